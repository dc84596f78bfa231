"""The anytime convex–concave procedure: guess, linearise, solve, verify, accept, charge.

One call plans one drone once (DESIGN §5). The loop is backend-agnostic: a backend (``ipopt``,
``qp``) proposes candidates for each linearised subproblem; the loop accepts the first one that
passes independent verification with a cost no higher than the current iterate's, charges the
iteration against the budget (compute model, ``mjswarm.atomica.compute``) and stops when the budget
is spent, the cost has converged or a candidate is rejected. An iteration whose charge ends past
the budget is discarded, as if interrupted: the anytime unit is one CCP iteration.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mjswarm.atomica.backend import Backend, Session, SolverWork, Step
from mjswarm.atomica.compute import ComputeMode, ComputeProfile, resolve_profile
from mjswarm.atomica.linearise import linearise
from mjswarm.atomica.params import DEFAULT_BACKEND, PlannerLimits, PlannerParams
from mjswarm.atomica.problem import (
    ABS_TOL,
    REL_TOL,
    Fixed,
    Subproblem,
    check_inputs,
    subproblem,
    va_ok,
)
from mjswarm.atomica.registry import BACKENDS
from mjswarm.curves.trajectory import Trajectory


@dataclass(frozen=True)
class PlanResult:
    """Outcome of one replan.

    Attributes:
        trajectory: the plan on [t_s, t_s + T], m segments on the own knot grid.
        iterations_run: CCP iterations solved (including a discarded or rejected last one).
        iterations_accepted: iterations that passed verification.
        costs: cost of the guess, then of each accepted iterate (never rising).
        cpu_time: s, thread CPU time spent in this call (a measurement of the host).
        status: "converged", "max_iterations", "budget", "no_iteration_fits", "rejected",
            "at_goal" or "solver_error: ...".
        neighbours_used: neighbours that added constraints (the others were culled).
        build_time: s, thread CPU time spent compiling a new problem shape (not in cpu_time,
            not charged to the budget: the onboard computer would have it precompiled).
        iteration_times: s, thread CPU time of each CCP iteration run (linearise, solve, verify).
        backend: the backend asked for ("ipopt" or "qp").
        qp_iterations: iterations solved as QPs (the others, if any, by Ipopt).
        compute_time: s of compute charged (the compute model's; deterministic when modelled).
        iteration_charges: s charged for each CCP iteration run.
        work: what the solver did in each CCP iteration run (the compute model's input).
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
    backend: str = DEFAULT_BACKEND
    qp_iterations: int = 0
    compute_time: float = 0.0
    iteration_charges: tuple[float, ...] = ()
    work: tuple[SolverWork, ...] = ()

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
            "compute_time": float(self.compute_time),
            "iteration_charges": [float(c) for c in self.iteration_charges],
            "t_start": self.trajectory.t_start,
            "t_end": self.trajectory.t_end,
        }


class Budget:
    """The compute budget of one replan: when an iteration may start, what it is charged.

    Args:
        mode: modelled (profile charges, no clock) or measured (thread CPU time).
        profile: coefficients of the modelled charge (also reported in measured mode).
        limit: s, δ_opt · compute_scale.
        max_iterations: deterministic mode: exactly this many iterations at most, no budget.
    """

    def __init__(
        self,
        mode: ComputeMode,
        profile: ComputeProfile,
        limit: float,
        max_iterations: int | None,
    ) -> None:
        self.mode, self.profile, self.limit = mode, profile, limit
        self.max_iterations = max_iterations
        self.spent = 0.0

    def may_start(self, run: int, floor: float) -> bool:
        """True if iteration ``run`` may start; ``floor`` is a lower bound of its charge (s).

        Never a prediction from past iterations (DESIGN §5.7): only the exact lower bound, so
        a drone with budget for one iteration always tries one.
        """
        if self.max_iterations is not None:
            return run < self.max_iterations
        return self.spent + floor <= self.limit

    def floor(self, backend: str, intervals: int) -> float:
        """s, a lower bound of any iteration's charge: the profile's (0 if it cannot charge)."""
        if not self.profile.charges(backend):  # measured mode on a profile without it
            return 0.0
        return self.profile.minimum(backend, intervals)

    def charge(self, step: Step, measured: float) -> float:
        """Charge one iteration (s); returns the charge."""
        measuring = self.mode == ComputeMode.MEASURED
        cost = measured if measuring else self.profile.charge(step.work)
        self.spent += cost
        return cost

    @property
    def exceeded(self) -> bool:
        """True if the last charge ended past the budget (that iteration is discarded)."""
        return self.max_iterations is None and self.spent > self.limit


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
    backend: str = DEFAULT_BACKEND,
    compute: str = ComputeMode.MODELLED,
    profile: ComputeProfile | None = None,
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
        compute_scale: budget multiplier: the budget is δ_opt·compute_scale s of compute.
        max_iterations: deterministic mode: at most this many CCP iterations, no budget.
        backend: a name in BACKENDS (default DEFAULT_BACKEND): "ipopt" (the exact subproblem,
            the reference) or "qp" (a QP on an inscribed polytope of the v/a balls; iterates
            off the polytope get an Ipopt iteration, see PlanResult.qp_iterations).
        compute: "modelled" (charges from the profile, no clock) or "measured" (thread CPU).
        profile: the compute profile (None: the shipped default).

    Returns:
        PlanResult; at worst the guess, with the status saying why.
    """
    t_clock = time.thread_time()
    goal_v = check_inputs(
        commit, t_s, goal, neighbours, params, limits, compute_scale, max_iterations
    )
    if backend not in BACKENDS:
        raise ValueError(f"backend: expected one of {tuple(BACKENDS)}, got {backend!r}")
    if compute not in tuple(ComputeMode):
        raise ValueError(f"compute: expected one of {[c.value for c in ComputeMode]}")
    profile = profile if profile is not None else resolve_profile(None)
    profile.check(backend, compute)  # modelled: its coefficients, or a ConfigError naming it
    sub = subproblem(commit, float(t_s), goal_v, neighbours, params, limits)
    budget = Budget(ComputeMode(compute), profile, params.delta_opt * compute_scale, max_iterations)
    knots = float(t_s) + sub.h * np.arange(params.m + 1)
    log = _Log(sub.cost(sub.guess))
    if log.costs[0] <= ABS_TOL:
        return log.result(knots, sub.guess, "at_goal", sub, backend, t_clock)
    try:
        session, log.build_time = BACKENDS[backend].open(sub)
    except Exception as err:  # noqa: BLE001 - CasADi build failure is a status, not a crash
        status = f"solver_error: {type(err).__name__}: {err}"
        return log.result(knots, sub.guess, status, sub, backend, t_clock)
    current, status = _iterate(sub, session, budget, BACKENDS[backend], log)
    return log.result(knots, current, status, sub, backend, t_clock)


@dataclass
class _Log:
    """What one plan() call did: iteration counts, costs, times and charges."""

    cost0: float
    run: int = 0
    accepted: int = 0
    qp: int = 0
    build_time: float = 0.0

    def __post_init__(self) -> None:
        self.costs: list[float] = [self.cost0]
        self.times: list[float] = []
        self.charges: list[float] = []
        self.work: list[SolverWork] = []

    def result(
        self,
        knots: np.ndarray,
        ctrl: np.ndarray,
        status: str,
        sub: Subproblem,
        backend: str,
        t_clock: float,
    ) -> PlanResult:
        return PlanResult(
            Trajectory(knots, ctrl),
            self.run,
            self.accepted,
            tuple(self.costs),
            time.thread_time() - t_clock - self.build_time,
            status,
            sub.iv.slots,
            self.build_time,
            tuple(self.times),
            backend,
            self.qp,
            float(sum(self.charges)),
            tuple(self.charges),
            tuple(self.work),
        )


def _iterate(
    sub: Subproblem, session: Session, budget: Budget, backend: Backend, log: _Log
) -> tuple[np.ndarray, str]:
    """The CCP loop from the guess; returns the last accepted iterate and the status."""
    current, cost_cur = sub.guess, log.costs[0]
    floor = budget.floor(backend.name, sub.n_intervals)
    while budget.may_start(log.run, floor):
        t_iter = time.thread_time()
        a_dir, rhs = linearise(current, sub.iv, sub.limits.d_min, sub.scale)
        sub.fixed[Fixed.SCALE] = sub.length**2 / max(cost_cur, 1e-6)  # an objective of 1
        try:
            step = session.step(sub.z_of(current), a_dir, rhs)
            candidate, stalled = _first_acceptable(sub, step, cost_cur, a_dir, rhs)
        except Exception as err:  # noqa: BLE001 - solver trouble is a status, not a crash
            log.run += 1
            return current, f"solver_error: {type(err).__name__}: {err}"
        log.build_time += step.work.build_time
        log.run += 1
        log.qp += step.work.backend == "qp"
        log.times.append(time.thread_time() - t_iter - step.work.build_time)
        log.work.append(step.work)
        log.charges.append(budget.charge(step, log.times[-1]))
        if budget.exceeded:
            return current, "budget" if log.accepted else "no_iteration_fits"
        if stalled:
            return current, "converged"
        if candidate is None:
            return current, "rejected"
        session.accepted(step)
        cand, cost_new = candidate
        log.accepted += 1
        log.costs.append(cost_new)
        decrease = cost_cur - cost_new
        current, cost_cur = cand, cost_new
        if decrease <= REL_TOL * abs(cost_new) + ABS_TOL:
            return current, "converged"
    if budget.max_iterations is not None:
        return current, "max_iterations"
    return current, "budget" if log.accepted else "no_iteration_fits"


def _first_acceptable(
    sub: Subproblem, step: Step, cost_cur: float, a_dir: np.ndarray, rhs: np.ndarray
) -> tuple[tuple[np.ndarray, float] | None, bool]:
    """The first candidate that verifies with a cost no higher (or None); stalled flag.

    Stalled: a candidate whose cost rose by less than the convergence tolerance — no real
    progress is left, so the current iterate is kept and the procedure has converged.
    """
    for zsol in step.candidates:
        if not np.all(np.isfinite(zsol)):
            continue
        cand = sub.ctrl_of(zsol)
        sep_ok = sub.separated(cand, a_dir, rhs)
        cost_new = sub.cost(cand)
        if cost_new > cost_cur and cost_new <= cost_cur + ABS_TOL + REL_TOL * cost_cur:
            return None, True
        if sep_ok and cost_new <= cost_cur and va_ok(cand, sub.h, sub.limits):
            return (cand, cost_new), False
    return None, False
