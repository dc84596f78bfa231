"""The reproduction's campaigns as stored: evaluations, rounds, cost and convergence of each."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from mjswarm.atomica.params import N_BASE_TASKS
from tuning.campaign.store import StoredEval, Study
from tuning.paper.plans import CampaignPlan, study_path

if TYPE_CHECKING:
    from tuning.paper.reproduce import Reproduction


@dataclass(frozen=True)
class CampaignData:
    """One campaign as stored: its plan, settings, evaluations and rounds."""

    plan: CampaignPlan
    total: int  # evaluations at this scale
    evals: list[StoredEval]
    rounds: list[dict[str, Any]]
    n_design: int

    @property
    def finished(self) -> list[StoredEval]:
        """Evaluations with a record, in index order."""
        return [e for e in self.evals if e.record is not None]

    @property
    def complete(self) -> bool:
        """Every evaluation of the budget finished."""
        return len(self.finished) >= self.total

    def repeats(self) -> int:
        """Finished evaluations whose (θ, task) had been flown before in the campaign."""
        seen: set[tuple] = set()
        n = 0
        for e in self.finished:
            key = (e.spec.task, int(e.spec.params["m"]), e.spec.params["T"],
                   e.spec.params["delta_opt"])  # fmt: skip
            n += key in seen
            seen.add(key)
        return n

    def eval_cpu(self) -> float:
        """s, host CPU of the finished evaluations."""
        return float(sum(e.record.cpu_s for e in self.finished))

    def optimiser_cpu(self) -> float:
        """s, host CPU of the decisions (GP fits and acquisition) over every round."""
        return float(sum(r["optimiser_cpu_s"] for r in self.rounds))

    def cumulative(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per finished evaluation (index order): count, campaign CPU so far (s), task-mean best.

        The task-mean best is the mean over the base tasks of the best successful mission time
        observed so far on each (nan until every task has a success). The CPU charges each round's
        decision to its first evaluation.
        """
        optimiser = {r["round"]: r["optimiser_cpu_s"] for r in self.rounds}
        charged: set[int] = set()
        best = np.full(N_BASE_TASKS, np.inf)
        count, cpu, mean_best, spent = [], [], [], 0.0
        for k, e in enumerate(self.finished, start=1):
            if e.round not in charged:
                spent += optimiser.get(e.round, 0.0)
                charged.add(e.round)
            spent += e.record.cpu_s
            if e.record.success:
                best[e.spec.task] = min(best[e.spec.task], e.record.mission_time)
            count.append(k)
            cpu.append(spent)
            mean_best.append(float(best.mean()) if np.isfinite(best).all() else math.nan)
        return np.array(count), np.array(cpu), np.array(mean_best)


def load_campaigns(repro: Reproduction, seed: int | None = None) -> list[CampaignData]:
    """The reproduction's campaigns as stored (studies opened with their settings).

    ``seed``: those of this campaign seed only (None: of every seed, seed by seed).
    """
    out = []
    for plan in repro.plans:
        if seed is not None and plan.seed != seed:
            continue
        settings = repro.settings[plan.name]
        study = Study(study_path(repro.out, plan.name), plan.name, plan.approach,
                      settings.identity())  # fmt: skip
        try:
            evals, rounds = study.evaluations(), study.rounds()
        finally:
            study.close()
        n_design = settings.init_per_task * len(settings.tasks)
        out.append(CampaignData(plan, repro.campaign_total(plan), evals, rounds, n_design))
    return out
