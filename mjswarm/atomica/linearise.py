"""Neighbour intervals and the separation constraints linearised on them (DESIGN §5.2).

For every neighbour and every common interval of the own and the neighbour's piece grids, the
own curve restricted to the interval must stay d_min from the neighbour's: the hull-closest-point
half-space of the two control polygons, linearised at the current iterate. Every iterate that
satisfies it is collision-free for all t. Where a plane tilted by SIDESTEP_ANGLE still separates
the hulls by d_min, the tilted plane is used instead (the current iterate satisfies it and it
separates by d_min); :func:`sidestep_directions` has the rule, which breaks the symmetry of
head-on encounters in every direction, vertical ones included.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mjswarm.atomica.params import PlannerLimits
from mjswarm.curves import bernstein
from mjswarm.curves.separation import BOX_MARGIN, UNIT_SCALE, beyond_boxes
from mjswarm.curves.trajectory import DEGREE, KNOT_TOL, Trajectory

N = DEGREE
NP = DEGREE + 1
SIDESTEP_ANGLE = math.radians(30.0)  # rad, tilt of separating planes (0 = off)
VERTICAL_SIN = math.sin(math.radians(15.0))  # below this horizontal share a direction is vertical


# --------------------------------------------------------------------------- neighbour intervals
@dataclass
class Intervals:
    """Neighbour constraint intervals laid out in solver slots."""

    seg: np.ndarray  # (Q,) own segment of each slot interval
    rmat: np.ndarray  # (Q, 8, 8) own restriction matrices
    nb_ctrl: np.ndarray  # (Q, 8, 3) m, neighbour control points
    pattern: tuple[tuple[int, ...], ...]  # intervals per own segment, per neighbour slot

    @property
    def slots(self) -> int:
        """Neighbours that add constraints."""
        return len(self.pattern)


def intervals(
    neighbours: Sequence[Trajectory],
    t_s: float,
    m: int,
    h: float,
    p0: np.ndarray,
    limits: PlannerLimits,
) -> Intervals:
    """Common intervals with every neighbour, culled, laid out as (slot, segment, k) in order."""
    t_hor = t_s + m * h
    own_knots = t_s + h * np.arange(m + 1)
    scale = limits.separation_scale
    speed = max(1.0, float(scale.max())) * limits.v_max  # m/s, in the separation metric
    reach_max = speed * (t_hor - t_s) + limits.d_min
    per_nb = []
    far = beyond_boxes(neighbours, p0, reach_max + 1e-9 + BOX_MARGIN, scale)
    for nb, out_of_reach in zip(neighbours, far, strict=True):
        if out_of_reach:
            continue  # culled below on every interval: its whole control box is out of reach
        t_hi = max(t_hor, nb.t_end)
        ks = _common_breaks(own_knots, nb.knots, t_s, t_hi)
        b = ks[1:]
        q = nb.pieces_on(ks)
        # Cull: the own curve stays within v_max·(t − t_s) of p0 (and hovers after the horizon);
        # distances in the separation metric ‖S x‖ <= max(S)·‖x‖.
        reach = speed * (np.minimum(b, t_hor) - t_s) + limits.d_min
        if not bernstein.any_hull_within((q - p0) * scale, reach + 1e-9):
            continue  # culled: it cannot come within d_min during the horizon
        per_nb.append((*_own_pieces(ks, t_s, h, m), q))
    if not per_nb:
        z = np.zeros((0,), dtype=int)
        return Intervals(z, np.zeros((0, NP, NP)), np.zeros((0, NP, 3)), ())
    pats = [tuple(int(c) for c in np.bincount(seg, minlength=m)) for seg, *_ in per_nb]
    order = sorted(range(len(per_nb)), key=lambda j: pats[j])  # canonical slot order
    segs = np.concatenate([per_nb[j][0] for j in order])
    u0s = np.concatenate([per_nb[j][1] for j in order])
    u1s = np.concatenate([per_nb[j][2] for j in order])
    qs = np.concatenate([per_nb[j][3] for j in order])
    rmat = bernstein.restriction_matrices(N, u0s, u1s)
    return Intervals(segs, rmat, qs, tuple(pats[j] for j in order))


def _common_breaks_np(
    own_knots: np.ndarray, nb_knots: np.ndarray, t_s: float, t_hi: float
) -> np.ndarray:
    """Sorted breaks (Q+1,) s of the own grid and a neighbour's knots on [t_s, t_hi].

    Breaks closer than 1e-7 s to the previous distinct one are dropped; the ends are t_s, t_hi.
    """
    ks = np.concatenate((own_knots, nb_knots, np.array([t_hi])))
    ks = np.unique(ks[(ks >= t_s - KNOT_TOL) & (ks <= t_hi + KNOT_TOL)])
    ks = ks[np.concatenate((np.array([True]), np.diff(ks) > 1e-7))]
    ks[0], ks[-1] = t_s, t_hi
    return ks


def _own_pieces_np(
    ks: np.ndarray, t_s: float, h: float, m: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each interval's own segment (Q,) and its bounds u0, u1 (Q,) in that segment's units."""
    a, b = ks[:-1], ks[1:]
    seg = np.clip(np.floor((0.5 * (a + b) - t_s) / h).astype(np.int64), 0, m - 1)
    u0 = np.clip((a - t_s) / h - seg, 0.0, 1.0)
    u1 = np.clip((b - t_s) / h - seg, 0.0, 1.0)
    return seg, u0, u1


# Compiled where numba is: a sort and elementwise operations, so the same values (tested).
_common_breaks, _own_pieces = _common_breaks_np, _own_pieces_np
if bernstein.HAVE_NUMBA:
    _compile = bernstein.numba.njit(cache=True, fastmath=False, nogil=True)
    _common_breaks, _own_pieces = _compile(_common_breaks_np), _compile(_own_pieces_np)


# --------------------------------------------------------------------------- linearisation
def sidestep_directions(a_dir: np.ndarray) -> np.ndarray:
    """(Q, 3) separating normals tilted by SIDESTEP_ANGLE: the right-hand rule in 3-D.

    The tilt must be odd (a → f(a) with f(−a) = −f(a)) so that the two drones of a pair, which
    see opposite normals, tilt one common plane and pass on opposite sides, and it must move
    every direction. A mostly horizontal normal turns about the world z axis, to its right (the
    rule of the road); a near-vertical one (horizontal share below VERTICAL_SIN: one drone above
    the other) tilts towards sign(a_z)·x, so the upper drone is pushed towards +x and the lower
    one towards −x. Any such direction keeps the current iterate feasible wherever the tilted
    plane still separates by d_min (checked by the caller).
    """
    cs, sn = math.cos(SIDESTEP_ANGLE), math.sin(SIDESTEP_ANGLE)
    out = np.stack(
        (
            cs * a_dir[:, 0] + sn * a_dir[:, 1],
            -sn * a_dir[:, 0] + cs * a_dir[:, 1],
            a_dir[:, 2],
        ),
        axis=1,
    )
    vertical = np.hypot(a_dir[:, 0], a_dir[:, 1]) < VERTICAL_SIN
    if np.any(vertical):
        av = a_dir[vertical]
        toward = np.zeros_like(av)
        toward[:, 0] = np.where(av[:, 2] >= 0.0, 1.0, -1.0)
        toward -= np.einsum("qd,qd->q", toward, av)[:, None] * av  # ⊥ a
        toward /= np.linalg.norm(toward, axis=1)[:, None]
        out[vertical] = cs * av + sn * toward
    return out


def linearise(
    ctrl: np.ndarray, iv: Intervals, d_min: float, scale: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Hull-closest-point half-spaces at iterate ``ctrl`` (m, 8, 3): a (Q, 3), rhs (Q,) m.

    With ``scale`` S (3,) the separation is ‖S (p_i − p_j)‖ >= d_min (an ellipsoid): the
    half-space is found in the scaled space and returned as (S a)ᵀ (P − Q) >= rhs.
    """
    if bernstein.HAVE_NUMBA and iv.rmat.flags.c_contiguous and ctrl.flags.c_contiguous:
        unit = scale is None
        rel = _relative(iv.rmat, ctrl, iv.seg, iv.nb_ctrl, UNIT_SCALE if unit else scale, not unit)
        q = rel.shape[0]
        a_dir, support = np.empty((q, 3)), np.empty(q)
        _directions(rel, bernstein.hull_closest_points(rel), d_min, SIDESTEP_ANGLE > 0.0,
                    a_dir, support)  # fmt: skip
        if scale is not None:
            a_dir = a_dir * scale
        return a_dir, support
    own = np.einsum("qij,qjd->qid", iv.rmat, ctrl[iv.seg])
    rel = own - iv.nb_ctrl
    if scale is not None:
        rel = rel * scale
    c = bernstein.hull_closest_points(rel)
    norm = np.linalg.norm(c, axis=1)
    safe = norm > 1e-12
    a_dir = np.zeros_like(c)
    a_dir[safe] = c[safe] / norm[safe, None]
    a_dir[~safe, 0] = 1.0
    support = np.einsum("qkd,qd->qk", rel, a_dir).min(axis=1)
    if SIDESTEP_ANGLE > 0.0:
        tilted = sidestep_directions(a_dir)
        t_support = np.einsum("qkd,qd->qk", rel, tilted).min(axis=1)
        use = t_support >= d_min
        a_dir[use], support[use] = tilted[use], t_support[use]
    if scale is not None:
        a_dir = a_dir * scale
    return a_dir, np.minimum(d_min, support)


_COS, _SIN = math.cos(SIDESTEP_ANGLE), math.sin(SIDESTEP_ANGLE)


def _relative(
    rmat: np.ndarray,
    ctrl: np.ndarray,
    seg: np.ndarray,
    nb_ctrl: np.ndarray,
    scale: np.ndarray,
    scaled: bool,
) -> np.ndarray:
    """(Q, 8, 3) (R_q·P_seg − Q_q)·S: linearise's relative control points, in its operations.

    R·P summed over j in order (np.einsum's order for these layouts), then the subtraction and,
    if ``scaled``, the product with S.
    """
    out = np.empty(nb_ctrl.shape)
    for q in range(rmat.shape[0]):
        s = seg[q]
        for i in range(NP):
            for d in range(3):
                acc = 0.0
                for j in range(NP):
                    acc += rmat[q, i, j] * ctrl[s, j, d]
                r = acc - nb_ctrl[q, i, d]
                out[q, i, d] = r * scale[d] if scaled else r
    return out


def _support(rel: np.ndarray, q: int, a0: float, a1: float, a2: float) -> float:
    """min_k rel[q, k]·a, each dot as np.einsum sums it here (bernstein.einsum_dot3); NaN wins."""
    low = bernstein.einsum_dot3(rel[q, 0, 0], rel[q, 0, 1], rel[q, 0, 2], a0, a1, a2)
    for k in range(1, rel.shape[1]):
        v = bernstein.einsum_dot3(rel[q, k, 0], rel[q, k, 1], rel[q, k, 2], a0, a1, a2)
        if low == low and (v != v or v < low):
            low = v
    return low


def _directions(
    rel: np.ndarray,
    closest: np.ndarray,
    d_min: float,
    sidestep: bool,
    a_dir: np.ndarray,
    support: np.ndarray,
) -> None:
    """Fill a_dir (Q, 3) and support (Q,) as linearise's numpy path (before the scale).

    The unit normal towards each hull's closest point (x if that is the origin), its support,
    the sidestep tilt of :func:`sidestep_directions` where that still separates by d_min, and
    min(d_min, support).
    """
    for q in range(rel.shape[0]):
        c0, c1, c2 = closest[q, 0], closest[q, 1], closest[q, 2]
        norm = math.sqrt((c0 * c0 + c1 * c1) + c2 * c2)
        if norm > 1e-12:
            a0, a1, a2 = c0 / norm, c1 / norm, c2 / norm
        else:
            a0, a1, a2 = 1.0, 0.0, 0.0
        low = _support(rel, q, a0, a1, a2)
        if sidestep:
            t0, t1, t2 = _COS * a0 + _SIN * a1, -_SIN * a0 + _COS * a1, a2
            if math.hypot(a0, a1) < VERTICAL_SIN:
                w0, w1, w2 = (1.0 if a2 >= 0.0 else -1.0), 0.0, 0.0
                dot = (w0 * a0 + w2 * a2) + w1 * a1
                w0, w1, w2 = w0 - dot * a0, w1 - dot * a1, w2 - dot * a2
                wn = math.sqrt((w0 * w0 + w1 * w1) + w2 * w2)
                w0, w1, w2 = w0 / wn, w1 / wn, w2 / wn
                t0, t1, t2 = _COS * a0 + _SIN * w0, _COS * a1 + _SIN * w1, _COS * a2 + _SIN * w2
            t_low = _support(rel, q, t0, t1, t2)
            if t_low >= d_min:
                a0, a1, a2, low = t0, t1, t2, t_low
        a_dir[q, 0], a_dir[q, 1], a_dir[q, 2] = a0, a1, a2
        support[q] = d_min if d_min <= low else low


def _supports(rel: np.ndarray, a_dir: np.ndarray) -> np.ndarray:
    """(Q,) min_k rel[q, k]·a_dir[q] (as :func:`_support`)."""
    out = np.empty(rel.shape[0])
    for q in range(rel.shape[0]):
        out[q] = _support(rel, q, a_dir[q, 0], a_dir[q, 1], a_dir[q, 2])
    return out


if bernstein.HAVE_NUMBA:
    _relative = bernstein.numba.njit(cache=True, fastmath=False, nogil=True)(_relative)
    _support = bernstein.numba.njit(cache=True, fastmath=False, nogil=True, inline="always")(
        _support
    )
    _directions = bernstein.numba.njit(cache=True, fastmath=False, nogil=True)(_directions)
    _supports = bernstein.numba.njit(cache=True, fastmath=False, nogil=True)(_supports)


def separation(ctrl: np.ndarray, iv: Intervals, a_dir: np.ndarray) -> np.ndarray:
    """(Q,) m, smallest signed distance of the relative control points along each normal."""
    layouts = (iv.rmat, ctrl, a_dir)  # einsum sums in this order for these (C) layouts
    if bernstein.HAVE_NUMBA and all(x.flags.c_contiguous and x.dtype == float for x in layouts):
        return _supports(_relative(iv.rmat, ctrl, iv.seg, iv.nb_ctrl, UNIT_SCALE, False), a_dir)
    own = np.einsum("qij,qjd->qid", iv.rmat, ctrl[iv.seg])
    return np.einsum("qkd,qd->qk", own - iv.nb_ctrl, a_dir).min(axis=1)
