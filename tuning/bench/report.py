"""The benchmark report: Markdown and one figure, from the stored runs only (nothing runs here).

Statistics across seeds are :mod:`tuning.paper.replicates`' (:class:`Spread`: mean ± SE, median,
IQR, range; :class:`Across`: per-seed paired differences, their 95 % interval over seeds, the
Wilcoxon p, the win rate and the verdict). Each approach is scored by the regret of its own goal
(shared: one θ for every task against the best task-average; per task: one θ per task against
each task's optimum), as the oracle (best θ flown) and the inference (the recommendation).

Sections: the table and whether its best task-average cell sits on the domain's bound; the seeds
of each run against the seed rule; the final regrets; the evaluations to reach 0.1 s and 0.05 s;
the paired comparisons; the landscape (:mod:`tuning.bench.landscape`); with a replicated MuJoCo
reproduction, its verdict beside the table's (:mod:`tuning.bench.mujoco`).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from itertools import combinations
from pathlib import Path
from typing import Any

import numpy as np

from tuning.bench.diagnosis import (
    ABLATED,
    DESIGN_SEEDS,
    ablation_lines,
    design_lines,
    paired,
    recommendation_lines,
    verdict_lines,
)
from tuning.bench.landscape import bound_sentence, landscape, markdown
from tuning.bench.runs import APPROACHES, RunResult
from tuning.paper.replicates import Across, Spread, trace_band
from tuning.tabular.truth import Truth

THRESHOLDS = (0.1, 0.05)  # s, regrets whose first reach is counted
FAMILIES = {"shared": "one θ for every task", "per-task": "one θ per task"}
MANY_SEEDS, FEW_SEEDS = 20, 10  # seeds asked of cheap and of costly runs
CHEAP_DECISIONS_S = 60.0  # s of decision CPU per run below which a run is cheap
DESIGN_SIZES = (3, 18)  # design per task of the reduced and the paper's budget
DODGE = 0.012  # share of the budget between the inference markers of neighbouring approaches


def _groups(runs: Sequence[RunResult]) -> dict[tuple[str, int], list[RunResult]]:
    """(approach, budget) → runs in seed order, approaches in :data:`APPROACHES` order."""
    out: dict[tuple[str, int], list[RunResult]] = {}
    order = list(APPROACHES)
    for r in sorted(runs, key=lambda r: (order.index(r.approach), r.budget, r.seed)):
        out.setdefault((r.approach, r.budget), []).append(r)
    return out


def first_reach(trace: Sequence[float], threshold: float) -> int | None:
    """Evaluations until the trace is ≤ ``threshold`` (1-based), None if never."""
    for i, v in enumerate(trace):
        if math.isfinite(v) and v <= threshold + 1e-12:
            return i + 1
    return None


def _on_cpu(run: RunResult, grid: np.ndarray) -> np.ndarray:
    """The run's oracle trace at CPU values ``grid`` (s): the last value charged by then."""
    cpu, trace = np.asarray(run.cpu_s), np.asarray(run.oracle)
    idx = np.searchsorted(cpu, grid, side="right") - 1
    return np.where(idx >= 0, trace[np.maximum(idx, 0)], np.nan)


def _families(groups: dict[tuple[str, int], list[RunResult]]) -> list[str]:
    """The families (:data:`FAMILIES` order) that have at least one run."""
    have = {APPROACHES[a][0] for a, _ in groups}
    return [f for f in FAMILIES if f in have]


def _trace_panel(ax: Any, rs: Sequence[RunResult], label: str) -> str:
    """Oracle regret against evaluations: mean ± SE band, median dashed; returns the colour."""
    n, mean, se = trace_band([np.asarray(r.oracle) for r in rs])
    stack = np.vstack([np.asarray(r.oracle)[: len(n)] for r in rs])
    with warnings.catch_warnings():  # NaN before every task has an evaluation
        warnings.simplefilter("ignore", RuntimeWarning)
        med = np.nanmedian(stack, axis=0)
    from matplotlib.colors import to_hex  # noqa: PLC0415 - plotting only when a report is written

    (line,) = ax.plot(n, mean, label=label)
    colour = to_hex(line.get_color())
    ax.fill_between(n, mean - se, mean + se, color=colour, alpha=0.2)
    ax.plot(n, med, "--", color=colour, lw=0.8)
    return colour


def _cpu_panel(ax: Any, rs: Sequence[RunResult], grid: np.ndarray, colour: str) -> None:
    """Oracle regret against CPU charged (s): mean ± SE where every seed has spent that much."""
    on = np.vstack([_on_cpu(r, grid) for r in rs])
    _, mean, se = trace_band(list(on))
    late = ~np.isfinite(on).all(axis=0)  # before every seed has spent that much
    mean, se = np.where(late, np.nan, mean), np.where(late, np.nan, se)
    ax.plot(grid, mean, color=colour)
    ax.fill_between(grid, mean - se, mean + se, color=colour, alpha=0.2)


def _inference_points(
    ax: Any,
    groups: dict[tuple[str, int], list[RunResult]],
    approach: str,
    colour: str,
    dodge: float = 0.0,
) -> None:
    """The inference regret (s) at each budget run: mean ± SE over seeds, a diamond at x = budget.

    ``dodge``: a shift of x by this share of the budget, so that approaches at one budget do not
    hide each other.
    """
    budgets = sorted(b for a, b in groups if a == approach)
    spreads = [Spread(tuple(r.inference for r in groups[(approach, b)])) for b in budgets]
    ax.errorbar(
        [b * (1.0 + dodge) for b in budgets],
        [s.mean for s in spreads],
        yerr=[0.0 if math.isnan(s.se) else s.se for s in spreads],
        fmt="D",
        color=colour,
        markersize=5,
        capsize=3,
        markeredgecolor="black",
        markeredgewidth=0.5,
    )


def figure(runs: Sequence[RunResult], path: Path) -> None:
    """Regret against evaluations and CPU, one row per family that has runs.

    Lines: the oracle regret (s) of the largest budget run, mean ± SE band over seeds, median
    dashed; diamonds: the inference regret (s) at each budget run, mean ± SE over seeds. The
    ablation's methods are left to the report's tables (unless nothing else ran).
    """
    import matplotlib  # noqa: PLC0415 - plotting only when a report is written

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415
    from matplotlib.lines import Line2D  # noqa: PLC0415
    from matplotlib.ticker import NullFormatter  # noqa: PLC0415

    drawn = [r for r in runs if r.approach not in ABLATED] or list(runs)  # the ablation: tables
    groups = _groups(drawn)
    families = _families(groups)
    largest = {a: max(b for (x, b) in groups if x == a) for a, _ in groups}
    fig, axes = plt.subplots(len(families), 2, figsize=(12, 4.3 * len(families)), squeeze=False)
    for row, family in enumerate(families):
        mine = [(a, groups[(a, largest[a])]) for a in largest if APPROACHES[a][0] == family]
        cpus = [c for _, rs in mine for r in rs for c in r.cpu_s if c > 0]
        cpu_grid = np.geomspace(min(cpus), max(cpus), 200) if cpus else np.array([1.0])
        for i, (a, rs) in enumerate(mine):
            colour = _trace_panel(axes[row][0], rs, f"{a} ({len(rs)} seeds)")
            _cpu_panel(axes[row][1], rs, cpu_grid, colour)
            _inference_points(axes[row][0], groups, a, colour, DODGE * (i - (len(mine) - 1) / 2))
        for col, xlabel in enumerate(("evaluations", "CPU charged (s): mission rows + decisions")):
            ax = axes[row][col]
            ax.set_xlabel(xlabel)
            ax.set_ylabel(f"regret (s), {FAMILIES[family]}")
            ax.set_yscale("symlog", linthresh=0.01)
            if col == 1:
                ax.set_xscale("log")
                ax.xaxis.set_minor_formatter(NullFormatter())
            ax.grid(alpha=0.3)
        handles, labels = axes[row][0].get_legend_handles_labels()
        marker = Line2D([], [], marker="D", color="grey", ls="none", markeredgecolor="black")
        axes[row][0].legend(
            [*handles, marker], [*labels, "inference at the budget (mean ± SE)"], fontsize=8
        )
    fig.suptitle(
        "Regret over seeds: the best θ flown (oracle: mean ± SE band, median dashed) and "
        "the recommendation (inference: diamonds)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _final_table(groups: dict[tuple[str, int], list[RunResult]]) -> list[str]:
    lines = [
        "| approach | goal | budget | seeds | oracle regret (s) | inference regret (s) | "
        "mission CPU (s) | decision CPU (s) |",
        "|" + " --- |" * 8,
    ]
    for (a, b), rs in groups.items():
        oracle = Spread(tuple(r.oracle[-1] for r in rs if math.isfinite(r.oracle[-1])))
        inference = Spread(tuple(r.inference for r in rs))
        lines.append(
            f"| {a} | {APPROACHES[a][0]} | {b} | {len(rs)} | {oracle.text()} | "
            f"{inference.text()} | {np.mean([r.mission_cpu_s for r in rs]):.0f} | "
            f"{np.mean([r.decision_cpu_s for r in rs]):.0f} |"
        )
    return lines


def _reach_table(groups: dict[tuple[str, int], list[RunResult]]) -> list[str]:
    """Per approach and budget, the evaluations until the oracle regret reaches each threshold."""
    head = " | ".join(f"to ≤ {t} s" for t in THRESHOLDS)
    lines = [f"| approach | budget | {head} |", "| --- | --- |" + " --- |" * len(THRESHOLDS)]
    for (a, b), rs in groups.items():
        cells = []
        for t in THRESHOLDS:
            hits = [first_reach(r.oracle, t) for r in rs]
            reached = tuple(float(h) for h in hits if h is not None)
            every = float(np.median([math.inf if h is None else h for h in hits]))
            median = "never" if math.isinf(every) else f"{every:.0f}"
            cells.append(
                f"median over all seeds {median}; the {len(reached)}/{len(rs)} seeds that "
                f"reached it: {Spread(reached).text()}"
            )
        lines.append(f"| {a} | {b} | " + " | ".join(cells) + " |")
    return lines


def seeds_lines(groups: dict[tuple[str, int], list[RunResult]]) -> list[str]:
    """Which runs have ≥ :data:`MANY_SEEDS` seeds and which fewer, against the seed rule."""
    many, fewer = [], []
    for (a, b), rs in groups.items():
        cpu = float(np.mean([r.decision_cpu_s for r in rs]))
        asked = MANY_SEEDS if cpu < CHEAP_DECISIONS_S else FEW_SEEDS
        met = "met" if len(rs) >= asked else "**not met**"
        text = f"{a} at {b} ({len(rs)} seeds; decisions {cpu:.0f} s CPU per run: ≥ {asked} {met})"
        (many if len(rs) >= MANY_SEEDS else fewer).append(text)
    return [
        f"Seeds: ≥ {MANY_SEEDS} where a run's decisions cost under {CHEAP_DECISIONS_S:.0f} s of "
        f"CPU, ≥ {FEW_SEEDS} otherwise.",
        "",
        f"- ≥ {MANY_SEEDS} seeds: " + ("; ".join(many) or "none") + ".",
        f"- fewer than {MANY_SEEDS}: " + ("; ".join(fewer) or "none") + ".",
    ]


def _pairs(groups: dict[tuple[str, int], list[RunResult]]) -> list[str]:
    lines = []
    budgets = sorted({b for _, b in groups})
    for family in FAMILIES:
        for b in budgets:
            names = [a for (a, bb) in groups if bb == b and APPROACHES[a][0] == family
                     and a not in ABLATED]  # fmt: skip
            if len(names) < 2:
                continue
            lines += [f"**{family}, budget {b}** (a − b regret per seed; negative: a better)", ""]
            for a, c in combinations(names, 2):
                for what in ("inference", "oracle"):
                    diffs = paired(groups[(a, b)], groups[(c, b)], what).diffs
                    lines.append(f"- {a} vs {c}, {what}: {Across(a, c, diffs).text()}")
            lines.append("")
    return lines


def _head(truth: Truth, info: dict[str, Any], figure_link: str) -> list[str]:
    """The report's title, provenance, table and scoring paragraphs (Markdown lines)."""
    table, meta = truth.table, truth.table.meta
    optima = ", ".join(f"task {t} {truth.task_optimum[p]:.3f} s" for p, t in enumerate(table.tasks))
    return [
        "# The tuning problem as a benchmark: regret on the tabulated objective",
        "",
        f"Written by `{info['command']}` from the runs stored in `{info['results']}` "
        f"(total wall time of the runs {info['wall_s']:.0f} s on this machine).",
        "",
        f"Table `{info['table']}` (digest {table.digest}): profile "
        f"{meta.get('profile_name')}, planner {meta.get('planner')}, grid m "
        f"{list(table.grid.m_values)} × {len(table.grid.t_values)} T × "
        f"{len(table.grid.delta_values)} δ_opt, tasks "
        f"{list(table.tasks)}, code {meta.get('code_version')}, mission CPU of all rows "
        f"{table.cpu_s.sum():.0f} s. Optima: {optima}; task average "
        f"{truth.average_optimum:.3f} s at {truth.average_argmin().as_dict()}.",
        "",
        "Regret (s): shared approaches are scored by one θ for every task against the best "
        "task-average score, per-task ones by one θ per task against each task's optimum; "
        "failing θ score their task's worst success + 10 % of its range. *Oracle*: the best θ "
        "flown so far; *inference*: the campaign's recommendation — under the average "
        "approach's racing methods (the default) the best θ flown on every task inside the "
        "budget; under the others (the paper's) the confirmed recommendation, whose "
        "confirmation flies up to 4 candidates per group after the budget, outside the budget "
        "and its CPU, so it can beat the oracle — and Optuna's best trial. Cells: mean ± SE over "
        "seeds (median, IQR, range); in the paired lines “faster” reads “lower regret”.",
        "",
        f"![regret]({figure_link})",
        "",
    ]


def write(
    md_path: Path,
    png_path: Path,
    runs: Sequence[RunResult],
    truth: Truth,
    info: dict[str, Any],
    replicates: Path | None = None,
) -> None:
    """Write the report ``md_path`` and its figure ``png_path`` from ``runs``.

    ``replicates``: a replicated MuJoCo reproduction's folder (its ``evaluation.db``), placed
    beside the table's statistics (:mod:`tuning.bench.mujoco`); None: no such section.
    """
    if not runs:
        raise ValueError("no finished runs to report")
    figure(runs, png_path)
    groups = _groups(runs)
    try:
        rel = png_path.relative_to(md_path.parent).as_posix()
    except ValueError:
        rel = png_path.as_posix()
    land = landscape(truth)
    lines = [
        *_head(truth, info, rel),
        bound_sentence(land),
        "",
        *seeds_lines(groups),
        "",
        "## Final regret",
        "",
        *_final_table(groups),
        "",
        "## The defaults against their peers",
        "",
        *verdict_lines(groups),
        "## Diagnosis: where the recommendation lands",
        "",
        f"The initial design's m (share of the design's points over {len(DESIGN_SEEDS)} seeds, "
        "six tasks): the paper's rule cycles m within each task, so a design of 3 per task "
        "never flies m ≥ 5, where the optimum lies; the strata rule spreads every task's "
        "points over the range of m.",
        "",
        *design_lines(len(truth.table.tasks), DESIGN_SIZES),
        "",
        "Where the shared approaches' recommendations land, and the regret the recommendation "
        "adds to the best θ the run flew (negative: the recommendation beat every flown θ, as "
        "a confirmation outside the budget can):",
        "",
        *recommendation_lines(groups, truth.average_argmin().m),
        "",
        "## Ablation: the MTBO approaches' levers",
        "",
        *ablation_lines(groups),
        "## Evaluations to reach a regret (oracle)",
        "",
        *_reach_table(groups),
        "",
        "## Paired across seeds",
        "",
        *_pairs(groups),
        *markdown(land),
    ]
    if replicates is not None:
        from tuning.bench.mujoco import section  # noqa: PLC0415 - the replicates' readers

        lines += section(replicates, truth, runs)
    md_path.write_text("\n".join(lines))
