"""QP backend: the subproblem as a convex QP on an inscribed polytope, solved by DAQP (CasADi).

Same variables and the same verify-and-accept as the Ipopt backend (the loop verifies every
candidate against the exact problem):
- The terminal cost is replaced by its quadratic majoriser at the current iterate,
  √(x² + ε²) <= √(x₀² + ε²) + (x² − x₀²) / (2√(x₀² + ε²)), tight at x₀: a majorise–minimise step,
  so the true cost (which the accept test uses) still never rises.
- Each ball ‖V_k‖ <= v_max, ‖A_k‖ <= a_max is replaced by an inscribed polytope of
  POLYTOPE_FACETS = 92 facets (geodesic icosphere normals): sound, worst-case loss of speed or
  acceleration POLYTOPE_LOSS = 2.8 % (along a facet normal; none at its vertices).
- The QP is feasible at the current iterate only if that lies in the polytope: plans made by
  the QP backend do, hover segments do, and the guess is made of the commit's own segments.
  An iterate outside it (a commit planned by Ipopt) gets an Ipopt iteration instead.
- Only 1–2 % of the ~4,000 polytope rows are ever active: the QP is solved by DAQP on a working
  set of nearly tight rows, re-solved with every violated row added until the solution
  satisfies all rows (then it is the full QP's optimum).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import casadi as ca
import numpy as np

from mjswarm.atomica.backend import Pattern, ShapeCache, SolverWork, Step
from mjswarm.atomica.ipopt import IpoptBackend, IpoptSession
from mjswarm.atomica.problem import (
    NP,
    SNAP_H,
    Fixed,
    N,
    Subproblem,
    interval_segments,
    layout,
)
from mjswarm.atomica.rows import SeparationRows
from mjswarm.curves import bernstein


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


POLY_N, POLY_R = ball_polytope()
POLY_NT = np.ascontiguousarray(POLY_N.T)  # (3, F): the normals by axis, for the facet kernel
POLYTOPE_FACETS = POLY_N.shape[0]
POLYTOPE_LOSS = 1.0 - POLY_R  # worst-case relative speed/acceleration loss of the QP backend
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
KEEP_SLACK = 0.1  # working set: rows with slack below this fraction of their scale at x0
ROW_BUCKET = 32  # working-set sizes are rounded up to multiples of this (one conic per size)
WS_ROUNDS = 4  # constraint-generation rounds before the full QP is solved
WS_TOL = 1e-10  # relative (to the row scale) violation that sends a row into the working set

_QP_SOLVERS: dict[tuple[int, int], Any] = {}  # (m, working-set rows) -> conic
_EYE3 = np.eye(3)  # the Hessian is I₃ ⊗ H_z: np.kron's products, without its overhead
_POLY_ROWS: dict[int, np.ndarray] = {}


def _facet_values(
    d_va: np.ndarray, x: np.ndarray, normals_t: np.ndarray, axis_outer: bool
) -> np.ndarray:
    """(R, F) Σ_d Σ_i (d_va[r, i]·x[i, d])·n[f, d] in one running sum per entry.

    The order is the one in which ``np.einsum("ri,id,fd->rf", d_va, x, n)`` sums for x's
    layout: over d, then i, for a column-major x (``axis_outer``: the iterates), over i, then
    d, for a row-major one (the fixed initial points), so the compiled kernel gives its bits.
    The loop over facets is innermost, where it vectorises without reordering any sum.
    """
    rows, size = d_va.shape
    dims, facets = normals_t.shape
    out = np.zeros((rows, facets))
    for r in range(rows):
        acc = out[r]
        for outer in range(dims if axis_outer else size):
            for inner in range(size if axis_outer else dims):
                i, d = (inner, outer) if axis_outer else (outer, inner)
                ax = d_va[r, i] * x[i, d]
                for f in range(facets):
                    acc[f] += ax * normals_t[d, f]
    return out


if bernstein.HAVE_NUMBA:
    _facet_values = bernstein.numba.njit(cache=True, fastmath=False, nogil=True)(_facet_values)


def _poly_rows(m: int, d_va: np.ndarray) -> np.ndarray:
    """Constant polytope rows (R·F, 3 nz) for m: facet n of row r is n ⊗ d_va[r] (axis blocks)."""
    if m not in _POLY_ROWS:
        rows = np.einsum("fd,ri->rfdi", POLY_N, d_va)  # (R, F, 3, nz)
        _POLY_ROWS[m] = rows.reshape(-1, 3 * d_va.shape[1])
    return _POLY_ROWS[m]


class QPShape:
    """One QP problem shape: constant matrices (snap Hessian, polytope rows, separation maps).

    The conic instances depend only on m and the working-set size and are shared (_QP_SOLVERS).

    Variables are w = vec(z) (column-major: axis blocks of nz), the same free, jet-scaled
    variables as the Ipopt problem, in the same length unit L about p0.
    """

    def __init__(self, m: int, pattern: Pattern) -> None:
        self.m, self.pattern = m, pattern
        lay = self.layout = layout(m)
        nz = self.nz = lay.nz
        self.seg_of_int = interval_segments(m, pattern)
        self.n_int = self.seg_of_int.size
        a3 = lay.A.reshape(m, NP, nz)
        f3 = lay.F.reshape(m, NP, 3)
        hb = np.einsum("sij,jk,skl->il", a3.transpose(0, 2, 1), SNAP_H, a3)  # Σ A_sᵀ H A_s
        self.q_snap = 0.5 * (hb + hb.T)  # (nz, nz)
        self.g_snap = np.einsum("sij,jk,skl->il", a3.transpose(0, 2, 1), SNAP_H, f3)  # (nz, 3)
        self.a_last, self.f_last = a3[-1, N], f3[-1, N]  # x_last = a_last·z + f_last·x_init
        self.last_outer = np.outer(self.a_last, self.a_last)  # (nz, nz), in the terminal Hessian
        # Velocity / acceleration differences of the scaled control points: D z + E x_init.
        dv = np.array([a3[s, k + 1] - a3[s, k] for s, k in lay.v_rows])
        ev = np.array([f3[s, k + 1] - f3[s, k] for s, k in lay.v_rows])
        da = np.array([a3[s, k + 2] - 2 * a3[s, k + 1] + a3[s, k] for s, k in lay.a_rows])
        ea = np.array([f3[s, k + 2] - 2 * f3[s, k + 1] + f3[s, k] for s, k in lay.a_rows])
        self.d_va = np.concatenate((dv, da))  # (R, nz)
        self.e_va = np.concatenate((ev, ea))  # (R, 3)
        self.n_v = dv.shape[0]
        self.n_va = self.d_va.shape[0]
        # Polytope rows: facet n on row r: Σ_d n_d (d_va[r]·z_d) <= b_r − n·(e_va[r] @ x_init).
        self.a_poly = _poly_rows(m, self.d_va)  # (R·F, 3 nz), shared by every shape of this m
        self.n_poly = self.a_poly.shape[0]
        # Separation rows: (R_q A_s)[k]·z_d weighted by a_d; R_q varies, A_s is constant.
        self.a_seg = a3[self.seg_of_int]  # (Q, 8, nz)
        self.f_seg = f3[self.seg_of_int]  # (Q, 8, 3)
        self.n_rows = self.n_poly + NP * self.n_int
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
        return _facets(self.d_va, x_cur)

    def poly_offsets(self, x_init: np.ndarray) -> np.ndarray:
        """(R, F) constant parts n·(E x_init) of the facet rows (x_init (3, 3))."""
        return _facets(self.e_va, x_init)


def _facets(rows: np.ndarray, x: np.ndarray) -> np.ndarray:
    """np.einsum("ri,id,fd->rf", rows, x, POLY_N): compiled for the two layouts it sums alike.

    A C- and F-contiguous x (one column or row) goes to einsum itself, as does any other layout.
    """
    f_order, c_order = x.flags.f_contiguous, x.flags.c_contiguous
    if bernstein.HAVE_NUMBA and f_order != c_order:
        return _facet_values(rows, x, POLY_NT, f_order)
    return np.einsum("ri,id,fd->rf", rows, x, POLY_N)


def _block_hessian(
    k: float, c_snap: float, q_snap: np.ndarray, w: float, last_outer: np.ndarray, out: np.ndarray
) -> None:
    """Fill out (3 nz, 3 nz) = I₃ ⊗ H_z, H_z = k·(c_snap·Q + w·L), as _solve's numpy path does.

    Every entry is the product E[a, b]·H_z[i, j] np.multiply forms, off-diagonal zeros (with
    their signs) included.
    """
    nz = q_snap.shape[0]
    for i in range(nz):
        for j in range(nz):
            h = k * (c_snap * q_snap[i, j] + w * last_outer[i, j])
            for a in range(3):
                for b in range(3):
                    out[a * nz + i, b * nz + j] = (1.0 if a == b else 0.0) * h


def _poly_upper(
    b_poly: np.ndarray, factor: float, cur: np.ndarray, off: np.ndarray, uba: np.ndarray
) -> None:
    """Fill uba[:R·F] = max(b·factor, cur + off) − off, row-major (as np.maximum: NaN wins)."""
    facets = b_poly.shape[1]
    for r in range(b_poly.shape[0]):
        for f in range(facets):
            x, y = b_poly[r, f] * factor, cur[r, f] + off[r, f]
            uba[r * facets + f] = (x if (x >= y or x != x) else y) - off[r, f]


def _within_polytope(cur: np.ndarray, off: np.ndarray, b_poly: np.ndarray, factor: float) -> bool:
    """np.all(cur + off <= b_poly·factor): the iterate lies in the polytope (False on NaN)."""
    for r in range(cur.shape[0]):
        for f in range(cur.shape[1]):
            if not cur[r, f] + off[r, f] <= b_poly[r, f] * factor:
                return False
    return True


def _einsum_dot(x: np.ndarray, y: np.ndarray) -> float:
    """Σ x[n]·y[n] summed as np.einsum sums two unit-stride operands in numpy's baseline build.

    Two lanes (SSE2 doubles, no FMA): blocks of 8 are added in the order 6, 4, 2, 0 to lane 0
    and 7, 5, 3, 1 to lane 1, the rest pairwise in order (a missing last element adds 0), and the
    result is lane 0 + lane 1.
    """
    n = x.shape[0]
    l0 = l1 = 0.0
    i = 0
    while n - i >= 8:
        l0 = x[i + 6] * y[i + 6] + l0
        l1 = x[i + 7] * y[i + 7] + l1
        l0 = x[i + 4] * y[i + 4] + l0
        l1 = x[i + 5] * y[i + 5] + l1
        l0 = x[i + 2] * y[i + 2] + l0
        l1 = x[i + 3] * y[i + 3] + l1
        l0 = x[i] * y[i] + l0
        l1 = x[i + 1] * y[i + 1] + l1
        i += 8
    while i < n:
        l0 = x[i] * y[i] + l0
        l1 = (x[i + 1] * y[i + 1] if i + 1 < n else 0.0) + l1
        i += 2
    return l0 + l1


def _separation_values(
    q_lin: np.ndarray, zz: np.ndarray, a_dir: np.ndarray, out: np.ndarray
) -> None:
    """out[8q + k] = a_dir[q]·(q_lin[q, k] @ zz), as _row_values' two einsums sum it.

    ``zz`` (nz, 3) must have unit stride along nz (the F-ordered view of x); the 3-vector dot is
    :func:`bernstein.einsum_dot3`, and each o_d = 0 + Σ_n (the einsum's zeroed output).
    """
    for q in range(q_lin.shape[0]):
        a0, a1, a2 = a_dir[q, 0], a_dir[q, 1], a_dir[q, 2]
        for k in range(q_lin.shape[1]):
            row = q_lin[q, k]
            o0 = _einsum_dot(row, zz[:, 0]) + 0.0
            o1 = _einsum_dot(row, zz[:, 1]) + 0.0
            o2 = _einsum_dot(row, zz[:, 2]) + 0.0
            out[q * q_lin.shape[1] + k] = bernstein.einsum_dot3(o0, o1, o2, a0, a1, a2)


if bernstein.HAVE_NUMBA:
    _block_hessian = bernstein.numba.njit(cache=True, fastmath=False, nogil=True)(_block_hessian)
    _poly_upper = bernstein.numba.njit(cache=True, fastmath=False, nogil=True)(_poly_upper)
    _within_polytope = bernstein.numba.njit(cache=True, fastmath=False, nogil=True)(
        _within_polytope
    )
    _einsum_dot = bernstein.numba.njit(cache=True, fastmath=False, nogil=True, inline="always")(
        _einsum_dot
    )
    _separation_values = bernstein.numba.njit(cache=True, fastmath=False, nogil=True)(
        _separation_values
    )


def qp_working_set(
    qshape: QPShape,
    hess: np.ndarray,
    grad: np.ndarray,
    a_blocks: Sequence[np.ndarray],
    lba: np.ndarray,
    uba: np.ndarray,
    x0: np.ndarray,
    row_scale: np.ndarray,
    values: Callable[[np.ndarray], np.ndarray] | None = None,
    work: SolverWork | None = None,
) -> dict[str, Any]:
    """Solve min ½xᵀHx + gᵀx s.t. lba <= A x <= uba by constraint generation.

    A is the row-wise stack of ``a_blocks`` (not copied: the constant polytope block is shared).
    ``values(x)`` = A x computed cheaply from the rows' structure (default: the dense product;
    a large dense matvec here also wakes OpenBLAS threads, which is slow on a busy machine).
    Each DAQP solve is counted in ``work`` (rows × variables², variables³).

    Only 1–2 % of the polytope rows are ever active, so the QP is solved on a working set (rows
    nearly tight at x0) and re-solved with every row the solution violates added; a solution
    that satisfies every row is the optimum of the full QP (it solves a relaxation). After
    WS_ROUNDS rounds the full QP is solved. Row sizes are padded to ROW_BUCKET multiples with
    free rows so that a few cached conic instances serve every working set.
    """
    n_rows = sum(b.shape[0] for b in a_blocks)
    if values is None:

        def values(x: np.ndarray) -> np.ndarray:
            return np.concatenate([b @ x for b in a_blocks])

    keep = np.empty(n_rows, dtype=np.bool_)
    _tight_rows(values(x0), lba, uba, row_scale, keep)
    compiled = bernstein.HAVE_NUMBA and len(a_blocks) == 2
    for rnd in range(WS_ROUNDS + 1):
        idx = np.flatnonzero(keep) if rnd < WS_ROUNDS else np.arange(n_rows)
        rows = max(ROW_BUCKET, -(-idx.size // ROW_BUCKET) * ROW_BUCKET)
        if compiled:
            a_ws, lo, hi = np.empty((rows, x0.size)), np.empty(rows), np.empty(rows)
            _working_rows(idx, a_blocks[0], a_blocks[1], lba, uba, a_ws, lo, hi)
        else:  # the numpy path, which the kernel reproduces (tested)
            starts = np.cumsum([0] + [b.shape[0] for b in a_blocks])
            a_ws = np.zeros((rows, x0.size))
            lo, hi = np.full(rows, -np.inf), np.full(rows, np.inf)
            lo[: idx.size], hi[: idx.size] = lba[idx], uba[idx]
            split = np.searchsorted(idx, starts)
            for b, o, i0, i1 in zip(a_blocks, starts, split[:-1], split[1:], strict=False):
                a_ws[i0:i1] = b[idx[i0:i1] - o]
        sol = qshape.solver(rows)(h=hess, g=grad, a=a_ws, lba=lo, uba=hi, x0=x0)
        if work is not None:
            work.solves += 1
            work.qp_row_work += float(rows) * x0.size**2
            work.qp_var_work += float(x0.size) ** 3
        z = dense_vector(sol["x"])
        if idx.size == n_rows or not bernstein.all_finite(z):
            return sol
        if not _add_violated(values(z), lba, uba, row_scale, keep):
            return sol
    return sol


def dense_vector(value: ca.DM) -> np.ndarray:
    """A solver output (n, 1) as a numpy vector (n,), every element (3× faster than __array__)."""
    return np.array(value.elements())


def _working_rows(
    idx: np.ndarray,
    first: np.ndarray,
    second: np.ndarray,
    lba: np.ndarray,
    uba: np.ndarray,
    a_ws: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
) -> None:
    """Fill the working set: rows ``idx`` (sorted) of A = [first; second] and their bounds.

    a_ws (rows, n), lo, hi (rows,) get the kept rows first, then free padding rows (zero, ±inf).
    """
    n_first = first.shape[0]
    for r in range(idx.shape[0]):
        k = idx[r]
        if k < n_first:
            for c in range(a_ws.shape[1]):
                a_ws[r, c] = first[k, c]
        else:
            for c in range(a_ws.shape[1]):
                a_ws[r, c] = second[k - n_first, c]
        lo[r], hi[r] = lba[k], uba[k]
    for r in range(idx.shape[0], a_ws.shape[0]):
        for c in range(a_ws.shape[1]):
            a_ws[r, c] = 0.0
        lo[r], hi[r] = -np.inf, np.inf


def _tight_rows(
    val: np.ndarray, lba: np.ndarray, uba: np.ndarray, row_scale: np.ndarray, keep: np.ndarray
) -> None:
    """Mark in keep the rows nearly tight at x0: min(val − lba, uba − val) <= KEEP_SLACK·scale."""
    for r in range(val.shape[0]):
        lo, hi = val[r] - lba[r], uba[r] - val[r]
        keep[r] = lo == lo and hi == hi and min(lo, hi) <= KEEP_SLACK * row_scale[r]


def _add_violated(
    val: np.ndarray, lba: np.ndarray, uba: np.ndarray, row_scale: np.ndarray, keep: np.ndarray
) -> bool:
    """Add the rows violated beyond WS_TOL·row_scale at val to keep; True if one was not in it."""
    fresh = False
    for r in range(val.shape[0]):
        below, above = lba[r] - val[r], val[r] - uba[r]
        if below == below and above == above and max(below, above) > WS_TOL * row_scale[r]:
            fresh = fresh or not keep[r]
            keep[r] = True
    return fresh


if bernstein.HAVE_NUMBA:
    _compile = bernstein.numba.njit(cache=True, fastmath=False, nogil=True)
    _tight_rows, _add_violated = _compile(_tight_rows), _compile(_add_violated)
    _working_rows = _compile(_working_rows)


class QPSession:
    """The QP on one replan's subproblem, with an Ipopt iteration for iterates off the polytope."""

    def __init__(self, sub: Subproblem, qshape: QPShape, ipopt: IpoptBackend) -> None:
        self.sub, self.qshape, self.ipopt = sub, qshape, ipopt
        self.fallback: IpoptSession | None = None
        fixed, nz, iv = sub.fixed, qshape.nz, sub.iv
        # Polytope bounds b (R, F) in scaled units, inscribed in the tightened balls.
        self.radius = sub.ball_radii(qshape.n_v, qshape.n_va)
        self.b_poly = np.broadcast_to(
            (POLY_R * self.radius)[:, None], (qshape.n_va, POLYTOPE_FACETS)
        )
        self.poly_off = qshape.poly_offsets(sub.x_init)
        self.sep = SeparationRows(sub, qshape.a_seg, qshape.f_seg)
        self.a_sep = np.empty((NP * iv.seg.size, 3 * nz))
        self.lba = np.full(qshape.n_rows, -np.inf)
        self.uba = np.full(qshape.n_rows, np.inf)
        self.g_goal = sub.x_init.T @ qshape.f_last - fixed[Fixed.GOAL]  # (3,) x_last − goal
        # The gradient's two constant parts (nz, 3): snap energy of the fixed points, goal term.
        self.g_snap_init = qshape.g_snap @ sub.x_init
        self.g_goal_outer = np.outer(qshape.a_last, self.g_goal)
        self.row_scale = np.concatenate(
            (
                np.repeat(self.radius, POLYTOPE_FACETS),
                np.full(NP * iv.seg.size, sub.limits.d_min / sub.length),
            )
        )
        self.a_dir = np.zeros((iv.seg.size, 3))
        self.hess = np.empty((3 * nz, 3 * nz))  # each solve's Hessian, written in place

    def step(self, x0: np.ndarray, a_dir: np.ndarray, rhs: np.ndarray) -> Step:
        """The QP at x0 if x0 lies in the polytope, else an Ipopt iteration."""
        poly_cur = self.qshape.poly_values(x0.reshape(self.qshape.nz, 3, order="F"))
        if bernstein.HAVE_NUMBA:
            inside = _within_polytope(poly_cur, self.poly_off, self.b_poly, 1.0 + POLY_TOL)
        else:
            inside = bool(np.all(poly_cur + self.poly_off <= self.b_poly * (1.0 + POLY_TOL)))
        if inside:
            step = Step(iter(()), SolverWork("qp", self.sub.n_intervals))
            step.candidates = self._solve(x0, a_dir, rhs, poly_cur, step.work)
            return step
        build = 0.0
        if self.fallback is None:
            shape, build = self.ipopt.shape(self.sub.m, self.sub.iv.pattern)
            self.fallback = IpoptSession(self.sub, shape)
        step = self.fallback.step(x0, a_dir, rhs)
        step.work.build_time = build
        return step

    def accepted(self, step: Step) -> None:
        """An accepted Ipopt iteration warm-starts the next Ipopt one; a QP iteration resets it."""
        if self.fallback is not None:
            if step.work.backend == "qp":
                self.fallback.lam = None
            else:
                self.fallback.accepted(step)

    def _row_values(self, x: np.ndarray) -> np.ndarray:
        """A x from the structure: polytope rows n·(D z_d), separation rows a·(R A_s z)."""
        zz = x.reshape(self.qshape.nz, 3, order="F")
        d_va = self.qshape.d_va
        if not self.sub.iv.seg.size:
            return ((d_va @ zz) @ POLY_N.T).ravel()
        q_lin, a_dir = self.sep.q_lin, self.a_dir
        if bernstein.HAVE_NUMBA and q_lin.flags.c_contiguous and a_dir.flags.c_contiguous:
            n_poly = d_va.shape[0] * POLYTOPE_FACETS
            out = np.empty(n_poly + q_lin.shape[0] * NP)
            np.matmul(d_va @ zz, POLY_N.T, out=out[:n_poly].reshape(d_va.shape[0], -1))
            _separation_values(q_lin, zz, a_dir, out[n_poly:])
            return out
        poly = ((d_va @ zz) @ POLY_N.T).ravel()
        own = np.einsum("qkn,nd->qkd", q_lin, zz)  # numpy: the kernel's reference (tested)
        return np.concatenate((poly, np.einsum("qkd,qd->qk", own, a_dir).ravel()))

    def _solve(
        self,
        x0: np.ndarray,
        a_dir: np.ndarray,
        rhs: np.ndarray,
        poly_cur: np.ndarray,
        work: SolverWork,
    ) -> Iterator[np.ndarray]:
        """One convex QP: snap energy + majorised terminal cost, polytope v/a, separation."""
        qs, sub = self.qshape, self.sub
        fixed, nz, c_snap, scale = sub.fixed, qs.nz, sub.c_snap, sub.fixed[Fixed.SCALE]
        zz = x0.reshape(nz, 3, order="F")
        e0 = qs.a_last @ zz + self.g_goal  # (3,) scaled terminal error of the current iterate
        s0 = math.sqrt(float(e0 @ e0) + fixed[Fixed.EPS] ** 2)
        w = fixed[Fixed.RHO] / (2.0 * s0)  # majoriser: ρ_l (‖e‖² − ‖e0‖²) / (2 s0) + const
        grad = 2.0 * scale * (c_snap * self.g_snap_init + w * self.g_goal_outer)  # (nz, 3)
        if bernstein.HAVE_NUMBA:  # the numpy expressions below, elementwise, in one pass each
            hess = self.hess
            _block_hessian(2.0 * scale, c_snap, qs.q_snap, w, qs.last_outer, hess)
            _poly_upper(self.b_poly, 1.0 - POLY_SHRINK, poly_cur, self.poly_off, self.uba)
        else:
            hz = 2.0 * scale * (c_snap * qs.q_snap + w * qs.last_outer)
            hess = np.multiply(_EYE3[:, None, :, None], hz[None, :, None, :]).reshape(3 * nz, -1)
            cur = poly_cur + self.poly_off
            self.uba[: qs.n_poly] = (
                np.maximum(self.b_poly * (1.0 - POLY_SHRINK), cur) - self.poly_off
            ).ravel()
        self.a_dir = a_dir
        iv = sub.iv
        if iv.rmat.shape[0]:
            self.sep.matrix(a_dir, self.a_sep)
            self.lba[qs.n_poly :] = self.sep.bounds(a_dir, rhs)
        blocks = (qs.a_poly, self.a_sep)
        sol = qp_working_set(
            qs,
            hess,
            grad.ravel(order="F"),
            blocks,
            self.lba,
            self.uba,
            x0,
            self.row_scale,
            self._row_values,
            work,
        )
        yield dense_vector(sol["x"])


class QPBackend:
    """DAQP on the polytope QP, Ipopt iterations where the iterate is off the polytope."""

    name = "qp"

    def __init__(self, ipopt: IpoptBackend) -> None:
        self.ipopt = ipopt
        self._cache = ShapeCache(QPShape)

    def shape(self, m: int, pattern: Pattern) -> tuple[QPShape, float]:
        """The cached QP shape for m and the interval pattern; s of build time."""
        return self._cache.get(m, pattern)

    def open(self, sub: Subproblem) -> tuple[QPSession, float]:
        """A session on ``sub``; s spent building its shape."""
        qshape, build = self.shape(sub.m, sub.iv.pattern)
        return QPSession(sub, qshape, self.ipopt), build

    def clear(self) -> None:
        """Forget every QP shape and conic instance."""
        self._cache.clear()
        _QP_SOLVERS.clear()
