"""Single-task approach (Dai et al. 2020; paper §4.2): one θ per task. CLI: python -m tuning.single.

Each round evaluates every task t at its own argmax of μ_t + √β_n σ_t (MT-GP-UCB, original units,
m by enumeration), in parallel. β_n follows GP-UCB theory for a finite domain (Srinivas et al.
2010, Thm 1): β_n = s · 2 log(|D| n² π² / (6 δ)) with confidence δ = 0.1 and |D| = 6·100² (the six
m values times a 1 % grid of the two continuous parameters), n the round number; s is
``--beta-scale`` (default 0.2, the factor-5 deflation Srinivas et al. used in their experiments,
because the theoretical value over-explores). The recommendation is, per task, the argmax of its
posterior mean.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence

import numpy as np
from botorch.acquisition import PosteriorMean, UpperConfidenceBound

from mjswarm.params import ParamSet
from tuning.campaign import Data, Settings, main, maximize_mixed
from tuning.model import MultiTaskModel
from tuning.space import M_VALUES, decode

DELTA = 0.1  # GP-UCB confidence parameter δ
DOMAIN_SIZE = len(M_VALUES) * 100**2  # |D| of the discretised domain


def beta(n: int, scale: float = 0.2) -> float:
    """Exploration weight β_n of round ``n`` ≥ 1 (see module docstring)."""
    if n < 1:
        raise ValueError(f"n: expected ≥ 1, got {n}")
    if not (math.isfinite(scale) and scale > 0):
        raise ValueError(f"scale: expected a finite number > 0, got {scale}")
    return scale * 2.0 * math.log(DOMAIN_SIZE * n**2 * math.pi**2 / (6.0 * DELTA))


class SingleTaskApproach:
    """The single-task approach as a campaign :class:`~tuning.campaign.Approach`."""

    name = "single"

    def batch_size(self, settings: Settings) -> int:
        """Points per round: one per task."""
        return len(settings.tasks)

    def propose(
        self, model: MultiTaskModel, data: Data, settings: Settings, round_index: int, size: int
    ) -> list[tuple[np.ndarray, int]]:
        """Every task (the first ``size``) at the argmax of its UCB with β of this round."""
        b = beta(round_index, settings.beta_scale)
        points = []
        for t in range(min(size, model.n_tasks)):
            acq = UpperConfidenceBound(
                model.model, beta=b, posterior_transform=model.task_transform(t)
            )
            x, _ = maximize_mixed(acq, settings)
            points.append((x, t))
        return points

    def recommend(self, model: MultiTaskModel, settings: Settings) -> ParamSet:
        """One θ per task: argmax of that task's posterior mean."""
        per_task = {}
        for t, task in enumerate(settings.tasks):
            acq = PosteriorMean(model.model, posterior_transform=model.task_transform(t))
            x, _ = maximize_mixed(acq, settings)
            per_task[task] = decode(x)
        return ParamSet(per_task=per_task)


def cli(argv: Sequence[str] | None = None) -> int:
    """``python -m tuning.single`` (flags: see ``--help``)."""
    return main(SingleTaskApproach(), argv)


if __name__ == "__main__":
    sys.exit(cli())
