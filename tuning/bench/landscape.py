"""The landscape of a complete table: failures, where the budget pays, importances, roughness.

- Failures: the share of grid θ that fail per task, and of θ failing on at least one task.
- Where the budget pays: per δ_opt value, the best task-average score over m and T (s).
- Importance: the functional-ANOVA decomposition of a function on a full product grid is exact:
  with the grand mean μ, main effects f_i(x_i) = E[f | x_i] − μ and pair effects f_ij = E[f |
  x_i, x_j] − f_i − f_j − μ (expectations over the uniform grid), the variance splits into
  Σ V_i + Σ V_ij + V_rest. Shares are reported for the task-average score and each task's.
- Roughness: |ΔT_m| between grid neighbours (one step along one axis, both successful), per axis:
  median, 90th percentile and largest (s).
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np

from tuning.tabular.truth import Truth

AXES = ("m", "T", "δ_opt")


@dataclass(frozen=True)
class Landscape:
    """What :func:`landscape` measures (see the module docstring); times in s."""

    fail_share: dict[int, float]  # task → share of grid θ that fail
    fail_any: float  # share of θ failing on at least one task
    best_by_delta: list[tuple[float, float]]  # (δ_opt s, best task-average score s)
    importance: dict[str, dict[str, float]]  # "average" / "task k" → effect → variance share
    roughness: dict[str, tuple[float, float, float]]  # axis → (median, p90, max) |ΔT_m| s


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
    roughness = {}
    for axis, name in enumerate(AXES):
        t_m = table.mission_time  # (tasks, m, T, δ), NaN at failures
        diff = np.abs(np.diff(t_m, axis=axis + 1))
        diff = diff[np.isfinite(diff)]
        roughness[name] = (
            (float(np.median(diff)), float(np.percentile(diff, 90)), float(diff.max()))
            if diff.size
            else (np.nan, np.nan, np.nan)
        )
    fail_any = float((~ok).any(axis=0).mean())
    return Landscape(fail_share, fail_any, best_by_delta, importance, roughness)


def markdown(land: Landscape) -> list[str]:
    """The landscape section of the report (Markdown lines)."""
    lines = ["## The landscape of the table", ""]
    shares = ", ".join(f"task {t} {s:.0%}" for t, s in land.fail_share.items())
    lines += [f"Failing θ: {shares}; failing on at least one task {land.fail_any:.0%}.", ""]
    lines += [
        "Where the budget pays — the best task-average score (failures scored) per δ_opt:",
        "",
        "| δ_opt (s) | best mean score (s) |",
        "| --- | --- |",
    ]
    lines += [f"| {d:.3f} | {s:.3f} |" for d, s in land.best_by_delta]
    effects = list(next(iter(land.importance.values())))
    lines += [
        "",
        "Importance (functional ANOVA of the grid, share of variance):",
        "",
        "| score | " + " | ".join(effects) + " |",
        "| --- |" + " --- |" * len(effects),
    ]
    for name, shares_of in land.importance.items():
        lines.append(f"| {name} | " + " | ".join(f"{shares_of[e]:.0%}" for e in effects) + " |")
    lines += [
        "",
        "Roughness — |ΔT_m| between successful grid neighbours along one axis (s):",
        "",
        "| axis | median | 90th percentile | largest |",
        "| --- | --- | --- | --- |",
    ]
    for axis, (med, p90, top) in land.roughness.items():
        lines.append(f"| {axis} | {med:.3f} | {p90:.3f} | {top:.3f} |")
    return lines + [""]
