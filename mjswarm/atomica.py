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

QP backend (``plan(..., backend="qp")``), same variables, same verify-and-accept:
- The terminal cost is replaced by its quadratic majoriser at the current iterate,
  √(x² + ε²) <= √(x₀² + ε²) + (x² − x₀²) / (2√(x₀² + ε²)), tight at x₀: a majorise–minimise step,
  so the true cost (which the accept test uses) still never rises.
- Each ball ‖V_k‖ <= v_max, ‖A_k‖ <= a_max is replaced by an inscribed polytope of
  POLYTOPE_FACETS = 92 facets (geodesic icosphere normals): sound, worst-case loss of speed or
  acceleration POLYTOPE_LOSS = 2.8 % (along a facet normal; none at its vertices).
- The QP is feasible at the current iterate only if that lies in the polytope: plans made by
  the QP backend do, hover segments do, and the guess is made of the commit's own segments.
  An iterate outside it (a commit planned by Ipopt) gets the Ipopt iteration instead.
- Only 1–2 % of the ~4,000 polytope rows are ever active: the QP is solved by DAQP on a working
  set of nearly tight rows, re-solved with every violated row added until the solution
  satisfies all rows (then it is the full QP's optimum); about 2 ms per CCP iteration at m = 4
  with 5 neighbours, against ~18 ms with Ipopt.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from math import comb
from typing import Any

import casadi as ca
import numpy as np

from mjswarm import bernstein
from mjswarm.params import M_RANGE, PLANNER_BACKENDS, PlannerLimits, PlannerParams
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
        backend: the backend asked for ("ipopt" or "qp").
        qp_iterations: iterations solved as QPs (the others, if any, by Ipopt).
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
    backend: str = "ipopt"
    qp_iterations: int = 0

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
            "backend": str(self.backend),
            "qp_iterations": int(self.qp_iterations),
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
    _QP_CACHE.clear()
    _QP_SOLVERS.clear()


# --------------------------------------------------------------------------- QP backend
def ball_polytope(frequency: int = 3) -> tuple[np.ndarray, float]:
    """Inner polytope of the unit ball: facet normals (F, 3) and offset r, {x: n·x <= r}.

    The normals are the vertices of a geodesic icosphere (each icosahedron face split into
    frequency² triangles; frequency 3: 92 facets). r is the largest offset with every vertex
    of the polytope inside the unit sphere (the vertices of {n·x <= 1} are the polar points of
    the facets of the normals' hull), so the polytope is inscribed: sound. The speed reachable
    along a direction d is r / max_i(n_i·d): 1 at the polytope's vertices, r along a facet
    normal; the worst-case loss 1 − r is POLYTOPE_LOSS (2.8 % at frequency 3).
    """
    from scipy.spatial import ConvexHull  # noqa: PLC0415 - one-off, at import time only

    gr = (1.0 + math.sqrt(5.0)) / 2.0
    ico = []
    for a in (-1.0, 1.0):
        for b in (-1.0, 1.0):
            ico += [[0.0, a, b * gr], [a, b * gr, 0.0], [b * gr, 0.0, a]]
    v = np.array(ico) / math.hypot(1.0, gr)
    pts = []
    for tri in ConvexHull(v).simplices:
        pa, pb, pc = v[tri]
        for i in range(frequency + 1):
            for j in range(frequency + 1 - i):
                p = (i * pa + j * pb + (frequency - i - j) * pc) / frequency
                pts.append(p / np.linalg.norm(p))
    normals = np.unique(np.round(np.array(pts), 12), axis=0)
    hull = ConvexHull(normals)
    return normals, float(np.min(-hull.equations[:, 3]))


_POLY_N, _POLY_R = ball_polytope()
POLYTOPE_FACETS = _POLY_N.shape[0]
POLYTOPE_LOSS = 1.0 - _POLY_R  # worst-case relative speed/acceleration loss of the QP backend
POLY_TOL = 1e-8  # relative: an iterate counts as inside the polytope up to this violation
POLY_SHRINK = 1e-8  # relative tightening of the polytope in the QP (solver tolerance)
# DAQP (dual active set, dense): fastest accurate plugin measured here on the working-set QPs
# (qpOASES dense ~1.7x slower, qpOASES sparse ~4x, qrqp/HiGHS/OSQP slower or inaccurate).
QP_SOLVER = "daqp"
QP_OPTS: dict[str, Any] = {
    "daqp": {"primal_tol": 1e-12},
    "error_on_fail": False,
    "print_time": False,
}


_QP_SOLVERS: dict[tuple[int, int], Any] = {}  # (m, working-set rows) -> conic
_POLY_ROWS: dict[int, np.ndarray] = {}


def _poly_rows(m: int, d_va: np.ndarray) -> np.ndarray:
    """Constant polytope rows (R·F, 3 nz) for m: facet n of row r is n ⊗ d_va[r] (axis blocks)."""
    if m not in _POLY_ROWS:
        rows = np.einsum("fd,ri->rfdi", _POLY_N, d_va)  # (R, F, 3, nz)
        _POLY_ROWS[m] = rows.reshape(-1, 3 * d_va.shape[1])
    return _POLY_ROWS[m]


class _QPShape:
    """One QP problem shape: constant matrices (snap Hessian, polytope rows, separation maps).

    The conic instances depend only on m and the working-set size and are shared (_QP_SOLVERS).

    Variables are w = vec(z) (column-major: axis blocks of nz), the same free, jet-scaled
    variables as the Ipopt problem, in the same length unit L about p0.
    """

    def __init__(self, m: int, pattern: tuple[tuple[int, ...], ...]) -> None:
        self.m, self.pattern = m, pattern
        self.A, self.F, self.free = _free_layout(m)
        self.S_inv = np.linalg.inv(_jet_scaling(m))
        nz = self.nz = self.A.shape[1]
        self.v_rows, self.a_rows = _va_rows(m)
        self.seg_of_int = np.array(
            [seg for counts in pattern for seg in range(m) for _ in range(counts[seg])], dtype=int
        )
        self.n_int = self.seg_of_int.size
        a3 = self.A.reshape(m, NP, nz)
        f3 = self.F.reshape(m, NP, 3)
        hb = np.einsum("sij,jk,skl->il", a3.transpose(0, 2, 1), _SNAP_H, a3)  # Σ A_sᵀ H A_s
        self.q_snap = 0.5 * (hb + hb.T)  # (nz, nz)
        self.g_snap = np.einsum("sij,jk,skl->il", a3.transpose(0, 2, 1), _SNAP_H, f3)  # (nz, 3)
        self.a_last, self.f_last = a3[-1, N], f3[-1, N]  # x_last = a_last·z + f_last·x_init
        # Velocity / acceleration differences of the scaled control points: D z + E x_init.
        dv = np.array([a3[s, k + 1] - a3[s, k] for s, k in self.v_rows])
        ev = np.array([f3[s, k + 1] - f3[s, k] for s, k in self.v_rows])
        da = np.array([a3[s, k + 2] - 2 * a3[s, k + 1] + a3[s, k] for s, k in self.a_rows])
        ea = np.array([f3[s, k + 2] - 2 * f3[s, k + 1] + f3[s, k] for s, k in self.a_rows])
        self.d_va = np.concatenate((dv, da))  # (R, nz)
        self.e_va = np.concatenate((ev, ea))  # (R, 3)
        self.n_v = dv.shape[0]
        # Polytope rows: facet n on row r: Σ_d n_d (d_va[r]·z_d) <= b_r − n·(e_va[r] @ x_init).
        self.a_poly = _poly_rows(m, self.d_va)  # (R·F, 3 nz), shared by every shape of this m
        self.n_poly = self.a_poly.shape[0]
        # Separation rows: (R_q A_s)[k]·z_d weighted by a_d; R_q varies, A_s is constant.
        self.a_seg = a3[self.seg_of_int]  # (Q, 8, nz)
        self.f_seg = f3[self.seg_of_int]  # (Q, 8, 3)
        self.n_rows = self.n_poly + NP * self.n_int
        self.ema: float | None = None  # s, running estimate of one CCP iteration
        self.n_x = 3 * nz

    def solver(self, rows: int) -> Any:
        """The cached conic instance for a working set of ``rows`` constraint rows."""
        key = (self.m, rows)
        if key not in _QP_SOLVERS:
            nx = self.n_x
            sp = {"h": ca.Sparsity.dense(nx, nx), "a": ca.Sparsity.dense(rows, nx)}
            _QP_SOLVERS[key] = ca.conic(f"atomica_qp_{self.m}_{rows}", QP_SOLVER, sp, QP_OPTS)
        return _QP_SOLVERS[key]

    def poly_values(self, x_cur: np.ndarray) -> np.ndarray:
        """(R, F) facet values n·(D z_d) (scaled units) of an iterate's free variables (nz, 3)."""
        return np.einsum("ri,id,fd->rf", self.d_va, x_cur, _POLY_N)

    def poly_offsets(self, x_init: np.ndarray) -> np.ndarray:
        """(R, F) constant parts n·(E x_init) of the facet rows."""
        return np.einsum("ri,id,fd->rf", self.e_va, x_init, _POLY_N)


_QP_CACHE: dict[tuple[int, tuple[tuple[int, ...], ...]], _QPShape] = {}


def _qp_shape(m: int, pattern: tuple[tuple[int, ...], ...]) -> tuple[_QPShape, float]:
    """The cached QP shape for m and the interval pattern; build time (s)."""
    key = (m, pattern)
    if key in _QP_CACHE:
        return _QP_CACHE[key], 0.0
    t0 = time.thread_time()
    shape = _QPShape(m, pattern)
    _QP_CACHE[key] = shape
    return shape, time.thread_time() - t0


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


BACKENDS = PLANNER_BACKENDS
KEEP_SLACK = 0.1  # working set: rows with slack below this fraction of their scale at x0
ROW_BUCKET = 32  # working-set sizes are rounded up to multiples of this (one conic per size)
WS_ROUNDS = 4  # constraint-generation rounds before the full QP is solved
WS_TOL = 1e-10  # relative (to the row scale) violation that sends a row into the working set


def _qp_working_set(
    qshape: _QPShape,
    hess: np.ndarray,
    grad: np.ndarray,
    a_blocks: Sequence[np.ndarray],
    lba: np.ndarray,
    uba: np.ndarray,
    x0: np.ndarray,
    row_scale: np.ndarray,
    values: Callable[[np.ndarray], np.ndarray] | None = None,
) -> dict[str, Any]:
    """Solve min ½xᵀHx + gᵀx s.t. lba <= A x <= uba by constraint generation.

    A is the row-wise stack of ``a_blocks`` (not copied: the constant polytope block is shared).
    ``values(x)`` = A x computed cheaply from the rows' structure (default: the dense product;
    a large dense matvec here also wakes OpenBLAS threads, which is slow on a busy machine).

    Only 1–2 % of the polytope rows are ever active, so the QP is solved on a working set (rows
    nearly tight at x0) and re-solved with every row the solution violates added; a solution
    that satisfies every row is the optimum of the full QP (it solves a relaxation). After
    WS_ROUNDS rounds the full QP is solved. Row sizes are padded to ROW_BUCKET multiples with
    free rows so that a few cached conic instances serve every working set.
    """
    n_rows = sum(b.shape[0] for b in a_blocks)
    starts = np.cumsum([0] + [b.shape[0] for b in a_blocks])
    if values is None:

        def values(x: np.ndarray) -> np.ndarray:
            return np.concatenate([b @ x for b in a_blocks])

    val = values(x0)
    slack = np.minimum(val - lba, uba - val)
    keep = slack <= KEEP_SLACK * row_scale
    for rnd in range(WS_ROUNDS + 1):
        idx = np.flatnonzero(keep) if rnd < WS_ROUNDS else np.arange(n_rows)
        rows = max(ROW_BUCKET, -(-idx.size // ROW_BUCKET) * ROW_BUCKET)
        a_ws = np.zeros((rows, x0.size))
        lo, hi = np.full(rows, -np.inf), np.full(rows, np.inf)
        lo[: idx.size], hi[: idx.size] = lba[idx], uba[idx]
        split = np.searchsorted(idx, starts)
        for b, o, i0, i1 in zip(a_blocks, starts, split[:-1], split[1:], strict=False):
            a_ws[i0:i1] = b[idx[i0:i1] - o]
        sol = qshape.solver(rows)(h=hess, g=grad, a=a_ws, lba=lo, uba=hi, x0=x0)
        z = np.asarray(sol["x"]).ravel()
        if idx.size == n_rows or not np.all(np.isfinite(z)):
            return sol
        val = values(z)
        viol = np.maximum(lba - val, val - uba) > WS_TOL * row_scale
        if not np.any(viol & ~keep):
            return sol
        keep |= viol
    return sol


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
    backend: str = "ipopt",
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
        backend: "ipopt" (the convex subproblem with the exact v/a balls, Ipopt) or "qp" (a
            convex QP per iteration: quadratic majoriser of the terminal cost, v/a balls
            replaced by an inscribed polytope of POLYTOPE_FACETS facets, qpOASES). An
            iteration whose current iterate lies outside the polytope (a commit planned by
            Ipopt) is solved by Ipopt instead; see PlanResult.qp_iterations.

    Returns:
        PlanResult; at worst the guess, with the status saying why.
    """
    t_clock = time.thread_time()
    goal_v = _check_inputs(
        commit, t_s, goal, neighbours, params, limits, compute_scale, max_iterations
    )
    if backend not in BACKENDS:
        raise ValueError(f"backend: expected one of {BACKENDS}, got {backend!r}")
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
    n_qp = 0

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
            backend,
            n_qp,
        )

    if cost0 <= ABS_TOL:
        return result(guess, 0, 0, [cost0], "at_goal")
    shape: _Shape | None = None
    qshape: _QPShape | None = None
    try:
        if backend == "qp":
            qshape, build_time = _qp_shape(m, iv.pattern)
        else:
            shape, build_time = _shape(m, iv.pattern)
        t_clock += build_time  # one-off compilation is not part of the onboard budget
    except Exception as err:  # noqa: BLE001 - CasADi build failure is a status, not a crash
        return result(guess, 0, 0, [cost0], f"solver_error: {type(err).__name__}: {err}")
    base: _Shape | _QPShape = qshape if qshape is not None else shape  # type: ignore[assignment]
    nz = base.nz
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
    n_va = len(base.v_rows) + len(base.a_rows)
    free_l = np.array([s for s, _ in base.free])
    free_k = np.array([k for _, k in base.free])
    if qshape is not None:
        # Polytope bounds b (R, F) in scaled units, inscribed in the tightened balls.
        radius = np.concatenate(
            (
                np.full(qshape.n_v, 1.0 / math.sqrt(fixed[6])),
                np.full(n_va - qshape.n_v, 1.0 / math.sqrt(fixed[7])),
            )
        )
        b_poly = np.broadcast_to((_POLY_R * radius)[:, None], (n_va, POLYTOPE_FACETS))
        poly_off = qshape.poly_offsets(x_init)
        q_lin = np.einsum("qij,qjn->qin", iv.rmat, qshape.a_seg)  # (Q, 8, nz)
        q_off = np.einsum("qij,qjp,pd->qid", iv.rmat, qshape.f_seg, x_init)  # (Q, 8, 3)
        nb_rel = (iv.nb_ctrl - p0) / length  # (Q, 8, 3)
        a_sep = np.empty((NP * iv.seg.size, 3 * nz))
        lba = np.full(qshape.n_rows, -np.inf)
        uba = np.full(qshape.n_rows, np.inf)
        g_goal = x_init.T @ qshape.f_last - fixed[0:3]  # (3,) x_last offset minus goal
        row_scale = np.concatenate(
            (np.repeat(radius, POLYTOPE_FACETS), np.full(NP * iv.seg.size, limits.d_min / length))
        )

        def row_values(x: np.ndarray) -> np.ndarray:
            """A x from the structure: polytope rows n·(D z_d), separation rows a·(R A_s z)."""
            zz = x.reshape(nz, 3, order="F")
            poly = ((qshape.d_va @ zz) @ _POLY_N.T).ravel()
            if not iv.seg.size:
                return poly
            own = np.einsum("qkn,nd->qkd", q_lin, zz)
            return np.concatenate((poly, np.einsum("qkd,qd->qk", own, a_dir_cur[0]).ravel()))

        a_dir_cur: list[np.ndarray] = [np.zeros((iv.seg.size, 3))]

    def z_of(ctrl: np.ndarray) -> np.ndarray:
        return (base.S_inv @ ((ctrl[free_l, free_k] - p0) / length)).ravel(order="F")

    def ctrl_of(zv: np.ndarray) -> np.ndarray:
        zz = zv.reshape(nz, 3, order="F")
        xs = base.A @ zz + base.F @ x_init
        out = p0 + length * xs.reshape(m, NP, 3)
        out[0, :3] = guess[0, :3]  # bit-exact initial state
        return out

    def qp_solve(x0: np.ndarray, a_dir: np.ndarray, rhs: np.ndarray, scale: float) -> Any:
        """One convex QP: snap energy + majorised terminal cost, polytope v/a, separation."""
        assert qshape is not None
        zz = x0.reshape(nz, 3, order="F")
        e0 = qshape.a_last @ zz + g_goal  # (3,) scaled terminal error of the current iterate
        s0 = math.sqrt(float(e0 @ e0) + fixed[4] ** 2)
        w = fixed[3] / (2.0 * s0)  # majoriser: ρ_l (‖e‖² − ‖e0‖²) / (2 s0) + const
        hz = 2.0 * scale * (c_snap * qshape.q_snap + w * np.outer(qshape.a_last, qshape.a_last))
        hess = np.kron(np.eye(3), hz)
        grad = (
            2.0 * scale * (c_snap * (qshape.g_snap @ x_init) + w * np.outer(qshape.a_last, g_goal))
        )  # (nz, 3)
        cur = poly_cur + poly_off
        uba[: qshape.n_poly] = (np.maximum(b_poly * (1.0 - POLY_SHRINK), cur) - poly_off).ravel()
        a_dir_cur[0] = a_dir
        if iv.rmat.shape[0]:
            a_sep[:] = np.einsum("qkn,qd->qkdn", q_lin, a_dir).reshape(-1, 3 * nz)
            bound = (rhs + SEP_MARGIN) / length
            lba[qshape.n_poly :] = (
                bound[:, None]
                + np.einsum("qkd,qd->qk", nb_rel, a_dir)
                - np.einsum("qkd,qd->qk", q_off, a_dir)
            ).ravel()
        blocks = (qshape.a_poly, a_sep)
        return _qp_working_set(
            qshape, hess, grad.ravel(order="F"), blocks, lba, uba, x0, row_scale, row_values
        )

    current, cost_cur = guess, cost0
    costs = [cost0]
    run = acc = 0
    status = "max_iterations"
    lam: tuple[np.ndarray, np.ndarray] | None = None
    last_iter = base.ema or 0.0
    while True:
        ema = max([s.ema for s in (shape, qshape) if s is not None and s.ema] or [0.0])
        if max_iterations is not None:
            if run >= max_iterations:
                status = "max_iterations"
                break
        else:
            spent = time.thread_time() - t_clock
            if spent + max(last_iter, ema) > budget:
                status = "budget" if acc else "no_iteration_fits"
                break
        t_iter = time.thread_time()
        a_dir, rhs = _linearise(current, iv, limits.d_min)
        fixed[8] = length**2 / max(cost_cur, 1e-6)  # the solver sees an objective of 1
        x0 = z_of(current)
        use_qp = False
        if qshape is not None:
            poly_cur = qshape.poly_values(x0.reshape(nz, 3, order="F"))
            use_qp = bool(np.all(poly_cur + poly_off <= b_poly * (1.0 + POLY_TOL)))
        candidate = None
        stalled = False
        solver_used: _Shape | _QPShape
        try:
            if use_qp:
                assert qshape is not None
                solver_used = qshape
                attempts: Any = (qp_solve(x0, a_dir, rhs, fixed[8]),)
            else:
                if shape is None:  # QP backend, iterate outside the polytope: Ipopt iteration
                    shape, b_time = _shape(m, iv.pattern)
                    build_time += b_time
                    t_clock += b_time
                    t_iter += b_time
                solver_used = shape
                attempts = _ipopt_attempts(shape, fixed, iv, a_dir, rhs, p0, length, x0, lam)
            for sol in attempts:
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
        n_qp += use_qp
        dt = time.thread_time() - t_iter
        iter_times.append(dt)
        last_iter = dt
        solver_used.ema = dt if solver_used.ema is None else 0.8 * solver_used.ema + 0.2 * dt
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
        lam = (
            None if use_qp else (np.asarray(sol["lam_g"]).ravel(), np.asarray(sol["lam_x"]).ravel())
        )
        if decrease <= REL_TOL * abs(cost_new) + ABS_TOL:
            status = "converged"
            break
    return result(current, run, acc, costs, status)


def _ipopt_attempts(
    shape: _Shape,
    fixed: np.ndarray,
    iv: _Intervals,
    a_dir: np.ndarray,
    rhs: np.ndarray,
    p0: np.ndarray,
    length: float,
    x0: np.ndarray,
    lam: tuple[np.ndarray, np.ndarray] | None,
) -> Any:
    """Ipopt solutions of one CCP subproblem, lazily: warm start first (if any), then cold."""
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
    n_va = len(shape.v_rows) + len(shape.a_rows)
    lbg = np.full(shape.n_g, -np.inf)
    ubg = np.full(shape.n_g, np.inf)
    ubg[:n_va] = 1.0
    lbg[n_va:] = 0.0
    for warm in (True, False) if lam is not None else (False,):
        kwargs: dict[str, Any] = {"x0": x0, "p": pvec, "lbg": lbg, "ubg": ubg}
        if warm and lam is not None:
            kwargs["lam_g0"], kwargs["lam_x0"] = lam
        yield shape.solver(warm)(**kwargs)
