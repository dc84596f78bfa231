"""SOCP backend: the exact convex subproblem as a second-order cone program, solved by Clarabel.

The same problem as the Ipopt backend's, not an approximation of it:
- the snap energy is the quadratic objective (½ wᵀPw + qᵀw);
- the terminal cost ρ(√(‖e‖² + ε²) − ε) is ρ·t with the cone ‖(e, ε)‖ <= t (t its epigraph);
- each velocity / acceleration ball ‖D_r z + E_r x_init‖ <= r is a 4-dimensional cone;
- the linearised separation rows are the non-negative cone;
- and one constraint the other backends lack: every control point at or above FLOOR_Z (a
  symmetric standoff's exact optimum can sidestep downwards, through the floor: a 16-drone
  antipodal swap of the soak crashed that way; Ipopt, without it, crashed on a 24-drone one).
Clarabel (an interior-point conic solver) needs no starting point, so any iterate can be solved
from (unlike the QP backend's polytope), and no Ipopt fallback is needed. As the QP's polytope
rows, every cone and row is loosened to the current iterate's value where that violates it (the
fixed initial points of a drone that starts at d_min cannot gain the solve's 1e-6 m margin): the
program is always feasible at its iterate, and the CCP loop verifies the candidate exactly.

Variables are w = vec(z) (column-major: axis blocks of nz, the Ipopt problem's scaled free
variables) and t, in the length unit L about p0. The constant rows (the cones of the terminal
error and of the balls) are built once per m; the separation rows change every iteration.
"""

from __future__ import annotations

from collections.abc import Iterator
from functools import cache

import clarabel
import numpy as np
from scipy import sparse

from mjswarm.atomica.backend import Pattern, ShapeCache, SolverWork, Step
from mjswarm.atomica.params import FLOOR_Z
from mjswarm.atomica.problem import NP, Fixed, Subproblem
from mjswarm.atomica.qp import KEEP_SLACK, WS_ROUNDS, WS_TOL, QPShape
from mjswarm.atomica.rows import SeparationRows

SOLVED = {clarabel.SolverStatus.Solved, clarabel.SolverStatus.AlmostSolved}
MAX_ITER = 60  # interior-point iterations per solve (Ipopt's cap, ipopt.py)


@cache
def _settings() -> clarabel.DefaultSettings:
    """Clarabel's settings: silent, single-threaded, its default tolerances (1e-8)."""
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.max_iter = MAX_ITER
    s.max_threads = 1
    return s


class SOCPShape:
    """Constant cone rows of one problem shape (m, interval pattern).

    Row order of the constraint matrix: the separation and floor rows of the working set
    (non-negative cone), then the terminal cone (t, e, ε) and one cone (r, v) per velocity or
    acceleration row.
    """

    def __init__(self, m: int, pattern: Pattern) -> None:
        self.qp = QPShape(m, pattern)  # the same constant maps (snap Hessian, D, E, A_s, F_s)
        qs = self.qp
        nz, n_va = qs.nz, qs.n_va
        self.n_x = 3 * nz + 1  # w and t
        eye3 = np.eye(3)
        soc = np.zeros((5 + 4 * n_va, self.n_x))
        soc[0, -1] = -1.0  # t
        soc[1:4, : 3 * nz] = -np.kron(eye3, qs.a_last[None, :])  # e = a_last·z_d + g_goal_d
        blocks = -np.einsum("de,ri->rdei", eye3, qs.d_va).reshape(n_va, 3, 3 * nz)
        soc[5:].reshape(n_va, 4, self.n_x)[:, 1:, : 3 * nz] = blocks  # v = D_r z_d + E_r x_d
        self.a_soc = sparse.csc_matrix(soc)
        self.cones = [clarabel.SecondOrderConeT(5), *[clarabel.SecondOrderConeT(4)] * n_va]
        self.p_snap = np.kron(eye3, qs.q_snap)  # (3 nz, 3 nz) per unit of 2·scale·c_snap
        self.p_upper = sparse.csc_matrix(np.triu(np.pad(self.p_snap, ((0, 1), (0, 1)))))
        # The floor: the altitude of every control point (the curve by its hull) >= FLOOR_Z.
        self.a_floor = np.zeros((NP * m, 3 * nz))
        self.a_floor[:, 2 * nz :] = qs.layout.A


    def objective_matrix(self, weight: float) -> sparse.csc_matrix:
        """The upper triangle of weight·P_snap (padded for t) in CSC: Clarabel's P.

        The entries are weight·p of the cached pattern: the products the dense construction
        forms, in its order. If one of them is zero where p is not (an underflow), or the weight
        is not finite (0·inf), the pattern would differ, and the dense construction is used.
        """
        upper = self.p_upper
        data = weight * upper.data if np.isfinite(weight) else None
        if data is None or np.count_nonzero(data) != data.size:
            return sparse.csc_matrix(np.triu(np.pad(weight * self.p_snap, ((0, 1), (0, 1)))))
        return sparse.csc_matrix((data, upper.indices, upper.indptr), shape=upper.shape)


class SOCPSession:
    """Clarabel on one replan's subproblem: one cone program per CCP iteration."""

    def __init__(self, sub: Subproblem, shape: SOCPShape) -> None:
        self.sub, self.shape = sub, shape
        qs, fixed = shape.qp, sub.fixed
        radius = sub.ball_radii(qs.n_v, qs.n_va)
        b_soc = np.zeros(5 + 4 * qs.n_va)
        b_soc[1:4] = sub.x_init.T @ qs.f_last - fixed[Fixed.GOAL]  # terminal error offset
        b_soc[4] = fixed[Fixed.EPS]  # ε / L
        self.radius = radius  # scaled ball radii (tightened by BOUND_MARGIN)
        self.va_off = qs.e_va @ sub.x_init  # (R, 3) the fixed initial points' part of each row
        b_soc[5:].reshape(qs.n_va, 4)[:, 1:] = self.va_off
        self.b_soc = b_soc
        self.sep = SeparationRows(sub, qs.a_seg, qs.f_seg)
        self.lb_floor = (FLOOR_Z - sub.p0[2]) / sub.length - qs.layout.F @ sub.x_init[:, 2]

    def step(self, x0: np.ndarray, a_dir: np.ndarray, rhs: np.ndarray) -> Step:
        """The cone program linearised at x0 by (a_dir, rhs) (x0 picks the first working set)."""
        step = Step(iter(()), SolverWork("socp", self.sub.n_intervals))
        qs = self.shape.qp
        cur = qs.d_va @ x0.reshape(qs.nz, 3, order="F") + self.va_off  # (R, 3) v/a at x0
        # Each ball contains x0 (an iterate a solver tolerance outside a tightened ball).
        self.b_soc[5:].reshape(qs.n_va, 4)[:, 0] = np.maximum(
            self.radius, np.sqrt(np.einsum("rd,rd->r", cur, cur))
        )
        step.candidates = self._solve(x0, a_dir, rhs, step.work)
        return step

    def accepted(self, step: Step) -> None:
        """Nothing to keep: an interior-point solve starts from its own point."""

    def _solve(
        self, x0: np.ndarray, a_dir: np.ndarray, rhs: np.ndarray, work: SolverWork
    ) -> Iterator[np.ndarray]:
        """One cone program, its separation rows by constraint generation (as the QP's).

        Only the rows nearly tight at the current iterate are in the first solve; every row a
        solution violates is added and the program solved again, until a solution satisfies
        every row (then it is the optimum of the full program: it solved a relaxation). After
        WS_ROUNDS rounds the full program is solved.
        """
        shape, sub = self.shape, self.sub
        qs, fixed = shape.qp, sub.fixed
        scale = fixed[Fixed.SCALE]
        weight = 2.0 * scale * fixed[Fixed.C_SNAP]  # 2 · objective scale · c_snap
        p_mat = shape.objective_matrix(weight)
        q = np.empty(shape.n_x)
        q[:-1] = (weight * (qs.g_snap @ sub.x_init)).ravel(order="F")
        q[-1] = scale * fixed[Fixed.RHO]  # ρ / L
        # a_rows w >= lba: the separation rows, then the floor's.
        a_rows = np.concatenate((self.sep.matrix(a_dir), shape.a_floor))
        lba = np.concatenate((self.sep.bounds(a_dir, rhs), self.lb_floor))
        # Feasible at the current iterate, as the QP's polytope rows are: a row the iterate
        # violates (rows of the fixed initial points, iterates a solver tolerance short of the
        # margin) is bounded by its value there instead; the loop still verifies every row.
        val0 = a_rows @ x0
        lba = np.minimum(lba, val0)
        row_scale = sub.limits.d_min / sub.length
        keep = val0 - lba <= KEEP_SLACK * row_scale
        for rnd in range(WS_ROUNDS + 1):
            idx = np.flatnonzero(keep) if rnd < WS_ROUNDS else np.arange(lba.size)
            rows = np.zeros((idx.size, shape.n_x))
            rows[:, :-1] = -a_rows[idx]
            w = self._cone_program(p_mat, q, rows, -lba[idx], work)
            if w is None or idx.size == lba.size:
                break
            viol = lba - a_rows @ w > WS_TOL * row_scale
            if not np.any(viol & ~keep):
                break
            keep |= viol
        if w is not None:
            yield w

    def _cone_program(
        self,
        p_mat: sparse.csc_matrix,
        q: np.ndarray,
        a_sep: np.ndarray,
        b_sep: np.ndarray,
        work: SolverWork,
    ) -> np.ndarray | None:
        """Solve with linear rows ``a_sep x + s = b_sep, s >= 0``: w, or None if unsolved."""
        shape = self.shape
        a_mat = sparse.vstack((sparse.csc_matrix(a_sep), shape.a_soc), format="csc")
        b = np.concatenate((b_sep, self.b_soc))
        cones = [clarabel.NonnegativeConeT(b_sep.size), *shape.cones] if b_sep.size else shape.cones
        sol = clarabel.DefaultSolver(p_mat, q, a_mat, b, cones, _settings()).solve()
        iters = int(sol.iterations)
        work.solves += 1
        work.inner_iterations += iters
        work.inner_row_iterations += iters * a_mat.shape[0]
        work.inner_var_iterations += iters * shape.n_x
        return np.asarray(sol.x)[:-1] if sol.status in SOLVED else None


class SOCPBackend:
    """The exact subproblem (v/a balls) as a cone program, solved by Clarabel."""

    name = "socp"

    def __init__(self) -> None:
        self._cache = ShapeCache(SOCPShape)

    def open(self, sub: Subproblem) -> tuple[SOCPSession, float]:
        """A session on ``sub``; s spent building its shape."""
        shape, build = self._cache.get(sub.m, sub.iv.pattern)
        return SOCPSession(sub, shape), build

    def clear(self) -> None:
        """Forget every shape."""
        self._cache.clear()
