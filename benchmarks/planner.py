"""CPU time of the ATOMICA planner per CCP iteration and per replan, against a naive baseline.

Scenes: the own drone mid-flight (one earlier plan spliced onto its hover commit) among moving
neighbours on their own random knot grids, all within interaction range. For every m in {2, 4, 7}
and neighbours in {0, 1, 5, 11} and every backend ("ipopt", "qp", "socp"): SCENES scenes x 2
replans in deterministic mode (up to 10 CCP iterations, i.e. to convergence); each backend replans
from its own earlier plan (a QP replan starts from a QP plan, as in a mission); same seeds, so
nearly the same neighbours (they are placed and planned around the own commit). The baseline
solves the first CCP subproblem of the first backend's replan (same linearised constraints, same
cost) with a `casadi.Opti` built from scratch per call, in raw physical units with control points
and explicit equality constraints (Ipopt defaults, max_iter 200); "ratio" is baseline / iteration.

With the QP among the backends, a line per (m, neighbours) and other backend gives its ratio to
the QP of the per-iteration medians (the exact backends' cost relative to the default, measured
in the same run).

Run: python benchmarks/planner.py [--scenes 6] [--backends ipopt,qp,socp]
Last line: {"benchmark": "planner", "rows": [...], "to_qp": [...]}. Times are thread CPU time.
"""

from __future__ import annotations

import argparse
import json
import time

import casadi as ca
import numpy as np

from mjswarm import atomica
from mjswarm.atomica.params import PlannerLimits, PlannerParams
from mjswarm.curves import bernstein
from mjswarm.curves.trajectory import DEGREE, Trajectory

LIM = PlannerLimits()
ALTITUDE = 1.5  # m, of the scenes (above the socp backend's floor, params.FLOOR_Z)
NP = DEGREE + 1


def scene(rng: np.random.Generator, n_nb: int, params: PlannerParams, backend: str = "ipopt"):
    """Own moving commit, goal and n_nb moving neighbours (all separated from the own commit).

    The own commit is planned with ``backend`` (a QP-backend replan starts from a QP plan);
    the neighbours with Ipopt, so both backends see the same neighbours.
    """
    up = np.array([0.0, 0.0, ALTITUDE])
    start = up.copy()
    goal = np.array([4.0, 0.0, 0.0]) + up
    own = Trajectory.hover(start, 0.0, 1.0)
    first = atomica.plan(own, 0.0, goal, [], params, LIM, max_iterations=3, backend=backend)
    own = own.splice(first.trajectory, 0.0)
    obstacles = [own]
    nbs = []
    box = 2.0 + 0.15 * n_nb
    while len(nbs) < n_nb:
        p0 = rng.uniform(-box, box, 3) * [1, 1, 0.3] + [1.5, 0, 0] + up
        if (
            min(
                np.linalg.norm(o.sample(np.linspace(0, 3, 30), 0)[0] - p0, axis=1).min()
                for o in obstacles
            )
            < LIM.d_min + 0.3
        ):
            continue
        pj = PlannerParams(int(rng.integers(2, 8)), float(rng.uniform(0.6, 2.0)), 0.1)
        t0 = float(rng.uniform(-0.2, 0.2))
        c = Trajectory.hover(p0, t0, 1.0)
        nb_goal = np.array([3.0, 0, 0]) - (p0 - up) + up
        res = atomica.plan(c, t0, nb_goal, obstacles, pj, LIM, max_iterations=3)
        tr = c.splice(res.trajectory, t0)
        obstacles.append(tr)
        nbs.append(tr)
    return own, goal, nbs


def naive_opti(commit, t_s, goal, nbs, params) -> tuple[float, str]:
    """First CCP subproblem with a casadi.Opti rebuilt for this call; (CPU s, Ipopt status)."""
    t0 = time.thread_time()
    m, h = params.m, params.h
    guess = atomica.guess_ctrl(commit, t_s, m, h)
    iv = atomica.linearise.intervals(nbs, t_s, m, h, guess[0, 0], LIM)
    a_dir, rhs = atomica.linearise.linearise(guess, iv, LIM.d_min)
    opti = ca.Opti()
    xs = [opti.variable(NP, 3) for _ in range(m)]
    for k in range(3):
        opti.subject_to(xs[0][k, :] == guess[0, k][None, :])
    dm = [bernstein.difference_matrix(DEGREE, r) for r in range(4)]
    for s in range(m - 1):
        for r in range(4):
            end = (dm[r] @ np.eye(NP))[-1]
            start = (dm[r] @ np.eye(NP))[0]
            opti.subject_to(ca.mtimes(end[None, :], xs[s]) == ca.mtimes(start[None, :], xs[s + 1]))
    for k in range(4, DEGREE):
        opti.subject_to(xs[-1][k, :] == xs[-1][DEGREE, :])
    for s in range(m):
        for k in range(DEGREE):
            opti.subject_to(ca.sumsqr(DEGREE / h * (xs[s][k + 1, :] - xs[s][k, :])) <= LIM.v_max**2)
        for k in range(DEGREE - 1):
            acc = (
                DEGREE * (DEGREE - 1) / h**2 * (xs[s][k + 2, :] - 2 * xs[s][k + 1, :] + xs[s][k, :])
            )
            opti.subject_to(ca.sumsqr(acc) <= LIM.a_max**2)
    for q in range(iv.rmat.shape[0]):
        own = ca.mtimes(iv.rmat[q], xs[int(iv.seg[q])]) - iv.nb_ctrl[q]
        opti.subject_to(ca.mtimes(own, a_dir[q][:, None]) >= rhs[q])
    hs = ca.DM(atomica.problem.SNAP_H)
    energy = sum(ca.sum1(ca.sum2(x * ca.mtimes(hs, x))) for x in xs)
    e = xs[-1][DEGREE, :].T - goal
    cost = LIM.rho * (ca.sqrt(ca.sumsqr(e) + LIM.eps**2) - LIM.eps)
    opti.minimize(cost + atomica.snap_weight(m) * energy)
    for s in range(m):
        opti.set_initial(xs[s], guess[s])
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "max_iter": 200})
    try:
        opti.solve()
        status = "ok"
    except RuntimeError:
        status = opti.stats()["return_status"]
    return time.thread_time() - t0, status


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=6, help="scenes per configuration")
    parser.add_argument("--backends", default="ipopt,qp,socp", help="plan() backends, a,b,...")
    args = parser.parse_args()
    backends = [b for b in args.backends.split(",") if b]
    rows = []
    ratios = []
    print(
        f"{'backend':>7} {'m':>2} {'nb':>3} {'iter ms med':>11} {'p90':>7} {'replan med':>10} "
        f"{'p90':>7} {'it/replan':>9} {'cost':>7} {'baseline':>9} {'ratio':>6}  statuses"
    )
    for m in (2, 4, 7):
        params = PlannerParams(m, 1.5, 0.1)
        for n_nb in (0, 1, 5, 11):
            base: list[float] = []
            for backend in backends:
                rng = np.random.default_rng(1000 * m + n_nb)  # same scenes for every backend
                iters, replans, counts, final, statuses = [], [], [], [], {}
                for _ in range(args.scenes):
                    own, goal, nbs = scene(rng, n_nb, params, backend)
                    t_s = params.h
                    for k in range(2):
                        kw = {"max_iterations": 10, "backend": backend}
                        res = atomica.plan(own, t_s, goal, nbs, params, LIM, **kw)
                        if res.build_time > 0:  # first use of this shape: time it again, compiled
                            res = atomica.plan(own, t_s, goal, nbs, params, LIM, **kw)
                        iters += list(res.iteration_times)
                        replans.append(res.cpu_time)
                        counts.append(res.iterations_run)
                        final.append(res.costs[-1])
                        statuses[res.status] = statuses.get(res.status, 0) + 1
                        if k == 0 and backend == backends[0]:
                            b_time, _ = naive_opti(own, t_s, goal, nbs, params)
                            base.append(b_time)
                        own = own.splice(res.trajectory, t_s)
                        t_s += params.h
                it = np.array(iters) * 1e3
                rp = np.array(replans) * 1e3
                bl = np.array(base) * 1e3
                row = {
                    "backend": backend,
                    "m": m,
                    "neighbours": n_nb,
                    "iter_ms_median": round(float(np.median(it)), 3),
                    "iter_ms_p90": round(float(np.percentile(it, 90)), 3),
                    "replan_ms_median": round(float(np.median(rp)), 3),
                    "replan_ms_p90": round(float(np.percentile(rp, 90)), 3),
                    "iterations_per_replan": round(float(np.mean(counts)), 2),
                    "final_cost_mean": round(float(np.mean(final)), 4),
                    "baseline_ms_median": round(float(np.median(bl)), 3),
                    "baseline_ratio": round(float(np.median(bl) / np.median(it)), 2),
                }
                rows.append(row)
                print(
                    f"{backend:>7} {m:>2} {n_nb:>3} {row['iter_ms_median']:>11.2f} "
                    f"{row['iter_ms_p90']:>7.2f} {row['replan_ms_median']:>10.2f} "
                    f"{row['replan_ms_p90']:>7.2f} {row['iterations_per_replan']:>9.2f} "
                    f"{row['final_cost_mean']:>7.3f} {row['baseline_ms_median']:>9.2f} "
                    f"{row['baseline_ratio']:>6.1f}  {statuses}",
                    flush=True,
                )
            med = {r["backend"]: r["iter_ms_median"] for r in rows[-len(backends) :]}
            for other in (b for b in med if b != "qp" and "qp" in med):
                ratio = {"backend": other, "m": m, "neighbours": n_nb,
                         "ratio": round(med[other] / med["qp"], 2)}  # fmt: skip
                ratios.append(ratio)
                print(f"{other + '/qp':>9} {m:>2} {n_nb:>3} {ratio['ratio']:>9.2f}", flush=True)
    print(json.dumps({"benchmark": "planner", "rows": rows, "to_qp": ratios}))


if __name__ == "__main__":
    main()
