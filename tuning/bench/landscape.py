"""The landscape of a complete table: failures, where the budget pays, importances, roughness.

- Failures: the share of grid θ that fail per task, of θ failing on at least one task, and of all
  rows (task × θ).
- Where the budget pays: per δ_opt value (the planner's compute budget per replan, s), the best
  task-average score over m and T (s), and whether the best δ_opt is interior to its range.
- Importance: the functional-ANOVA decomposition of a function on a full product grid is exact:
  with the grand mean μ, main effects f_i(x_i) = E[f | x_i] − μ and pair effects f_ij = E[f |
  x_i, x_j] − f_i − f_j − μ (expectations over the uniform grid), the variance splits into
  Σ V_i + Σ V_ij + V_rest. Shares are reported for the task-average score and each task's.
- Roughness: |ΔT_m| between grid neighbours (one step along one axis, both successful), per axis:
  median, 90th percentile and largest (s).
- The optimum: the best task-average cell, whether it sits on the domain's bound (m at an end of
  :data:`tuning.space.M_VALUES`, T or δ_opt at an end of its range) and its grid neighbours (one
  step along each axis) with their scores and failing tasks.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np

from mjswarm.atomica.params import DELTA_RANGE, T_RANGE, PlannerParams
from tuning.space import M_VALUES
from tuning.tabular.truth import Truth

AXES = ("m", "T", "δ_opt")
BOUNDS = {"m": (min(M_VALUES), max(M_VALUES)), "T": T_RANGE, "δ_opt": DELTA_RANGE}  # the domain
UNITS = {"m": "", "T": " s", "δ_opt": " s"}


@dataclass(frozen=True)
class Neighbour:
    """One grid cell beside the optimum (or the optimum itself, ``axis`` ""); times in s."""

    axis: str  # the axis stepped along ("" for the optimum)
    step: int  # −1 or +1 grid steps along ``axis`` (0 for the optimum)
    params: PlannerParams
    score: float  # task-average score (s), failures scored
    gap: float  # score − the optimum's (s)
    failing: tuple[int, ...]  # tasks that fail at this cell


@dataclass(frozen=True)
class Landscape:
    """What :func:`landscape` measures (see the module docstring); times in s."""

    fail_share: dict[int, float]  # task → share of grid θ that fail
    fail_any: float  # share of θ failing on at least one task
    best_by_delta: list[tuple[float, float]]  # (δ_opt s, best task-average score s)
    importance: dict[str, dict[str, float]]  # "average" / "task k" → effect → variance share
    roughness: dict[str, tuple[float, float, float]]  # axis → (median, p90, max) |ΔT_m| s
    fail_rows: float = 0.0  # share of all rows (task × θ) that fail
    optimum: PlannerParams | None = None  # the best task-average cell
    on_bound: tuple[str, ...] = ()  # "m = 7", "T = 0.3 s": the bounds the optimum sits on
    neighbours: tuple[Neighbour, ...] = ()  # the optimum first, then its grid neighbours

    @property
    def best_delta_interior(self) -> bool:
        """The best δ_opt row of :attr:`best_by_delta` is not at an end of the δ_opt range."""
        d = min(self.best_by_delta, key=lambda x: x[1])[0]
        return not any(np.isclose(d, end) for end in DELTA_RANGE)


def anova(values: np.ndarray) -> dict[str, float]:
    """Variance shares of the main and pair effects of ``values`` on a full grid (n_m, n_T, n_δ)."""
    f = np.asarray(values, dtype=float)
    total = f.var()
    if total <= 0:
        return {name: 0.0 for name in AXES}
    mu = f.mean()
    axes = range(f.ndim)
    main = {i: f.mean(axis=tuple(a for a in axes if a != i)) - mu for i in axes}
    out = {AXES[i]: float(main[i].var()) / total for i in axes}
    for i, j in combinations(axes, 2):
        other = tuple(a for a in axes if a not in (i, j))
        pair = f.mean(axis=other) - main[i][:, None] - main[j][None, :] - mu
        out[f"{AXES[i]}×{AXES[j]}"] = float(pair.var()) / total
    out["rest"] = max(0.0, 1.0 - sum(out.values()))
    return out


def on_bound(params: PlannerParams) -> tuple[str, ...]:
    """The domain bounds θ sits on (``"m = 7"``, ``"δ_opt = 0.01 s"``), none if interior."""
    out = []
    for name, value in zip(AXES, (params.m, params.T, params.delta_opt), strict=True):
        for end in BOUNDS[name]:
            if np.isclose(value, end):
                out.append(f"{name} = {end:g}{UNITS[name]}")
    return tuple(out)


def neighbours(truth: Truth) -> tuple[Neighbour, ...]:
    """The best task-average cell and its grid neighbours (one step along each axis)."""
    table = truth.table
    shape = table.grid.shape
    average = truth.average.reshape(shape)
    best = np.unravel_index(int(np.argmin(truth.average)), shape)
    cells: list[tuple[str, int, tuple[int, ...]]] = [("", 0, tuple(int(i) for i in best))]
    for axis, name in enumerate(AXES):
        for step in (-1, 1):
            idx = [int(i) for i in best]
            idx[axis] += step
            if 0 <= idx[axis] < shape[axis]:
                cells.append((name, step, tuple(idx)))
    out = []
    for name, step, (i, j, k) in cells:
        failing = tuple(t for p, t in enumerate(table.tasks) if not table.success[p, i, j, k])
        score = float(average[i, j, k])
        gap = score - truth.average_optimum
        out.append(Neighbour(name, step, table.grid.params(i, j, k), score, gap, failing))
    return tuple(out)


def _roughness(mission_time: np.ndarray) -> dict[str, tuple[float, float, float]]:
    """Per axis, (median, p90, max) of |ΔT_m| (s) between successful neighbours of any task."""
    out = {}
    for axis, name in enumerate(AXES):
        diff = np.abs(np.diff(mission_time, axis=axis + 1))  # (tasks, m, T, δ), NaN at failures
        diff = diff[np.isfinite(diff)]
        out[name] = (
            (float(np.median(diff)), float(np.percentile(diff, 90)), float(diff.max()))
            if diff.size
            else (np.nan, np.nan, np.nan)
        )
    return out


def landscape(truth: Truth) -> Landscape:
    """Measure the landscape of ``truth``'s table."""
    table = truth.table
    shape = table.grid.shape
    ok = table.success
    fail_share = {t: float(1.0 - ok[p].mean()) for p, t in enumerate(table.tasks)}
    average = truth.average.reshape(shape)
    best_by_delta = [
        (float(d), float(average[:, :, k].min())) for k, d in enumerate(table.grid.delta_values)
    ]
    importance = {"average": anova(average)}
    for p, t in enumerate(table.tasks):
        importance[f"task {t}"] = anova(truth.scores[p].reshape(shape))
    optimum = truth.average_argmin()
    return Landscape(
        fail_share=fail_share,
        fail_any=float((~ok).any(axis=0).mean()),
        best_by_delta=best_by_delta,
        importance=importance,
        roughness=_roughness(table.mission_time),
        fail_rows=float(1.0 - ok.mean()),
        optimum=optimum,
        on_bound=on_bound(optimum),
        neighbours=neighbours(truth),
    )


def bound_sentence(land: Landscape) -> str:
    """One sentence: whether the best task-average cell sits on the domain's bound."""
    if land.optimum is None:
        return ""
    cell = _theta(land.optimum)
    if not land.on_bound:
        return f"The best task-average cell ({cell}) is interior to the domain on every axis."
    where = " and ".join(land.on_bound)
    bound = "bound" if len(land.on_bound) == 1 else "bounds"
    return (
        f"The best task-average cell is {cell}: the optimum sits on the {bound} {where}: a tuner "
        f"that stays away from the {bound} is measurably wrong, not unlucky."
    )


def _theta(p: PlannerParams) -> str:
    return f"m = {p.m}, T = {p.T:.3f} s, δ_opt = {p.delta_opt:.3f} s"


def _budget_lines(land: Landscape) -> list[str]:
    d_best, s_best = min(land.best_by_delta, key=lambda x: x[1])
    lo, hi = DELTA_RANGE
    where = (
        f"interior to the range {lo:g}–{hi:g} s: the budget pays up to there and no further"
        if land.best_delta_interior
        else f"at an end of the range {lo:g}–{hi:g} s: the best budget may lie beyond the domain"
    )
    return [
        "Where the budget pays — the best task-average score (failures scored) per δ_opt:",
        "",
        "| δ_opt (s) | best mean score (s) |",
        "| --- | --- |",
        *[f"| {d:.3f} | {s:.3f} |" for d, s in land.best_by_delta],
        "",
        f"The best δ_opt is {d_best:.3f} s ({s_best:.3f} s), {where}.",
    ]


def _neighbour_lines(land: Landscape) -> list[str]:
    lines = [
        "The optimum's cell and its grid neighbours (one step along each axis; the task-average "
        "score with failures scored):",
        "",
        "| cell | m | T (s) | δ_opt (s) | mean score (s) | − optimum (s) | failing tasks |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for n in land.neighbours:
        cell = "optimum" if not n.axis else f"{n.axis} {'−' if n.step < 0 else '+'}1"
        failing = ", ".join(map(str, n.failing)) or "none"
        lines.append(
            f"| {cell} | {n.params.m} | {n.params.T:.3f} | {n.params.delta_opt:.3f} | "
            f"{n.score:.3f} | {n.gap:+.3f} | {failing} |"
        )
    return lines


def markdown(land: Landscape) -> list[str]:
    """The landscape section of the report (Markdown lines)."""
    lines = ["## The landscape of the table", ""]
    shares = ", ".join(f"task {t} {s:.0%}" for t, s in land.fail_share.items())
    lines += [
        f"Failing θ: {shares}; failing on at least one task {land.fail_any:.0%}; of all rows "
        f"(task × θ) {land.fail_rows:.0%}.",
        "",
        *_budget_lines(land),
    ]
    effects = list(next(iter(land.importance.values())))
    lines += [
        "",
        "Importance (functional ANOVA of the full grid, exact: main effects, pairs and the rest "
        "as shares of the variance of the score):",
        "",
        "| score | " + " | ".join(effects) + " |",
        "| --- |" + " --- |" * len(effects),
    ]
    for name, shares_of in land.importance.items():
        lines.append(f"| {name} | " + " | ".join(f"{shares_of[e]:.0%}" for e in effects) + " |")
    lines += [
        "",
        "Roughness — |ΔT_m| between successful grid neighbours along one axis, every task (s):",
        "",
        "| axis | median | 90th percentile | largest |",
        "| --- | --- | --- | --- |",
    ]
    for axis, (med, p90, top) in land.roughness.items():
        lines.append(f"| {axis} | {med:.3f} | {p90:.3f} | {top:.3f} |")
    lines += ["", *_neighbour_lines(land)]
    return lines + [""]
