"""The table's verdict beside a replicated MuJoCo reproduction's (``python -m tuning.reproduce``).

Read-only, from the reproduction's stored files by the reproduction's own readers: the evaluation
missions (:func:`tuning.paper.evalstore.read_missions`), the recommendations (its stored sets) and
the average campaign's budget (its study at the first seed). Three comparisons of average − random
(s, negative: the average approach better), each across campaign seeds (:class:`Across`):

- MuJoCo: the recommendations' mean T_m on the evaluation's circles, paired on the same missions
  (:func:`tuning.paper.replicates.across`), as docs/replicates.md states it;
- the table: the inference (and oracle) regret of the benchmark's runs at the reproduction's
  budget, paired by seed;
- the MuJoCo recommendations scored on the table: the same θ, the table's base-task score at the
  nearest grid point. Against the first it isolates the scoring (circles vs base tasks on the
  grid), against the second the campaigns (flown in MuJoCo vs on the table).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

from mjswarm.errors import ConfigError
from tuning.bench.runs import RunResult, inference_regret
from tuning.campaign.settings import NEW_METHODS, STORED_METHOD, Settings
from tuning.campaign.store import Study, stored_settings
from tuning.paper import replicates as rp
from tuning.paper.evalstore import EvaluationStore, read_meta, read_missions
from tuning.paper.plans import SCALES, evaluation_path, seed_name, study_path
from tuning.paper.replicates_report import KEYS, SPANS, seeds_in, span_label, span_sizes
from tuning.tabular.truth import Truth

A, B = "average", "random"  # the pair the replicated verdict is about
BENCH_BATCH = Settings.__dataclass_fields__["batch"].default  # the benchmark's campaigns' batch


def check(folder: Path) -> None:
    """ConfigError unless ``folder`` holds a reproduction's evaluation with replicated seeds."""
    path = evaluation_path(folder)
    if read_meta(path) is None:
        raise ConfigError(f"--replicates: {path}: no evaluation database")
    if len(seeds_in(read_missions(path))) < 2:
        raise ConfigError(f"--replicates: {path}: fewer than two campaign seeds flown")


def budget_of(folder: Path, seed: int) -> tuple[int, str]:
    """The average campaign's evaluations at ``seed`` and the scale of :data:`SCALES` they fit."""
    name = seed_name(A, seed)
    path = study_path(folder, name)
    study = Study.reader(path, name)
    try:
        budget = sum(e.record is not None for e in study.evaluations())
    finally:
        study.close()
    settings = stored_settings(path, name) or {}
    design, tasks = settings.get("init_per_task"), len(settings.get("tasks", ()))
    for scale in SCALES.values():
        if scale.init_per_task == design and design * tasks + scale.iterations == budget:
            return budget, (
                f"the {scale.name} scale: {design} per task × {tasks} tasks + {scale.iterations}"
            )
    return budget, "the budget of no scale of the reproduction"


def bench_approach(folder: Path, seed: int) -> str:
    """The benchmark approach of the reproduction's average campaigns' method (stored study).

    A study stored without a method flew the paper's (``average-paper`` on the table); the
    default method is ``average``; any other is its ablation approach.
    """
    name = seed_name(A, seed)
    method = (stored_settings(study_path(folder, name), name) or {}).get("method", STORED_METHOD)
    if method == NEW_METHODS[A]:
        return A
    return f"{A}-{method.replace('+', '-')}"


def _table_across(runs: Sequence[RunResult], budget: int, what: str, mine_a: str) -> rp.Across:
    """``mine_a`` − random on the table at ``budget``: ``what`` ("inference"/"oracle") per seed."""

    def value(r: RunResult) -> float:
        return r.inference if what == "inference" else r.oracle[-1]

    mine = {
        name: {r.seed: value(r) for r in runs if r.approach == key and r.budget == budget}
        for name, key in ((A, mine_a), (B, B))
    }
    seeds = sorted(mine[A].keys() & mine[B].keys())
    diffs = {s: mine[A][s] - mine[B][s] for s in seeds if math.isfinite(mine[A][s] - mine[B][s])}
    return rp.Across(A, B, diffs)


def _scored(folder: Path, truth: Truth, seeds: Sequence[int]) -> rp.Across:
    """The MuJoCo recommendations' shared regret on the table: average − random per seed (s)."""
    store = EvaluationStore.reader(evaluation_path(folder))
    try:
        sets = store.sets()
    finally:
        store.db.close()
    diffs = {}
    for s in seeds:
        a, b = sets.get(seed_name(A, s)), sets.get(seed_name(B, s))
        if a is not None and b is not None and "params" in a and "params" in b:
            diffs[s] = inference_regret(truth, "shared", a) - inference_regret(truth, "shared", b)
    return rp.Across(A, B, diffs)


def _differences(folder: Path, truth: Truth, seed: int) -> str:
    """Sentences on what the two set-ups share and where they differ, from their stored meta."""
    meta = read_meta(evaluation_path(folder)) or {}
    profile = (meta.get("compute_profile") or {}).get("name")
    planner = meta.get("planner")
    mine = truth.table.meta.get("profile_name"), truth.table.meta.get("planner")
    same = (
        f"Both fly the `{profile}` profile with the {planner} planner."
        if (profile, planner) == mine
        else f"The table flies `{mine[0]}` with the {mine[1]} planner, the reproduction "
        f"`{profile}` with the {planner} planner: the comparison is across computers or planners."
    )
    name = seed_name(A, seed)
    batch = (stored_settings(study_path(folder, name), name) or {}).get("batch")
    n_m, n_t, n_d = truth.table.grid.shape
    sizes = ", ".join(map(str, meta.get("sizes", ())))
    return (
        f"{same} MuJoCo scores a recommendation on {meta.get('scenarios')} random circles "
        f"(r = {meta.get('radius')} m, start jitter {meta.get('start_jitter')} m) per swarm "
        f"size ({sizes} drones), the table on its base tasks without jitter at the nearest of "
        f"its {n_m} × {n_t} × {n_d} grid points; the reproduction's average campaigns decide "
        f"{batch} points per round, the benchmark's {BENCH_BATCH}."
    )


def verdict_sentence(mujoco: rp.Across, table: rp.Across, scored: rp.Across) -> str:
    """Whether the table reproduces the MuJoCo verdict, and what the scored θ say about why."""
    if not table.n:
        return "The table benchmark has no paired average and random runs at this budget yet."
    if table.verdict == mujoco.verdict:
        head = f"The table reproduces the MuJoCo verdict (**{mujoco.verdict}**)."
    else:
        head = (
            f"The table does not reproduce the MuJoCo verdict: in MuJoCo **{mujoco.verdict}**, "
            f"on the table **{table.verdict}**."
        )
    if not scored.n:
        return head
    agree = scored.verdict == mujoco.verdict
    if table.verdict == mujoco.verdict:
        tail = (
            "Scored on the table, the MuJoCo campaigns' own recommendations agree."
            if agree
            else f"Scored on the table, the MuJoCo campaigns' own recommendations give "
            f"**{scored.verdict}**: the base tasks on the grid rank those θ otherwise than the "
            "circles do."
        )
    else:
        tail = (
            "Scored on the table, the MuJoCo campaigns' own recommendations keep the MuJoCo "
            "verdict, so the scoring (base tasks on the grid against the circles) does not "
            "explain the difference: the campaigns run on the table decide otherwise than those "
            "flown in MuJoCo."
            if agree
            else f"Scored on the table, the MuJoCo campaigns' own recommendations give "
            f"**{scored.verdict}** too: the scoring (base tasks on the grid against the circles) "
            "accounts for the difference."
        )
    return f"{head} {tail}"


def section(folder: Path, truth: Truth, runs: Sequence[RunResult]) -> list[str]:
    """The section "Beside the MuJoCo replicates" (Markdown lines)."""
    path = evaluation_path(folder)
    missions = read_missions(path)
    seeds = seeds_in(missions)
    sizes = tuple((read_meta(path) or {}).get("sizes", ()))
    budget, scale = budget_of(folder, seeds[0])
    mujoco = {
        span: rp.across(missions, A, B, seeds, KEYS, span_sizes(span, sizes)) for span in SPANS
    }
    approach = bench_approach(folder, seeds[0])
    table = {what: _table_across(runs, budget, what, approach) for what in ("inference", "oracle")}
    scored = _scored(folder, truth, seeds)
    differences = _differences(folder, truth, seeds[0])
    return [
        "## Beside the MuJoCo replicates",
        "",
        f"The replicated reproduction in `{folder.name}` ({len(seeds)} campaign seeds) against "
        f"this table at its budget, {budget} evaluations ({scale}). {differences} "
        "Average − random across seeds (s; negative: the average approach better). The "
        f"benchmark's runs are matched by budget only: they are the table's runs of budget "
        f"{budget}, whatever their design per task; the average approach's are `{approach}`, "
        "the runs of the method the reproduction's average campaigns flew.",
        "",
        *[
            f"- MuJoCo, recommendation on the circles, {span_label(s, sizes)}: {mujoco[s].text()}"
            for s in SPANS
        ],
        f"- Table, inference regret at {budget}: {table['inference'].text()}",
        f"- Table, oracle regret at {budget}: {table['oracle'].text()}",
        f"- The MuJoCo recommendations scored on the table: {scored.text()}",
        "",
        verdict_sentence(mujoco["all"], table["inference"], scored),
        "",
    ]
