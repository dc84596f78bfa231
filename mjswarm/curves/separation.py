"""Separation between two committed trajectories: a proof (control hulls) and a measurement.

Both curves hover outside their knots. On each interval of their common refinement both are single
degree-7 polynomials, so their difference is one too, and its control-point hull contains the
difference curve: if that hull stays ≥ d from the origin, so does the curve for every t. Hulls are
tightened by de Casteljau subdivision where the first test fails; a curve that passes is separated
for all t, a curve that fails may still be (the test is conservative).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache

import numpy as np

from mjswarm.curves import bernstein
from mjswarm.curves.trajectory import DEGREE, Trajectory, common_intervals

HOVER_TAIL = 1.0  # s checked past the later end: both curves are constant there
UNIT_SCALE = np.ones(3)  # the separation metric's scale when it is the round one (S = I)
BOX_MARGIN = 1e-6  # m: a gap of the control boxes this far past a bound is no rounding artefact
HULL_DEPTH = 3  # de Casteljau halvings the hull test tries before it gives up


def _boxes_apart(
    lo_a: np.ndarray, hi_a: np.ndarray, lo_b: np.ndarray, hi_b: np.ndarray, scale: np.ndarray | None
) -> float:
    if bernstein.HAVE_NUMBA:
        gap = _box_gap_vector(lo_a, hi_a, lo_b, hi_b, UNIT_SCALE if scale is None else scale)
    else:
        gap = np.maximum(0.0, np.maximum(lo_b - hi_a, lo_a - hi_b))
        if scale is not None:
            gap = gap * scale
    return math.sqrt(float(gap @ gap))  # numpy's dot (BLAS); √ is correctly rounded


def _box_gap_vector(
    lo_a: np.ndarray, hi_a: np.ndarray, lo_b: np.ndarray, hi_b: np.ndarray, scale: np.ndarray
) -> np.ndarray:
    """(3,) per-axis gap of two boxes, max(0, lo_b − hi_a, lo_a − hi_b)·S (m), elementwise."""
    gap = np.empty(3)
    for d in range(3):
        x = max(lo_b[d] - hi_a[d], lo_a[d] - hi_b[d])
        gap[d] = (x if x > 0.0 else 0.0) * scale[d]
    return gap


if bernstein.HAVE_NUMBA:
    _box_gap_vector = bernstein.numba.njit(cache=True, fastmath=False, nogil=True)(_box_gap_vector)


def box_gap(a: Trajectory, b: Trajectory, scale: np.ndarray | None = None) -> float:
    """Distance (m) between the control-point boxes of ``a`` and ``b``, in the metric ‖S x‖.

    A lower bound on the distance of any control hull of a − b on any interval (restricted control
    points are convex combinations of the segments'), so of the curves themselves.
    """
    (lo_a, hi_a), (lo_b, hi_b) = a.box(), b.box()
    return _boxes_apart(lo_a, hi_a, lo_b, hi_b, scale)


def box_distance(a: Trajectory, point: np.ndarray, scale: np.ndarray | None = None) -> float:
    """Distance (m, metric ‖S x‖) from ``point`` (3,) to the control box of ``a``.

    A lower bound on the distance of every restricted control hull of ``a`` from it (as box_gap).
    """
    lo, hi = a.box()
    return _boxes_apart(lo, hi, point, point, scale)


def beyond_boxes(
    trajs: Sequence[Trajectory],
    other: np.ndarray | Trajectory,
    limit: float,
    scale: np.ndarray | None = None,
) -> np.ndarray:
    """(K,) bool: each trajectory's control box lies farther than ``limit`` (m) from ``other``.

    ``other`` is a point (3,) m (the test is ``box_distance(traj, other, scale) > limit``) or a
    trajectory (``box_gap(other, traj, scale) > limit``). The decisions are those functions'
    own: the compiled pass sums the squared gaps in its own order, which can move a distance by
    a few ulps, so a distance within a relative 1e-12 of ``limit`` (or NaN) is left undecided
    there and taken from them.
    """
    if isinstance(other, Trajectory):
        box = other.box_array()

        def exact(t: Trajectory) -> float:
            return box_gap(other, t, scale)
    else:
        box = np.stack((other, other))

        def exact(t: Trajectory) -> float:
            return box_distance(t, other, scale)

    if not bernstein.HAVE_NUMBA:
        return np.array([exact(t) > limit for t in trajs], dtype=bool)
    boxes = np.empty((len(trajs), 2, 3))
    for k, t in enumerate(trajs):
        boxes[k] = t.box_array()
    verdict = np.empty(len(trajs), dtype=np.int8)
    _box_verdicts(boxes, box, UNIT_SCALE if scale is None else scale, float(limit), verdict)
    out = verdict == 1
    for k in np.flatnonzero(verdict == 2):
        out[k] = exact(trajs[k]) > limit
    return out


def _box_verdicts(
    boxes: np.ndarray, other: np.ndarray, scale: np.ndarray, limit: float, verdict: np.ndarray
) -> None:
    """verdict[k] = 1 if box k lies farther than limit from box other, 0 if nearer, 2 if close."""
    band = 1e-12 * abs(limit)
    for k in range(boxes.shape[0]):
        s = 0.0
        for d in range(3):
            x = max(other[0, d] - boxes[k, 1, d], boxes[k, 0, d] - other[1, d])
            g = (x if x > 0.0 else 0.0) * scale[d]
            s += g * g
        dist = math.sqrt(s)
        if dist > limit + band:
            verdict[k] = 1
        elif dist < limit - band:
            verdict[k] = 0
        else:
            verdict[k] = 2


if bernstein.HAVE_NUMBA:
    _box_verdicts = bernstein.numba.njit(cache=True, fastmath=False, nogil=True)(_box_verdicts)


@lru_cache(maxsize=1)
def _halves() -> np.ndarray:
    """(2, n+1, n+1) restriction matrices onto [0, ½] and [½, 1]."""
    return np.stack(
        [
            bernstein.restriction_matrix(DEGREE, 0.0, 0.5),
            bernstein.restriction_matrix(DEGREE, 0.5, 1.0),
        ]
    )


def window(a: Trajectory, b: Trajectory, t0: float) -> tuple[float, float]:
    """[t0, t1] s covering both curves from t0 on, including a stretch of both hovering."""
    return t0, max(a.t_end, b.t_end, t0) + HOVER_TAIL


def hull_separated(
    a: Trajectory,
    b: Trajectory,
    t0: float,
    d_min: float,
    depth: int = HULL_DEPTH,
    tol: float = 1e-6,
    scale: np.ndarray | None = None,
) -> bool:
    """True if ``a`` and ``b`` are proven ≥ d_min − tol (m) apart for every t ≥ t0 (s).

    ``scale`` (3,): the distance is ‖scale ⊙ (a − b)‖ (an ellipsoidal separation shape).
    """
    if box_gap(a, b, scale) > d_min - tol + BOX_MARGIN:
        return True  # every hull of the test lies that far out: its first pass would accept all
    return _hull_test(a, b, t0, d_min, depth, tol, scale)


def hull_separated_from(
    a: Trajectory,
    others: Sequence[Trajectory],
    t0: float,
    d_min: float,
    tol: float = 1e-6,
    scale: np.ndarray | None = None,
) -> bool:
    """True if ``hull_separated(a, b, t0, d_min, tol=tol, scale=scale)`` for every b in others.

    The box checks run in one compiled pass (:func:`beyond_boxes`); the hull tests only where a
    box check does not decide, in order, stopping at the first that fails.
    """
    far = beyond_boxes(others, a, d_min - tol + BOX_MARGIN, scale)
    return all(
        far[k] or _hull_test(a, b, t0, d_min, HULL_DEPTH, tol, scale) for k, b in enumerate(others)
    )


def _hull_test(
    a: Trajectory,
    b: Trajectory,
    t0: float,
    d_min: float,
    depth: int,
    tol: float,
    scale: np.ndarray | None,
) -> bool:
    """The hull test of :func:`hull_separated` on the common refinement, without the box check."""
    bound = d_min - tol
    t0, t1 = window(a, b, t0)
    _, pa, pb = common_intervals(a, b, t0, t1)
    rel = pa - pb  # (Q, n+1, 3) control points of the difference curve on each interval
    if scale is not None:
        rel = rel * scale
    for _ in range(depth + 1):
        dist = np.linalg.norm(bernstein.hull_closest_points(rel), axis=-1)
        rel = rel[dist < bound]
        if rel.shape[0] == 0:
            return True
        rel = np.einsum("sij,qjd->qsid", _halves(), rel).reshape(-1, DEGREE + 1, 3)
    return False


def sampled_separation(
    a: Trajectory, b: Trajectory, t0: float, dt: float = 0.005, scale: np.ndarray | None = None
) -> float:
    """Minimum of ‖scale ⊙ (a(t) − b(t))‖ (m) over t ≥ t0 sampled every ``dt`` s (and knots)."""
    t0, t1 = window(a, b, t0)
    knots = np.concatenate((a.knots, b.knots))
    t = np.unique(np.concatenate((np.arange(t0, t1, dt), knots[(knots >= t0) & (knots <= t1)])))
    rel = a.sample(t, 0)[0] - b.sample(t, 0)[0]
    if scale is not None:
        rel = rel * scale
    return float(np.min(np.linalg.norm(rel, axis=-1)))
