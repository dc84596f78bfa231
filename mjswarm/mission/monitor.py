"""Per-step kernels of the mission loop (compiled by numba): monitors and the reference gather.

:func:`step_monitors` is the mission's per-step pass: distances, health, and on a sound step the
arrival and tracking updates (:func:`arrivals`, :func:`excursions`, the same kernels the mission
runs after judging a failure). A 3-vector norm is √(x₀² + x₁² + x₂²), summed left to right.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np


@numba.njit(cache=True, fastmath=False, nogil=True, inline="always")
def _norm3(x0: float, x1: float, x2: float) -> float:
    return math.sqrt((x0 * x0 + x1 * x1) + x2 * x2)


@numba.njit(cache=True, fastmath=False, nogil=True)
def _distances(
    pos: np.ndarray,
    vel: np.ndarray,
    goals: np.ndarray,
    ref: np.ndarray,
    dist: np.ndarray,
    speed: np.ndarray,
    err: np.ndarray,
) -> float:
    """Fill dist, speed, err (N,) and return the smallest pairwise distance (m; NaN propagates)."""
    n = pos.shape[0]
    for i in range(n):
        dist[i] = _norm3(pos[i, 0] - goals[i, 0], pos[i, 1] - goals[i, 1], pos[i, 2] - goals[i, 2])
        speed[i] = _norm3(vel[i, 0], vel[i, 1], vel[i, 2])
        err[i] = _norm3(pos[i, 0] - ref[i, 0], pos[i, 1] - ref[i, 1], pos[i, 2] - ref[i, 2])
    best = math.inf
    for i in range(n):
        for j in range(i + 1, n):
            d = _norm3(pos[i, 0] - pos[j, 0], pos[i, 1] - pos[j, 1], pos[i, 2] - pos[j, 2])
            if d < best or d != d:
                best = d
                if d != d:
                    return d
    return best


@numba.njit(cache=True, nogil=True, inline="always")
def _all_finite(x: np.ndarray) -> bool:
    for i in range(x.shape[0]):
        for k in range(x.shape[1]):
            if not math.isfinite(x[i, k]):
                return False
    return True


@numba.njit(cache=True, fastmath=False, nogil=True)
def _health(
    pos: np.ndarray, quat: np.ndarray, vel: np.ndarray, omega: np.ndarray, max_tilt_cos: float
) -> tuple[bool, bool, int]:
    """(qpos finite, qvel finite, the most tilted drone past ``max_tilt_cos`` or −1)."""
    if not (_all_finite(pos) and _all_finite(quat)):
        return False, False, -1
    moving = _all_finite(vel) and _all_finite(omega)
    worst, lowest = -1, math.inf
    for i in range(quat.shape[0]):
        cos_tilt = 1.0 - 2.0 * (quat[i, 1] * quat[i, 1] + quat[i, 2] * quat[i, 2])
        if cos_tilt < lowest:
            worst, lowest = i, cos_tilt
    return True, moving, worst if lowest < max_tilt_cos else -1


@numba.njit(cache=True, nogil=True)
def arrivals(
    best: np.ndarray,
    dist: np.ndarray,
    speed: np.ndarray,
    arrived: np.ndarray,
    radius: float,
    max_speed: float,
    fresh: np.ndarray,
) -> int:
    """One step of the arrival monitor over the drones, in place; the number of new arrivals.

    ``best`` (N,) m is lowered to this step's ``dist`` (as ``np.minimum``: NaN propagates), and
    ``fresh`` (N,) bool marks the drones not yet ``arrived`` that are within ``radius`` m of
    their goal and slower than ``max_speed`` m/s (``speed`` (N,)).
    """
    count = 0
    for i in range(dist.shape[0]):
        d = dist[i]
        if best[i] == best[i] and (d != d or d < best[i]):
            best[i] = d
        fresh[i] = d < radius and speed[i] < max_speed and not arrived[i]
        count += fresh[i]
    return count


@numba.njit(cache=True, nogil=True)
def excursions(err: np.ndarray, alarm: np.ndarray, threshold: float, fresh: np.ndarray) -> int:
    """One step of the tracking alarm, in place; the number of excursions that began now.

    ``fresh`` (N,) bool marks the drones whose error ``err`` (N,) m rose above ``threshold`` m
    this step; ``alarm`` (N,) bool becomes ``err > threshold``.
    """
    count = 0
    for i in range(err.shape[0]):
        high = err[i] > threshold
        fresh[i] = high and not alarm[i]
        alarm[i] = high
        count += fresh[i]
    return count


@numba.njit(cache=True, fastmath=False, nogil=True)
def step_monitors(
    pos: np.ndarray,
    vel: np.ndarray,
    quat: np.ndarray,
    omega: np.ndarray,
    goals: np.ndarray,
    ref: np.ndarray,
    warnings: np.ndarray,
    bad_warnings: np.ndarray,
    contacts: int,
    limits: np.ndarray,
    best: np.ndarray,
    arrived: np.ndarray,
    alarm: np.ndarray,
    fresh_arrivals: np.ndarray,
    fresh_excursions: np.ndarray,
    dist: np.ndarray,
    speed: np.ndarray,
    err: np.ndarray,
) -> tuple[bool, float, int, int, bool, bool, int]:
    """Every per-step monitor of the mission in one pass; the arrival and tracking updates if sound.

    Measures the state (pos, vel, quat, omega: (N, 3) or (N, 4), views of the physics state do)
    against the ``goals`` and the reference positions ``ref`` (N, 3) m: ``dist``, ``speed`` and
    ``err`` (N,) are filled as by :func:`distances`, the health as by :func:`health` (tilt limit
    ``limits[0]`` as cos). The step is sound if none of MuJoCo's bad-state ``warnings`` counters
    (at ``bad_warnings``) is set, there are no ``contacts`` in the collision pass, the state is
    finite, no drone is tilted past the limit and the smallest pairwise distance is at least
    ``limits[1]`` m. Only a sound step runs :func:`arrivals` (radius ``limits[2]`` m, speed
    ``limits[3]`` m/s) and :func:`excursions` (``limits[4]`` m) in place here; on any other
    step the caller judges the failure first and then runs them itself, so a failure found
    first leaves ``best``, ``arrived`` and ``alarm`` as they were.

    Returns:
        (sound, separation m (NaN propagates), new arrivals, new excursions, positions and
        attitudes finite, velocities finite, the most tilted drone past the limit or −1); the
        counts are 0 when the step is not sound.
    """
    sep = _distances(pos, vel, goals, ref, dist, speed, err)
    finite, moving, tilted = _health(pos, quat, vel, omega, limits[0])
    warned = False
    for w in range(bad_warnings.shape[0]):
        if warnings[bad_warnings[w]]:
            warned = True
    sound = not warned and contacts == 0 and finite and moving and tilted < 0
    if not (sound and sep >= limits[1]):
        return False, sep, 0, 0, finite, moving, tilted
    n_arrivals = arrivals(best, dist, speed, arrived, limits[2], limits[3], fresh_arrivals)
    n_excursions = excursions(err, alarm, limits[4], fresh_excursions)
    return True, sep, n_arrivals, n_excursions, finite, moving, tilted


@numba.njit(cache=True, nogil=True)
def take_reference(block: np.ndarray, index: np.ndarray, out: np.ndarray) -> None:
    """out[:, i] = block[:, i, index[i]]: every drone's sampled reference at this step (a copy).

    ``block`` (R, N, K, 3) holds K steps of R derivatives per drone, ``index`` (N,) each drone's
    step in its block, ``out`` (R, N, 3) receives them (the mission's ``ref``, filled in place).

    Raises:
        IndexError: a drone's step lies outside its block.
    """
    for i in range(block.shape[1]):
        k = index[i]
        if not 0 <= k < block.shape[2]:
            raise IndexError("take_reference: a drone's step lies outside its block")
        for r in range(block.shape[0]):
            for d in range(3):
                out[r, i, d] = block[r, i, k, d]


def health(state: Any, max_tilt_cos: float) -> tuple[bool, bool, int]:
    """Whether a swarm state is sound, in one pass.

    Args:
        state: a :class:`~mjswarm.flight.sim.SwarmState` (pos, quat, vel, omega of every drone).
        max_tilt_cos: cos of the tilt beyond which a drone has crashed.

    Returns:
        (positions and attitudes finite, velocities finite (False when the first is),
        index of the most tilted drone — the argmin of cos tilt = 1 − 2 (q₁² + q₂²), the first on a
        tie — if it is below ``max_tilt_cos``, else −1).
    """
    ok, moving, tilted = _health(state.pos, state.quat, state.vel, state.omega, max_tilt_cos)
    return bool(ok), bool(moving), int(tilted)


def distances(
    pos: np.ndarray, vel: np.ndarray, goals: np.ndarray, ref: np.ndarray
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """Monitor distances of one step.

    Args:
        pos: (N, 3) m, positions.
        vel: (N, 3) m/s, velocities.
        goals: (N, 3) m, goals.
        ref: (N, 3) m, reference positions.

    Returns:
        (smallest pairwise distance m (inf for one drone), distance to goal (N,) m,
        speed (N,) m/s, tracking error (N,) m).
    """
    n = pos.shape[0]
    dist, speed, err = np.empty(n), np.empty(n), np.empty(n)
    c = np.ascontiguousarray
    sep = _distances(c(pos), c(vel), c(goals, dtype=float), c(ref), dist, speed, err)
    return float(sep), dist, speed, err
