"""The benchmark report: Markdown and one figure, from the stored runs only (nothing runs here).

Statistics across seeds are :mod:`tuning.paper.replicates`' (:class:`Spread`: mean ± SE, median,
IQR, range; :class:`Across`: per-seed paired differences, their 95 % interval over seeds, the
Wilcoxon p, the win rate and the verdict). Each approach is scored by the regret of its own goal
(shared: one θ for every task against the best task-average; per task: one θ per task against
each task's optimum), as the oracle (best θ flown) and the inference (the recommendation).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from itertools import combinations
from pathlib import Path
from typing import Any

import numpy as np

from tuning.bench.landscape import landscape, markdown
from tuning.bench.runs import APPROACHES, RunResult
from tuning.paper.replicates import Across, Spread, trace_band
from tuning.tabular.truth import Truth

THRESHOLDS = (0.1, 0.05)  # s, regrets whose first reach is counted
FAMILIES = {"shared": "one θ for every task", "per-task": "one θ per task"}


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


def figure(runs: Sequence[RunResult], path: Path) -> None:
    """Regret against evaluations and against CPU, per family: mean ± SE band, median dashed."""
    import matplotlib  # noqa: PLC0415 - plotting only when a report is written

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    groups = _groups(runs)
    largest = {a: max(b for (x, b) in groups if x == a) for a, _ in groups}
    fig, axes = plt.subplots(2, 2, figsize=(12, 8.5), squeeze=False)
    for row, family in enumerate(FAMILIES):
        mine = [(a, groups[(a, largest[a])]) for a in largest if APPROACHES[a][0] == family]
        cpus = [c for _, rs in mine for r in rs for c in r.cpu_s if c > 0]
        cpu_grid = np.geomspace(min(cpus), max(cpus), 200) if cpus else np.array([1.0])
        for a, rs in mine:
            n, mean, se = trace_band([np.asarray(r.oracle) for r in rs])
            stack = np.vstack([np.asarray(r.oracle)[: len(n)] for r in rs])
            with warnings.catch_warnings():  # NaN before every task has an evaluation
                warnings.simplefilter("ignore", RuntimeWarning)
                med = np.nanmedian(stack, axis=0)
            (line,) = axes[row][0].plot(n, mean, label=f"{a} ({len(rs)} seeds)")
            axes[row][0].fill_between(n, mean - se, mean + se, color=line.get_color(), alpha=0.2)
            axes[row][0].plot(n, med, "--", color=line.get_color(), lw=0.8)
            on = np.vstack([_on_cpu(r, cpu_grid) for r in rs])
            _, cmean, cse = trace_band(list(on))
            late = ~np.isfinite(on).all(axis=0)  # before every seed has spent that much
            cmean, cse = np.where(late, np.nan, cmean), np.where(late, np.nan, cse)
            axes[row][1].plot(cpu_grid, cmean, color=line.get_color())
            axes[row][1].fill_between(
                cpu_grid, cmean - cse, cmean + cse, color=line.get_color(), alpha=0.2
            )
        for col, xlabel in enumerate(("evaluations", "CPU charged (s): mission rows + decisions")):
            ax = axes[row][col]
            ax.set_xlabel(xlabel)
            ax.set_ylabel(f"oracle regret (s), {FAMILIES[family]}")
            ax.set_yscale("symlog", linthresh=0.01)
            if col == 1:
                ax.set_xscale("log")
            ax.grid(alpha=0.3)
        axes[row][0].legend(fontsize=8)
    fig.suptitle("Simple regret of the best θ flown: mean ± SE over seeds (median dashed)")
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
    head = " | ".join(f"to ≤ {t} s" for t in THRESHOLDS)
    lines = [f"| approach | budget | {head} |", "| --- | --- |" + " --- |" * len(THRESHOLDS)]
    for (a, b), rs in groups.items():
        cells = []
        for t in THRESHOLDS:
            hits = [first_reach(r.oracle, t) for r in rs]
            reached = tuple(float(h) for h in hits if h is not None)
            cells.append(f"{Spread(reached).text()} ({len(reached)}/{len(rs)} seeds reached)")
        lines.append(f"| {a} | {b} | " + " | ".join(cells) + " |")
    return lines


def _pairs(groups: dict[tuple[str, int], list[RunResult]]) -> list[str]:
    lines = []
    budgets = sorted({b for _, b in groups})
    for family in FAMILIES:
        for b in budgets:
            names = [a for (a, bb) in groups if bb == b and APPROACHES[a][0] == family]
            if len(names) < 2:
                continue
            lines += [f"**{family}, budget {b}** (a − b regret per seed; negative: a better)", ""]
            for a, c in combinations(names, 2):
                for what in ("inference", "oracle"):
                    va = {r.seed: _value(r, what) for r in groups[(a, b)]}
                    vc = {r.seed: _value(r, what) for r in groups[(c, b)]}
                    diffs = {
                        s: va[s] - vc[s]
                        for s in sorted(va.keys() & vc.keys())
                        if math.isfinite(va[s] - vc[s])
                    }
                    lines.append(f"- {a} vs {c}, {what}: {Across(a, c, diffs).text()}")
            lines.append("")
    return lines


def _value(run: RunResult, what: str) -> float:
    return run.inference if what == "inference" else run.oracle[-1]


def write(
    md_path: Path, png_path: Path, runs: Sequence[RunResult], truth: Truth, info: dict[str, Any]
) -> None:
    """Write the report ``md_path`` and its figure ``png_path`` from ``runs``."""
    if not runs:
        raise ValueError("no finished runs to report")
    figure(runs, png_path)
    table, groups = truth.table, _groups(runs)
    meta = table.meta
    optima = ", ".join(f"task {t} {truth.task_optimum[p]:.3f} s" for p, t in enumerate(table.tasks))
    try:
        rel = png_path.relative_to(md_path.parent)
    except ValueError:
        rel = png_path
    lines = [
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
        "flown so far; *inference*: the campaign's confirmed recommendation (its confirmation "
        "flies up to 4 candidates per group after the budget, outside the budget and its CPU, "
        "so it can beat the oracle), Optuna's best trial. Cells: mean ± SE over seeds (median, "
        "IQR, range); in the paired lines “faster” reads “lower regret”.",
        "",
        f"![regret]({rel})",
        "",
        "## Final regret",
        "",
        *_final_table(groups),
        "",
        "## Evaluations to reach a regret (oracle)",
        "",
        *_reach_table(groups),
        "",
        "## Paired across seeds",
        "",
        *_pairs(groups),
        *markdown(landscape(truth)),
    ]
    md_path.write_text("\n".join(lines))
