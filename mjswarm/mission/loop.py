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

import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from mjswarm import stop
from mjswarm.atomica.compute import resolve_profile
from mjswarm.atomica.params import ParamSet, PlannerParams
from mjswarm.curves.trajectory import Trajectory
from mjswarm.flight.control import Reference
from mjswarm.flight.disturbances import disturbances_for
from mjswarm.flight.sim import Swarm
from mjswarm.host import code_version, cpu_description, library_versions
from mjswarm.mission import monitor, planpool
from mjswarm.mission.checks import StepChecks
from mjswarm.mission.commits import CommitHook, CommitProtocol
from mjswarm.mission.detours import DetourPolicy
from mjswarm.mission.drones import DroneState
from mjswarm.mission.faults import FaultFlight
from mjswarm.mission.feed import RecordingFeed
from mjswarm.mission.gcfreeze import collector_frozen
from mjswarm.mission.result import DroneStats, MissionResult, totals
from mjswarm.mission.thresholds import (
    ARRIVAL_RADIUS,
    ARRIVAL_SPEED,
    DEADLOCK_WINDOW,
    MAX_TILT_COS,
    REFERENCE_BLOCK,
    TRACKING_ALARM,
    WALL_CHECK_STEPS,
)
from mjswarm.mission.warmup import warm_kernels
from mjswarm.review.trace import Watch
from mjswarm.scenario import Protocol, Scenario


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
    mission = Mission(scenario, drone_params, record_path, wall_limit, check_invariant, watch)
    if on_commit is not None:
        mission.on_commit = on_commit
        for i, d in enumerate(mission.drones):
            on_commit(i, 0.0, d.commit.t_start, d.commit)
    with collector_frozen():
        try:
            return mission.run()
        except Exception as err:  # noqa: BLE001 - a solver/physics exception is a failed flight
            return mission.result("error", f"{type(err).__name__}: {err}")




class Mission(CommitProtocol, StepChecks, DetourPolicy, RecordingFeed):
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
            DroneState(p, scenario.goals[i].copy(), Trajectory.hover(starts[i], 0.0, p.T))
            for i, p in enumerate(drone_params)
        ]
        self.versions = np.zeros(self.n, dtype=int)
        # s, per drone: its pending plan's publication time, else its next replan (an arrived
        # drone's is stale, which only costs a look): _events does nothing while all are later.
        self.due = np.zeros(self.n)
        self.next_due = 0.0  # s, min(due), kept by _events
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
        self._start_monitors(starts)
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

    def _start_monitors(self, starts: np.ndarray) -> None:
        """The monitors' state and buffers, from the (N, 3) m starts flown."""
        self.arrived = np.zeros(self.n, dtype=bool)  # (N,) drones that reached their goal
        self.n_arrived = 0  # drones in self.arrived (counted: no reduction per step)
        self.alarm = np.zeros(self.n, dtype=bool)  # (N,) tracking error above TRACKING_ALARM
        self.fresh = np.zeros(self.n, dtype=bool)  # (N,) this step's new arrivals
        self.fresh_alarm = np.zeros(self.n, dtype=bool)  # (N,) this step's new excursions
        self.dist = np.zeros(self.n)  # (N,) m, this step's distances to goal
        self.speed = np.zeros(self.n)  # (N,) m/s, this step's speeds
        self.err = np.zeros(self.n)  # (N,) m, this step's tracking errors
        self.health = (True, True, -1)  # this step's (finite, moving, most tilted or −1)
        self.step_limits = np.array(
            [MAX_TILT_COS, self.collision_size, ARRIVAL_RADIUS, ARRIVAL_SPEED, TRACKING_ALARM]
        )
        self.min_sep = math.inf
        self.best_dist = np.linalg.norm(starts - self.sc.goals, axis=1)
        self.last_pos = starts  # (N, 3) m, latest measured positions
        self.progress: list[tuple[float, np.ndarray]] = []

    def _start_reference(self) -> None:
        """The controller's reference buffers, sampled from the commits block by block."""
        self.ref = np.zeros((5, self.n, 3))  # position..snap of every commit now, filled in place
        # Validated once: it views self.ref, which only ever holds samples of valid trajectories.
        self.reference = Reference(*self.ref, np.zeros(self.n))
        assert np.shares_memory(self.reference.snap, self.ref), "Reference must view self.ref"
        self.ref_block = np.zeros((5, self.n, REFERENCE_BLOCK, 3))
        self.ref_origin = np.full(self.n, -(10**9), dtype=int)  # step at block index 0
        self.ref_fresh_until = -1  # every drone's block covers the steps before this one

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
            sound, sep_now, arrivals, excursions = self._monitors()
            self._observe(step, self.live, thrusts, sep_now)  # views: this step only
            self.last_pos = self.live.pos
            if self.watch is not None:
                self._watch("stepped", self.t)
            if not sound:  # a check may fire: the failure first, then arrivals
                failure = self._failure(self.live, sep_now)
                if failure is not None:
                    return self.result(*failure)
                arrivals = self._arrival_check()
            if arrivals:
                self._arrived(self.fresh)
            if self.n_arrived == self.n:
                return self.result(None, "all drones reached their goals")
            if not sound:
                excursions = self._tracking_check()
            if excursions:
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
        self._finish_recording(res, success, reason, detail)
        return res
