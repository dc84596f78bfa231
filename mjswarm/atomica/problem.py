"""The ATOMICA subproblem, stated once: variables, scaling, constraints, cost and verification.

Minimise ρ(√(‖p(t_s+T) − goal‖² + ε²) − ε) + Ĵ_snap over [t_s, t_s + T] subject to separation d_min
from every neighbour for all t (horizon and hover extension), ‖v‖ <= v_max, ‖a‖ <= a_max, the
committed position, velocity and acceleration at t_s, C³ continuity and terminal rest (DESIGN §5).

Ĵ_snap is the snap energy normalised by that of a rest-to-rest unit move over the horizon:
Ĵ = ∫‖snap‖² dt · T⁷ / S₇, so a rest-to-rest move of D metres over the horizon costs D² (m²),
independently of (m, T); ρ (m) then trades metres of terminal distance against it.

Numerics (why they look like this):
- The curve is parametrised by its free control points only (a local, sparse basis): the initial
  state, C³ continuity and terminal rest hold by construction, to machine precision.
- Lengths are in units of L = v_max·T about the start point, time in units of h: solvers see O(1).
- Each neighbour constraint is the hull-closest-point half-space of DESIGN §5.2 on every common
  interval, so every iterate is collision-free for all t and the cost never rises; the intervals
  and the (possibly tilted) planes are :mod:`mjswarm.atomica.linearise`'s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cache
from math import comb
from typing import Any

import numpy as np

from mjswarm.atomica.linearise import Intervals, intervals, separation
from mjswarm.atomica.params import M_RANGE, PlannerLimits, PlannerParams
from mjswarm.curves import bernstein
from mjswarm.curves.trajectory import DEGREE, Trajectory

N = DEGREE
NP = DEGREE + 1
REL_TOL = 1e-3  # relative cost decrease below which the CCP has converged
ABS_TOL = 1e-6  # absolute cost decrease below which the CCP has converged
SEP_MARGIN = 1e-6  # m, solved-for extra separation so that verification holds exactly
BOUND_MARGIN = 1e-6  # relative tightening of the v/a bounds in the solve
VERIFY_TOL = 1e-9  # verification slack (m, relative for v/a)
GAP_TOL = 1e-6  # m, largest position jump accepted between segments of an input trajectory


class Fixed:
    """Where each fixed parameter sits in ``Subproblem.fixed`` (scaled units: lengths / L).

    The vector is the head of Ipopt's parameter vector (CasADi takes one), and the QP and SOCP
    backends read the same entries by these names.
    """

    GOAL = slice(0, 3)  # (goal − p0) / L
    RHO = 3  # ρ / L, terminal-error weight
    EPS = 4  # ε / L, smoothing of the terminal-error norm
    C_SNAP = 5  # snap-energy weight
    S_V = 6  # velocity-ball scale (N L / (v_max h))², tightened by BOUND_MARGIN
    S_A = 7  # acceleration-ball scale (N (N − 1) L / (a_max h²))², tightened likewise
    SCALE = 8  # objective scale: the CCP loop sets it so that the solver sees an objective of 1
    X_INIT = slice(9, 18)  # the three fixed initial control points, column-major (ca.reshape)
    SIZE = 18


N_FIXED_P = Fixed.SIZE

# --------------------------------------------------------------------------- constant algebra
SNAP_H = bernstein.energy_matrix(N, 4, 1.0) / (840.0**2)  # D4ᵀ G D4: snap energy, h = 1 units
_REST = np.array([0.0] * 4 + [1.0] * 4)
_SNAP_NORM = float(_REST @ SNAP_H @ _REST)  # S₇ / 840²: rest-to-rest unit move, one segment


def snap_weight(m: int) -> float:
    """Weight c with Ĵ = c · Σ_segments Σ_axes Pᵀ (D4ᵀ G D4) P (m equal segments)."""
    return float(m) ** 7 / _SNAP_NORM


@dataclass(frozen=True, eq=False)
class Layout:
    """The free variables of an m-segment plan and the maps between them and control points.

    Attributes:
        m: segments.
        A: (8m, nz) per-axis map from the jet-scaled free variables to all control points.
        F: (8m, 3) per-axis map from the three fixed initial control points.
        free: (segment, k) of each free control point, in variable order.
        S_inv: (nz, nz) inverse of the jet scaling (free control points -> variables).
        v_rows: (segment, k) of the velocity control points that involve free points.
        a_rows: (segment, k) of the acceleration control points that involve free points.
    """

    m: int
    A: np.ndarray
    F: np.ndarray
    free: tuple[tuple[int, int], ...]
    S_inv: np.ndarray
    v_rows: tuple[tuple[int, int], ...]
    a_rows: tuple[tuple[int, int], ...]
    free_segment: np.ndarray = field(init=False)  # (nz,) segment of each free control point
    free_point: np.ndarray = field(init=False)  # (nz,) index of each in its segment

    def __post_init__(self) -> None:
        object.__setattr__(self, "free_segment", np.array([s for s, _ in self.free]))
        object.__setattr__(self, "free_point", np.array([k for _, k in self.free]))

    @property
    def nz(self) -> int:
        """Free variables per axis."""
        return self.A.shape[1]


@cache
def layout(m: int) -> Layout:
    """The (cached) free-variable layout of an m-segment plan."""
    a_mat, f_mat, free = _free_layout(m)
    v_rows, a_rows = _va_rows(m)
    s_inv = np.linalg.inv(_jet_scaling(m))
    return Layout(m, a_mat, f_mat, tuple(free), s_inv, tuple(v_rows), tuple(a_rows))


def _free_layout(m: int) -> tuple[np.ndarray, np.ndarray, list[tuple[int, int]]]:
    """Per-axis map X (m·8,) = A z + F x_init for the free control points z.

    Free: segment 0 control points 3..7; middle segments 4..7; last segment one point (4..7
    equal: terminal rest). Segment l+1's points 0..3 follow from segment l's 4..7 by C³
    continuity written as control-point differences (equal durations, no h factors).
    """
    free: list[tuple[int, int]] = [(0, k) for k in range(3, NP)]
    for seg in range(1, m - 1):
        free += [(seg, k) for k in range(4, NP)]
    free.append((m - 1, N))
    nz = len(free)
    coef = np.zeros((m, NP, nz + 3))
    for k in range(3):
        coef[0, k, nz + k] = 1.0
    idx = {fk: i for i, fk in enumerate(free)}
    for seg in range(m):
        if seg > 0:
            p4, p5, p6, p7 = (coef[seg - 1, k] for k in range(4, 8))
            coef[seg, 0] = p7
            coef[seg, 1] = 2 * p7 - p6
            coef[seg, 2] = 4 * p7 - 4 * p6 + p5
            coef[seg, 3] = 8 * p7 - 12 * p6 + 6 * p5 - p4
        for k in range(NP):
            if (seg, k) in idx:
                coef[seg, k, idx[(seg, k)]] = 1.0
        if seg == m - 1:
            for k in range(4, N):
                coef[seg, k] = coef[seg, N]
    flat = coef.reshape(m * NP, nz + 3)
    return flat[:, :nz] @ _jet_scaling(m), flat[:, nz:], free


def _jet_scaling(m: int) -> np.ndarray:
    """Per-axis change of variables z = S w: each free group as its end point and scaled jet.

    A group P_{8−n}..P_7 is written through q_r = ∇^r P_7 = w_r · s^r with s = 1/(7m), the
    size of one control-point step at v_max over the horizon in units of L. Raw control points
    make Ipopt see differences of 1e−4 between O(1) numbers (80+ iterations at m = 7); this
    makes every variable O(1) (about 11 iterations).
    """
    s = 1.0 / (N * m)

    def block(n: int) -> np.ndarray:
        b = np.zeros((n, n))
        for row in range(n):
            j = N - (NP - n + row)  # backward offset from P_7
            for r in range(j + 1):
                b[row, r] = (-1) ** r * comb(j, r) * s**r
        return b

    blocks = [block(5)] + [block(4) for _ in range(m - 2)] + [np.eye(1)]
    size = sum(b.shape[0] for b in blocks)
    out = np.zeros((size, size))
    i = 0
    for b in blocks:
        out[i : i + b.shape[0], i : i + b.shape[0]] = b
        i += b.shape[0]
    return out


def _va_rows(m: int) -> tuple[list[tuple[int, int]], list[tuple[int, int]]]:
    """(segment, k) of the velocity and acceleration control points that involve free points."""
    v = [
        (s, k)
        for s in range(m)
        for k in range(N)
        if not (s == 0 and k < 2) and not (s == m - 1 and k >= 4)
    ]
    a = [
        (s, k)
        for s in range(m)
        for k in range(N - 1)
        if not (s == 0 and k < 1) and not (s == m - 1 and k >= 4)
    ]
    return v, a


def interval_segments(m: int, pattern: tuple[tuple[int, ...], ...]) -> np.ndarray:
    """(Q,) own segment of every interval slot of an interval pattern, in slot order."""
    return np.array(
        [seg for counts in pattern for seg in range(m) for _ in range(counts[seg])], dtype=int
    )


def va_ok(ctrl: np.ndarray, h: float, limits: PlannerLimits) -> bool:
    """True if every velocity and acceleration control point is within v_max / a_max."""
    v_lim = limits.v_max * (1 + VERIFY_TOL) + 1e-12
    a_lim = limits.a_max * (1 + VERIFY_TOL) + 1e-12
    if bernstein.HAVE_NUMBA and ctrl.flags.c_contiguous and ctrl.shape[1:] == (N + 1, 3):
        v_scale = float(bernstein.derivative_scale(N, 1, h))
        a_scale = float(bernstein.derivative_scale(N, 2, h))
        return bool(
            _within(ctrl, bernstein.difference_matrix(N, 1), v_scale, v_lim)
            and _within(ctrl, bernstein.difference_matrix(N, 2), a_scale, a_lim)
        )
    v = bernstein.derivative_ctrl(ctrl, 1, h)
    a = bernstein.derivative_ctrl(ctrl, 2, h)
    v_ok = np.max(np.linalg.norm(v, axis=-1)) <= v_lim
    a_ok = np.max(np.linalg.norm(a, axis=-1)) <= a_lim
    return bool(v_ok and a_ok)


def _within(ctrl: np.ndarray, diff: np.ndarray, scale: float, limit: float) -> bool:
    """True if every derivative control point (Δ·P)·scale of ctrl (m, 8, 3) has norm <= limit.

    The same operations as derivative_ctrl and np.linalg.norm: Σ_j Δ[i, j]·P[s, j, d] summed in
    order (einsum's order here), times the scale, then √((x₀² + x₁²) + x₂²); NaN fails.
    """
    for s in range(ctrl.shape[0]):
        for i in range(diff.shape[0]):
            x0 = x1 = x2 = 0.0
            for j in range(diff.shape[1]):
                x0 += diff[i, j] * ctrl[s, j, 0]
                x1 += diff[i, j] * ctrl[s, j, 1]
                x2 += diff[i, j] * ctrl[s, j, 2]
            x0, x1, x2 = x0 * scale, x1 * scale, x2 * scale
            if not math.sqrt((x0 * x0 + x1 * x1) + x2 * x2) <= limit:
                return False
    return True


if bernstein.HAVE_NUMBA:
    _within = bernstein.numba.njit(cache=True, fastmath=False, nogil=True)(_within)


def _snap_energy(ctrl: np.ndarray, hess: np.ndarray) -> float:
    """Σ_sijd ctrl[s,i,d]·H[i,j]·ctrl[s,j,d] for a C-ordered ctrl (m, 8, 3).

    In the order np.einsum("sid,ij,sjd->") sums it for that layout (s, i, j, d outermost to
    innermost, each product (c·H)·c added straight to the total), so the cost has the same bits.
    """
    out = 0.0
    for s in range(ctrl.shape[0]):
        for i in range(ctrl.shape[1]):
            for j in range(ctrl.shape[1]):
                h = hess[i, j]
                for d in range(3):
                    out += (ctrl[s, i, d] * h) * ctrl[s, j, d]
    return out


if bernstein.HAVE_NUMBA:
    _snap_energy = bernstein.numba.njit(cache=True, fastmath=False, nogil=True)(_snap_energy)


def cost(ctrl: np.ndarray, goal: np.ndarray, limits: PlannerLimits, c_snap: float) -> float:
    """The true cost (m²-like units) of a plan's control points (m, 8, 3)."""
    e = ctrl[-1, -1] - goal
    term = limits.rho * (math.sqrt(float(e @ e) + limits.eps**2) - limits.eps)
    if bernstein.HAVE_NUMBA and ctrl.flags.c_contiguous:
        energy = _snap_energy(ctrl, SNAP_H)
    else:  # the numpy path, which the kernel reproduces bit for bit for C-ordered ctrl (tested)
        energy = float(np.einsum("sid,ij,sjd->", ctrl, SNAP_H, ctrl))
    return term + c_snap * energy


def guess_ctrl(commit: Trajectory, t_s: float, m: int, h: float) -> np.ndarray:
    """Exact guess (m, 8, 3) m: the commit on the own grid t_s + k·h, hovering past its end.

    Raises ValueError naming ``commit`` if a commit knot inside the horizon is off the grid
    (the guess would not be one polynomial per segment).
    """
    breaks = t_s + h * np.arange(m + 1)
    inner = commit.knots[(commit.knots > t_s + 1e-7) & (commit.knots < breaks[-1] - 1e-7)]
    if inner.size:
        off = np.abs((inner - t_s) / h - np.round((inner - t_s) / h)) * h
        # A knot off the grid only matters if the commit is not constant there.
        bad = inner[off > 1e-7]
        if bad.size:
            d = commit.sample(np.concatenate((bad - 1e-9, bad + 1e-9)), order=3)
            left, right = np.split(d, 2, axis=1)
            if np.max(np.abs(left - right)[1:]) > 1e-6 or np.max(np.abs(d[1:])) > 1e-9:
                raise ValueError(f"commit: knot at {bad[0]:.6f} s is not on the own grid (h={h})")
    return commit.pieces_on(breaks)


# --------------------------------------------------------------------------- one replan's problem
@dataclass(eq=False)
class Subproblem:
    """One replan's convex subproblem in scaled units, shared by every backend.

    Attributes:
        layout: the free variables of m segments.
        h: s, segment duration.
        goal: (3,) m.
        limits: v_max, a_max, d_min, ρ, ε.
        c_snap: snap-energy weight.
        guess: (m, 8, 3) m, the exact guess (the commit on the own grid).
        p0: (3,) m, origin of the scaled coordinates (the plan's start point).
        length: m, length unit L = v_max·T.
        fixed: (N_FIXED_P,) the fixed parameters in scaled units, by :class:`Fixed`.
        x_init: (3, 3) scaled initial control points (points × axes).
        iv: the neighbour intervals.
    """

    layout: Layout
    h: float
    goal: np.ndarray
    limits: PlannerLimits
    c_snap: float
    guess: np.ndarray
    p0: np.ndarray
    length: float
    fixed: np.ndarray
    x_init: np.ndarray
    iv: Intervals

    @property
    def m(self) -> int:
        """Segments."""
        return self.layout.m

    def ball_radii(self, n_v: int, n_va: int) -> np.ndarray:
        """(n_va,) scaled radii of the tightened balls: n_v velocity rows, then acceleration."""
        return np.concatenate((
            np.full(n_v, 1.0 / math.sqrt(self.fixed[Fixed.S_V])),
            np.full(n_va - n_v, 1.0 / math.sqrt(self.fixed[Fixed.S_A])),
        ))  # fmt: skip

    @property
    def scale(self) -> np.ndarray | None:
        """(3,) separation scale S of an ellipsoidal shape, None for the sphere."""
        return None if self.limits.vertical_ratio == 1.0 else self.limits.separation_scale

    @property
    def n_intervals(self) -> int:
        """Neighbour constraint intervals (each adds NP rows)."""
        return int(self.iv.seg.size)

    def z_of(self, ctrl: np.ndarray) -> np.ndarray:
        """Scaled free variables (3 nz,), column-major by axis, of control points (m, 8, 3)."""
        lay = self.layout
        free = ctrl[lay.free_segment, lay.free_point]
        return (lay.S_inv @ ((free - self.p0) / self.length)).ravel(order="F")

    def ctrl_of(self, zv: np.ndarray) -> np.ndarray:
        """Control points (m, 8, 3) m of scaled free variables; the initial state bit-exact."""
        lay = self.layout
        zz = zv.reshape(lay.nz, 3, order="F")
        xs = lay.A @ zz + lay.F @ self.x_init
        out = self.p0 + self.length * xs.reshape(lay.m, NP, 3)
        out[0, :3] = self.guess[0, :3]
        return out

    def cost(self, ctrl: np.ndarray) -> float:
        """The true cost of control points (m, 8, 3)."""
        return cost(ctrl, self.goal, self.limits, self.c_snap)

    def separated(self, ctrl: np.ndarray, a_dir: np.ndarray, rhs: np.ndarray) -> bool:
        """True if ``ctrl`` satisfies every linearised separation constraint (a, rhs)."""
        if not self.iv.rmat.shape[0]:
            return True
        return bool(np.all(separation(ctrl, self.iv, a_dir) >= rhs - VERIFY_TOL))


def subproblem(
    commit: Trajectory,
    t_s: float,
    goal: np.ndarray,
    neighbours: Sequence[Trajectory],
    params: PlannerParams,
    limits: PlannerLimits,
) -> Subproblem:
    """State the subproblem of one replan: guess, scaling and neighbour intervals."""
    m, horizon = params.m, params.T
    h = horizon / m
    guess = guess_ctrl(commit, t_s, m, h)
    c_snap = snap_weight(m)
    p0 = guess[0, 0].copy()
    iv = intervals(neighbours, t_s, m, h, p0, limits)
    length = max(limits.v_max * horizon, 1e-3)  # m, length unit
    fixed = np.empty(N_FIXED_P)
    fixed[Fixed.GOAL] = (goal - p0) / length
    fixed[Fixed.RHO] = limits.rho / length
    fixed[Fixed.EPS] = limits.eps / length
    fixed[Fixed.C_SNAP] = c_snap
    tightened = (1.0 - BOUND_MARGIN) ** 2
    fixed[Fixed.S_V] = (N * length / (limits.v_max * h)) ** 2 / tightened
    fixed[Fixed.S_A] = (N * (N - 1) * length / (limits.a_max * h * h)) ** 2 / tightened
    fixed[Fixed.SCALE] = 1.0
    x_init = (guess[0, :3] - p0) / length  # (3 points, 3 axes)
    fixed[Fixed.X_INIT] = x_init.ravel(order="F")  # column-major (points × axes) for ca.reshape
    return Subproblem(layout(m), h, goal, limits, c_snap, guess, p0, length, fixed, x_init, iv)


# --------------------------------------------------------------------------- input validation
def _check_traj(traj: Any, name: str) -> None:
    if not isinstance(traj, Trajectory):
        raise ValueError(f"{name}: expected a Trajectory, got {type(traj).__name__}")
    gap = traj.continuity_gap()
    if gap > GAP_TOL:
        raise ValueError(f"{name}: trajectory has a gap of {gap:.3g} m between segments")


def check_inputs(
    commit: Any,
    t_s: Any,
    goal: Any,
    neighbours: Any,
    params: Any,
    limits: Any,
    compute_scale: Any,
    max_iterations: Any,
) -> np.ndarray:
    """Validate plan()'s arguments (ValueError naming the argument); returns the goal (3,)."""
    _check_traj(commit, "commit")
    if isinstance(t_s, bool) or not isinstance(t_s, int | float) or not math.isfinite(t_s):
        raise ValueError(f"t_s: expected a finite time (s), got {t_s!r}")
    g = np.asarray(goal, dtype=float) if goal is not None else np.array([np.nan])
    if g.shape != (3,) or not np.all(np.isfinite(g)):
        raise ValueError(f"goal: expected a finite (3,) position (m), got {goal!r}")
    if not isinstance(params, PlannerParams):
        raise ValueError(f"params: expected PlannerParams, got {type(params).__name__}")
    if not M_RANGE[0] <= params.m <= M_RANGE[1]:
        raise ValueError(f"params.m: expected {M_RANGE[0]}..{M_RANGE[1]}, got {params.m}")
    if not isinstance(limits, PlannerLimits):
        raise ValueError(f"limits: expected PlannerLimits, got {type(limits).__name__}")
    for name in ("v_max", "a_max", "d_min", "rho", "eps", "vertical_ratio"):
        v = getattr(limits, name)
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise ValueError(f"limits.{name}: expected a finite number > 0, got {v!r}")
    ok = isinstance(compute_scale, int | float) and not isinstance(compute_scale, bool)
    if not ok or not math.isfinite(compute_scale) or compute_scale <= 0:
        raise ValueError(f"compute_scale: expected a finite number > 0, got {compute_scale!r}")
    if max_iterations is not None and (
        isinstance(max_iterations, bool)
        or not isinstance(max_iterations, int)
        or max_iterations < 0
    ):
        raise ValueError(
            f"max_iterations: expected an integer >= 0 or None, got {max_iterations!r}"
        )
    if isinstance(neighbours, Trajectory) or not isinstance(neighbours, Sequence):
        raise ValueError("neighbours: expected a sequence of Trajectory")
    for j, nb in enumerate(neighbours):
        _check_traj(nb, f"neighbours[{j}]")
    return g
