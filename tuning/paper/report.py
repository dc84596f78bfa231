"""The reproduction's report (``<out>.md``) and figures, written only from the stored data.

Every number in the report is computed here from the study databases, the evaluation database
and the paper's own values (``tuning/defaults/paper_*.yaml``); no figure is typed by hand. The
statistics are the ones :mod:`tuning.paper.evaluate` uses: mean mission time over successful
missions
± the 95 % Student-t half-width. A *paired* difference compares two sets on the same scenario and
mission seed (both successful), so scenario-to-scenario spread cancels.

Files in ``<out>``: ``results.csv`` (one row per evaluation mission), ``mission_time.png``,
``convergence.png`` (all campaigns), ``convergence_<campaign>.png`` (per task), ``paired.png``.
"""

from __future__ import annotations

import csv
import datetime as dt
import math
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mjswarm.compute import resolve_profile
from mjswarm.errors import read_yaml
from mjswarm.params import (
    DEFAULT_BACKEND,
    N_BASE_TASKS,
    ParamSet,
    PlannerLimits,
    load_param_file,
    parse_param_set,
    write_param_file,
)
from tuning.campaign.loop import plot_convergence
from tuning.campaign.store import StoredEval, Study
from tuning.paper import confirm_report
from tuning.paper import evaluate as ev
from tuning.paper.evalstore import StoredMission

if TYPE_CHECKING:
    from tuning.paper.reproduce import CampaignPlan, Reproduction

PAPER_TABLE2 = ev.DEFAULTS_DIR / "paper_table2.yaml"  # the paper's Table 2 mission times
PAPER_SETS = {"average": "paper_average", "single": "paper_single"}  # campaign → paper set
CSV_FIELDS = (
    "set", "size", "scenario", "trial", "scenario_seed", "seed", "success", "status", "reason",
    "mission_time", "min_separation", "cpu_time", "wall_time",
)  # fmt: skip


def paper_table2() -> dict[str, dict[int, float]]:
    """The paper's Table 2: approach (average, single) → swarm size → mean T_m (s)."""
    raw = read_yaml(PAPER_TABLE2, "paper table")["mission_time"]
    return {k: {int(n): float(t) for n, t in v.items()} for k, v in raw.items()}


@dataclass(frozen=True)
class CampaignData:
    """One campaign as stored: its plan, settings, evaluations and rounds."""

    plan: CampaignPlan
    total: int  # evaluations at this scale
    evals: list[StoredEval]
    rounds: list[dict[str, Any]]
    n_design: int

    @property
    def finished(self) -> list[StoredEval]:
        """Evaluations with a record, in index order."""
        return [e for e in self.evals if e.record is not None]

    @property
    def complete(self) -> bool:
        """Every evaluation of the budget finished."""
        return len(self.finished) >= self.total

    def repeats(self) -> int:
        """Finished evaluations whose (θ, task) had been flown before in the campaign."""
        seen: set[tuple] = set()
        n = 0
        for e in self.finished:
            key = (e.spec.task, int(e.spec.params["m"]), e.spec.params["T"],
                   e.spec.params["delta_opt"])  # fmt: skip
            n += key in seen
            seen.add(key)
        return n

    def eval_cpu(self) -> float:
        """s, host CPU of the finished evaluations."""
        return float(sum(e.record.cpu_s for e in self.finished))

    def optimiser_cpu(self) -> float:
        """s, host CPU of the decisions (GP fits and acquisition) over every round."""
        return float(sum(r["optimiser_cpu_s"] for r in self.rounds))

    def cumulative(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per finished evaluation (index order): count, campaign CPU so far (s), task-mean best.

        The task-mean best is the mean over the base tasks of the best successful mission time
        observed so far on each (nan until every task has a success). The CPU charges each round's
        decision to its first evaluation.
        """
        optimiser = {r["round"]: r["optimiser_cpu_s"] for r in self.rounds}
        charged: set[int] = set()
        best = np.full(N_BASE_TASKS, np.inf)
        count, cpu, mean_best, spent = [], [], [], 0.0
        for k, e in enumerate(self.finished, start=1):
            if e.round not in charged:
                spent += optimiser.get(e.round, 0.0)
                charged.add(e.round)
            spent += e.record.cpu_s
            if e.record.success:
                best[e.spec.task] = min(best[e.spec.task], e.record.mission_time)
            count.append(k)
            cpu.append(spent)
            mean_best.append(float(best.mean()) if np.isfinite(best).all() else math.nan)
        return np.array(count), np.array(cpu), np.array(mean_best)


def load_campaigns(repro: Reproduction) -> list[CampaignData]:
    """Every campaign of the reproduction as stored (studies opened with their settings)."""
    from tuning.paper.reproduce import CAMPAIGNS, study_path

    out = []
    for plan in CAMPAIGNS:
        settings = repro.settings[plan.name]
        study = Study(study_path(repro.out, plan.name), plan.name, plan.approach,
                      settings.identity())  # fmt: skip
        try:
            evals, rounds = study.evaluations(), study.rounds()
        finally:
            study.close()
        n_design = settings.init_per_task * len(settings.tasks)
        out.append(CampaignData(plan, repro.campaign_total(plan), evals, rounds, n_design))
    return out


@dataclass(frozen=True)
class Stat:
    """Mean ± 95 % t half-width of successful mission times, and success counts."""

    n: int  # values (successful missions, or pairs)
    flown: int  # missions flown (or pairs attempted)
    mean: float | None
    ci95: float | None

    def text(self, with_success: bool = True) -> str:
        """``mean ± ci (succ/flown)`` as the tables print it."""
        if self.mean is None:
            value = "—"
        elif self.ci95 is None:
            value = f"{self.mean:.2f}"
        else:
            value = f"{self.mean:.2f} ± {self.ci95:.2f}"
        return f"{value} ({self.n}/{self.flown})" if with_success else value


def stat(values: Sequence[float], flown: int) -> Stat:
    """:class:`Stat` of ``values`` out of ``flown``."""
    if not values:
        return Stat(0, flown, None, None)
    mean, ci = ev.t_interval(values)
    return Stat(len(values), flown, mean, ci)


def table2(missions: Sequence[StoredMission]) -> dict[tuple[str, int], Stat]:
    """(set, size) → statistics of its missions."""
    groups: dict[tuple[str, int], list[StoredMission]] = {}
    for m in missions:
        groups.setdefault((m.set_name, m.size), []).append(m)
    return {
        key: stat([m.mission_time for m in rows if m.success], len(rows))
        for key, rows in groups.items()
    }


def paired(missions: Sequence[StoredMission], a: str, b: str) -> dict[int, Stat]:
    """Per size, statistics of T_m(a) − T_m(b) over (scenario, trial) where both flew.

    ``n`` counts the pairs in which both succeeded (the differences), ``flown`` the pairs flown.
    """
    out: dict[int, Stat] = {}
    for size in sorted({m.size for m in missions if m.set_name == a}):
        s = paired_over(missions, a, b, {size})
        if s.flown:
            out[size] = s
    return out


def paired_over(missions: Sequence[StoredMission], a: str, b: str, sizes: Collection[int]) -> Stat:
    """Statistics of T_m(a) − T_m(b) pooled over ``sizes``, paired per (size, scenario, trial).

    ``n`` counts the pairs in which both succeeded (the differences), ``flown`` the pairs flown.
    """
    by_key = {m.key: m for m in missions}
    diffs, flown = [], 0
    for m in missions:
        if m.set_name != a or m.size not in sizes:
            continue
        other = by_key.get((b, m.size, m.scenario, m.trial))
        if other is None:
            continue
        flown += 1
        if m.success and other.success:
            diffs.append(m.mission_time - other.mission_time)
    return stat(diffs, flown)


def write_csv(path: Path, missions: Sequence[StoredMission]) -> None:
    """results.csv: one row per stored evaluation mission (columns :data:`CSV_FIELDS`)."""
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=CSV_FIELDS)
        writer.writeheader()
        for m in missions:
            res = m.result or {}
            row = {
                "set": m.set_name, "size": m.size, "scenario": m.scenario, "trial": m.trial,
                "scenario_seed": m.scenario_seed, "seed": m.seed,
                "success": str(m.success).lower(), "status": m.status, "reason": m.reason,
                "mission_time": m.mission_time, "min_separation": res.get("min_separation"),
                "cpu_time": round(m.cpu_s, 4), "wall_time": round(m.wall_s, 4),
            }  # fmt: skip
            writer.writerow({k: "" if v is None else v for k, v in row.items()})


def _theta(p: dict[str, Any] | None) -> list[str]:
    if p is None:
        return ["", "", ""]
    return [str(int(p["m"])), f"{p['T']:.3f}", f"{p['delta_opt']:.3f}"]


def _theta_of(param_set: ParamSet | None, task: int | None) -> dict[str, Any] | None:
    """θ of ``task`` (None: the shared θ) in ``param_set`` as a dict, or None."""
    if param_set is None:
        return None
    if param_set.shared is not None:
        return param_set.shared.as_dict()
    if task is None or param_set.per_task is None or task not in param_set.per_task:
        return None
    return param_set.per_task[task].as_dict()


def _rows_table1(sets: dict[str, dict[str, Any]], campaigns: Sequence[CampaignData]) -> list[str]:
    paper = {k: load_param_file(ev.DEFAULT_SETS[v]) for k, v in PAPER_SETS.items()}
    lines = [
        "| method | task | m | T [s] | δ_opt [s] | paper m | paper T [s] | paper δ_opt [s] |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for c in campaigns:
        raw = sets.get(c.plan.name)
        found = None if raw is None else parse_param_set(raw, c.plan.name)
        ref = paper.get(c.plan.name)
        status = "" if c.complete else " (campaign not finished)"
        per_task = [ps.per_task for ps in (found, ref) if ps is not None and ps.per_task]
        keys: list[int | None] = sorted(per_task[0]) if per_task else [None]
        for k, key in enumerate(keys):
            label = c.plan.label + status if k == 0 else ""
            cols = _theta(_theta_of(found, key)) + _theta(_theta_of(ref, key))
            lines.append(
                f"| {label} | {'all' if key is None else key} | " + " | ".join(cols) + " |"
            )
    return lines


def set_labels(campaigns: Sequence[CampaignData]) -> dict[str, str]:
    """Evaluation set name → column label."""
    labels = {"hand_tuned": "hand-tuned", "paper_average": "paper's average θ",
              "paper_single": "paper's single θ"}  # fmt: skip
    labels.update({c.plan.name: c.plan.label for c in campaigns})
    return labels


def _rows_table2(
    cells: dict[tuple[str, int], Stat], names: Sequence[str], sizes: Sequence[int],
    labels: dict[str, str],
) -> list[str]:  # fmt: skip
    paper = paper_table2()
    cols = ["size"] + [labels[n] for n in names] + ["paper: average", "paper: single"]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---:|" * len(cols)]
    for size in sizes:
        row = [str(size)]
        for name in names:
            cell = cells.get((name, size))
            row.append("not flown" if cell is None else cell.text())
        row += [_num(paper["average"].get(size)), _num(paper["single"].get(size))]
        lines.append("| " + " | ".join(row) + " |")
    return lines


def _num(value: float | None, digits: int = 2) -> str:
    return "" if value is None else f"{value:.{digits}f}"


def _signed(s: Stat) -> str:
    if s.mean is None:
        return "—"
    return f"{s.mean:+.2f}" + ("" if s.ci95 is None else f" ± {s.ci95:.2f}")


def _rows_paired(pairs: dict[int, Stat], sizes: Sequence[int]) -> list[str]:
    paper = paper_table2()
    lines = [
        "| size | pairs (both succeeded / flown) | single − average [s] | significant | "
        "paper: single − average [s] |",
        "|---:|---:|---:|---|---:|",
    ]
    for size in sizes:
        s = pairs.get(size)
        p_diff = None
        if size in paper["single"] and size in paper["average"]:
            p_diff = paper["single"][size] - paper["average"][size]
        if s is None:
            lines.append(
                f"| {size} | not flown | | | {'' if p_diff is None else f'{p_diff:+.2f}'} |"
            )
            continue
        verdict = _significance(s, "single", "average")
        lines.append(
            f"| {size} | {s.n}/{s.flown} | {_signed(s)} | {verdict} | "
            f"{'' if p_diff is None else f'{p_diff:+.2f}'} |"
        )
    return lines


def _significance(s: Stat, first: str = "first", second: str = "second") -> str:
    """Which of a − b is faster when the 95 % interval excludes 0 ("no" if it does not)."""
    if s.mean is None or s.ci95 is None:
        return "—"
    if s.mean + s.ci95 < 0:
        return f"yes: {first} faster"
    if s.mean - s.ci95 > 0:
        return f"yes: {second} faster"
    return "no"


def _rows_comparisons(
    comparisons: dict[tuple[str, str], dict[int, Stat]], sizes: Sequence[int]
) -> list[str]:
    """Table: one row per size, one column per paired comparison (except single − average)."""
    keys = [k for k in comparisons if k != ("single", "average")]
    lines = ["| size | " + " | ".join(f"{a} − {b} [s]" for a, b in keys) + " |",
             "|---:|" + "---:|" * len(keys)]  # fmt: skip
    for size in sizes:
        cols = []
        for key in keys:
            st = comparisons[key].get(size)
            cols.append("" if st is None else f"{_signed(st)} ({st.n}/{st.flown})")
        lines.append(f"| {size} | " + " | ".join(cols) + " |")
    return lines


def _percent(part: float, whole: float) -> str:
    return f"{100 * part / whole:.1f} %" if whole else "—"


def _rows_planner(missions: Sequence[StoredMission], names: Sequence[str],
                  labels: dict[str, str]) -> list[str]:  # fmt: skip
    """Table: per set, the planner's behaviour over its evaluation missions (from the results)."""
    lines = [
        "| set | missions | worst separation [m] | replans | rejected | starved | CCP iterations "
        "per replan | detours per mission | invariant violations |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name in names:
        res = [m.result for m in missions if m.set_name == name and m.result is not None]
        if not res:
            continue
        seps = [r["min_separation"] for r in res if r.get("min_separation") is not None]
        replans = sum(r["replans"] for r in res)
        share = {key: _percent(sum(r[key] for r in res), replans)
                 for key in ("rejected_plans", "starvation")}  # fmt: skip
        per_replan = sum(r["accepted_iterations"] for r in res) / replans if replans else 0.0
        lines.append(
            f"| {labels.get(name, name)} | {len(res)} | {min(seps) if seps else math.nan:.3f} | "
            f"{replans} | {share['rejected_plans']} | {share['starvation']} | {per_replan:.2f} | "
            f"{sum(r['detours'] for r in res) / len(res):.2f} | "
            f"{sum(r['invariant_violations'] for r in res)} |"
        )
    return lines


def _rows_cost(campaigns: Sequence[CampaignData]) -> list[str]:
    lines = [
        "| campaign | evaluations | failures | repeated (θ, task) | CPU of missions [s] | "
        "CPU of the optimiser [s] | campaign CPU [s] | × average |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    base = next((c for c in campaigns if c.plan.name == "average"), None)
    base_cpu = None if base is None else base.eval_cpu() + base.optimiser_cpu()
    for c in campaigns:
        total = c.eval_cpu() + c.optimiser_cpu()
        fails = sum(1 for e in c.finished if not e.record.success)
        ratio = f"{total / base_cpu:.2f}" if base_cpu else ""
        lines.append(
            f"| {c.plan.label} | {len(c.finished)}/{c.total} | {fails} | {c.repeats()} | "
            f"{c.eval_cpu():.0f} | "
            f"{c.optimiser_cpu():.0f} | {total:.0f} | {ratio} |"
        )
    return lines


def _plot_convergence_all(path: Path, campaigns: Sequence[CampaignData]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_n, ax_cpu) = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for c in campaigns:
        count, cpu, best = c.cumulative()
        if not np.isfinite(best).any():
            continue
        ax_n.step(count, best, where="post", label=c.plan.label)
        ax_cpu.step(cpu, best, where="post", label=c.plan.label)
    from matplotlib.ticker import NullFormatter

    if campaigns:
        ax_n.axvline(campaigns[0].n_design, color="grey", linestyle=":", label="end of design")
    ax_n.set_xlabel("evaluations")
    ax_cpu.set_xlabel("campaign CPU [s]: missions + optimiser")
    ax_cpu.set_xscale("log")
    ax_cpu.xaxis.set_minor_formatter(NullFormatter())
    ax_n.set_ylabel("task-mean best T_m so far [s]")
    ax_n.legend(fontsize=8)
    for ax in (ax_n, ax_cpu):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _plot_paired(path: Path, pairs: dict[str, dict[int, Stat]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for i, (label, per) in enumerate(pairs.items()):
        sizes = [s for s, v in sorted(per.items()) if v.mean is not None]
        x = np.array(sizes, dtype=float) + 0.1 * (i - (len(pairs) - 1) / 2)
        y = [per[s].mean for s in sizes]
        err = [per[s].ci95 or 0.0 for s in sizes]
        ax.errorbar(x, y, yerr=err, marker="o", capsize=3, label=label)
    paper = paper_table2()
    sizes = sorted(paper["single"])
    ax.plot(sizes, [paper["single"][s] - paper["average"][s] for s in sizes], "k--", marker="x",
            label="paper: single − average")  # fmt: skip
    ax.axhline(0.0, color="grey", linewidth=0.8)
    ax.set_xlabel("swarm size [drones]")
    ax.set_ylabel("paired difference of T_m [s] (95 % CI)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _stat_cells(cells: dict[tuple[str, int], Stat], names: Sequence[str]) -> list[ev.Cell]:
    return [
        ev.Cell(name, size, s.flown, s.n, s.mean, s.ci95, None)
        for name in names
        for (n, size), s in sorted(cells.items(), key=lambda kv: kv[0][1])
        if n == name
    ]


def _when(t: float | None) -> str:
    if t is None:
        return "—"
    return dt.datetime.fromtimestamp(t, tz=dt.UTC).strftime("%Y-%m-%d %H:%M UTC")


def _paper_diffs(paper: dict[str, dict[int, float]], sizes: Sequence[int]) -> str:
    """The paper's single − average per size, as text."""
    return ", ".join(
        f"{paper['single'][n] - paper['average'][n]:+.2f} s at {n}"
        for n in sizes
        if n in paper["single"] and n in paper["average"]
    )


COMPARISONS: tuple[tuple[str, str], ...] = (  # paired (a, b): T_m(a) − T_m(b), same missions
    ("single", "average"),
    ("average", "independent"),
    ("average", "random"),
    ("single", "hand_tuned"),
    ("average", "paper_average"),
    ("single", "paper_single"),
)


def pair_summary(per: dict[int, Stat], a: str, b: str) -> str:
    """Where ``a`` or ``b`` is significantly faster (95 % interval of a − b excludes 0)."""
    faster = [n for n, v in sorted(per.items()) if _significance(v) == "yes: first faster"]
    slower = [n for n, v in sorted(per.items()) if _significance(v) == "yes: second faster"]
    tied = [n for n in sorted(per) if n not in faster and n not in slower]
    parts = []
    if faster:
        parts.append(f"{a} faster at {', '.join(map(str, faster))} drones")
    if slower:
        parts.append(f"{b} faster at {', '.join(map(str, slower))} drones")
    if tied:
        parts.append(f"no significant difference at {', '.join(map(str, tied))}")
    return "; ".join(parts)


def _bound_note(theta: dict[str, Any]) -> str:
    from mjswarm.params import DELTA_RANGE, T_RANGE

    notes = []
    for key, (lo, hi), name in (("T", T_RANGE, "T"), ("delta_opt", DELTA_RANGE, "δ_opt")):
        span = hi - lo
        if theta[key] <= lo + 0.01 * span:
            notes.append(f"{name} at the lower bound of the domain")
        elif theta[key] >= hi - 0.01 * span:
            notes.append(f"{name} at the upper bound of the domain")
    return "" if not notes else " (" + ", ".join(notes) + ")"


def table1_findings(sets: dict[str, dict[str, Any]]) -> list[str]:
    """Sentences comparing the θ found with the paper's Table 1."""
    out = []
    for name, paper_name in PAPER_SETS.items():
        if name not in sets:
            continue
        found = parse_param_set(sets[name], name)
        ref = load_param_file(ev.DEFAULT_SETS[paper_name])
        keys: list[int | None] = sorted(ref.per_task) if ref.per_task else [None]
        parts = []
        for key in keys:
            mine, theirs = _theta_of(found, key), _theta_of(ref, key)
            if mine is None or theirs is None:
                continue
            where = "" if key is None else f"task {key}: "
            parts.append(
                f"{where}m {int(mine['m'])} vs {int(theirs['m'])}, T {mine['T']:.2f} vs "
                f"{theirs['T']:.2f} s, δ_opt {mine['delta_opt']:.3f} vs "
                f"{theirs['delta_opt']:.3f} s{_bound_note(mine)}"
            )
        same_m = sum(
            1
            for key in keys
            if (_theta_of(found, key) or {}).get("m") == (_theta_of(ref, key) or {}).get("m")
        )
        out.append(
            f"**Table 1, {name} approach** (here vs the paper): "
            + "; ".join(parts)
            + f". m agrees in {same_m} of {len(keys)}."
        )
    return out


def _share(c: CampaignData) -> str:
    return _percent(c.optimiser_cpu(), c.eval_cpu() + c.optimiser_cpu())


def budget_findings(
    sets: dict[str, dict[str, Any]], missions: Sequence[StoredMission]
) -> list[str]:
    """Why a tuned δ_opt sits at the domain's lower bound, from the evaluation's planner stats."""
    from mjswarm.params import DELTA_RANGE

    out = []
    for name in PAPER_SETS:
        if name not in sets:
            continue
        found = parse_param_set(sets[name], name)
        thetas = [found.shared] if found.shared else list((found.per_task or {}).values())
        low = [p for p in thetas if p is not None and p.delta_opt <= DELTA_RANGE[0] * 1.01]
        res = [m.result for m in missions if m.set_name == name and m.result is not None]
        replans = sum(r["replans"] for r in res)
        if not low or not replans:
            continue
        starved = sum(r["starvation"] for r in res)
        per = sum(r["accepted_iterations"] for r in res) / replans
        hand = [m.result for m in missions if m.set_name == "hand_tuned" and m.result is not None]
        hand_replans = sum(r["replans"] for r in hand)
        hand_theta = load_param_file(ev.DEFAULT_SETS["hand_tuned"]).shared
        compare = (
            ""
            if not hand_replans or hand_theta is None
            else f" (the hand-tuned δ_opt = {hand_theta.delta_opt:g} s: "
            f"{sum(r['accepted_iterations'] for r in hand) / hand_replans:.2f})"
        )
        out.append(
            f"**Why δ_opt sits at its lower bound** ({name} set, {len(low)} of {len(thetas)} θ): "
            f"over its evaluation missions {_percent(starved, replans)} of the replans were "
            f"starved and a replan accepted {per:.2f} CCP iterations on average{compare}. The "
            "convex–concave iterations converge within what the shortest budget buys on the "
            f"modelled onboard computer (profile `{res[0].get('compute_profile', 'default')}`), "
            "so a longer δ_opt only adds latency: a plan starts δ_opt after its replan. A slower "
            "onboard computer (`--compute-scale`, or a profile of the paper's) is expected to "
            "move the optimum up; not measured here."
        )
    return out


def findings(
    campaigns: Sequence[CampaignData],
    sets: dict[str, dict[str, Any]],
    cells: dict[tuple[str, int], Stat],
    comparisons: dict[tuple[str, str], dict[int, Stat]],
    sizes: Sequence[int],
) -> list[str]:
    """The point-by-point comparison with the paper, as sentences computed from the data."""
    paper = paper_table2()
    pairs = comparisons.get(("single", "average"), {})
    transfer = comparisons.get(("average", "independent"), {})
    out: list[str] = table1_findings(sets)
    small = [s for s in sizes if s <= 4 and s in pairs and pairs[s].mean is not None]
    large = [s for s in sizes if s >= 8 and s in pairs and pairs[s].mean is not None]
    if small:
        text = ", ".join(f"{_signed(pairs[s])} s at {s}" for s in small)
        sig = [s for s in small if _significance(pairs[s]).startswith("yes")]
        verdict = (
            "agrees (no size with a 95 % interval excluding 0)"
            if not sig
            else f"differs at {', '.join(map(str, sig))} drones (interval excludes 0)"
        )
        out.append(
            "**Small swarms (2–4 drones).** The paper: comparable, a slight advantage for the "
            f"average set (single − average {_paper_diffs(paper, small)}). "
            f"Here single − average is {text}: {verdict}."
        )
    if large:
        text = ", ".join(f"{_signed(pairs[s])} s at {s}" for s in large)
        faster = [s for s in large if _significance(pairs[s]) == "yes: first faster"]
        slower = [s for s in large if _significance(pairs[s]) == "yes: second faster"]
        means = [pairs[s].mean for s in large]
        growing = all(b <= a for a, b in zip(means, means[1:], strict=False))
        if len(faster) == len(large):
            verdict = "agrees: the single-task set is faster at every size, significantly"
        elif slower:
            verdict = (f"does not agree: the average set is significantly faster at "
                       f"{', '.join(map(str, slower))} drones")  # fmt: skip
        elif faster:
            verdict = (f"agrees in part: significant at {', '.join(map(str, faster))} drones, "
                       "within the noise elsewhere")  # fmt: skip
        else:
            verdict = "not reproduced: no size with a 95 % interval excluding 0"
        gap = "the gap grows with the swarm" if growing else "the gap does not grow monotonically"
        out.append(
            "**Large swarms (8–12 drones).** The paper: the single-task set is consistently faster "
            "and the gap grows with the swarm "
            f"({_paper_diffs(paper, large)}). "
            f"Here single − average is {text}: {verdict}; {gap}."
        )
    by = {c.plan.name: c for c in campaigns}
    if "average" in by and "single" in by and by["average"].finished and by["single"].finished:
        a, s = by["average"], by["single"]
        ratio = (s.eval_cpu() + s.optimiser_cpu()) / max(a.eval_cpu() + a.optimiser_cpu(), 1e-9)
        per_eval = (s.eval_cpu() / len(s.finished)) / max(a.eval_cpu() / len(a.finished), 1e-9)
        state = "" if a.complete and s.complete else " (so far; a campaign is not finished)"
        out.append(
            "**Cost.** The paper: the single-task approach needs nearly an order of magnitude more "
            f"computation. Here its campaign CPU is {ratio:.1f}× the average approach's{state}: "
            f"{len(s.finished)} vs {len(a.finished)} missions, {per_eval:.2f}× the CPU per "
            f"mission; the optimiser's share of the campaign CPU is {_share(s)} (single) and "
            f"{_share(a)} (average)."
        )
    if transfer:
        text = ", ".join(f"{_signed(v)} s at {k}" for k, v in sorted(transfer.items()))
        sig = [k for k, v in transfer.items() if _significance(v).startswith("yes")]
        out.append(
            "**Transfer of the multi-task GP** (not in the paper). The same average approach with "
            "one independent GP per task, at the same number of evaluations: MTGP − independent "
            f"is {text}: {pair_summary(transfer, 'the multi-task GP', 'independent GPs')}"
            + (
                " — at this budget the task covariance buys no measurable mission time."
                if not sig
                else "."
            )
        )
    ours = [(n, cells[("average", n)].mean) for n in sizes if ("average", n) in cells]
    ours = [(n, t) for n, t in ours if t is not None]
    if ours:
        text = ", ".join(f"{t:.2f} vs {paper['average'][n]:.2f} s at {n}" for n, t in ours
                         if n in paper["average"])  # fmt: skip
        out.append(
            "**Absolute mission times** of the average set, here vs the paper: " + text + ". "
            "The vehicles, controllers, limits and solvers differ, and the random chords of the "
            "circle scenarios are not the paper's, so only the comparisons between sets carry over."
        )
    for (a, b), per in comparisons.items():
        if (a, b) in (("single", "average"), ("average", "independent")) or not per:
            continue
        out.append(f"**{a} vs {b}** (paired, same missions): {pair_summary(per, a, b)}.")
    for c in campaigns:
        count, _, best = c.cumulative()
        if len(best) and np.isfinite(best[-1]):
            design = best[min(c.n_design, len(best)) - 1]
            out.append(
                f"**Convergence, {c.plan.label}.** Mean over tasks of the best T_m observed: "
                + (f"{design:.2f} s after the initial design, " if np.isfinite(design) else "")
                + f"{best[-1]:.2f} s after {count[-1]} evaluations."
            )
    return out


def _cpus_of(results: list[dict[str, Any] | None]) -> str:
    """The CPUs (model, SIMD level, BLAS kernel) that flew the stored missions, with counts."""
    counts: dict[str, int] = {}
    for r in results:
        if r is not None:
            cpu = r.get("host") or "CPU not recorded (flown before issue 21)"
            counts[cpu] = counts.get(cpu, 0) + 1
    return "; ".join(f"{cpu}: {n} missions" for cpu, n in sorted(counts.items())) or "—"


def setup_differences(repro: Reproduction) -> list[str]:
    """What the reproduction does differently from the paper, from the code's own settings."""
    avg, single = repro.settings["average"], repro.settings["single"]
    from mjswarm.scene import TIMESTEP

    profile = resolve_profile(repro.compute_profile)
    charged = (
        f"in the modelled mode: profile `{profile.name}`, an onboard computer {profile.speedup:g}× "
        "the calibration machine, so that a θ's cost does not depend on the host"
        if repro.compute == "modelled"
        else "as the thread CPU time of the host (measured mode: results depend on the machine)"
    )
    return [
        f"Simulator and vehicle: MuJoCo at {1 / TIMESTEP:g} Hz with a Crazyflie-class quadrotor "
        "(`models/cf2.yaml`) under a geometric SE(3) controller; the paper flies its own "
        "simulation of its vehicles.",
        f"Planner: ATOMICA with the `{DEFAULT_BACKEND}` subproblem backend (the soak benchmark's "
        f"choice; `--planner ipopt` is the exact reference). The compute budget δ_opt is charged "
        f"{charged}.",
        f"Average approach: {avg.batch} points per round (kriging believer), each round "
        + ("decided while the previous one flies" if avg.overlap else "decided after it")
        + "; the paper evaluates one point per iteration. At the chosen θ it passes over tasks "
        "already flown there (a deterministic mission flown again adds nothing).",
        f"Single-task approach: GP-UCB with β scaled by {single.beta_scale:g} (see "
        "`tuning/single.py`); the paper does not give its β_n schedule.",
        "Failures (collision, crash, deadlock, timeout) score a penalty slightly worse than the "
        "worst success of the initial design, as in the paper.",
    ]


def write_report(repro: Reproduction, appendix: Sequence[str] = ()) -> Path:
    """Write ``<out>.md``, ``results.csv`` and the figures from the stored data; the report path.

    ``appendix``: lines of further sections, written at the end.
    """
    from tuning.paper.reproduce import FIXED_SETS, report_path

    out = repro.out
    out.mkdir(parents=True, exist_ok=True)
    campaigns = load_campaigns(repro)
    missions = repro.evaluation.missions()
    sets = repro.evaluation.sets()
    runs = repro.evaluation.runs()
    scale = repro.scale
    labels = set_labels(campaigns)
    names = ["hand_tuned", *[c.plan.name for c in campaigns], *PAPER_SETS.values()]
    names = [n for n in names if n in sets]
    cells = table2(missions)
    comparisons = {(a, b): paired(missions, a, b) for a, b in COMPARISONS}
    pairs = comparisons[("single", "average")]
    transfer = comparisons[("average", "independent")]
    write_csv(out / "results.csv", missions)
    for c in campaigns:
        if c.plan.name in sets:
            comment = (
                f"{c.plan.label}: recommendation of study {c.plan.name!r} ({scale.name} scale)"
            )
            write_param_file(
                out / f"{c.plan.name}_params.yaml",
                parse_param_set(sets[c.plan.name], c.plan.name),
                comment,
            )
    _plot_convergence_all(out / "convergence.png", campaigns)
    for c in campaigns:
        if c.finished:
            plot_convergence(c.evals, c.rounds, repro.settings[c.plan.name],
                             out / f"convergence_{c.plan.name}.png", c.plan.label)  # fmt: skip
    if cells:
        ev.write_plot(out / "mission_time.png", _stat_cells(cells, names))
    _plot_paired(out / "paired.png", {"single − average": pairs, "MTGP − independent": transfer})

    per_set = len(scale.sizes) * scale.scenarios * scale.trials
    expected = per_set * (len(FIXED_SETS) + len(campaigns))
    done_campaigns = sum(c.complete for c in campaigns)
    complete = done_campaigns == len(campaigns) and len(missions) >= expected
    wall = sum((r["ended"] or r["started"]) - r["started"] for r in runs)
    eval_cpu = sum(m.cpu_s for m in missions)
    versions = sorted({r["code_version"] for r in runs if r["code_version"]})
    hosts = sorted({r["host"] for r in runs if r["host"]})
    flown = [m.result for m in missions]
    flown += [e.record.result for c in campaigns for e in c.finished if e.record]
    flown_on = _cpus_of(flown)
    profile = resolve_profile(repro.compute_profile)
    lines = [
        f"# Reproduction of the paper at {scale.name} scale",
        "",
        "Written by `python -m tuning.reproduce --out " + _rel(out) + f" --scale {scale.name}` "
        "from the stored data only (studies and evaluation in "
        f"[{out.name}/]({out.name}/)): rerunning the command continues the runs and rewrites "
        "this file.",
        "",
        "**Status: complete.**"
        if complete
        else (
            f"**Status: partial** — {done_campaigns} of {len(campaigns)} campaigns finished, "
            f"{len(missions)} of {expected} evaluation missions flown; the tables below hold what "
            "is stored so far."
        ),
        "",
        "## What was run",
        "",
        f"- Campaigns (seed {repro.settings['average'].seed}, the six base tasks, "
        f"{scale.init_per_task} initial points per task, N_max = {scale.iterations}; the "
        f"average approaches decide {repro.settings['average'].batch} points per round):",
    ]
    for c in campaigns:
        lines.append(f"  - {c.plan.label} (`{c.plan.name}.db`): {len(c.finished)} of {c.total} "
                     f"evaluations, {len(c.rounds)} decisions")  # fmt: skip
    lines += [
        f"- Evaluation (`evaluation.db`): {len(scale.sizes)} sizes "
        f"({', '.join(map(str, scale.sizes))} drones) × {scale.scenarios} random circle scenarios "
        f"(r = {ev.RADIUS:g} m) × {scale.trials} trials, the same scenarios and mission seeds for "
        f"every set; {len(missions)} of {expected} missions flown.",
        f"- Missions: ATOMICA with the {DEFAULT_BACKEND} backend, compute `{repro.compute}` on the "
        f"onboard computer `{profile.name}` ({profile.stands_for or profile.machine}, "
        f"{profile.speedup:g}× the calibration machine): the outcomes are the same on any machine "
        "of the same CPU class (README, Reproducibility).",
        f"- Missions flown on: {flown_on}.",
        f"- Host: {'; '.join(hosts) or '—'}; {len(runs)} run(s) between "
        f"{_when(runs[0]['started'] if runs else None)} and "
        f"{_when(max((r['ended'] or r['started']) for r in runs) if runs else None)}, "
        f"{wall / 3600:.2f} h of wall clock in all; code {', '.join(versions) or '—'}.",
        "",
        "## Where this setup differs from the paper's",
        "",
        *[f"- {text}" for text in setup_differences(repro)],
        "",
        "## Parameters found (the paper's Table 1 layout)",
        "",
        *_rows_table1(sets, campaigns),
        "",
        "Parameter files: "
        + ", ".join(
            f"[{c.plan.name}]({out.name}/{c.plan.name}_params.yaml)"
            for c in campaigns
            if c.plan.name in sets
        )  # fmt: skip
        + ". Average-type campaigns recommend one θ for every drone, the single-task campaign "
        "one θ per base task (each drone loads the θ of the base task its path crossings give it).",
        "",
        "## Mission time by swarm size (the paper's Table 2 layout)",
        "",
        "Mean T_m over successful missions ± 95 % Student-t half-width (successful / flown "
        "missions), [results.csv](" + out.name + "/results.csv): one row per mission. The last "
        "two columns are the paper's Table 2 (its Table 1 sets flown on its own testbed).",
        "",
        *_rows_table2(cells, names, scale.sizes, labels),
        "",
        f"![mission time]({out.name}/mission_time.png)",
        "",
        "## Single-task − average, paired",
        "",
        "Per size, the difference of T_m on the same scenario and mission seed (both successful), "
        "mean ± 95 % t half-width; negative: the single-task set is faster.",
        "",
        *_rows_paired(pairs, scale.sizes),
        "",
        "Other paired comparisons on the same missions (a − b, mean ± 95 % half-width, "
        "both successful; negative: a is faster):",
        "",
        *_rows_comparisons(comparisons, scale.sizes),
        "",
        f"![paired differences]({out.name}/paired.png)",
        "",
        "## How the planner flew the evaluation",
        "",
        "Over all evaluation missions of each set (from the stored mission results): the worst "
        f"centre distance between two drones (d_min = {PlannerLimits().d_min:g} m), replans of "
        "all drones, the share rejected by the commit check and the share that accepted no CCP "
        "iteration within δ_opt (starved), accepted iterations per replan, altitude detours, "
        "and violations of the commit invariant (must be 0).",
        "",
        *_rows_planner(missions, names, labels),
        "",
        "## Convergence and cost",
        "",
        "Mean over the six base tasks of the best successful T_m observed so far, against "
        "evaluations and against campaign CPU (missions + optimiser). This is each campaign's "
        "*search* progress; the average-type campaigns optimise one θ for all tasks, so their "
        "per-task bests need not be flown at their recommendation.",
        "",
        f"![convergence]({out.name}/convergence.png)",
        "",
        *_rows_cost(campaigns),
        "",
        "CPU figures are host measurements (they scale with the machine); the mission outcomes "
        f"are modelled. Evaluation missions: {eval_cpu:.0f} s of CPU.",
        "",
        *confirm_report.section(repro, campaigns, missions, paired),
        "",
        "## Compared with the paper, point by point",
        "",
    ]
    lines += [f"- {text}" for text in findings(campaigns, sets, cells, comparisons, scale.sizes)]
    lines += [f"- {text}" for text in budget_findings(sets, missions)]
    failures = [m for m in missions if not m.success]
    if failures:
        reasons: dict[str, int] = {}
        for m in failures:
            reasons[f"{labels.get(m.set_name, m.set_name)}: {m.reason}"] = (
                reasons.get(f"{labels.get(m.set_name, m.set_name)}: {m.reason}", 0) + 1
            )
        lines.append("- **Failed evaluation missions**: " + "; ".join(
            f"{k} × {v}" for k, v in sorted(reasons.items())) + ".")  # fmt: skip
    if appendix:
        lines += ["", *appendix]
    path = report_path(out)
    path.write_text("\n".join(lines) + "\n")
    return path


def _rel(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return path.name
