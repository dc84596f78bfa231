"""ATOMICA planner: one drone, one replan, by an anytime convex–concave procedure (CasADi/Ipopt).

Minimise ρ(√(‖p(t_s+T) − goal‖² + ε²) − ε) + Ĵ_snap over [t_s, t_s + T] subject to separation d_min
from every neighbour for all t (horizon and hover extension), ‖v‖ <= v_max, ‖a‖ <= a_max, the
committed position, velocity and acceleration at t_s, C³ continuity and terminal rest (DESIGN §5).

Ĵ_snap is the snap energy normalised by that of a rest-to-rest unit move over the horizon:
Ĵ = ∫‖snap‖² dt · T⁷ / S₇, so a rest-to-rest move of D metres over the horizon costs D² (m²),
independently of (m, T); ρ (m) then trades metres of terminal distance against it.

Numerics (why they look like this):
- The curve is parametrised by its free control points only (a local, sparse basis): the initial
  state, C³ continuity and terminal rest hold by construction, to machine precision.
- Lengths are in units of L = v_max·T about the start point, time in units of h: Ipopt sees O(1).
- Each neighbour constraint is the hull-closest-point half-space of DESIGN §5.2 on every common
  interval, so every iterate is collision-free for all t and the cost never rises. Where the plane
  tilted by SIDESTEP_ANGLE about the world z axis still separates the hulls by d_min, the tilted
  plane is used instead (both properties still hold: the current iterate satisfies it and it
  separates by d_min); this right-hand rule breaks the symmetry of head-on encounters, which
  otherwise deadlock face to face (exact swaps, circle scenarios).
- One ``nlpsol`` per problem shape (m, neighbour slots, intervals per segment), cached per process;
  everything else is a parameter; unused interval slots are switched off through their bounds.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from math import comb
from typing import Any

import casadi as ca
import numpy as np

from mjswarm import bernstein
from mjswarm.params import M_RANGE, PlannerLimits, PlannerParams
from mjswarm.trajectory import DEGREE, KNOT_TOL, Trajectory

N = DEGREE
NP = DEGREE + 1
REL_TOL = 1e-3  # relative cost decrease below which the CCP has converged
ABS_TOL = 1e-6  # absolute cost decrease below which the CCP has converged
SEP_MARGIN = 1e-6  # m, solved-for extra separation so that verification holds exactly
BOUND_MARGIN = 1e-6  # relative tightening of the v/a bounds in the solve
VERIFY_TOL = 1e-9  # verification slack (m, relative for v/a)
GAP_TOL = 1e-6  # m, largest position jump accepted between segments of an input trajectory
SIDESTEP_ANGLE = math.radians(30.0)  # rad, right-hand tilt of separating planes (0 = off)


@dataclass(frozen=True)
class PlanResult:
    """Outcome of one replan.

    Attributes:
        trajectory: the plan on [t_s, t_s + T], m segments on the own knot grid.
        iterations_run: CCP iterations solved (including a discarded or rejected last one).
        iterations_accepted: iterations that passed verification.
        costs: cost of the guess, then of each accepted iterate (never rising).
        cpu_time: s, thread CPU time spent in this call.
        status: "converged", "max_iterations", "budget", "no_iteration_fits", "rejected",
            "at_goal" or "solver_error: ...".
        neighbours_used: neighbours that added constraints (the others were culled).
        build_time: s, thread CPU time spent compiling a new problem shape (not in cpu_time,
            not charged to the budget: the onboard computer would have it precompiled).
        iteration_times: s, thread CPU time of each CCP iteration run (linearise, solve, verify).
    """

    trajectory: Trajectory
    iterations_run: int
    iterations_accepted: int
    costs: tuple[float, ...]
    cpu_time: float
    status: str
    neighbours_used: int = 0
    build_time: float = 0.0
    iteration_times: tuple[float, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable summary (no trajectory arrays)."""
        return {
            "iterations_run": int(self.iterations_run),
            "iterations_accepted": int(self.iterations_accepted),
            "costs": [float(c) for c in self.costs],
            "cpu_time": float(self.cpu_time),
            "status": str(self.status),
            "neighbours_used": int(self.neighbours_used),
            "build_time": float(self.build_time),
            "iteration_times": [float(t) for t in self.iteration_times],
            "t_start": self.trajectory.t_start,
            "t_end": self.trajectory.t_end,
        }


# --------------------------------------------------------------------------- constant algebra
_SNAP_H = bernstein.energy_matrix(N, 4, 1.0) / (840.0**2)  # D4ᵀ G D4: snap energy, h = 1 units
_REST = np.array([0.0] * 4 + [1.0] * 4)
_SNAP_NORM = float(_REST @ _SNAP_H @ _REST)  # S₇ / 840²: rest-to-rest unit move, one segment


def snap_weight(m: int) -> float:
    """Weight c with Ĵ = c · Σ_segments Σ_axes Pᵀ (D4ᵀ G D4) P (m equal segments)."""
    return float(m) ** 7 / _SNAP_NORM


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


# --------------------------------------------------------------------------- solver cache
N_FIXED_P = 9 + 9  # goal(3), rho/L, eps/L, c_snap, s_v, s_a, objective scale, x_init(3,3)
P_PER_INTERVAL = NP * NP + 3 + NP  # R (8×8), a (3), rhs (8)


class _Shape:
    """One compiled problem shape: the nlpsol instances and what is needed to fill them."""

    def __init__(self, m: int, pattern: tuple[tuple[int, ...], ...]) -> None:
        self.m, self.pattern, self.slots = m, pattern, len(pattern)
        self.A, self.F, self.free = _free_layout(m)
        self.S_inv = np.linalg.inv(_jet_scaling(m))
        self.nz = self.A.shape[1]
        self.v_rows, self.a_rows = _va_rows(m)
        self.seg_of_int = np.array(
            [seg for counts in pattern for seg in range(m) for _ in range(counts[seg])], dtype=int
        )
        self.n_int = self.seg_of_int.size
        self.n_g = len(self.v_rows) + len(self.a_rows) + NP * self.n_int
        self.ema: float | None = None  # s, running estimate of one CCP iteration
        self._solvers: dict[bool, Any] = {}
        self._problem = self._build_problem()

    def _build_problem(self) -> dict[str, Any]:
        m, nz = self.m, self.nz
        z = ca.SX.sym("z", nz, 3)
        p = ca.SX.sym("p", N_FIXED_P + P_PER_INTERVAL * self.n_int)
        goal, rho_l, eps_l, c_snap = p[0:3], p[3], p[4], p[5]
        s_v, s_a = p[6], p[7]
        x_init = ca.reshape(p[9:18], 3, 3)  # rows: control points 0..2, cols: axes
        a_dm = ca.sparsify(ca.DM(self.A))
        f_dm = ca.sparsify(ca.DM(self.F))
        xs = a_dm @ z + f_dm @ x_init  # (8m, 3)
        segs = [xs[s * NP : (s + 1) * NP, :] for s in range(m)]
        hs = ca.DM(_SNAP_H)
        energy = 0
        for s in range(m):
            energy += ca.sum1(ca.sum2(segs[s] * (hs @ segs[s])))
        e = segs[-1][N, :].T - goal
        f = p[8] * (rho_l * (ca.sqrt(ca.sumsqr(e) + eps_l**2) - eps_l) + c_snap * energy)
        g = []
        for s, k in self.v_rows:
            g.append(s_v * ca.sumsqr(segs[s][k + 1, :] - segs[s][k, :]))
        for s, k in self.a_rows:
            g.append(s_a * ca.sumsqr(segs[s][k + 2, :] - 2 * segs[s][k + 1, :] + segs[s][k, :]))
        off = N_FIXED_P
        for s in self.seg_of_int:
            r_mat = ca.reshape(p[off : off + NP * NP], NP, NP)
            a_vec = p[off + NP * NP : off + NP * NP + 3]
            rhs = p[off + NP * NP + 3 : off + P_PER_INTERVAL]
            off += P_PER_INTERVAL
            g.append(r_mat @ (segs[int(s)] @ a_vec) - rhs)
        return {"x": ca.vec(z), "p": p, "f": f, "g": ca.vertcat(*g) if g else ca.SX(0, 1)}

    def solver(self, warm: bool) -> Any:
        """The (cached) Ipopt instance, cold or warm-start flavoured."""
        if warm not in self._solvers:
            opts: dict[str, Any] = {
                "print_time": False,
                "error_on_fail": False,
                "ipopt.print_level": 0,
                "ipopt.sb": "yes",
                "ipopt.tol": 1e-6,
                "ipopt.acceptable_tol": 1e-4,
                "ipopt.acceptable_iter": 3,
                "ipopt.max_iter": 60,
                "ipopt.mu_strategy": "adaptive",
                "ipopt.mumps_scaling": 0,
            }
            if warm:
                opts.update(
                    {
                        "ipopt.warm_start_init_point": "yes",
                        "ipopt.warm_start_bound_push": 1e-6,
                        "ipopt.warm_start_mult_bound_push": 1e-6,
                        "ipopt.warm_start_slack_bound_push": 1e-6,
                        "ipopt.mu_init": 1e-4,
                    }
                )
            self._solvers[warm] = ca.nlpsol(
                f"atomica_{self.m}_{warm}", "ipopt", self._problem, opts
            )
        return self._solvers[warm]


_CACHE: dict[tuple[int, tuple[tuple[int, ...], ...]], _Shape] = {}


def _shape(m: int, pattern: tuple[tuple[int, ...], ...]) -> tuple[_Shape, float]:
    """The cached shape for m and the intervals per own segment of each slot; build time (s)."""
    key = (m, pattern)
    if key in _CACHE:
        return _CACHE[key], 0.0
    t0 = time.thread_time()
    shape = _Shape(m, pattern)
    shape.solver(False)
    shape.solver(True)
    _CACHE[key] = shape
    return shape, time.thread_time() - t0


def clear_cache() -> None:
    """Forget every compiled solver (tests, memory)."""
    _CACHE.clear()


# --------------------------------------------------------------------------- validation
def _check_traj(traj: Any, name: str) -> None:
    if not isinstance(traj, Trajectory):
        raise ValueError(f"{name}: expected a Trajectory, got {type(traj).__name__}")
    gap = traj.continuity_gap()
    if gap > GAP_TOL:
        raise ValueError(f"{name}: trajectory has a gap of {gap:.3g} m between segments")


def _check_inputs(
    commit: Any,
    t_s: Any,
    goal: Any,
    neighbours: Any,
    params: Any,
    limits: Any,
    compute_scale: Any,
    max_iterations: Any,
) -> np.ndarray:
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
    for field in ("v_max", "a_max", "d_min", "rho", "eps"):
        v = getattr(limits, field)
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise ValueError(f"limits.{field}: expected a finite number > 0, got {v!r}")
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


# --------------------------------------------------------------------------- the procedure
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


def _cost(ctrl: np.ndarray, goal: np.ndarray, limits: PlannerLimits, c_snap: float) -> float:
    e = ctrl[-1, -1] - goal
    term = limits.rho * (math.sqrt(float(e @ e) + limits.eps**2) - limits.eps)
    energy = float(np.einsum("sid,ij,sjd->", ctrl, _SNAP_H, ctrl))
    return term + c_snap * energy


@dataclass
class _Intervals:
    """Neighbour constraint intervals laid out in solver slots."""

    seg: np.ndarray  # (Q,) own segment of each slot interval
    rmat: np.ndarray  # (Q, 8, 8) own restriction matrices
    nb_ctrl: np.ndarray  # (Q, 8, 3) m, neighbour control points
    pattern: tuple[tuple[int, ...], ...]  # intervals per own segment, per neighbour slot

    @property
    def slots(self) -> int:
        """Neighbours that add constraints."""
        return len(self.pattern)


def _intervals(
    neighbours: Sequence[Trajectory],
    t_s: float,
    m: int,
    h: float,
    p0: np.ndarray,
    limits: PlannerLimits,
) -> _Intervals:
    """Common intervals with every neighbour, culled, laid out as (slot, segment, k) in order."""
    t_hor = t_s + m * h
    own_knots = t_s + h * np.arange(m + 1)
    per_nb = []
    for nb in neighbours:
        t_hi = max(t_hor, nb.t_end)
        ks = np.concatenate((own_knots, nb.knots, [t_hi]))
        ks = np.unique(ks[(ks >= t_s - KNOT_TOL) & (ks <= t_hi + KNOT_TOL)])
        ks = ks[np.concatenate(([True], np.diff(ks) > 1e-7))]
        ks[0], ks[-1] = t_s, t_hi
        a, b = ks[:-1], ks[1:]
        q = nb.pieces_on(ks)
        # Cull: the own curve stays within v_max·(t − t_s) of p0 (and hovers after the horizon).
        reach = limits.v_max * (np.minimum(b, t_hor) - t_s) + limits.d_min
        dist = np.linalg.norm(bernstein.hull_closest_points(q - p0), axis=1)
        if not np.any(dist <= reach + 1e-9):
            continue  # culled: it cannot come within d_min during the horizon
        mid = 0.5 * (a + b)
        seg = np.clip(np.floor((mid - t_s) / h).astype(int), 0, m - 1)
        u0 = np.clip((a - t_s) / h - seg, 0.0, 1.0)
        u1 = np.clip((b - t_s) / h - seg, 0.0, 1.0)
        per_nb.append((seg, u0, u1, q))
    if not per_nb:
        z = np.zeros((0,), dtype=int)
        return _Intervals(z, np.zeros((0, NP, NP)), np.zeros((0, NP, 3)), ())
    pats = [tuple(int(c) for c in np.bincount(seg, minlength=m)) for seg, *_ in per_nb]
    order = sorted(range(len(per_nb)), key=lambda j: pats[j])  # canonical slot order
    segs = np.concatenate([per_nb[j][0] for j in order])
    u0s = np.concatenate([per_nb[j][1] for j in order])
    u1s = np.concatenate([per_nb[j][2] for j in order])
    qs = np.concatenate([per_nb[j][3] for j in order])
    rmat = bernstein.restriction_matrices(N, u0s, u1s)
    return _Intervals(segs, rmat, qs, tuple(pats[j] for j in order))


def _linearise(ctrl: np.ndarray, iv: _Intervals, d_min: float) -> tuple[np.ndarray, np.ndarray]:
    """Hull-closest-point half-spaces at iterate ``ctrl`` (m, 8, 3): a (Q, 3), rhs (Q,) m."""
    own = np.einsum("qij,qjd->qid", iv.rmat, ctrl[iv.seg])
    rel = own - iv.nb_ctrl
    c = bernstein.hull_closest_points(rel)
    norm = np.linalg.norm(c, axis=1)
    safe = norm > 1e-12
    a_dir = np.zeros_like(c)
    a_dir[safe] = c[safe] / norm[safe, None]
    a_dir[~safe, 0] = 1.0
    support = np.einsum("qkd,qd->qk", rel, a_dir).min(axis=1)
    if SIDESTEP_ANGLE > 0.0:
        # Right-hand rule: tilt the plane about the world z axis where the tilted plane still
        # separates the hulls by d_min. Any such direction keeps the current iterate feasible and
        # the d_min guarantee for all t; the tilt breaks the symmetry of head-on encounters.
        cs, sn = math.cos(SIDESTEP_ANGLE), math.sin(SIDESTEP_ANGLE)
        tilted = np.stack(
            (
                cs * a_dir[:, 0] + sn * a_dir[:, 1],
                -sn * a_dir[:, 0] + cs * a_dir[:, 1],
                a_dir[:, 2],
            ),
            axis=1,
        )
        t_support = np.einsum("qkd,qd->qk", rel, tilted).min(axis=1)
        use = t_support >= d_min
        a_dir[use], support[use] = tilted[use], t_support[use]
    return a_dir, np.minimum(d_min, support)


def _separation(ctrl: np.ndarray, iv: _Intervals, a_dir: np.ndarray) -> np.ndarray:
    own = np.einsum("qij,qjd->qid", iv.rmat, ctrl[iv.seg])
    return np.einsum("qkd,qd->qk", own - iv.nb_ctrl, a_dir).min(axis=1)


def _va_ok(ctrl: np.ndarray, h: float, limits: PlannerLimits) -> bool:
    v = bernstein.derivative_ctrl(ctrl, 1, h)
    a = bernstein.derivative_ctrl(ctrl, 2, h)
    v_ok = np.max(np.linalg.norm(v, axis=-1)) <= limits.v_max * (1 + VERIFY_TOL) + 1e-12
    a_ok = np.max(np.linalg.norm(a, axis=-1)) <= limits.a_max * (1 + VERIFY_TOL) + 1e-12
    return bool(v_ok and a_ok)


def plan(
    commit: Trajectory,
    t_s: float,
    goal: np.ndarray,
    neighbours: Sequence[Trajectory],
    params: PlannerParams,
    limits: PlannerLimits = PlannerLimits(),  # noqa: B008 - frozen, immutable default
    *,
    compute_scale: float = 1.0,
    max_iterations: int | None = None,
) -> PlanResult:
    """Plan one drone once on [t_s, t_s + T] (DESIGN §5); never raises for solver trouble.

    Args:
        commit: the drone's committed trajectory; its knots lie on the own grid t0 + k·h
            (h = T/m) and t_s is one of them (or the commit is constant there).
        t_s: s, plan start.
        goal: (3,) m, goal position.
        neighbours: the other drones' committed trajectories (any knot grids, hovering past
            their ends).
        params: θ = (m, T, δ_opt).
        limits: v_max, a_max, d_min, ρ, ε.
        compute_scale: budget multiplier: the budget is δ_opt·compute_scale of thread CPU time.
        max_iterations: deterministic mode: at most this many CCP iterations, no clock.

    Returns:
        PlanResult; at worst the guess, with the status saying why.
    """
    t_clock = time.thread_time()
    goal_v = _check_inputs(
        commit, t_s, goal, neighbours, params, limits, compute_scale, max_iterations
    )
    m, horizon = params.m, params.T
    h = horizon / m
    t_s = float(t_s)
    knots = t_s + h * np.arange(m + 1)
    guess = guess_ctrl(commit, t_s, m, h)
    c_snap = snap_weight(m)
    cost0 = _cost(guess, goal_v, limits, c_snap)
    budget = params.delta_opt * compute_scale
    p0 = guess[0, 0].copy()
    iv = _intervals(neighbours, t_s, m, h, p0, limits)
    build_time = 0.0
    iter_times: list[float] = []

    def result(ctrl: np.ndarray, run: int, acc: int, costs: list[float], status: str) -> PlanResult:
        return PlanResult(
            Trajectory(knots, ctrl),
            run,
            acc,
            tuple(costs),
            time.thread_time() - t_clock,
            status,
            iv.slots,
            build_time,
            tuple(iter_times),
        )

    if cost0 <= ABS_TOL:
        return result(guess, 0, 0, [cost0], "at_goal")
    try:
        shape, build_time = _shape(m, iv.pattern)
        t_clock += build_time  # one-off compilation is not part of the onboard budget
    except Exception as err:  # noqa: BLE001 - CasADi build failure is a status, not a crash
        return result(guess, 0, 0, [cost0], f"solver_error: {type(err).__name__}: {err}")
    length = max(limits.v_max * horizon, 1e-3)  # m, length unit
    fixed = np.empty(N_FIXED_P)
    fixed[0:3] = (goal_v - p0) / length
    fixed[3] = limits.rho / length
    fixed[4] = limits.eps / length
    fixed[5] = c_snap
    fixed[6] = (N * length / (limits.v_max * h)) ** 2 / (1.0 - BOUND_MARGIN) ** 2
    fixed[7] = (N * (N - 1) * length / (limits.a_max * h * h)) ** 2 / (1.0 - BOUND_MARGIN) ** 2
    x_init = (guess[0, :3] - p0) / length  # (3 points, 3 axes)
    fixed[9:18] = x_init.ravel(order="F")  # column-major (points × axes) for ca.reshape
    n_va = len(shape.v_rows) + len(shape.a_rows)
    lbg = np.full(shape.n_g, -np.inf)
    ubg = np.full(shape.n_g, np.inf)
    ubg[:n_va] = 1.0
    free_l = np.array([s for s, _ in shape.free])
    free_k = np.array([k for _, k in shape.free])

    def z_of(ctrl: np.ndarray) -> np.ndarray:
        return (shape.S_inv @ ((ctrl[free_l, free_k] - p0) / length)).ravel(order="F")

    def ctrl_of(zv: np.ndarray) -> np.ndarray:
        zz = zv.reshape(shape.nz, 3, order="F")
        xs = shape.A @ zz + shape.F @ x_init
        out = p0 + length * xs.reshape(m, NP, 3)
        out[0, :3] = guess[0, :3]  # bit-exact initial state
        return out

    current, cost_cur = guess, cost0
    costs = [cost0]
    run = acc = 0
    status = "max_iterations"
    lam: tuple[np.ndarray, np.ndarray] | None = None
    last_iter = shape.ema or 0.0
    while True:
        if max_iterations is not None:
            if run >= max_iterations:
                status = "max_iterations"
                break
        else:
            spent = time.thread_time() - t_clock
            if spent + max(last_iter, shape.ema or 0.0) > budget:
                status = "budget" if acc else "no_iteration_fits"
                break
        t_iter = time.thread_time()
        a_dir, rhs = _linearise(current, iv, limits.d_min)
        fixed[8] = length**2 / max(cost_cur, 1e-6)  # Ipopt sees an objective of 1 at the start
        if iv.rmat.shape[0]:
            ivp = np.concatenate(
                (
                    np.transpose(iv.rmat, (0, 2, 1)).reshape(-1, NP * NP),  # column-major
                    a_dir,
                    ((rhs + SEP_MARGIN)[:, None] + np.einsum("qkd,qd->qk", iv.nb_ctrl - p0, a_dir))
                    / length,
                ),
                axis=1,
            )
            pvec = np.concatenate((fixed, ivp.ravel()))
        else:
            pvec = fixed
        lbg[n_va:] = 0.0
        x0 = z_of(current)
        candidate = None
        stalled = False
        try:
            for warm in (True, False) if lam is not None else (False,):
                kwargs: dict[str, Any] = {"x0": x0, "p": pvec, "lbg": lbg, "ubg": ubg}
                if warm and lam is not None:
                    kwargs["lam_g0"], kwargs["lam_x0"] = lam
                sol = shape.solver(warm)(**kwargs)
                zsol = np.asarray(sol["x"]).ravel()
                if not np.all(np.isfinite(zsol)):
                    continue
                cand = ctrl_of(zsol)
                sep_ok = True
                if iv.rmat.shape[0]:
                    sep = _separation(cand, iv, a_dir)
                    sep_ok = bool(np.all(sep >= rhs - VERIFY_TOL))
                cost_new = _cost(cand, goal_v, limits, c_snap)
                if cost_new > cost_cur and cost_new <= cost_cur + ABS_TOL + REL_TOL * cost_cur:
                    stalled = True  # no real progress left: keep the current iterate
                    break
                if sep_ok and cost_new <= cost_cur and _va_ok(cand, h, limits):
                    candidate = (cand, cost_new, sol)
                    break
        except Exception as err:  # noqa: BLE001 - solver trouble is a status, not a crash
            run += 1
            status = f"solver_error: {type(err).__name__}: {err}"
            break
        run += 1
        dt = time.thread_time() - t_iter
        iter_times.append(dt)
        last_iter = dt
        shape.ema = dt if shape.ema is None else 0.8 * shape.ema + 0.2 * dt
        if max_iterations is None and time.thread_time() - t_clock > budget:
            status = "budget" if acc else "no_iteration_fits"
            break
        if stalled:
            status = "converged"
            break
        if candidate is None:
            status = "rejected"
            break
        cand, cost_new, sol = candidate
        acc += 1
        costs.append(cost_new)
        decrease = cost_cur - cost_new
        current, cost_cur = cand, cost_new
        lam = (np.asarray(sol["lam_g"]).ravel(), np.asarray(sol["lam_x"]).ravel())
        if decrease <= REL_TOL * abs(cost_new) + ABS_TOL:
            status = "converged"
            break
    return result(current, run, acc, costs, status)
