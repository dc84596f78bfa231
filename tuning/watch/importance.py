"""Which part of θ matters: PED-ANOVA importance of m, T and δ_opt for mission time.

Optuna's :class:`~optuna.importance.PedAnovaImportanceEvaluator` (Watanabe et al., IJCAI 2023)
compares, per parameter, the distribution of the best ``target_quantile`` of the points with that
of all points (Pearson divergence of Parzen estimates): a parameter whose good values are spread
like all its values does not matter. It needs no surrogate model (no scikit-learn) and works on
the points as they are — a grid (docs/landscape.jsonl) or a campaign's evaluations, which are not
uniform (the GP samples where it expects good missions), so a campaign's importances say which
parameter separates its good evaluations from its others, not a global variance share.

Failures (no mission time) are left out: a parameter that mostly decides *whether* a mission
succeeds shows up in the failure counts, not here. Importances are normalised to sum to 1.
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from tuning.watch.mirror import distributions

PARAMS = ("m", "T", "delta_opt")
TARGET_QUANTILE = 0.1  # the "good" points: the best 10 % (Optuna's default)


def importance(
    points: Iterable[tuple[dict[str, float], float | None]],
    target_quantile: float = TARGET_QUANTILE,
) -> dict[str, float]:
    """PED-ANOVA importance of m, T, δ_opt for ``points``: (θ, mission time s or None: failed).

    Returns parameter → share (sums to 1; all NaN when fewer than 2 points succeeded, or
    when the good points are fewer than 2: raise ``target_quantile`` for small sets).
    """
    import optuna
    from optuna.importance import PedAnovaImportanceEvaluator, get_param_importances
    from optuna.trial import TrialState, create_trial

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    dists = distributions(None)
    study = optuna.create_study(direction="minimize")
    n_ok = 0
    for theta, value in points:
        ok = value is not None and math.isfinite(value)
        n_ok += ok
        study.add_trial(
            create_trial(
                state=TrialState.COMPLETE if ok else TrialState.FAIL,
                value=float(value) if ok else None,
                params={
                    "m": int(theta["m"]),
                    "T": float(theta["T"]),
                    "delta_opt": float(theta["delta_opt"]),
                },  # fmt: skip
                distributions=dists,
            )
        )
    if n_ok < 2 or n_ok * target_quantile < 2:
        return dict.fromkeys(PARAMS, math.nan)
    evaluator = PedAnovaImportanceEvaluator(target_quantile=target_quantile)
    out = get_param_importances(study, evaluator=evaluator, params=list(PARAMS))
    return {p: float(out.get(p, 0.0)) for p in PARAMS}


def mean_over_tasks(rows: Sequence[dict[str, Any]]) -> list[tuple[dict[str, float], float | None]]:
    """One point per θ of landscape-like ``rows``: its mission time averaged over the tasks (s).

    A θ that failed on any task is a failure (its mean is not a mission time).
    """
    by_theta: dict[tuple[int, float, float], list[float | None]] = defaultdict(list)
    for r in rows:
        ok = r.get("success", r.get("mission_time") is not None)
        by_theta[(int(r["m"]), float(r["T"]), float(r["delta_opt"]))].append(
            r["mission_time"] if ok else None
        )
    out = []
    for (m, t_h, delta), times in by_theta.items():
        mean = None if any(t is None for t in times) else sum(times) / len(times)
        out.append(({"m": m, "T": t_h, "delta_opt": delta}, mean))
    return out


def landscape_importance(
    path: str | Path, target_quantile: float = 0.25
) -> dict[str, dict[str, float]]:
    """Importance of m, T, δ_opt per onboard computer from grid rows (docs/landscape.jsonl).

    Each row: ``profile``, ``task``, θ, ``success``, ``mission_time`` (s). Per profile, one point
    per θ (:func:`mean_over_tasks`). The default quantile, 0.25, keeps 9 of a 36-point grid.
    """
    rows = [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]
    profiles: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        profiles[str(r.get("profile", "default"))].append(r)
    return {p: importance(mean_over_tasks(rs), target_quantile) for p, rs in profiles.items()}


def study_importance(
    storage: str | Path, name: str, target_quantile: float = TARGET_QUANTILE
) -> dict[str, dict[str, float]]:
    """Importance of m, T, δ_opt in stored study ``name``: per base task and over all tasks.

    Keys ``task<k>`` (that task's evaluations) and ``all`` (every evaluation as one point: the
    task's own spread counts against θ there). Read-only on ``storage``.
    """
    from tuning.campaign.store import Study

    study = Study.reader(storage, name)
    try:
        evals = [e for e in study.evaluations() if e.record is not None]
    finally:
        study.close()
    points = {e.spec.index: (e.spec.params, e.record.mission_time) for e in evals}
    out = {"all": importance(points.values(), target_quantile)}
    for task in sorted({e.spec.task for e in evals}):
        mine = [points[e.spec.index] for e in evals if e.spec.task == task]
        out[f"task{task}"] = importance(mine, target_quantile)
    return out


def shares_text(shares: dict[str, float]) -> str:
    """``m 0.18, T 0.76, δ_opt 0.06`` (``—`` when there were too few points)."""
    if any(math.isnan(v) for v in shares.values()):
        return "—"
    return ", ".join(f"{'δ_opt' if p == 'delta_opt' else p} {shares[p]:.2f}" for p in PARAMS)


def evaluations_importance(evals: Iterable[Any]) -> dict[str, float]:
    """:func:`importance` of the finished ones of store evaluations ``evals`` (StoredEval)."""
    return importance((e.spec.params, e.record.mission_time) for e in evals if e.record)


def report_lines(campaigns: Sequence[tuple[str, Sequence[Any]]]) -> list[str]:
    """Report lines on which part of θ mattered in each campaign: (label, its evaluations).

    Empty without optuna (the ``dashboard`` extra), so the report is written without it.
    """
    from tuning.watch.observers import has_optuna

    if not has_optuna() or not campaigns:
        return []
    parts = [f"{label}: {shares_text(evaluations_importance(evals))}" for label, evals in campaigns]
    return [
        "Which part of θ separated each campaign's good evaluations from its others (PED-ANOVA "
        "importance over its successful evaluations, best 10 % against all, "
        "`tuning.watch.importance`; docs/watching.md): " + "; ".join(parts) + ".",
    ]
