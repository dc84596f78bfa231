"""A benchmark row looked up for a peer optimiser (Optuna, Ax): its value and the failure rule.

The campaigns score a failed mission by their failure reward (:func:`penalty_from`); a peer that
sees values, not rewards, gets the same rule on the successes it has seen so far on the task.
"""

from __future__ import annotations

from collections.abc import Sequence

from mjswarm.atomica.params import PlannerParams
from tuning.campaign.objective import penalty_from
from tuning.tabular.data import Table

Evaluations = list[tuple[PlannerParams, int]]  # (grid point θ, base task) in evaluation order


def look_up(
    table: Table, params: PlannerParams, task: int, seen: dict[int, list[float]]
) -> tuple[float, float]:
    """The row of grid point θ on ``task``: its value (s; a failure the penalty) and CPU (s).

    A success is its mission time, and its reward joins ``seen`` (the successes per task); a
    failure is minus the campaigns' failure reward on the successes seen so far (:func:`penalty`).
    """
    row = table.row(params, task)
    if row["success"]:
        seen[task].append(-row["mission_time"])
        return float(row["mission_time"]), float(row["cpu_s"])
    return -penalty(seen, task), float(row["cpu_s"])


def fly_trial(
    table: Table,
    params: PlannerParams,
    tasks: Sequence[int],
    seen: dict[int, list[float]],
    decision_s: float,
    evals: Evaluations,
    charged: list[float],
) -> tuple[list[float], float]:
    """One peer trial: grid point θ looked up on ``tasks``; (values in s, mission CPU in s).

    Each look-up is appended to ``evals`` and its CPU to ``charged``, the trial's decision CPU
    ``decision_s`` charged to its first evaluation.
    """
    values, mission = [], 0.0
    for k, task in enumerate(tasks):
        value, cpu = look_up(table, params, task, seen)
        values.append(value)
        evals.append((params, task))
        charged.append(cpu + (decision_s if k == 0 else 0.0))
        mission += cpu
    return values, mission


def penalty(seen: dict[int, list[float]], task: int) -> float:
    """The failure reward on ``task``: the campaigns' rule on the successes seen so far."""
    own = penalty_from(seen[task])
    if own is not None:
        return own
    every = [r for v in seen.values() for r in v]
    return penalty_from(every) if every else -100.0
