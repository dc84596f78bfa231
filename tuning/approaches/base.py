"""The approach protocol: what an approach (average, single-task, random, TPE) gives the loop.

The loop (:mod:`tuning.campaign.loop`) knows an approach only through :class:`Approach`: the
initial design, the budget per iteration, the batch size, the next points from the model and the
data, and the recommendation. Adding an approach is one new module behind this protocol (and a
line in :mod:`tuning.approaches.registry`); ``tests/test_tuning_approaches.py`` runs one contract
over every registered approach.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from mjswarm.atomica.params import ParamSet, PlannerParams
from tuning.campaign.settings import Settings

if TYPE_CHECKING:  # the protocol module stays light: the models import torch
    from tuning.core.model import GPModel


@dataclass
class Data:
    """Finished evaluations as model data: encoded θ (n, 3), model task (n,), model reward (n,).

    ``y`` is what the model is fitted on: the reward −T_m (s), or its warped form under a
    method that warps (:class:`tuning.campaign.settings.Method`); ``reward`` the reward in
    seconds where it differs from ``y`` (None: ``y`` is in seconds). ``penalty``: the failure
    reward in seconds.
    """

    x: np.ndarray
    task: np.ndarray
    y: np.ndarray
    penalty: float | None
    reward: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.y)

    @property
    def seconds(self) -> np.ndarray:
        """Rewards in seconds (−T_m; the failure penalty on failures), (n,)."""
        return self.y if self.reward is None else self.reward


Pending = list[tuple[np.ndarray, int]]  # (encoded θ (3,), model task index) still being flown


class Approach(Protocol):
    """What differs between the approaches."""

    name: str
    uses_model: bool  # False: propose and recommend get model None
    uses_data: bool  # False: proposals draw on no data, so every round is decided at once

    def design(self, settings: Settings) -> list[tuple[PlannerParams, int]]:
        """Round 0: (θ, base task) pairs."""
        ...

    def per_iteration(self, settings: Settings) -> int:
        """Evaluations one unit of ``--iterations`` buys."""
        ...

    def batch_size(self, settings: Settings) -> int:
        """Evaluations per round."""
        ...

    def propose(
        self,
        model: GPModel | None,
        data: Data,
        settings: Settings,
        round_index: int,
        size: int,
        pending: Pending,
    ) -> list[tuple[np.ndarray, int]]:
        """``size`` points (encoded θ (3,), model task index) to evaluate next."""
        ...

    def recommend(self, model: GPModel | None, data: Data, settings: Settings) -> ParamSet:
        """Recommended parameter set from the final model and data."""
        ...
