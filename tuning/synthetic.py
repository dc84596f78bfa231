"""Six-task synthetic "mission time" family over the real θ space, for testing the tuner cheaply.

Task t's mission time (s) is ``c_t + a_t·h1(x) + b_t·h2(x)`` with two latent bowls h1, h2 over the
encoded θ (:mod:`tuning.space`), so the tasks follow a rank-2 coregionalisation structure like the
model's: tasks 0 and 1 are almost pure h1 (correlation ≈ 1), task 5 is mostly h2. Optima are known
by dense enumeration (:func:`optimum`, :func:`average_optimum`). Every function here has the
evaluation signature ``fn(params, task, seed, record_path) -> dict`` (a MissionResult-like dict), is
module level and therefore importable by worker processes. Besides the deterministic family there
are a noisy variant, a variant with a failure region, and misbehaving functions for executor tests;
:func:`observations` is data of the family as a campaign gathers it, for model tests and benchmarks.
"""

from __future__ import annotations

import os
import time
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from mjswarm.atomica.params import PlannerParams
from tuning.space import M_ENCODED, encode, initial_design, random_params

N_TASKS = 6
_C = np.array([8.0, 9.0, 10.0, 11.0, 12.0, 14.0])  # s, best-case time per task
_A = np.array([6.0, 5.5, 5.0, 3.0, 2.0, 1.0])  # s, weight of latent bowl h1
_B = np.array([0.0, 0.3, 1.0, 3.0, 4.0, 5.0])  # s, weight of latent bowl h2
_P1 = np.array([0.25, 0.45, 0.6])  # encoded optimum of h1 (m = 3, T ≈ 1.07 s, δ ≈ 0.124 s)
_W1 = np.array([1.5, 2.0, 1.2])
_P2 = np.array([0.4, 0.25, 0.3])  # encoded optimum of h2
_W2 = np.array([1.0, 1.5, 1.0])


def _latent(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Latent bowls at encoded points ``x`` of shape (..., 3) → two arrays of shape (...)."""
    h1 = np.sum(_W1 * (x - _P1) ** 2, axis=-1) + 0.05 * np.sin(7.0 * x[..., 1]) ** 2
    h2 = np.sum(_W2 * (x - _P2) ** 2, axis=-1) + 0.1 * x[..., 0] * x[..., 2]
    return h1, h2


def time_encoded(x: np.ndarray, task: int) -> np.ndarray:
    """Noise-free mission time (s) of ``task`` at encoded points ``x`` of shape (..., 3)."""
    if not 0 <= task < N_TASKS:
        raise ValueError(f"task: expected 0..{N_TASKS - 1}, got {task}")
    h1, h2 = _latent(np.asarray(x, dtype=float))
    return _C[task] + _A[task] * h1 + _B[task] * h2


def true_time(params: PlannerParams, task: int) -> float:
    """Noise-free mission time (s) of ``task`` at θ."""
    return float(time_encoded(encode(params), task))


@cache
def _grid() -> np.ndarray:
    """Dense grid over encoded θ: (6·101·101, 3)."""
    lin = np.linspace(0.0, 1.0, 101)
    m, t, d = np.meshgrid(np.array(M_ENCODED), lin, lin, indexing="ij")
    return np.stack([m.ravel(), t.ravel(), d.ravel()], axis=-1)


def optimum(task: int) -> float:
    """Smallest mission time (s) of ``task`` over the domain (dense enumeration)."""
    return float(time_encoded(_grid(), task).min())


def average_optimum(tasks: list[int]) -> float:
    """Smallest average mission time (s) over ``tasks`` for one shared θ (dense enumeration)."""
    grid = _grid()
    return float(np.mean([time_encoded(grid, t) for t in tasks], axis=0).min())


def observations(
    n: int, per_task: int = 18, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Noise-free observations of the family as a campaign gathers them (n of them).

    The initial design (``per_task`` θ per task) first, then uniform θ on the tasks in turn.
    Returns encoded θ (n, 3), tasks (n,) and rewards −time (n,).
    """
    design = initial_design(list(range(N_TASKS)), per_task, seed)[:n]
    rng = np.random.default_rng(seed)
    while len(design) < n:
        design.append((random_params(rng), len(design) % N_TASKS))
    x = np.array([encode(p) for p, _ in design])
    task = np.array([t for _, t in design])
    y = np.array([-time_encoded(xx, t) for xx, t in zip(x, task, strict=True)])
    return x, task, y


def _result(time_s: float | None, reason: str | None = None) -> dict[str, Any]:
    return {
        "success": reason is None,
        "reason": reason,
        "mission_time": time_s if reason is None else None,
        "cpu_time": 0.0,
    }


def evaluate(params: PlannerParams, task: int, seed: int, record_path: Path | None) -> dict:
    """Deterministic synthetic evaluation: always succeeds with the noise-free time."""
    return _result(true_time(params, task))


def evaluate_noisy(params: PlannerParams, task: int, seed: int, record_path: Path | None) -> dict:
    """Synthetic evaluation with Gaussian noise (σ = 0.1 s) drawn from ``seed``."""
    noise = 0.1 * np.random.default_rng([seed, task]).standard_normal()
    return _result(true_time(params, task) + float(noise))


def evaluate_with_failures(
    params: PlannerParams, task: int, seed: int, record_path: Path | None
) -> dict:
    """Like :func:`evaluate` but short horizons with large budgets deadlock on tasks ≥ 2."""
    x = encode(params)
    if task >= 2 and x[1] < 0.25 and x[2] > 0.5:
        return _result(None, "deadlock")
    return _result(true_time(params, task))


def always_fail(params: PlannerParams, task: int, seed: int, record_path: Path | None) -> dict:
    """Every evaluation fails (a collision): exercises all-failure designs."""
    return _result(None, "collision")


def fail_first(params: PlannerParams, task: int, seed: int, record_path: Path | None) -> dict:
    """Fails the first 12 evaluations of a study (seed = study seed·100 000 + index)."""
    if seed % 100_000 < 12:
        return _result(None, "collision")
    return _result(true_time(params, task))


def crash(params: PlannerParams, task: int, seed: int, record_path: Path | None) -> dict:
    """Raises on task 1, else like :func:`evaluate` (executor tests)."""
    if task == 1:
        raise RuntimeError("synthetic crash")
    return evaluate(params, task, seed, record_path)


def die(params: PlannerParams, task: int, seed: int, record_path: Path | None) -> dict:
    """Kills its own process on task 1, else like :func:`evaluate` (executor tests)."""
    if task == 1:
        os._exit(17)
    return evaluate(params, task, seed, record_path)


def hang(params: PlannerParams, task: int, seed: int, record_path: Path | None) -> dict:
    """Sleeps for a minute on task 1, else like :func:`evaluate` (time-limit tests)."""
    if task == 1:
        time.sleep(60.0)
    return evaluate(params, task, seed, record_path)


def slow(params: PlannerParams, task: int, seed: int, record_path: Path | None) -> dict:
    """Like :func:`evaluate` after 0.2 s of sleep, so a campaign can be killed mid-way."""
    time.sleep(0.2)
    return evaluate(params, task, seed, record_path)



def uneven(params: PlannerParams, task: int, seed: int, record_path: Path | None) -> dict:
    """Like :func:`evaluate_noisy` after a sleep of 0.6 s at even seeds, 0.02 s at odd ones.

    A campaign's seed of evaluation i is seed·100 000 + i, so every round of two consecutive
    evaluations has a slow and a fast one, as missions of one round end at different times
    (scheduling tests: the fast one's worker should start the next point at once).
    """
    time.sleep(0.6 if seed % 2 == 0 else 0.02)
    return evaluate_noisy(params, task, seed, record_path)
