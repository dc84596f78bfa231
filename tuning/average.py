"""Average approach (Swersky et al. 2013, paper §4.2): one θ for all tasks; tuning.average CLI.

Each decision: (1) the incumbent is the best, over evaluated θ, of the task average of observed
rewards and, for tasks not observed at that θ, the posterior means (imputation); (2) θ maximises
LogEI of the averaged objective, whose posterior is the scalarisation of the all-task posterior
with weights 1/T mapped through the per-task standardisation (mean (1/T)Σμ_t, variance
(1/T²)ΣΣΣ_tt'); m by enumeration, T and δ_opt continuous; (3) the task evaluated is the one with the
largest single-task LogEI at θ. A batch of several points (parallel workers) is decided by kriging
believer: each chosen point is added as a pending observation at its posterior mean before the next.
The recommendation is the argmax of the posterior mean of the average.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

import numpy as np
import torch
from botorch.acquisition import LogExpectedImprovement, PosteriorMean

from mjswarm.params import ParamSet
from tuning.campaign import Data, Settings, main, maximize_mixed
from tuning.model import DTYPE, MultiTaskModel
from tuning.space import decode


def imputed_table(model: MultiTaskModel, data: Data) -> tuple[np.ndarray, np.ndarray]:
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


def incumbent(model: MultiTaskModel, data: Data) -> float:
    """Best task-averaged observed-or-imputed reward over the evaluated θ (−s)."""
    _, table = imputed_table(model, data)
    return float(table.mean(axis=1).max())


def choose_task(model: MultiTaskModel, data: Data, x: np.ndarray) -> int:
    """Model task with the largest single-task LogEI at encoded θ ``x`` (3,), original units."""
    x_t = torch.tensor(np.asarray(x, dtype=float)[None, None, :], dtype=DTYPE)
    values = []
    for t in range(model.n_tasks):
        mine = data.y[data.task == t]
        best = float(mine.max()) if mine.size else float(model.predict_mean(x[None])[0, t])
        acq = LogExpectedImprovement(model.model, best, posterior_transform=model.task_transform(t))
        with torch.no_grad():
            values.append(float(acq(x_t)))
    return int(np.argmax(values))


class AverageApproach:
    """The average approach as a campaign :class:`~tuning.campaign.Approach`."""

    name = "average"

    def batch_size(self, settings: Settings) -> int:
        """Points per round: ``settings.batch`` (the number of workers)."""
        return settings.batch

    def propose(
        self, model: MultiTaskModel, data: Data, settings: Settings, round_index: int, size: int
    ) -> list[tuple[np.ndarray, int]]:
        """``size`` (θ, task) decided sequentially with kriging-believer pending points."""
        best_f = incumbent(model, data)
        points: list[tuple[np.ndarray, int]] = []
        current = model
        for _ in range(size):
            acq = LogExpectedImprovement(
                current.model, best_f, posterior_transform=current.average_transform()
            )
            x, _ = maximize_mixed(acq, settings)
            task = choose_task(current, data, x)
            points.append((x, task))
            if len(points) < size:
                current = model.with_pending(
                    np.array([p[0] for p in points]), np.array([p[1] for p in points])
                )
        return points

    def recommend(self, model: MultiTaskModel, settings: Settings) -> ParamSet:
        """One θ: argmax of the posterior mean of the task average."""
        acq = PosteriorMean(model.model, posterior_transform=model.average_transform())
        x, _ = maximize_mixed(acq, settings)
        return ParamSet(shared=decode(x))


def cli(argv: Sequence[str] | None = None) -> int:
    """``python -m tuning.average`` (flags: see ``--help``)."""
    return main(AverageApproach(), argv)


if __name__ == "__main__":
    sys.exit(cli())
