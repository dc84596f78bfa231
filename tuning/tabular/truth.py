"""Ground truth of a complete table: optima per task and of the task average, simple regrets.

Scores (s, lower is better): a successful row scores its mission time T_m; a failed row scores its
task's failure time, the task's worst success plus 10 % of its range of successes (as
:mod:`tuning.testfunctions` scores failures), so that a failing θ is worse than every success. The
*shared* regret of one θ is its mean score over the tasks minus the best such mean (the average
approach's goal); the *per-task* regret of one θ per task is the mean over tasks of each task's
score minus that task's optimum (the single-task approach's goal). A proposed θ is scored at its
nearest grid point (:mod:`tuning.tabular.grid`).

Traces after every evaluation (θ, task) of a campaign: the *oracle* regret of the best θ flown so
far (shared: the best true mean score over every θ flown on any task; per task: each task's best θ
among those flown on it, NaN until every task has one).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from mjswarm.atomica.params import PlannerParams
from tuning.tabular.data import Table

FAILURE_MARGIN = 0.1  # failure time = worst success + this × the range of successes


class Truth:
    """Scores, optima and regrets of a complete :class:`~tuning.tabular.data.Table`."""

    def __init__(self, table: Table) -> None:
        if not table.complete:
            missing = int((~table.flown).sum())
            raise ValueError(f"table {table.source}: {missing} rows missing (build it first)")
        self.table = table
        n = len(table.tasks)
        t_m = table.mission_time.reshape(n, -1)  # (n_tasks, G) s
        ok = np.isfinite(t_m)
        if not ok.any():
            raise ValueError(f"table {table.source}: no successful row")
        lo = np.array([t_m[p, ok[p]].min() if ok[p].any() else np.nan for p in range(n)])
        hi = np.array([t_m[p, ok[p]].max() if ok[p].any() else np.nan for p in range(n)])
        worst = np.nanmax(hi) + FAILURE_MARGIN * (np.nanmax(hi) - np.nanmin(lo))
        self.failure_time = np.where(np.isfinite(hi), hi + FAILURE_MARGIN * (hi - lo), worst)
        self.scores = np.where(ok, t_m, self.failure_time[:, None])  # (n_tasks, G) s
        self.average = self.scores.mean(axis=0)  # (G,) s
        self.task_optimum = self.scores.min(axis=1)  # (n_tasks,) s
        self.average_optimum = float(self.average.min())

    def flat(self, params: PlannerParams) -> int:
        """Flat grid index of the grid point nearest to θ."""
        return int(np.ravel_multi_index(self.table.grid.index(params), self.table.grid.shape))

    def _params(self, flat: int) -> PlannerParams:
        return self.table.grid.params(*np.unravel_index(flat, self.table.grid.shape))

    def task_argmin(self, position: int) -> PlannerParams:
        """Best θ of the task at ``position``."""
        return self._params(int(np.argmin(self.scores[position])))

    def average_argmin(self) -> PlannerParams:
        """Best shared θ (mean score over the tasks)."""
        return self._params(int(np.argmin(self.average)))

    def shared_regret(self, params: PlannerParams) -> float:
        """Regret (s) of one θ for every task."""
        return float(self.average[self.flat(params)] - self.average_optimum)

    def per_task_regret(self, params: Mapping[int, PlannerParams]) -> float:
        """Regret (s) of one θ per task (``{task: θ}``, every task of the table)."""
        gaps = [
            self.scores[p, self.flat(params[t])] - self.task_optimum[p]
            for p, t in enumerate(self.table.tasks)
        ]
        return float(np.mean(gaps))

    def oracle_traces(
        self, evaluations: Sequence[tuple[PlannerParams, int]]
    ) -> tuple[np.ndarray, np.ndarray]:
        """Shared and per-task oracle regret (s) after each evaluation (θ, task), shapes (n,)."""
        n = len(evaluations)
        shared, per_task = np.full(n, np.nan), np.full(n, np.nan)
        best_avg = np.inf
        best_task = np.full(len(self.table.tasks), np.inf)
        for i, (params, task) in enumerate(evaluations):
            g = self.flat(params)
            best_avg = min(best_avg, float(self.average[g]))
            p = self.table.position(task)
            best_task[p] = min(best_task[p], float(self.scores[p, g]))
            shared[i] = best_avg - self.average_optimum
            if np.isfinite(best_task).all():
                per_task[i] = float(np.mean(best_task - self.task_optimum))
        return shared, per_task
