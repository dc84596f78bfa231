"""Path-crossing geometry and base-task assignment of straight start→goal paths (DESIGN §7).

A drone's base task (paper §5.2) is set by how many other straight start→goal paths cross its own,
projected on the ground plane (x, y). Two paths *cross* when their closed ground-plane segments
come within :data:`CROSSING_TOL` of each other. So a colinear overlap counts (e.g. a swap), and so
does a touch at an endpoint: a path that ends on another path, starts on it, or shares an endpoint
with it (one drone's goal is another's start) is an interaction the two drones must resolve, and
counting it errs on the side of the more careful parameter set. A drone with start == goal in the
ground plane is a point that crosses every path through it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mjswarm.atomica.params import N_BASE_TASKS

CROSSING_TOL: float = 1e-6  # m, ground-plane distance at which two paths count as touching
ANTIPARALLEL_DEG: float = 150.0  # deg, angle above which a single crossing is head-on (task 2)


def check_points(value: Any, name: str) -> np.ndarray:
    """Validate an (N, 3) array of finite coordinates; ValueError naming ``name``."""
    arr = np.array(value, dtype=float, copy=True)
    if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] < 1:
        raise ValueError(f"{name}: expected an (N, 3) array with N ≥ 1, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected finite coordinates")
    return arr


def _cross2(u: np.ndarray, v: np.ndarray) -> float:
    return float(u[0] * v[1] - u[1] * v[0])


def _point_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[float, np.ndarray]:
    """Distance (m) from 2-D point p to segment ab and the closest point of ab."""
    r = b - a
    rr = float(r @ r)
    t = 0.0 if rr == 0 else min(1.0, max(0.0, float((p - a) @ r) / rr))
    q = a + t * r
    return float(np.linalg.norm(p - q)), q


def _segment_crossing(
    a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray, tol: float
) -> np.ndarray | None:
    """Where closed 2-D segments ab and cd meet (within ``tol`` m), or None.

    Orientation tests use signed distances to the other segment's line, so a value within ``tol``
    counts as zero (colinear / touching) instead of taking a random sign from rounding. Returns the
    crossing point for a proper crossing, the midpoint of the overlap for colinear segments and the
    touching point otherwise.
    """
    r, s = b - a, d - c
    la, lc = float(np.linalg.norm(r)), float(np.linalg.norm(s))
    if la <= tol or lc <= tol:  # at least one degenerate (point) path: its nearer end counts,
        ends, seg = ((a, b), (c, d)) if la <= tol else ((c, d), (a, b))  # whatever its direction
        (dist, q), p = min(((_point_segment(p, *seg), p) for p in ends), key=lambda x: x[0][0])
        return (p + q) / 2 if dist <= tol else None
    d1, d2 = _cross2(r, c - a) / la, _cross2(r, d - a) / la  # c, d relative to line ab
    d3, d4 = _cross2(s, a - c) / lc, _cross2(s, b - c) / lc  # a, b relative to line cd
    if abs(d1) <= tol and abs(d2) <= tol:  # colinear: overlap of the projections on ab
        u = r / la
        tc, td = float((c - a) @ u), float((d - a) @ u)
        lo, hi = max(0.0, min(tc, td)), min(la, max(tc, td))
        if lo > hi + tol:
            return None
        return a + u * (lo + hi) / 2
    if (d1 > tol and d2 < -tol or d1 < -tol and d2 > tol) and (
        d3 > tol and d4 < -tol or d3 < -tol and d4 > tol
    ):
        return a + r * (_cross2(c - a, s) / _cross2(r, s))
    best: tuple[float, np.ndarray] | None = None
    for p, seg in ((a, (c, d)), (b, (c, d)), (c, (a, b)), (d, (a, b))):
        dist, q = _point_segment(p, *seg)
        if dist <= tol and (best is None or dist < best[0]):
            best = (dist, (p + q) / 2)
    return None if best is None else best[1]


def _check_paths(starts: Any, goals: Any) -> tuple[np.ndarray, np.ndarray]:
    s = check_points(starts, "starts")
    g = check_points(goals, "goals")
    if s.shape != g.shape:
        raise ValueError(f"goals: expected shape {s.shape} like starts, got {g.shape}")
    return s, g


def _z_at(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Altitude (m) of 3-D path a→b where its ground projection is closest to 2-D point p."""
    r = b[:2] - a[:2]
    rr = float(r @ r)
    t = 0.0 if rr == 0 else min(1.0, max(0.0, float((p - a[:2]) @ r) / rr))
    return float(a[2] + t * (b[2] - a[2]))


def path_crossings(starts: np.ndarray, goals: np.ndarray) -> list[tuple[int, int, np.ndarray]]:
    """Pairs of drones whose straight start→goal paths cross in the ground plane.

    Args:
        starts: (N, 3) m.
        goals: (N, 3) m.

    Returns:
        ``(i, j, point)`` for every crossing pair i < j, with ``point`` (3,) m: the crossing in x, y
        (midpoint of the overlap for colinear paths, the contact for touching ones) and z the mean
        of both paths' altitudes there. Touching and colinear overlap count (module docstring).
    """
    s, g = _check_paths(starts, goals)
    out: list[tuple[int, int, np.ndarray]] = []
    n = len(s)
    for i in range(n):
        for j in range(i + 1, n):
            p = _segment_crossing(s[i, :2], g[i, :2], s[j, :2], g[j, :2], CROSSING_TOL)
            if p is not None:
                z = (_z_at(p, s[i], g[i]) + _z_at(p, s[j], g[j])) / 2
                out.append((i, j, np.array([p[0], p[1], z])))
    return out


def crossing_counts(starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """(N,) int: how many other paths cross each drone's path (``starts``, ``goals`` (N, 3) m)."""
    s, _ = _check_paths(starts, goals)
    counts = np.zeros(len(s), dtype=int)
    for i, j, _p in path_crossings(starts, goals):
        counts[i] += 1
        counts[j] += 1
    return counts


def assign_base_tasks(starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """(N,) int base task per drone (DESIGN §7); ``starts``, ``goals`` (N, 3) m.

    0 crossings → 0; 1 → 2 if the two ground-plane directions are more than 150° apart (head-on,
    a degenerate point path is never head-on), else 1; 2 → 3; 3 → 4; 4 or more → 5.
    """
    s, g = _check_paths(starts, goals)
    crossings = path_crossings(s, g)
    partners: list[list[int]] = [[] for _ in range(len(s))]
    for i, j, _p in crossings:
        partners[i].append(j)
        partners[j].append(i)
    cos_limit = math.cos(math.radians(ANTIPARALLEL_DEG))
    tasks = np.zeros(len(s), dtype=int)
    for i, others in enumerate(partners):
        k = len(others)
        if k == 0:
            tasks[i] = 0
        elif k == 1:
            u, v = (g[i] - s[i])[:2], (g[others[0]] - s[others[0]])[:2]
            nu, nv = float(np.linalg.norm(u)), float(np.linalg.norm(v))
            head_on = nu > CROSSING_TOL and nv > CROSSING_TOL and (u @ v) / (nu * nv) < cos_limit
            tasks[i] = 2 if head_on else 1
        else:
            tasks[i] = min(k + 1, N_BASE_TASKS - 1)
    return tasks
