"""Optuna's TPESampler as a campaign approach (``python -m tuning.tpe``): one θ for all tasks.

Round 0 is random search's design (:func:`tuning.approaches.random.draw`: the θ ``tuning.random``
flies at the same seed, so the two are paired): ``--init-per-task`` θ, each flown on every task.
Every later round is one TPE trial: one θ flown on every task (a round of len(tasks)
evaluations), its value the mean over the tasks of the campaign's reward (−s; a failure scores
the campaign's penalty), which TPE maximises.

The sampler keeps no state between decisions: each one builds a fresh in-memory Optuna study
whose ``TPESampler`` (Optuna's defaults, ``n_startup_trials`` = ``--init-per-task``) is seeded
from the campaign seed and the round, adds the finished rounds as completed trials and the rounds
still flying as running ones (``Study.add_trials``; TPE's constant liar sees the latter), in
evaluation order, and asks for one trial. A decision is thus a function of the stored evaluations,
and a resumed campaign makes the same proposals. The domain is Optuna's: m an integer over its
six values, T and δ_opt floats over their ranges (s); on a table the campaign stores the grid
point of the proposal, which later decisions see.

``--iterations`` counts evaluations after round 0, as for ``tuning.random``. The recommendation
is the evaluated θ of best mean reward over all tasks (``best_average`` of
:mod:`tuning.approaches.random`); the campaign's confirmation then applies as for random search.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mjswarm.atomica.params import DELTA_RANGE, T_RANGE, PlannerParams
from tuning.approaches.base import Data, Pending
from tuning.approaches.random import RandomApproach
from tuning.campaign.settings import Settings
from tuning.core.model import GPModel
from tuning.space import M_VALUES, decode, encode

SEED_TAG = 7877  # tells the sampler's seeds apart from the other seeds derived from --seed
Round = tuple[np.ndarray, list[float]]  # encoded θ (3,), the rewards (−s) of its tasks so far


def rounds_of(x: np.ndarray, task: np.ndarray, y: np.ndarray | None = None) -> list[Round]:
    """Consecutive evaluations grouped into rounds: a new one where θ changes or a task repeats.

    Args:
        x: encoded θ (n, 3) in evaluation order.
        task: model task index (n,).
        y: rewards (n,), −s; None for evaluations still flying (the rounds' lists stay empty).
    """
    out: list[tuple[np.ndarray, list[float], set[int]]] = []
    for i, (xi, ti) in enumerate(zip(x, task, strict=True)):
        if not out or not np.array_equal(out[-1][0], xi) or int(ti) in out[-1][2]:
            out.append((np.asarray(xi, dtype=float), [], set()))
        out[-1][2].add(int(ti))
        if y is not None:
            out[-1][1].append(float(y[i]))
    return [(xi, values) for xi, values, _ in out]


def distributions() -> dict[str, Any]:
    """Optuna's distributions of θ: m integer, T and δ_opt (s) floats over the domain."""
    from optuna.distributions import FloatDistribution, IntDistribution

    return {
        "m": IntDistribution(min(M_VALUES), max(M_VALUES)),
        "T": FloatDistribution(*T_RANGE),
        "delta_opt": FloatDistribution(*DELTA_RANGE),
    }


def _params(x: np.ndarray) -> dict[str, Any]:
    """Encoded θ (3,) as Optuna parameters (decoded, kept inside the distributions' bounds)."""
    p = decode(x)
    return {
        "m": int(p.m),
        "T": float(np.clip(p.T, *T_RANGE)),
        "delta_opt": float(np.clip(p.delta_opt, *DELTA_RANGE)),
    }


def sampler_seed(settings: Settings, round_index: int) -> int:
    """Seed of the TPE sampler of decision ``round_index`` (a pure function of the campaign)."""
    seq = np.random.SeedSequence([settings.seed, round_index, SEED_TAG])
    return int(seq.generate_state(1)[0])


def replay(data: Data, pending: Pending, settings: Settings, round_index: int) -> Any:
    """An in-memory Optuna study of the finished rounds (complete) and the flying ones (running)."""
    import optuna
    from optuna.trial import TrialState, create_trial

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.TPESampler(
        seed=sampler_seed(settings, round_index), n_startup_trials=settings.init_per_task
    )
    study = optuna.create_study(direction="maximize", sampler=sampler)
    dists = distributions()
    trials = [
        create_trial(params=_params(x), distributions=dists, value=float(np.mean(values)))
        for x, values in rounds_of(data.x, data.task, data.y)
    ]
    if pending:
        xs = np.array([p[0] for p in pending], dtype=float)
        tasks = np.array([p[1] for p in pending], dtype=int)
        trials += [
            create_trial(state=TrialState.RUNNING, params=_params(x), distributions=dists)
            for x, _ in rounds_of(xs, tasks)
        ]
    study.add_trials(trials)
    return study


class TPEApproach(RandomApproach):
    """Optuna's TPE as a campaign :class:`~tuning.approaches.base.Approach` (no GP model).

    Random search's design, rounds (one θ on every task) and recommendation (the evaluated θ of
    best mean reward over the tasks); only the proposals after the design are TPE's.
    """

    name = "tpe"
    uses_model = False
    uses_data = True

    def propose(
        self,
        model: GPModel | None,
        data: Data,
        settings: Settings,
        round_index: int,
        size: int,
        pending: Pending,
    ) -> list[tuple[np.ndarray, int]]:
        """TPE's next θ (see the module docstring) on the first ``size`` tasks."""
        trial = replay(data, pending, settings, round_index).ask(distributions())
        p = trial.params
        x = encode(PlannerParams(m=int(p["m"]), T=float(p["T"]), delta_opt=float(p["delta_opt"])))
        return [(x, t) for t in range(min(size, len(settings.tasks)))]
