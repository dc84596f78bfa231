"""Per-step kernels of the mission loop (compiled by numba): monitors and the reference gather.

The monitors' distances are computed in one pass over the drones.

Every 3-vector norm is √((x₀² + x₁²) + x₂²), the order in which ``np.linalg.norm(·, axis=-1)``
sums three squares, so the monitors see the same bits as the numpy expressions they replace.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

try:
    import numba
except ImportError:  # pragma: no cover - numba is a declared dependency; numpy path remains
    numba = None

HAVE_NUMBA = numba is not None


def _norm3(x0: float, x1: float, x2: float) -> float:
    return math.sqrt((x0 * x0 + x1 * x1) + x2 * x2)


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


def _all_finite(x: np.ndarray) -> bool:
    for i in range(x.shape[0]):
        for k in range(x.shape[1]):
            if not math.isfinite(x[i, k]):
                return False
    return True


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


def step_checks(
    pos: np.ndarray,
    vel: np.ndarray,
    quat: np.ndarray,
    omega: np.ndarray,
    goals: np.ndarray,
    ref: np.ndarray,
    warnings: np.ndarray,
    bad_warnings: np.ndarray,
    limits: np.ndarray,
    best: np.ndarray,
    arrived: np.ndarray,
    alarm: np.ndarray,
    fresh_arrivals: np.ndarray,
    fresh_excursions: np.ndarray,
    err: np.ndarray,
) -> tuple[bool, float, int, int]:
    """The mission's per-step monitors in one pass, when no failure check fires.

    If none of MuJoCo's bad-state ``warnings`` counters (at ``bad_warnings``) is set, the state
    (pos, vel, quat, omega: (N, 3) or (N, 4), views of the physics state do) is finite, no drone
    is tilted past ``limits[0]`` (cos) and the smallest pairwise distance is at least
    ``limits[1]`` m, it does this step's work of :func:`distances`, :func:`arrivals` (radius
    ``limits[2]`` m, speed ``limits[3]`` m/s) and :func:`excursions` (``limits[4]`` m) in place,
    with the same values, and returns (True, separation m, new arrivals, new excursions);
    ``err`` (N,) gets the tracking errors (m).
    Otherwise it changes nothing and returns (False, ...): the caller takes the full path.
    """
    for w in range(bad_warnings.shape[0]):
        if warnings[bad_warnings[w]]:
            return False, math.nan, 0, 0
    max_tilt_cos, collision_size, radius, max_speed, threshold = (
        limits[0], limits[1], limits[2], limits[3], limits[4]
    )  # fmt: skip
    ok, moving, tilted = _health(pos, quat, vel, omega, max_tilt_cos)
    if not (ok and moving) or tilted >= 0:
        return False, math.nan, 0, 0
    n = pos.shape[0]
    sep = math.inf
    for i in range(n):
        for j in range(i + 1, n):
            d = _norm3(pos[i, 0] - pos[j, 0], pos[i, 1] - pos[j, 1], pos[i, 2] - pos[j, 2])
            if d < sep:
                sep = d
    if sep < collision_size:
        return False, sep, 0, 0
    n_arrivals = n_excursions = 0
    for i in range(n):
        dist = _norm3(pos[i, 0] - goals[i, 0], pos[i, 1] - goals[i, 1], pos[i, 2] - goals[i, 2])
        speed = _norm3(vel[i, 0], vel[i, 1], vel[i, 2])
        e = _norm3(pos[i, 0] - ref[i, 0], pos[i, 1] - ref[i, 1], pos[i, 2] - ref[i, 2])
        err[i] = e
        if best[i] == best[i] and dist < best[i]:  # dist is finite: the state is
            best[i] = dist
        fresh_arrivals[i] = dist < radius and speed < max_speed and not arrived[i]
        n_arrivals += fresh_arrivals[i]
        high = e > threshold
        fresh_excursions[i] = high and not alarm[i]
        alarm[i] = high
        n_excursions += fresh_excursions[i]
    return True, sep, n_arrivals, n_excursions


def take_reference(block: np.ndarray, index: np.ndarray, out: np.ndarray) -> None:
    """out[:, i] = block[:, i, index[i]]: every drone's sampled reference at this step (a copy).

    ``block`` (R, N, K, 3) holds K steps of R derivatives per drone, ``index`` (N,) each drone's
    step in its block, ``out`` (R, N, 3) receives them (the mission's ``ref``, filled in place).
    """
    out[:] = block[:, np.arange(block.shape[1]), index]


def _take_reference(block: np.ndarray, index: np.ndarray, out: np.ndarray) -> None:
    for i in range(block.shape[1]):
        k = index[i]
        if not 0 <= k < block.shape[2]:
            raise IndexError("take_reference: a drone's step lies outside its block")
        for r in range(block.shape[0]):
            for d in range(3):
                out[r, i, d] = block[r, i, k, d]


if HAVE_NUMBA:
    take_reference = numba.njit(cache=True, nogil=True)(_take_reference)
    arrivals = numba.njit(cache=True, nogil=True)(arrivals)
    excursions = numba.njit(cache=True, nogil=True)(excursions)
    _norm3 = numba.njit(cache=True, fastmath=False, nogil=True, inline="always")(_norm3)
    _distances = numba.njit(cache=True, fastmath=False, nogil=True)(_distances)
    _all_finite = numba.njit(cache=True, nogil=True, inline="always")(_all_finite)
    _health = numba.njit(cache=True, fastmath=False, nogil=True)(_health)
    step_checks = numba.njit(cache=True, fastmath=False, nogil=True)(step_checks)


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
    if not HAVE_NUMBA:  # pragma: no cover - numba is a declared dependency
        iu = np.triu_indices(pos.shape[0], 1)
        seps = np.linalg.norm(pos[iu[0]] - pos[iu[1]], axis=-1)
        sep = float(seps.min()) if seps.size else math.inf
        norm = np.linalg.norm
        return sep, norm(pos - goals, axis=1), norm(vel, axis=1), norm(pos - ref, axis=1)
    n = pos.shape[0]
    dist, speed, err = np.empty(n), np.empty(n), np.empty(n)
    c = np.ascontiguousarray
    sep = _distances(c(pos), c(vel), c(goals, dtype=float), c(ref), dist, speed, err)
    return float(sep), dist, speed, err
