"""One mission: lockstep MuJoCo physics, SE(3) control, decentralized ATOMICA replanning, commits.

The loop (DESIGN §6), at 500 Hz of sim time:

1. publish the plans whose compute latency has elapsed (the commit check of the decentralized
   protocol: a plan that conflicts with a commit published after its snapshot is discarded);
2. start the replans that are due (each drone on its own knot grid, planning from the state of its
   *committed* trajectory at the plan start t_s = first own knot ≥ t + δ_opt);
3. control every drone on its commit, step the physics once;
4. watch for contact, crash, arrival, deadlock, timeout and the wall-clock limit.

Sim time stops while a planner computes (lockstep); the cost of computing is paid in sim time as
the latency δ_opt between the start of a replan and its publication.

``run_mission`` never raises for a failed flight: a failure is a :class:`MissionResult`.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from mjswarm import atomica, stop
from mjswarm.atomica.compute import resolve_profile
from mjswarm.atomica.params import ParamSet, PlannerParams
from mjswarm.curves import separation
from mjswarm.curves.trajectory import Trajectory
from mjswarm.flight.control import Reference
from mjswarm.flight.disturbances import disturbances_for
from mjswarm.flight.sim import Swarm
from mjswarm.host import code_version, cpu_description, library_versions
from mjswarm.mission import monitor, planpool
from mjswarm.mission.faults import FaultFlight
from mjswarm.mission.gcfreeze import collector_frozen
from mjswarm.mission.result import DroneStats, MissionResult, totals
from mjswarm.mission.warmup import warm_kernels
from mjswarm.review.record import write_recording
from mjswarm.review.trace import (
    EnvironmentBuffer,
    EventKind,
    EventRecord,
    PlanRecord,
    TraceBuffer,
    Watch,
)
from mjswarm.scenario import Protocol, Scenario, path_crossings

LOG = logging.getLogger(__name__)


ARRIVAL_RADIUS = 0.1  # m, distance to goal that counts as arrived
ARRIVAL_SPEED = 0.1  # m/s, speed below which an arrival counts
DEADLOCK_WINDOW = 5.0  # s, a window with no progress by any drone still en route is a deadlock
DEADLOCK_PROGRESS = 0.05  # m, progress that counts (decrease of the best distance to goal)
PROGRESS_PERIOD = 0.25  # s, how often the progress history is sampled
STALL_WINDOW = 2.0  # s, a drone en route that gained < STALL_PROGRESS in it takes a detour
STALL_PROGRESS = 0.1  # m, progress that ends a stall (decrease of the best distance to goal)
DETOUR_LAYERS = (0.6, -0.6, 0.0)  # m, altitude offset of a detour goal, by drone index mod 3
DETOUR_END = 1.0  # m, horizontal distance to the goal below which a detour ends (or half its start)
ALTITUDE_BAND = (0.5, 3.0)  # m, detour goals stay at these altitudes
TRACKING_ALARM = 0.3  # m, tracking error counted as a resync event
MAX_TILT_COS = 0.0  # cos of the tilt beyond which the drone has crashed (90°)
REFERENCE_BLOCK = 250  # physics steps of reference sampled at once per drone (0.5 s)
PLAN_POINTS = 24  # samples of each plan kept for the recording
WALL_CHECK_STEPS = 250  # physics steps between wall-clock checks

# Told of every commit as it is published: (drone, sim time s, t_s s from which it differs from
# the drone's previous commit, the commit). The first commits (hovers) come at time 0.
CommitHook = Callable[[int, float, float, Trajectory], None]


@dataclass
class _Pending:
    """A plan computed and waiting for its publication time."""

    publish: float  # s, sim time of publication (start of replan + δ_opt)
    t_s: float  # s, start of the new plan on the own knot grid
    commit: Trajectory  # old commit up to t_s spliced with the new plan
    changed: bool  # False if the plan is the guess (nothing accepted): commit unchanged
    snapshot: np.ndarray  # (N,) int, commit versions seen when planning
    result: atomica.PlanResult


@dataclass
class _Drone:
    """Mutable per-drone state of a mission in progress."""

    params: PlannerParams
    goal: np.ndarray  # (3,) m
    commit: Trajectory
    next_plan: float = 0.0  # s, sim time of the next replan
    pending: _Pending | None = None
    arrival: float | None = None
    replans: int = 0
    rejected: int = 0
    iterations: int = 0
    accepted: int = 0
    starvation: int = 0
    resyncs: int = 0
    cpu: float = 0.0
    compute: float = 0.0  # s charged by the compute model
    detour: np.ndarray | None = None  # (3,) m, goal of a detour in progress (None: none)
    detour_end: float = 0.0  # m, horizontal distance to the goal at which the detour ends
    detours: int = 0


def run_mission(
    scenario: Scenario,
    params: ParamSet | PlannerParams | None = None,
    seed: int | None = None,
    *,
    record_path: str | Path | None = None,
    wall_limit: float | None = None,
    check_invariant: bool = False,
    watch: Watch | None = None,
    on_commit: CommitHook | None = None,
) -> MissionResult:
    """Fly one mission and return its outcome; never raises for a failed flight.

    Args:
        scenario: what to fly (starts, goals, limits, options).
        params: θ for every drone or per base task; overrides the scenario's (None: scenario's).
        seed: overrides ``scenario.sim.seed`` (start jitter); None keeps it.
        record_path: write a Rerun recording there (None: no recording).
        wall_limit: s of wall clock; overrides ``scenario.sim.wall_limit``.
        check_invariant: check after every commit that all pairs of commits keep d_min for all t
            (sampled every 5 ms); violations are counted in the result.
        watch: a live view (:mod:`mjswarm.review.live`) shown the mission as it flies; it only
        reads,
            and its time is not counted against the wall limit, so the result is the same.
        on_commit: told of every commit published (:data:`CommitHook`): the references the
            drones flew (:mod:`mjswarm.export.reference`); it only reads, the result is the same.

    Raises:
        ConfigError: bad input (e.g. a per-task parameter set without a drone's task).
    """
    if seed is not None:
        scenario = scenario.with_options(seed=int(seed))
    drone_params = scenario.resolve_params(params)
    mission = _Mission(scenario, drone_params, record_path, wall_limit, check_invariant, watch)
    if on_commit is not None:
        mission.on_commit = on_commit
        for i, d in enumerate(mission.drones):
            on_commit(i, 0.0, d.commit.t_start, d.commit)
    with collector_frozen():
        try:
            return mission.run()
        except Exception as err:  # noqa: BLE001 - a solver/physics exception is a failed flight
            return mission.result("error", f"{type(err).__name__}: {err}")


class _Mission:
    """A mission in progress: the swarm, each drone's commit and planner state, the monitors."""

    def __init__(
        self,
        scenario: Scenario,
        drone_params: list[PlannerParams],
        record_path: str | Path | None,
        wall_limit: float | None,
        check_invariant: bool,
        watch: Watch | None = None,
    ) -> None:
        self.sc = scenario
        self.limits = scenario.limits
        self.sep_scale = None if self.limits.vertical_ratio == 1.0 else self.limits.separation_scale
        self.n = scenario.n_drones
        self.tasks = scenario.tasks()
        starts = scenario.initial_positions()
        self.swarm = Swarm(starts, motor_lag=scenario.sim.motor_lag)
        self.dt = self.swarm.dt
        sw = self.swarm
        self.env = disturbances_for(
            scenario.environment, self.n, sw.vehicle, sw.dt, scenario.sim.seed
        )
        sw.disturbances = self.env  # None: the undisturbed physics
        self.link = None if self.env is None else self.env.commit_link
        self.drones = [
            _Drone(p, scenario.goals[i].copy(), Trajectory.hover(starts[i], 0.0, p.T))
            for i, p in enumerate(drone_params)
        ]
        self.versions = np.zeros(self.n, dtype=int)
        # s, per drone: its pending plan's publication time, else its next replan (an arrived
        # drone's is stale, which only costs a look): _events does nothing while all are later.
        self.due = np.zeros(self.n)
        self.next_due = 0.0  # s, min(due), kept by _events
        self.arrived = np.zeros(self.n, dtype=bool)  # (N,) drones that reached their goal
        self.n_arrived = 0  # drones in self.arrived (counted: no reduction per step)
        self.alarm = np.zeros(self.n, dtype=bool)  # (N,) tracking error above TRACKING_ALARM
        self.fresh = np.zeros(self.n, dtype=bool)  # (N,) this step's new arrivals
        self.fresh_alarm = np.zeros(self.n, dtype=bool)  # (N,) this step's new excursions
        self.err = np.zeros(self.n)  # (N,) m, this step's tracking errors (the quiet path's)
        self.profile = resolve_profile(scenario.sim.compute_profile)
        self.profile.check(scenario.sim.planner, scenario.sim.compute)  # before anything flies
        self.plan_options = {
            "compute_scale": scenario.sim.compute_scale,
            "max_iterations": scenario.sim.deterministic_iterations,
            "backend": scenario.sim.planner,
            "compute": scenario.sim.compute,
            "profile": self.profile,
        }
        parallel = scenario.sim.protocol == Protocol.DECENTRALIZED
        self.pool = planpool.pool(scenario.sim.workers) if parallel else None
        self.commit_log = [[d.commit] for d in self.drones]  # [j][v]: version v of j's commit
        self.timeout = scenario.timeout(drone_params)
        self.wall_limit = scenario.sim.wall_limit if wall_limit is None else float(wall_limit)
        self.check_invariant = check_invariant
        self.invariant_violations = 0
        self.collision_size = 2.0 * float(self.swarm.vehicle.collision_half_size[0])
        self.live = self.swarm.live_state  # views of the physics state: read, never kept
        self.step_limits = np.array(
            [MAX_TILT_COS, self.collision_size, ARRIVAL_RADIUS, ARRIVAL_SPEED, TRACKING_ALARM]
        )
        self.min_sep = math.inf
        self.best_dist = np.linalg.norm(starts - scenario.goals, axis=1)
        self.last_pos = starts  # (N, 3) m, latest measured positions
        self.progress: list[tuple[float, np.ndarray]] = []
        self.record_path = Path(record_path) if record_path is not None else None
        self.watch = watch
        self.watch_wall = 0.0  # s of wall clock spent in the watch (not held against the limit)
        self.on_commit: CommitHook | None = None  # told of every commit (run_mission's)
        self._start_trace(starts)
        self.faults = None  # the faults in flight; None (no fault) runs none of their code
        if scenario.faults:
            faults = (scenario.faults, self.swarm, self.collision_size, MAX_TILT_COS, self._event)
            self.faults = FaultFlight(*faults)
        self._start_reference()
        self.last: tuple[int, Any, np.ndarray, float] | None = None  # latest observation
        self.last_recorded = -1  # step of the latest recorded sample
        warm_kernels()  # before the clocks: no replan or step pays for loading a kernel
        self.wall_start = time.monotonic()
        self.t = 0.0

    def _start_reference(self) -> None:
        """The controller's reference buffers, sampled from the commits block by block."""
        self.ref = np.zeros((5, self.n, 3))  # position..snap of every commit now, filled in place
        # Validated once: it views self.ref, which only ever holds samples of valid trajectories.
        self.reference = Reference(*self.ref, np.zeros(self.n))
        assert np.shares_memory(self.reference.snap, self.ref), "Reference must view self.ref"
        self.ref_block = np.zeros((5, self.n, REFERENCE_BLOCK, 3))
        self.ref_origin = np.full(self.n, -(10**9), dtype=int)  # step at block index 0
        self.ref_fresh_until = -1  # every drone's block covers the steps before this one

    def _start_trace(self, starts: np.ndarray) -> None:
        """The buffers of the recording or the watch, from the (N, 3) m starts flown (or None)."""
        sc = self.sc
        self.trace: TraceBuffer | None = None
        self.env_trace: EnvironmentBuffer | None = None
        if self.record_path is None and self.watch is None:
            return
        crossings = path_crossings(sc.starts, sc.goals)
        scene = (sc.name, starts, sc.goals, self.tasks, crossings, self.limits.d_min)
        self.trace = TraceBuffer(*scene, self.collision_size, sc.recording.rate_hz)
        if self.env is not None:
            self.env_trace = EnvironmentBuffer(tuple(sc.environment.effects()), self.n)

    # ------------------------------------------------------------------ main loop
    def run(self) -> MissionResult:
        """Step until every drone arrived or a failure ends the mission."""
        step = 0
        self._reference(step)
        state = self.swarm.state()
        sep0 = monitor.distances(state.pos, state.vel, self.sc.goals, self.ref[0])[0]
        self._observe(step, state, self.swarm.last_thrusts, sep0)
        if self.watch is not None:
            self._watch("started", self.trace, self.swarm)
        while True:
            self.t = step * self.dt
            if self.faults is not None:
                self.faults.before_step(self)
            self._events()
            self._reference(step)
            thrusts = self.swarm.step(self.reference)
            step += 1
            self.t = step * self.dt
            quiet, sep_now, arrivals, excursions = self._quiet_step()
            if quiet:  # the same work as below, in one compiled pass (see _quiet_step)
                self._observe(step, self.live, thrusts, sep_now)  # views: this step only
                self.last_pos = self.live.pos
                if arrivals:
                    self._arrived(self.fresh)
            else:  # something may have failed, or a watch looks on: every check, in order
                state = self.swarm.state()
                sep_now, dist, speed, err = monitor.distances(
                    state.pos, state.vel, self.sc.goals, self.ref[0]
                )
                self._observe(step, state, thrusts, sep_now)
                if self.watch is not None:
                    self._watch("stepped", self.t)
                failure = self._failure(state, sep_now)
                if failure is not None:
                    return self.result(*failure)
                self._arrivals(state, dist, speed)
            if self.n_arrived == self.n:
                return self.result(None, "all drones reached their goals")
            if not quiet:
                self._tracking(err)
            elif excursions:
                self._excursions(self.fresh_alarm, self.err)
            if self._sample_progress():
                self._standoffs()
                if self._deadlocked():
                    return self.result("deadlock", f"no progress in {DEADLOCK_WINDOW:g} s")
            if self.t >= self.timeout:
                return self.result("timeout", f"not all drones arrived by {self.timeout:.1f} s")
            if step % WALL_CHECK_STEPS == 0:
                stop.check()  # a stop request ends the flight here: no result, nothing stored
                if self._wall_exceeded():
                    return self.result("wall_limit", f"wall clock exceeded {self.wall_limit:g} s")

    def _quiet_step(self) -> tuple[bool, float, int, int]:
        """This step's monitors in one compiled pass, if no failure check fires and none looks on.

        What distances, _failure and the kernels of _arrivals and _tracking do on a sound step,
        with the same values (:func:`monitor.step_checks`): ``best_dist``, ``fresh`` (new
        arrivals), ``alarm``, ``fresh_alarm`` (new excursions) and ``err`` in place; returns
        (True, separation m, new arrivals, new excursions). (False, ...) if a check may fire
        (a contact in the collision pass among them) or a watch looks on: nothing has changed.
        """
        if self.watch is not None or self.swarm.data.ncon:
            return False, math.nan, 0, 0
        live = self.live
        return monitor.step_checks(
            live.pos, live.vel, live.quat, live.omega, self.sc.goals, self.ref[0],
            self.swarm.warning_counters, self.swarm.bad_warnings, self.step_limits,
            self.best_dist, self.arrived, self.alarm, self.fresh, self.fresh_alarm, self.err,
        )  # fmt: skip

    def _observe(self, step: int, state: Any, thrusts: np.ndarray, sep_now: float) -> None:
        """Track the minimum separation (this step's: ``sep_now`` m) and feed the recording."""
        self.min_sep = min(self.min_sep, sep_now)
        if self.faults is not None:
            self.faults.observe(state.pos, sep_now)
        self.last = (step, state, thrusts, sep_now)
        if self.trace is not None and self.trace.due(step * self.dt):
            self._append(*self.last)

    def _append(self, step: int, state: Any, thrusts: np.ndarray, sep_now: float) -> None:
        assert self.trace is not None
        self.trace.append(
            step * self.dt, step, state.pos, state.quat, state.vel, thrusts, self.ref[0], sep_now
        )
        self.last_recorded = step
        if self.env_trace is not None and self.env is not None:
            self.env_trace.append(
                step * self.dt, step, self.env.wind, self.env.downwash, self.env.force
            )

    # ------------------------------------------------------------------ planning
    def _events(self) -> None:
        """Publish due plans (in drone order), then start due replans (in drone order).

        With a plan pool (``simulation.workers`` > 1, decentralized protocol) the replans due
        now are planned in parallel: they read only commits published before now, so each has
        the result it has in the serial loop.
        """
        eps = 0.5 * self.dt
        if self.next_due > self.t + eps:
            return
        try:
            self._due_events(eps)
        finally:
            self.next_due = float(self.due.min())  # due only changes in here

    def _due_events(self, eps: float) -> None:
        """_events' work when something is due (``eps``: half a step, s)."""
        for i, d in enumerate(self.drones):
            if d.pending is not None and d.pending.publish <= self.t + eps:
                self._publish(i)
        due = [
            i
            for i, d in enumerate(self.drones)
            if d.pending is None and d.arrival is None and d.next_plan <= self.t + eps
        ]
        if self.pool is not None and len(due) > 1:
            requests = [self._request(i) for i in due]
            results = self.pool.plan([r for r, _ in requests])
            for i, (request, snapshot), res in zip(due, requests, results, strict=True):
                self._planned(i, request.t_s, snapshot, res)
            return
        for i in due:
            request, snapshot = self._request(i)
            self._planned(i, request.t_s, snapshot, planpool.solve(request))
            stop.check()
            if self._wall_exceeded():
                return

    def _request(self, i: int) -> tuple[planpool.PlanRequest, np.ndarray]:
        """Drone i's replan from its commit at its next knot ≥ t + δ_opt, and its snapshot."""
        d = self.drones[i]
        p = d.params
        t_s = math.ceil((self.t + p.delta_opt) / p.h - 1e-9) * p.h
        sequential = self.sc.sim.protocol == Protocol.SEQUENTIAL
        neighbours = [
            (o.pending.commit if sequential and o.pending is not None else o.commit)
            for j, o in enumerate(self.drones)
            if j != i
        ]
        snapshot = self.versions.copy()
        if self.link is not None:  # what this drone has received of the others' commits
            snapshot = self.link.view(i, self.t)
            neighbours = [self.commit_log[j][v] for j, v in enumerate(snapshot) if j != i]
        request = planpool.PlanRequest(
            d.commit,
            t_s,
            d.goal if d.detour is None else d.detour,
            neighbours,
            p,
            self.limits,
            self.plan_options,
        )
        return request, snapshot

    def _planned(self, i: int, t_s: float, snapshot: np.ndarray, res: atomica.PlanResult) -> None:
        """Drone i planned ``res`` (from t_s, seeing ``snapshot``): publish it after δ_opt."""
        d = self.drones[i]
        d.replans += 1
        d.iterations += res.iterations_run
        d.accepted += res.iterations_accepted
        d.cpu += res.cpu_time
        d.compute += res.compute_time
        changed = res.iterations_accepted > 0
        if not changed:
            d.starvation += 1
        commit = d.commit.splice(res.trajectory, t_s) if changed else d.commit
        d.pending = _Pending(self.t + d.params.delta_opt, t_s, commit, changed, snapshot, res)
        self.due[i] = d.pending.publish

    def _publish(self, i: int) -> None:
        """Commit drone i's pending plan unless it conflicts with a newer commit of another."""
        d = self.drones[i]
        pend = d.pending
        assert pend is not None
        d.pending = None
        if self.faults is not None and self.faults.silenced(i):
            d.next_plan = self.due[i] = pend.t_s  # lost on the way: keeps its commit
            return
        rejected = False
        if pend.changed and self.sc.sim.protocol == Protocol.DECENTRALIZED:
            changed = np.flatnonzero(self.versions != pend.snapshot)
            newer = [self.drones[j].commit for j in changed if j != i]
            rejected = not separation.hull_separated_from(
                pend.commit, newer, pend.t_s, self.limits.d_min, scale=self.sep_scale
            )
        self._record_plan(i, pend, rejected)
        if rejected:
            d.rejected += 1
            d.next_plan = self.due[i] = self.t
            self._event(i, EventKind.REJECTED_PLAN, "plan conflicts with a newer commit")
            return
        d.next_plan = self.due[i] = pend.t_s
        if pend.changed:
            d.commit = pend.commit.drop_before(self.t - 1.0)
            self.versions[i] += 1
            if self.link is not None:
                self.commit_log[i].append(d.commit)
                self.link.publish(i, int(self.versions[i]), self.t)
            self.ref_origin[i] = -(10**9)
            self.ref_fresh_until = -1
            if self.check_invariant:
                self._check_invariant(i)
            if self.on_commit is not None:
                self.on_commit(i, self.t, pend.t_s, d.commit)

    def _check_invariant(self, i: int) -> None:
        """Count commit pairs (i, j) closer than d_min at any sampled t ≥ now."""
        tol = 1e-6
        for j, o in enumerate(self.drones):
            if j != i:
                sep = separation.sampled_separation(
                    self.drones[i].commit, o.commit, self.t, scale=self.sep_scale
                )
                if sep < self.limits.d_min - tol:
                    self.invariant_violations += 1

    # ------------------------------------------------------------------ reference
    def _reference(self, step: int) -> None:
        """Fill self.ref (5, N, 3) with each commit's position..snap at this step."""
        idx = step - self.ref_origin
        if step >= self.ref_fresh_until:  # some block may be stale (replaced or used up)
            stale = np.flatnonzero((idx < 0) | (idx >= REFERENCE_BLOCK))
            if stale.size:
                times = (step + np.arange(REFERENCE_BLOCK)) * self.dt
                for i in stale:
                    self.ref_block[:, i] = self.drones[i].commit.sample(times, 4)
                self.ref_origin[stale] = step
                idx = step - self.ref_origin
            self.ref_fresh_until = int(self.ref_origin.min()) + REFERENCE_BLOCK
        monitor.take_reference(self.ref_block, idx, self.ref)

    # ------------------------------------------------------------------ monitors
    def _failure(self, state: Any, sep_now: float) -> tuple[str, str] | None:
        """(reason, detail) if the swarm collided or crashed, else None."""
        if self.faults is not None:  # a faulty drone's contact, fall or tilt is its fault's outcome
            return self.faults.failure(self, state, sep_now)
        finite, moving, tilted = monitor.health(state, MAX_TILT_COS)
        if not finite:
            return "crash", "non-finite state"
        if self.swarm.flagged() or not moving:  # Swarm.warnings() for this state
            return "crash", "MuJoCo reported a simulation instability"
        pairs, floor = self.swarm.contacts()
        if pairs:
            i, j = pairs[0]
            return "collision", f"drones {i} and {j} touched at t={self.t:.2f} s"
        if sep_now < self.collision_size:
            return "collision", f"separation {sep_now:.3f} m below the vehicle size"
        if floor:
            return "crash", f"drone {floor[0]} hit the floor at t={self.t:.2f} s"
        if tilted >= 0:
            return "crash", f"drone {tilted} tilted beyond 90°"
        return None

    def _arrivals(self, state: Any, dist: np.ndarray, speed: np.ndarray) -> None:
        """Mark drones within ARRIVAL_RADIUS of their goal and slower than ARRIVAL_SPEED.

        ``dist`` (N,) m and ``speed`` (N,) m/s are this step's (:func:`monitor.distances`).
        """
        self.last_pos = state.pos
        if monitor.arrivals(
            self.best_dist, dist, speed, self.arrived, ARRIVAL_RADIUS, ARRIVAL_SPEED, self.fresh
        ):
            self._arrived(self.fresh)

    def _arrived(self, fresh: np.ndarray) -> None:
        """Mark the drones ``fresh`` (N,) bool as arrived now."""
        for i in np.flatnonzero(fresh):
            self.drones[i].arrival = self.t
            self.arrived[i] = True
            self.n_arrived += 1
            self._event(int(i), EventKind.ARRIVAL, f"reached its goal at {self.t:.2f} s")

    def _tracking(self, err: np.ndarray) -> None:
        """Count excursions of the tracking error ``err`` (N,) m beyond TRACKING_ALARM (events).

        The drone keeps planning from its commit: the SE(3) controller tracks commits to
        millimetres, so an excursion means a physical disturbance, and re-anchoring the commit at
        the measured state would void the separation guarantee the others rely on.
        """
        if monitor.excursions(err, self.alarm, TRACKING_ALARM, self.fresh_alarm):
            self._excursions(self.fresh_alarm, err)

    def _excursions(self, fresh: np.ndarray, err: np.ndarray) -> None:
        """Count the excursions that began now (``fresh`` (N,) bool; errors ``err`` (N,) m)."""
        for i in np.flatnonzero(fresh):
            self.drones[i].resyncs += 1
            self._event(int(i), EventKind.RESYNC, f"tracking error {err[i]:.2f} m")

    def _sample_progress(self) -> bool:
        """Every PROGRESS_PERIOD, append the best distances to the progress window; True if so."""
        if self.progress and self.t - self.progress[-1][0] < PROGRESS_PERIOD - 1e-9:
            return False
        self.progress.append((self.t, self.best_dist.copy()))
        while self.progress and self.t - self.progress[0][0] > DEADLOCK_WINDOW + 1e-9:
            self.progress.pop(0)
        return True

    def _deadlocked(self) -> bool:
        """True if no drone still en route gained DEADLOCK_PROGRESS within DEADLOCK_WINDOW."""
        t_old, old = self.progress[0]
        if self.t - t_old < DEADLOCK_WINDOW - PROGRESS_PERIOD:
            return False
        en_route = ~self.arrived
        gained = old - self.best_dist
        return bool(np.all(gained[en_route] < DEADLOCK_PROGRESS))

    def _standoffs(self) -> None:
        """Detour drones stalled in a standoff to another altitude layer; end detours past it.

        A drone en route that gained less than STALL_PROGRESS in STALL_WINDOW (its own progress,
        decentralized) plans towards its goal shifted by DETOUR_LAYERS[i mod 3] in altitude until
        it is within DETOUR_END (or half the distance at the detour's start) of the goal
        horizontally. Layers 0.6 m apart let drones of a many-way standoff pass over each other,
        which the sidestep tilt alone does not untangle. Only the cost changes: separation stays
        guaranteed by the commit invariant.
        """
        horizontal = np.linalg.norm((self.sc.goals - self.last_pos)[:, :2], axis=1)
        for i, d in enumerate(self.drones):
            if d.detour is not None and horizontal[i] < d.detour_end:
                d.detour = None
                self._event(i, EventKind.DETOUR, "detour ended")
        t_old, old = next(
            ((t, b) for t, b in self.progress if self.t - t <= STALL_WINDOW + 1e-9),
            self.progress[-1],
        )
        if self.n < 2 or self.t - t_old < STALL_WINDOW - PROGRESS_PERIOD:
            return
        for i in np.flatnonzero(old - self.best_dist < STALL_PROGRESS):
            d = self.drones[i]
            if self.arrived[i] or d.detour is not None or horizontal[i] < DETOUR_END:
                continue
            layer = DETOUR_LAYERS[i % len(DETOUR_LAYERS)]
            if layer == 0.0:
                continue
            d.detour = d.goal.copy()
            d.detour[2] = np.clip(d.goal[2] + layer, *ALTITUDE_BAND)
            d.detour_end = max(DETOUR_END, 0.5 * horizontal[i])
            d.detours += 1
            self._event(int(i), EventKind.DETOUR, f"stalled: detour at {layer:+.1f} m")

    def _wall_exceeded(self) -> bool:
        return time.monotonic() - self.wall_start - self.watch_wall > self.wall_limit

    def _watch(self, method: str, *args: Any) -> None:
        """Call the watch; one that fails is dropped with a warning (the flight goes on)."""
        t0 = time.monotonic()
        try:
            getattr(self.watch, method)(*args)
        except Exception as err:  # noqa: BLE001 - a broken live view must not end the flight
            LOG.warning("the live view stopped: %s: %s", type(err).__name__, err)
            self.watch = None
        finally:
            self.watch_wall += time.monotonic() - t0

    # ------------------------------------------------------------------ output
    def _event(self, drone: int | None, kind: EventKind, text: str) -> None:
        if self.trace is not None:
            self.trace.add_event(EventRecord(self.t, drone, kind.value, text))

    def _record_plan(self, i: int, pend: _Pending, rejected: bool) -> None:
        if self.trace is None:
            return
        res = pend.result
        t = np.linspace(pend.t_s, pend.t_s + self.drones[i].params.T, PLAN_POINTS)
        self.trace.add_plan(
            PlanRecord(
                time=self.t,
                drone=i,
                points=res.trajectory.sample(t, 0)[0],
                iterations=res.iterations_run,
                accepted=res.iterations_accepted,
                cpu_time=res.cpu_time,
                rejected=rejected,
                status=res.status,
                compute_time=res.compute_time,
            )
        )

    def result(self, reason: str | None, detail: str) -> MissionResult:
        """Build the MissionResult (success iff reason is None); write the recording if asked."""
        ds = self.drones
        arrivals = tuple(d.arrival for d in ds)
        success = reason is None
        if self.faults is not None:
            success, reason, detail = self.faults.judge(reason, detail, arrivals)
        stats = tuple(
            DroneStats(
                task=int(self.tasks[i]),
                params=d.params.as_dict(),
                arrival_time=d.arrival,
                replans=d.replans,
                rejected_plans=d.rejected,
                ccp_iterations=d.iterations,
                accepted_iterations=d.accepted,
                starvation=d.starvation,
                resyncs=d.resyncs,
                detours=d.detours,
                compute_time=d.compute,
                cpu_time=d.cpu,
            )
            for i, d in enumerate(ds)
        )
        res = MissionResult(
            scenario=self.sc.name,
            n_drones=self.n,
            seed=self.sc.sim.seed,
            planner=self.sc.sim.planner,
            compute=self.sc.sim.compute.value,
            compute_profile=self.profile.name,
            success=success,
            reason=reason,
            detail=detail,
            mission_time=max(a for a in arrivals if a is not None) if success else None,
            arrival_times=arrivals,
            min_separation=self.min_sep,
            sim_time=self.t,
            wall_time=time.monotonic() - self.wall_start,
            **totals(stats),
            invariant_violations=self.invariant_violations,
            drones=stats,
            faults=None if self.faults is None else self.faults.outcome(arrivals),
            environment=None if self.env is None else self.env.resolved(),
            host=cpu_description(),
            libraries=library_versions(),
            code=code_version(),
        )
        if self.trace is not None and (self.record_path is not None or self.watch is not None):
            if self.last is not None and self.last[0] != self.last_recorded:
                self._append(*self.last)  # the final state, off the recording grid
            if not success:
                self._event(None, EventKind.FAILURE, f"{reason}: {detail}")
            trace = self.trace.finish()
            if self.env_trace is not None:
                trace = replace(trace, environment=self.env_trace.finish())
            if self.record_path is not None:
                try:
                    write_recording(self.record_path, trace, res.to_dict())
                except Exception as err:  # noqa: BLE001 - the flight's result outlives its file
                    LOG.warning("could not write the recording %s: %s", self.record_path, err)
                self.record_path = None  # written or failed: once
            if self.watch is not None:
                self._watch("finished", trace, res.to_dict())
                self.watch = None  # once
        return res
