"""Random search over the same domain, budget, CLI and storage as the MTBO approaches (baseline).

CLI: ``python -m tuning.random`` with the campaign flags. Each round draws one θ uniformly over the
domain (m uniform over its six values, T and δ_opt uniform) from a seed derived from ``--seed`` and
the round, and evaluates it on every task; round 0 is ``--init-per-task`` such θ, so it costs as
many evaluations as the initial design. ``--iterations`` counts evaluations after round 0, as for
``tuning.average`` (for the budget of ``tuning.single --iterations I`` pass I·T). The recommendation
is the best observed: with ``--recommend average`` the θ of best mean reward over the tasks (among θ
flown on every task), with ``--recommend single`` each task's best evaluated θ.
"""

from __future__ import annotations

import numpy as np

from mjswarm.atomica.params import ParamSet, PlannerParams
from tuning.approaches.base import Data, Pending
from tuning.campaign.settings import Settings
from tuning.core.model import GPModel
from tuning.space import decode, encode, random_params


def draw(settings: Settings, round_index: int, k: int = 0) -> PlannerParams:
    """The ``k``-th random θ of round ``round_index`` (a pure function of the seed)."""
    return random_params(np.random.default_rng([settings.seed, round_index, k, 4099]))


def best_average(data: Data, n_tasks: int, complete: bool = False) -> np.ndarray | None:
    """Encoded θ (3,) of best mean reward (s) among θ observed on the most tasks (all, normally).

    ``complete``: only among θ observed on all ``n_tasks`` tasks (None if there is none).
    """
    rewards: dict[tuple[float, ...], dict[int, list[float]]] = {}
    for x, t, y in zip(data.x, data.task, data.seconds, strict=True):
        rewards.setdefault(tuple(x), {}).setdefault(int(t), []).append(float(y))
    need = n_tasks if complete else max(len(per) for per in rewards.values())
    scored = [
        (np.mean([np.mean(v) for v in per.values()]), key)
        for key, per in rewards.items()
        if len(per) == need
    ]
    if not scored:
        return None
    return np.array(max(scored, key=lambda s: s[0])[1])


class RandomApproach:
    """Random search as a campaign :class:`~tuning.approaches.base.Approach` (no model)."""

    name = "random"
    uses_model = False
    uses_data = False

    def design(self, settings: Settings) -> list[tuple[PlannerParams, int]]:
        """``init_per_task`` random θ, each on every task."""
        thetas = [draw(settings, 0, k) for k in range(settings.init_per_task)]
        return [(theta, task) for theta in thetas for task in settings.tasks]

    def per_iteration(self, settings: Settings) -> int:
        """One evaluation per iteration."""
        return 1

    def batch_size(self, settings: Settings) -> int:
        """One θ on every task per round."""
        return len(settings.tasks)

    def propose(
        self,
        model: GPModel | None,
        data: Data,
        settings: Settings,
        round_index: int,
        size: int,
        pending: Pending,
    ) -> list[tuple[np.ndarray, int]]:
        """A fresh random θ on the first ``size`` tasks."""
        x = encode(draw(settings, round_index))
        return [(x, t) for t in range(min(size, len(settings.tasks)))]

    def recommend(self, model: GPModel | None, data: Data, settings: Settings) -> ParamSet:
        """Best observed θ (average, or per task with ``--recommend single``)."""
        if settings.recommend == "average":
            return ParamSet(shared=decode(best_average(data, len(settings.tasks))))
        per_task = {}
        for t, task in enumerate(settings.tasks):
            mine = np.flatnonzero(data.task == t)
            per_task[task] = decode(data.x[mine[np.argmax(data.y[mine])]])
        return ParamSet(per_task=per_task)
