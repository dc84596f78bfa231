"""Average approach (Swersky et al. 2013, paper §4.2): one θ for all tasks (tuning.average).

Each decision: (1) the incumbent is the best, over evaluated θ, of the task average of observed
rewards and, for tasks not observed at that θ, the posterior means (imputation); (2) θ maximises
LogEI of the averaged objective, whose posterior is the scalarisation of the all-task posterior
with weights 1/T mapped through the per-task standardisation (mean (1/T)Σμ_t, variance
(1/T²)ΣΣΣ_tt'); m by enumeration, T and δ_opt continuous (:func:`tuning.core.acquire.maximise`);
(3) the
task evaluated is the one with the largest single-task LogEI at θ among the tasks not yet flown
there (a deterministic mission flown again adds nothing; :func:`choose_task`). A batch of several
points (parallel workers), and the points still flying, are handled by kriging believer: each is
added as a pending observation at its posterior mean before the next point is chosen. The
recommendation follows :func:`tuning.core.acquire.recommend` on the average (never worse in
posterior mean than the best evaluated θ, and where the posterior is confident).

The paper's method is that (``--method paper``). The levers of the other methods
(:class:`tuning.campaign.settings.Method`): the model fitted on −ln T_m (``log``), and racing
(``race``): before a new θ, a flown θ whose imputed average beats the best θ flown on every task
is flown on its missing tasks (:func:`race_point`), and the recommendation is the best θ flown
on every task (:func:`tuning.approaches.random.best_average`).
"""

from __future__ import annotations

import numpy as np
import torch

from mjswarm.atomica.params import ParamSet, PlannerParams
from tuning.approaches.base import Data, Pending
from tuning.approaches.random import best_average
from tuning.campaign.settings import Settings
from tuning.core.acquire import log_ei, maximise, recommend
from tuning.core.model import DTYPE, GPModel
from tuning.space import M_ENCODED, decode, initial_design


def imputed_table(model: GPModel, data: Data) -> tuple[np.ndarray, np.ndarray]:
    """Observed-or-imputed rewards at every evaluated θ.

    Returns:
        Unique evaluated encoded θ (k, 3) and the table (k, T): the mean of the observed rewards
        where θ was evaluated on task t, the posterior mean μ_t(θ) elsewhere (original units).
    """
    keys: dict[tuple[float, ...], int] = {}
    for x in data.x:
        keys.setdefault(tuple(x), len(keys))
    unique = np.array(list(keys)).reshape(-1, data.x.shape[1])
    table = model.predict_mean(unique)
    sums = np.zeros_like(table)
    counts = np.zeros_like(table)
    for x, t, y in zip(data.x, data.task, data.y, strict=True):
        sums[keys[tuple(x)], t] += y
        counts[keys[tuple(x)], t] += 1
    observed = counts > 0
    table[observed] = sums[observed] / counts[observed]
    return unique, table


def incumbent(model: GPModel, data: Data) -> float:
    """Best task-averaged observed-or-imputed reward over the evaluated θ (−s)."""
    _, table = imputed_table(model, data)
    return float(table.mean(axis=1).max())


RACE_KAPPA = 1.0  # race: posterior sds of the missing tasks' mean added to a challenger's score
FLOWN_TOL = 1e-9  # encoded θ this close to a flown (or flying) one on a task is a repeat of it


def flown_tasks(x: np.ndarray, data: Data, pending: Pending) -> set[int]:
    """Model tasks already evaluated, or being evaluated, at encoded θ ``x`` (3,)."""
    taken = {int(t) for xi, t in zip(data.x, data.task, strict=True)
             if np.abs(xi - x).max() <= FLOWN_TOL}  # fmt: skip
    return taken | {int(t) for xi, t in pending if np.abs(np.asarray(xi) - x).max() <= FLOWN_TOL}


def choose_task(
    model: GPModel, data: Data, x: np.ndarray, taken: set[int] | frozenset[int] = frozenset()
) -> int:
    """Model task with the largest single-task LogEI at encoded θ ``x`` (3,), original units.

    Tasks in ``taken`` (already flown at ``x``) are passed over while another is left: a mission
    is deterministic in the modelled compute mode, so flying it again adds nothing, while the
    average at ``x`` still lacks the other tasks. Measured in a first paper-scale run without this
    rule: 26 of the first 298 evaluations repeated a (θ, task), one of them ten times.
    """
    n = model.n_tasks
    best = np.empty(n)
    for t in range(n):
        mine = data.y[data.task == t]
        best[t] = float(mine.max()) if mine.size else float(model.predict_mean(x[None])[0, t])
    xs = torch.tensor(np.repeat(np.asarray(x, dtype=float)[None, :], n, axis=0), dtype=DTYPE)
    with torch.no_grad():
        values = log_ei(model, np.eye(n), best)(xs, torch.arange(n))
    if len(taken) < n:
        values[sorted(taken)] = -torch.inf
    return int(torch.argmax(values))


def race_point(model: GPModel, data: Data, believed: Pending) -> tuple[np.ndarray, int] | None:
    """The next flight of a race, or None: every θ that may beat the incumbent is flown.

    The incumbent is the best task average over the θ flown on every task. A θ not yet flown on
    every task is a challenger if its observed-or-imputed average (model units) plus
    ``RACE_KAPPA`` posterior sds of the imputed part beats it: it may be better, not only
    believed better. The best challenger is flown on the missing task (not already flying) where
    the posterior is least sure, so a challenger that is worse somewhere is found out early.
    This is SMAC's intensification on instances: a θ becomes the recommendation only once it is
    flown on every task, so the recommendation is never a belief about tasks it was not flown
    on. κ = 1 was chosen on the orin-nano table at the reduced budget (20 seeds: regret 0.22 s
    at κ = 0, 0.20 at 0.5, 0.17 at 1, 0.19 at 2; docs/benchmark.md).
    """
    unique, table = imputed_table(model, data)
    flown = np.zeros(table.shape, dtype=bool)
    index = {tuple(x): k for k, x in enumerate(unique)}
    for x, t in zip(data.x, data.task, strict=True):
        flown[index[tuple(x)], t] = True
    average = table.mean(axis=1)
    complete = flown.all(axis=1)
    best = float(average[complete].max()) if complete.any() else -np.inf
    n = model.n_tasks
    sd = np.array([model.predict_scalar(u[None], (~f) / n)[1][0] if (~f).any() else 0.0
                   for u, f in zip(unique, flown, strict=True)])  # fmt: skip
    average = average + RACE_KAPPA * sd
    for k in np.argsort(-average, kind="stable"):
        if average[k] <= best:
            return None
        missing = sorted(set(np.flatnonzero(~flown[k])) - flown_tasks(unique[k], data, believed))
        if missing:
            sd = [model.predict_scalar(unique[k][None], np.eye(model.n_tasks)[t])[1][0]
                  for t in missing]  # fmt: skip
            return unique[k].copy(), int(missing[int(np.argmax(sd))])
    return None


class AverageApproach:
    """The average approach as a campaign :class:`~tuning.approaches.base.Approach`."""

    name = "average"
    uses_model = True
    uses_data = True

    def design(self, settings: Settings) -> list[tuple[PlannerParams, int]]:
        """The Latin-hypercube initial design."""
        return initial_design(list(settings.tasks), settings.init_per_task, settings.seed,
                              settings.levers.design)  # fmt: skip

    def per_iteration(self, settings: Settings) -> int:
        """One evaluation per iteration."""
        return 1

    def batch_size(self, settings: Settings) -> int:
        """Points per round: ``settings.batch`` (the number of workers)."""
        return settings.batch

    def propose(
        self,
        model: GPModel | None,
        data: Data,
        settings: Settings,
        round_index: int,
        size: int,
        pending: Pending,
    ) -> list[tuple[np.ndarray, int]]:
        """``size`` (θ, task) decided sequentially with kriging-believer pending points."""
        assert model is not None
        best_f = incumbent(model, data)
        weights = np.full(model.n_tasks, 1.0 / model.n_tasks)
        points: list[tuple[np.ndarray, int]] = []
        for _ in range(size):
            believed = list(pending) + points
            if settings.levers.race:
                raced = race_point(model, data, believed)
                if raced is not None:
                    points.append(raced)
                    continue
            current = (
                model
                if not believed
                else model.with_pending(
                    np.array([p[0] for p in believed]), np.array([p[1] for p in believed])
                )
            )
            ((x, _),) = maximise(log_ei(current, weights, [best_f]), M_ENCODED, settings.polish)
            taken = flown_tasks(x, data, believed)
            points.append((x, choose_task(current, data, x, taken)))
        return points

    def recommend(self, model: GPModel | None, data: Data, settings: Settings) -> ParamSet:
        """One θ for all tasks (see :func:`tuning.core.acquire.recommend`)."""
        assert model is not None
        if settings.levers.race:
            complete = best_average(data, model.n_tasks, complete=True)
            if complete is not None:
                return ParamSet(shared=decode(complete))
        weights = np.full(model.n_tasks, 1.0 / model.n_tasks)
        return ParamSet(shared=decode(recommend(model, weights, data.x, M_ENCODED)))
