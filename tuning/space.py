"""Parameter space θ = (m, T, δ_opt): encoding to [0, 1]³ and the initial design (DESIGN §9).

The domain comes from :mod:`mjswarm.atomica.params` (M_RANGE, T_RANGE, DELTA_RANGE); the encoding
is the core's (:class:`tuning.core.space.Space`): ``x = (x_m, x_T, x_δ)`` with
``x_m = (m − m_lo)/(m_hi − m_lo)`` on the grid of integer m and the two continuous parameters
mapped linearly. The task index is a separate integer feature, never encoded.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import qmc

from mjswarm.atomica.params import DELTA_RANGE, M_RANGE, T_RANGE, PlannerParams
from tuning.core.space import DIM, Space

SPACE = Space(M_RANGE, (T_RANGE, DELTA_RANGE), int_name="m")
assert SPACE.dim == DIM
M_VALUES: tuple[int, ...] = SPACE.values  # admissible m


def encode_m(m: int) -> float:
    """Encoded coordinate of segment count ``m`` in [0, 1]."""
    return SPACE.encode_int(m)


M_ENCODED: tuple[float, ...] = SPACE.levels  # grid of x_m


def encode(params: PlannerParams) -> np.ndarray:
    """θ → x ∈ [0, 1]³ (shape (3,))."""
    return SPACE.encode(params.m, (params.T, params.delta_opt))


def decode(x: np.ndarray) -> PlannerParams:
    """Decode x ∈ [0, 1]³ (3,) to θ; m rounded to the nearest admissible value, x clipped."""
    m, (t_val, d_val) = SPACE.decode(x)
    return PlannerParams(m=m, T=t_val, delta_opt=d_val)


def initial_design(
    tasks: list[int], per_task: int, seed: int, m_rule: str = "cycle"
) -> list[tuple[PlannerParams, int]]:
    """Latin-hypercube initial design: ``per_task`` points per task, in task-cyclic order.

    T and δ_opt come from one scipy LHS per task. m, with ``m_rule`` ``cycle`` (the paper's),
    cycles through M_VALUES within each task (a counter shared with the task cycle would confound
    them: a task would only ever see one m), so fewer than 6 points per task never reach the
    largest m; with ``strata`` it is a third column of the task's LHS (stratum i of ``per_task``
    mapped to its m), so every task's points spread over the range of m. The order interleaves
    tasks (t0, t1, …, t0, t1, …) so that an interrupted design stays balanced.

    Args:
        tasks: base-task indices to cover.
        per_task: points per task (≥ 1).
        seed: seed of the Latin hypercubes.
        m_rule: ``cycle`` or ``strata``.

    Returns:
        List of (θ, task) of length ``len(tasks) * per_task``.
    """
    if per_task < 1:
        raise ValueError(f"per_task: expected ≥ 1, got {per_task}")
    if not tasks:
        raise ValueError("tasks: expected at least one task")
    if m_rule not in ("cycle", "strata"):
        raise ValueError(f"m_rule: expected cycle or strata, got {m_rule!r}")
    columns: dict[int, list[PlannerParams]] = {}
    for k, task in enumerate(tasks):
        sampler = qmc.LatinHypercube(d=2, seed=np.random.default_rng([seed, k, 7919]))
        unit = sampler.random(per_task)  # (per_task, 2) in [0, 1)
        if m_rule == "cycle":
            level = [i % len(M_VALUES) for i in range(per_task)]
        else:
            strata = qmc.LatinHypercube(d=1, seed=np.random.default_rng([seed, k, 104729]))
            level = [min(int(u * len(M_VALUES)), len(M_VALUES) - 1)
                     for u in strata.random(per_task)[:, 0]]  # fmt: skip
        columns[task] = [
            decode(np.array([M_ENCODED[level[i]], unit[i, 0], unit[i, 1]])) for i in range(per_task)
        ]
    return [(columns[task][i], task) for i in range(per_task) for task in tasks]


def random_params(rng: np.random.Generator) -> PlannerParams:
    """One θ drawn uniformly over the domain (m uniform over M_VALUES)."""
    return decode(np.array([rng.choice(M_ENCODED), rng.random(), rng.random()]))
