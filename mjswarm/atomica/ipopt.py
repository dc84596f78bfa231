"""Ipopt backend: the convex subproblem with the exact v/a balls, through a cached CasADi nlpsol.

One ``nlpsol`` per problem shape (m, intervals per own segment of each neighbour slot), cached per
process; everything else is a parameter. Warm-started from the previous accepted solution's
multipliers, with a cold solve as the fallback (warm starts diverge at m = 7, DESIGN §5.5).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import casadi as ca
import numpy as np

from mjswarm.atomica.backend import Pattern, ShapeCache, SolverWork, Step
from mjswarm.atomica.problem import (
    N_FIXED_P,
    NP,
    SEP_MARGIN,
    SNAP_H,
    Fixed,
    N,
    Subproblem,
    interval_segments,
    layout,
)

P_PER_INTERVAL = NP * NP + 3 + NP  # R (8×8), a (3), rhs (8)


class IpoptShape:
    """One compiled problem shape: the nlpsol instances and what is needed to fill them."""

    def __init__(self, m: int, pattern: Pattern) -> None:
        self.m, self.pattern, self.slots = m, pattern, len(pattern)
        self.layout = layout(m)
        self.nz = self.layout.nz
        self.seg_of_int = interval_segments(m, pattern)
        self.n_int = self.seg_of_int.size
        self.n_va = len(self.layout.v_rows) + len(self.layout.a_rows)
        self.n_g = self.n_va + NP * self.n_int
        self.lbg = np.full(self.n_g, -np.inf)  # v/a rows: g <= 1; separation rows: g >= 0
        self.ubg = np.full(self.n_g, np.inf)
        self.ubg[: self.n_va] = 1.0
        self.lbg[self.n_va :] = 0.0
        self._solvers: dict[bool, Any] = {}
        self._problem = self._build_problem()

    def _build_problem(self) -> dict[str, Any]:
        m, nz, lay = self.m, self.nz, self.layout
        z = ca.SX.sym("z", nz, 3)
        p = ca.SX.sym("p", N_FIXED_P + P_PER_INTERVAL * self.n_int)
        goal, rho_l, eps_l = p[Fixed.GOAL], p[Fixed.RHO], p[Fixed.EPS]
        c_snap, s_v, s_a = p[Fixed.C_SNAP], p[Fixed.S_V], p[Fixed.S_A]
        x_init = ca.reshape(p[Fixed.X_INIT], 3, 3)  # rows: control points 0..2, cols: axes
        a_dm = ca.sparsify(ca.DM(lay.A))
        f_dm = ca.sparsify(ca.DM(lay.F))
        xs = a_dm @ z + f_dm @ x_init  # (8m, 3)
        segs = [xs[s * NP : (s + 1) * NP, :] for s in range(m)]
        hs = ca.DM(SNAP_H)
        energy = 0
        for s in range(m):
            energy += ca.sum1(ca.sum2(segs[s] * (hs @ segs[s])))
        e = segs[-1][N, :].T - goal
        f = p[Fixed.SCALE] * (rho_l * (ca.sqrt(ca.sumsqr(e) + eps_l**2) - eps_l) + c_snap * energy)
        g = []
        for s, k in lay.v_rows:
            g.append(s_v * ca.sumsqr(segs[s][k + 1, :] - segs[s][k, :]))
        for s, k in lay.a_rows:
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
                # The parameters' multipliers are never used: skip computing them (and the
                # gradient function they need). Same Ipopt iterates, ~8 % less time per solve.
                "calc_lam_p": False,
                "no_nlp_grad": True,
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


class IpoptSession:
    """Ipopt on one replan's subproblem; keeps the last accepted multipliers for warm starts."""

    def __init__(self, sub: Subproblem, shape: IpoptShape) -> None:
        self.sub, self.shape = sub, shape
        self.lam: tuple[np.ndarray, np.ndarray] | None = None

    def step(self, x0: np.ndarray, a_dir: np.ndarray, rhs: np.ndarray) -> Step:
        """Solutions of the subproblem at x0, lazily: warm start first (if any), then cold."""
        step = Step(iter(()), SolverWork("ipopt", self.sub.n_intervals))
        step.candidates = self._attempts(x0, a_dir, rhs, step)
        return step

    def accepted(self, step: Step) -> None:
        """Keep the accepted solution's multipliers."""
        self.lam = step.state  # type: ignore[assignment]

    def _attempts(
        self, x0: np.ndarray, a_dir: np.ndarray, rhs: np.ndarray, step: Step
    ) -> Iterator[np.ndarray]:
        sub, shape = self.sub, self.shape
        iv = sub.iv
        if iv.rmat.shape[0]:
            ivp = np.concatenate(
                (
                    np.transpose(iv.rmat, (0, 2, 1)).reshape(-1, NP * NP),  # column-major
                    a_dir,
                    (
                        (rhs + SEP_MARGIN)[:, None]
                        + np.einsum("qkd,qd->qk", iv.nb_ctrl - sub.p0, a_dir)
                    )
                    / sub.length,
                ),
                axis=1,
            )
            pvec = np.concatenate((sub.fixed, ivp.ravel()))
        else:
            pvec = sub.fixed
        lbg, ubg = shape.lbg, shape.ubg
        lam = self.lam
        n_var = 3 * shape.nz
        work = step.work
        for warm in (True, False) if lam is not None else (False,):
            kwargs: dict[str, Any] = {"x0": x0, "p": pvec, "lbg": lbg, "ubg": ubg}
            if warm and lam is not None:
                kwargs["lam_g0"], kwargs["lam_x0"] = lam
            solver = shape.solver(warm)
            sol = solver(**kwargs)
            inner = int(solver.stats().get("iter_count", 0))
            work.solves += 1
            work.inner_iterations += inner
            work.inner_row_iterations += inner * shape.n_g
            work.inner_var_iterations += inner * n_var
            step.state = (np.asarray(sol["lam_g"]).ravel(), np.asarray(sol["lam_x"]).ravel())
            yield np.asarray(sol["x"]).ravel()


def _compiled(m: int, pattern: Pattern) -> IpoptShape:
    """A shape with both solver flavours compiled (warm and cold)."""
    shape = IpoptShape(m, pattern)
    shape.solver(False)
    shape.solver(True)
    return shape


class IpoptBackend:
    """The exact subproblem (v/a balls) solved by Ipopt; the reference backend."""

    name = "ipopt"

    def __init__(self) -> None:
        self._cache = ShapeCache(_compiled)

    def shape(self, m: int, pattern: Pattern) -> tuple[IpoptShape, float]:
        """The cached shape for m and the interval pattern; s of build time (0 when cached)."""
        return self._cache.get(m, pattern)

    def open(self, sub: Subproblem) -> tuple[IpoptSession, float]:
        """A session on ``sub``; s spent compiling its shape."""
        shape, build = self.shape(sub.m, sub.iv.pattern)
        return IpoptSession(sub, shape), build

    def clear(self) -> None:
        """Forget every compiled solver."""
        self._cache.clear()
