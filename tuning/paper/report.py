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
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mjswarm.atomica.compute import resolve_profile
from mjswarm.atomica.params import (
    DEFAULT_BACKEND,
    PlannerLimits,
    load_param_file,
    parse_param_set,
    write_param_file,
)
from tuning.paper import confirm_report, replicates_report
from tuning.paper import evaluate as ev
from tuning.paper.campaigns import CampaignData, load_campaigns
from tuning.paper.compare import (
    COMPARISONS,
    PAPER_SETS,
    Stat,
    _percent,
    _signed,
    _theta_of,
    one_campaign,
    paired,
    paper_table2,
    table2,
)
from tuning.paper.evalstore import StoredMission
from tuning.paper.figures import write_figures
from tuning.paper.findings import budget_findings, findings
from tuning.paper.plans import FIXED_SETS, evaluation_path, replicates_of, report_path

if TYPE_CHECKING:
    from tuning.paper.reproduce import Reproduction

CSV_FIELDS = (
    "set", "size", "scenario", "trial", "scenario_seed", "seed", "success", "status", "reason",
    "mission_time", "min_separation", "cpu_time", "wall_time",
)  # fmt: skip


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


def _rows_paired(pairs: dict[int, Stat], sizes: Sequence[int]) -> list[str]:
    paper = paper_table2()
    lines = [
        "| size | pairs (both succeeded / flown) | single − average [s] | this campaign | "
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
        verdict = one_campaign(s, "single", "average")
        lines.append(
            f"| {size} | {s.n}/{s.flown} | {_signed(s)} | {verdict} | "
            f"{'' if p_diff is None else f'{p_diff:+.2f}'} |"
        )
    return lines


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


def _when(t: float | None) -> str:
    if t is None:
        return "—"
    return dt.datetime.fromtimestamp(t, tz=dt.UTC).strftime("%Y-%m-%d %H:%M UTC")


def _importance(campaigns: Sequence[CampaignData]) -> list[str]:
    """The importance paragraph and its blank line (none without the dashboard extra)."""
    from tuning.watch.importance import report_lines

    lines = report_lines([(c.plan.label, c.finished) for c in campaigns])
    return [*lines, ""] if lines else []


def _tally(results: list[dict[str, Any] | None], describe: Callable[[dict[str, Any]], str]) -> str:
    """``<description>: <n> missions`` for each distinct description of the stored missions."""
    counts: dict[str, int] = {}
    for r in results:
        if r is not None:
            text = describe(r)
            counts[text] = counts.get(text, 0) + 1
    return "; ".join(f"{t}: {n} missions" for t, n in sorted(counts.items())) or "—"


def _cpu_of(result: dict[str, Any]) -> str:
    """The CPU (model, SIMD level, BLAS kernel) that flew a stored mission."""
    return result.get("host") or "CPU not recorded (flown before the CPU record)"


def _libraries_of(result: dict[str, Any]) -> str:
    """The library versions (and the code version) that flew a stored mission."""
    libs = result.get("libraries")
    text = (", ".join(f"{k} {v}" for k, v in libs.items()) if libs
            else "not recorded (flown before the library record)")  # fmt: skip
    return text + (f" (code {result['code']})" if result.get("code") else "")


def setup_differences(repro: Reproduction) -> list[str]:
    """What the reproduction does differently from the paper, from the code's own settings."""
    avg, single = repro.first('average'), repro.first('single')
    from mjswarm.flight.scene import TIMESTEP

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
        + {0: "decided after it", 1: "decided while the previous one flies"}.get(
            avg.rounds_ahead, f"decided while the previous {avg.rounds_ahead} fly"
        )
        + "; the paper evaluates one point per iteration. At the chosen θ it passes over tasks "
        "already flown there (a deterministic mission flown again adds nothing).",
        f"Single-task approach: GP-UCB with β scaled by {single.beta_scale:g} (see "
        "`tuning/approaches/single.py`); the paper does not give its β_n schedule.",
        "Failures (collision, crash, deadlock, timeout) score a penalty slightly worse than the "
        "worst success of the initial design, as in the paper.",
    ]


def write_report(repro: Reproduction, appendix: Sequence[str] = ()) -> Path:
    """Write ``<out>.md``, ``results.csv`` and the figures from the stored data; the report path.

    ``appendix``: lines of further sections, written at the end.
    """
    out = repro.out
    out.mkdir(parents=True, exist_ok=True)
    campaigns = load_campaigns(repro, repro.seeds[0])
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
    seeds_section = _seeds_section(repro, missions)
    across = (
        replicates_report.comparisons_across(
            missions, replicates_report.seeds_in(missions), scale.sizes)
        if len(repro.seeds) > 1 else None
    )  # fmt: skip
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
    write_figures(out, repro, campaigns, cells, names, comparisons)

    per_set = len(scale.sizes) * scale.scenarios * scale.trials
    expected = per_set * (len(FIXED_SETS) + len(repro.plans))
    every = load_campaigns(repro) if len(repro.seeds) > 1 else campaigns
    done_campaigns = sum(c.complete for c in every)
    complete = done_campaigns == len(every) and len(missions) >= expected
    wall = sum((r["ended"] or r["started"]) - r["started"] for r in runs)
    eval_cpu = sum(m.cpu_s for m in missions)
    versions = sorted({r["code_version"] for r in runs if r["code_version"]})
    hosts = sorted({r["host"] for r in runs if r["host"]})
    flown = [m.result for m in missions]
    flown += [e.record.result for c in campaigns for e in c.finished if e.record]
    flown_on, flown_with = _tally(flown, _cpu_of), _tally(flown, _libraries_of)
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
        f"- Campaigns (seed {repro.first('average').seed}, the six base tasks, "
        f"{scale.init_per_task} initial points per task, N_max = {scale.iterations}; the "
        f"average approaches decide {repro.first('average').batch} points per round):",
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
        "of the same CPU class (docs/reproducibility.md).",
        f"- Missions flown on: {flown_on}.",
        f"- Libraries of the missions: {flown_with}.",
        f"- Host: {'; '.join(hosts) or '—'}; {len(runs)} run(s) between "
        f"{_when(runs[0]['started'] if runs else None)} and "
        f"{_when(max((r['ended'] or r['started']) for r in runs) if runs else None)}, "
        f"{wall / 3600:.2f} h of wall clock in all; code {', '.join(versions) or '—'}.",
        "",
        *seeds_section,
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
        *_importance(campaigns),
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
    lines += [f"- {text}" for text in findings(campaigns, sets, cells, comparisons, scale.sizes,
                                                  across)]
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


def _seeds_section(repro: Reproduction, missions: Sequence[StoredMission]) -> list[str]:
    """Across campaign seeds (several seeds), or the one-seed note and where the seed falls."""
    if len(repro.seeds) > 1:
        return replicates_report.section(repro, missions)
    folder = replicates_of(repro.out)
    link = f"{folder.name}.md" if folder.parent == repro.out.parent else _rel(folder) + ".md"
    return replicates_report.one_seed_note(repro, missions, evaluation_path(folder), link)


def _rel(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return path.name
