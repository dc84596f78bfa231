"""Single-task approach (Dai et al. 2020; paper §4.2): one θ per task. CLI: python -m tuning.single.

Each round evaluates every task t at its own argmax of μ_t + √β_n σ_t (MT-GP-UCB, original units,
m by enumeration; :func:`tuning.core.acquire.maximise`), in parallel; points still flying are
pending
observations at their posterior means (kriging believer), which shrinks σ there. β_n follows GP-UCB
theory for a finite domain (Srinivas et al. 2010, Thm 1): β_n = s · 2 log(|D| n² π² / (6 δ)) with
confidence δ = 0.1 and |D| = 6·100² (the six m values times a 1 % grid of the two continuous
parameters), n the round number; s is ``--beta-scale``, default 0.05. Srinivas et al. deflated
the theoretical value by 5 (s = 0.2) in their experiments because it over-explores; at this
paper's small per-task budgets s = 0.2 still does: on the held-out six-task suite
(:mod:`tuning.testfunctions`, 8 evaluations per task) the recommendations beat random search at
equal evaluations on 65 % of the functions with s = 0.2 and on 80 % with s = 0.05 (√β_1 ≈ 1.2). The
recommendation follows :func:`tuning.core.acquire.recommend` per task.
"""

from __future__ import annotations

import math

import numpy as np

from mjswarm.atomica.params import ParamSet, PlannerParams
from tuning.approaches.base import Data, Pending
from tuning.campaign.settings import Settings
from tuning.core.acquire import maximise, recommend, ucb
from tuning.core.model import GPModel
from tuning.space import M_ENCODED, M_VALUES, decode, initial_design

DELTA = 0.1  # GP-UCB confidence parameter δ
DOMAIN_SIZE = len(M_VALUES) * 100**2  # |D| of the discretised domain


def beta(n: int, scale: float = 0.05) -> float:
    """Exploration weight β_n of round ``n`` ≥ 1 (see module docstring)."""
    if n < 1:
        raise ValueError(f"n: expected ≥ 1, got {n}")
    if not (math.isfinite(scale) and scale > 0):
        raise ValueError(f"scale: expected a finite number > 0, got {scale}")
    return scale * 2.0 * math.log(DOMAIN_SIZE * n**2 * math.pi**2 / (6.0 * DELTA))


class SingleTaskApproach:
    """The single-task approach as a campaign :class:`~tuning.approaches.base.Approach`."""

    name = "single"
    uses_model = True
    uses_data = True

    def design(self, settings: Settings) -> list[tuple[PlannerParams, int]]:
        """The Latin-hypercube initial design (m by the method's rule)."""
        return initial_design(list(settings.tasks), settings.init_per_task, settings.seed,
                              settings.levers.design)  # fmt: skip

    def per_iteration(self, settings: Settings) -> int:
        """One round of every task per iteration."""
        return len(settings.tasks)

    def batch_size(self, settings: Settings) -> int:
        """Points per round: one per task."""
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
        """Every task (the first ``size``) at the argmax of its UCB with β of this round."""
        assert model is not None
        if pending:
            model = model.with_pending(
                np.array([p[0] for p in pending]), np.array([p[1] for p in pending])
            )
        b = beta(round_index, settings.beta_scale)
        tasks = min(size, model.n_tasks)
        best = maximise(ucb(model, np.eye(model.n_tasks)[:tasks], b), M_ENCODED, settings.polish)
        return [(x, t) for t, (x, _) in enumerate(best)]

    def recommend(self, model: GPModel | None, data: Data, settings: Settings) -> ParamSet:
        """One θ per task: its best flown θ (racing methods), else the model's rule.

        The rule is :func:`tuning.core.acquire.recommend` over the task's evaluations; under a
        method with ``race`` a task's recommendation is the θ of best reward flown on it (every
        peer's rule: on the per-task goal a θ flown on its task is flown everywhere it counts).
        """
        assert model is not None
        per_task = {}
        for t, task in enumerate(settings.tasks):
            mine = data.x[data.task == t]
            if settings.levers.race and len(mine):
                per_task[task] = decode(mine[int(np.argmax(data.seconds[data.task == t]))])
                continue
            evaluated = mine if len(mine) else data.x
            x = recommend(model, np.eye(model.n_tasks)[t], evaluated, M_ENCODED)
            per_task[task] = decode(x)
        return ParamSet(per_task=per_task)
