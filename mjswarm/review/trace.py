"""Mission trace: the data a mission collects for its recording, in growable numpy buffers.

The mission loop fills a `TraceBuffer` at the recording rate (default 100 Hz, independent of the
500 Hz physics/control rate), adds one `PlanRecord` per replan and one `EventRecord` per event, and
calls `finish()` to get an immutable `MissionTrace`, which `mjswarm.review.record.write_recording`
turns into a Rerun file. Appending copies a few small arrays into preallocated chunks that grow by
doubling, so it costs microseconds inside the loop.

Conventions: positions in m in the world frame (z up), quaternions in MuJoCo order (w, x, y, z),
thrust in N per rotor, times in s of simulated time.

Use in the loop::

    buf = TraceBuffer(name, starts, goals, tasks, path_crossings(starts, goals), d_min, size)
    ...                                   # every physics step:
    if buf.due(t):
        buf.append(t, step, pos, quat, vel, thrust, ref_pos, min_separation)
    buf.add_plan(PlanRecord(...)); buf.add_event(EventRecord(t, i, "arrival", "...", step))
    write_recording(path, buf.finish(), result.to_dict())
"""

from __future__ import annotations

import math
import typing
from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from mjswarm.flight.sim import Swarm

__all__ = [
    "EnvironmentBuffer",
    "EnvironmentSeries",
    "EventKind",
    "EventRecord",
    "MissionTrace",
    "PlanRecord",
    "TraceBuffer",
    "synthetic_trace",
]

_INITIAL_CAPACITY = 1024  # samples: ~10 s at 100 Hz before the first doubling
_DUE_TOL = 1e-6  # fraction of a recording period forgiven when comparing float sim times


class EventKind(StrEnum):
    """Kinds of mission events shown in the recording's event log."""

    ARRIVAL = "arrival"
    REJECTED_PLAN = "rejected_plan"
    RESYNC = "resync"
    DETOUR = "detour"
    FAILURE = "failure"
    FAULT = "fault"  # a fault struck, ended, or took its drone out (mjswarm.mission.faults)
    INFO = "info"


@dataclass(frozen=True, eq=False)  # eq=False: holds an array; compare fields explicitly
class PlanRecord:
    """One replan of one drone, as published (or discarded) at its commit time."""

    time: float  # s, sim time at which the plan was published (its commit time)
    drone: int  # drone index 0..N-1
    points: np.ndarray  # (P, 3) m, the plan sampled from its start t_s to t_s + T
    iterations: int  # CCP iterations run
    accepted: int  # CCP iterations accepted
    cpu_time: float  # s, planner thread CPU time of this replan (host measurement)
    rejected: bool  # discarded by the commit check
    status: str  # solver / planner status text
    step: int | None = None  # physics step index of the commit; None: derived from the trace
    compute_time: float = 0.0  # s, compute charged to this replan by the compute model

    def __post_init__(self) -> None:
        if not math.isfinite(self.time):
            raise ValueError(f"PlanRecord.time: expected a finite number, got {self.time!r}")
        if int(self.drone) != self.drone or self.drone < 0:
            raise ValueError(f"PlanRecord.drone: expected an index >= 0, got {self.drone!r}")
        pts = np.asarray(self.points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 1:
            raise ValueError(f"PlanRecord.points: expected shape (P, 3), got {pts.shape}")
        object.__setattr__(self, "points", pts)


@dataclass(frozen=True)
class EventRecord:
    """One mission event: an arrival, a rejected plan, a resync, a failure (with reason), info."""

    time: float  # s, sim time of the event
    drone: int | None  # drone index, or None for swarm-level events
    kind: str  # one of EventKind's values
    text: str  # human-readable detail (e.g. the failure reason)
    step: int | None = None  # physics step index; None: derived from the trace

    def __post_init__(self) -> None:
        if not math.isfinite(self.time):
            raise ValueError(f"EventRecord.time: expected a finite number, got {self.time!r}")
        if self.kind not in EventKind._value2member_map_:
            kinds = ", ".join(k.value for k in EventKind)
            raise ValueError(f"EventRecord.kind: expected one of {kinds}, got {self.kind!r}")
        if self.drone is not None and (int(self.drone) != self.drone or self.drone < 0):
            raise ValueError(f"EventRecord.drone: expected an index >= 0 or None, got {self.drone}")


@dataclass(frozen=True, eq=False)  # eq=False: holds arrays; compare fields explicitly
class MissionTrace:
    """Everything recorded of one mission: the scene, K pose samples of N drones, plans, events."""

    name: str  # scenario / recording name
    starts: np.ndarray  # (N, 3) m
    goals: np.ndarray  # (N, 3) m
    tasks: np.ndarray  # (N,) int, base task 0..5 of each drone
    crossings: tuple[tuple[int, int, np.ndarray], ...]  # (i, j, point (2,) or (3,) m) per crossing
    d_min: float  # m, required centre-to-centre separation
    collision_size: float  # m, physical size: separation below it is contact
    rate_hz: float  # Hz, recording rate
    time: np.ndarray  # (K,) s
    step: np.ndarray  # (K,) int, physics step index
    pos: np.ndarray  # (K, N, 3) m
    quat: np.ndarray  # (K, N, 4) w, x, y, z
    vel: np.ndarray  # (K, N, 3) m/s
    thrust: np.ndarray  # (K, N, 4) N per rotor
    ref_pos: np.ndarray  # (K, N, 3) m, reference position of the committed trajectory
    min_separation: np.ndarray  # (K,) m, minimum pairwise centre distance (inf for one drone)
    plans: tuple[PlanRecord, ...]
    events: tuple[EventRecord, ...]
    environment: EnvironmentSeries | None = None  # disturbances, when the scenario has any

    @property
    def n_drones(self) -> int:
        """Number of drones N."""
        return int(self.starts.shape[0])

    @property
    def n_samples(self) -> int:
        """Number of recorded samples K."""
        return int(self.time.shape[0])


@dataclass(frozen=True, eq=False)  # eq=False: holds arrays; compare fields explicitly
class EnvironmentSeries:
    """Disturbances sampled with the trace (same rate): wind and the forces they caused."""

    effects: tuple[str, ...]  # names of the effects that were on
    time: np.ndarray  # (K,) s
    step: np.ndarray  # (K,) int, physics step index
    wind: np.ndarray  # (K, 3) m/s, world frame
    downwash: np.ndarray  # (K, N, 3) N, world frame
    force: np.ndarray  # (K, N, 3) N, total external force (downwash + drag + ground effect)


class EnvironmentBuffer:
    """Collects :class:`EnvironmentSeries` samples during the loop (list appends: µs each)."""

    def __init__(self, effects: tuple[str, ...], n: int) -> None:
        self.effects = tuple(effects)
        self.n = int(n)
        self._rows: list[tuple[float, int, np.ndarray, np.ndarray, np.ndarray]] = []

    def append(
        self, time: float, step: int, wind: np.ndarray, downwash: np.ndarray, force: np.ndarray
    ) -> None:
        """Store one sample: wind (3,) m/s, downwash (N, 3) N, force (N, 3) N (copied)."""
        self._rows.append((time, step, wind.copy(), downwash.copy(), force.copy()))

    def finish(self) -> EnvironmentSeries:
        """The samples as arrays."""
        k, n = len(self._rows), self.n
        rows = self._rows
        return EnvironmentSeries(
            effects=self.effects,
            time=np.array([r[0] for r in rows], dtype=float),
            step=np.array([r[1] for r in rows], dtype=np.int64),
            wind=np.array([r[2] for r in rows], dtype=float).reshape(k, 3),
            downwash=np.array([r[3] for r in rows], dtype=float).reshape(k, n, 3),
            force=np.array([r[4] for r in rows], dtype=float).reshape(k, n, 3),
        )


class TraceBuffer:
    """Collects mission data during the loop at the recording rate, in growable numpy chunks.

    The chunks are preallocated and grow by doubling (appending must cost a few µs: it runs inside
    the 500 Hz loop).
    """

    def __init__(
        self,
        name: str,
        starts: np.ndarray,  # (N, 3) m
        goals: np.ndarray,  # (N, 3) m
        tasks: np.ndarray,  # (N,) int base task per drone
        crossings: list[tuple[int, int, np.ndarray]],  # (i, j, point (2,) or (3,) m)
        d_min: float,  # m
        collision_size: float,  # m
        rate_hz: float = 100.0,  # Hz
        capacity: int = _INITIAL_CAPACITY,  # samples preallocated before the first doubling
    ) -> None:
        """Validate the scene and preallocate `capacity` samples for N drones."""
        starts = np.array(starts, dtype=float)
        goals = np.array(goals, dtype=float)
        if starts.ndim != 2 or starts.shape[1] != 3 or starts.shape[0] < 1:
            raise ValueError(f"starts: expected shape (N, 3) with N >= 1, got {starts.shape}")
        n = starts.shape[0]
        if goals.shape != (n, 3):
            raise ValueError(f"goals: expected shape ({n}, 3), got {goals.shape}")
        if not (np.isfinite(starts).all() and np.isfinite(goals).all()):
            raise ValueError("starts/goals: expected finite coordinates")
        tasks_arr = np.array(tasks)
        if tasks_arr.shape != (n,) or not np.issubdtype(tasks_arr.dtype, np.integer):
            raise ValueError(f"tasks: expected {n} integers, got {tasks_arr!r}")
        self._crossings = _check_crossings(crossings, n)
        scalars = (("d_min", d_min), ("collision_size", collision_size), ("rate_hz", rate_hz))
        for arg, value in scalars:
            ok = isinstance(value, int | float | np.floating) and not isinstance(value, bool)
            if not (ok and math.isfinite(value) and value > 0):
                raise ValueError(f"{arg}: expected a finite number > 0, got {value!r}")
        if isinstance(capacity, bool) or not isinstance(capacity, int) or capacity < 1:
            raise ValueError(f"capacity: expected an integer >= 1, got {capacity!r}")

        self.name = str(name)
        self._starts, self._goals, self._tasks = starts, goals, tasks_arr.astype(np.int64)
        self._d_min, self._collision_size = float(d_min), float(collision_size)
        self.rate_hz = float(rate_hz)
        self._n = n
        self._shapes = ((n, 3), (n, 4), (n, 3), (n, 4), (n, 3))  # pos, quat, vel, thrust, ref_pos
        self._k = 0  # samples stored
        self._next_tick = 0  # index of the next due sample on the grid t = tick / rate_hz
        self._last_time = -math.inf
        self._alloc(capacity)
        self._plans: list[PlanRecord] = []
        self._events: list[EventRecord] = []

    def _alloc(self, capacity: int) -> None:
        n = self._n
        self._time = np.empty(capacity)
        self._step = np.empty(capacity, dtype=np.int64)
        self._pos = np.empty((capacity, n, 3))
        self._quat = np.empty((capacity, n, 4))
        self._vel = np.empty((capacity, n, 3))
        self._thrust = np.empty((capacity, n, 4))
        self._ref = np.empty((capacity, n, 3))
        self._sep = np.empty(capacity)

    def _grow(self) -> None:
        old = (self._time, self._step, self._pos, self._quat, self._vel, self._thrust, self._ref)
        old_sep, k = self._sep, self._k
        self._alloc(2 * self._time.shape[0])
        new = (self._time, self._step, self._pos, self._quat, self._vel, self._thrust, self._ref)
        for dst, src in zip(new, old, strict=True):
            dst[:k] = src[:k]
        self._sep[:k] = old_sep[:k]

    def __len__(self) -> int:
        """Number of samples appended so far."""
        return self._k

    @property
    def capacity(self) -> int:
        """Samples the current buffers hold before the next doubling."""
        return int(self._time.shape[0])

    def due(self, time: float) -> bool:
        """True when a sample is due at this sim time (s): on the grid k / rate_hz, once each."""
        return time * self.rate_hz >= self._next_tick - _DUE_TOL

    def append(
        self,
        time: float,  # s, sim time
        step: int,  # physics step index
        pos: np.ndarray,  # (N, 3) m
        quat: np.ndarray,  # (N, 4) w, x, y, z (MuJoCo order)
        vel: np.ndarray,  # (N, 3) m/s
        thrust: np.ndarray,  # (N, 4) N per rotor
        ref_pos: np.ndarray,  # (N, 3) m
        min_separation: float,  # m
    ) -> None:
        """Store one sample (copies the arrays). Times must not decrease."""
        if time < self._last_time:
            raise ValueError(f"time: {time} s is before the previous sample at {self._last_time} s")
        k = self._k
        if k == self._time.shape[0]:
            self._grow()
        try:
            shapes = (pos.shape, quat.shape, vel.shape, thrust.shape, ref_pos.shape)
        except AttributeError:  # not arrays: slow path, convert
            pos, quat, vel, thrust, ref_pos = map(np.asarray, (pos, quat, vel, thrust, ref_pos))
            shapes = (pos.shape, quat.shape, vel.shape, thrust.shape, ref_pos.shape)
        if shapes != self._shapes:
            self._raise_shape(shapes)
        self._time[k] = time
        self._step[k] = step
        self._pos[k] = pos
        self._quat[k] = quat
        self._vel[k] = vel
        self._thrust[k] = thrust
        self._ref[k] = ref_pos
        self._sep[k] = min_separation
        self._k = k + 1
        self._last_time = time
        self._next_tick = math.floor(time * self.rate_hz + _DUE_TOL) + 1

    def _raise_shape(self, shapes: tuple[tuple[int, ...], ...]) -> None:
        names = ("pos", "quat", "vel", "thrust", "ref_pos")
        for arg, got, want in zip(names, shapes, self._shapes, strict=True):
            if got != want:
                raise ValueError(f"{arg}: expected shape {want}, got {got}")

    def add_plan(self, rec: PlanRecord) -> None:
        """Record one replan (committed or rejected)."""
        if not isinstance(rec, PlanRecord):
            raise ValueError(f"rec: expected a PlanRecord, got {type(rec).__name__}")
        if rec.drone >= self._n:
            raise ValueError(f"rec.drone: expected an index < {self._n}, got {rec.drone}")
        self._plans.append(rec)

    def add_event(self, rec: EventRecord) -> None:
        """Record one event."""
        if not isinstance(rec, EventRecord):
            raise ValueError(f"rec: expected an EventRecord, got {type(rec).__name__}")
        if rec.drone is not None and rec.drone >= self._n:
            raise ValueError(f"rec.drone: expected an index < {self._n}, got {rec.drone}")
        self._events.append(rec)

    def finish(self) -> MissionTrace:
        """Return the collected data as an immutable trace (trimmed copies; buffer stays usable)."""
        k = self._k
        return MissionTrace(
            name=self.name,
            starts=self._starts.copy(),
            goals=self._goals.copy(),
            tasks=self._tasks.copy(),
            crossings=self._crossings,
            d_min=self._d_min,
            collision_size=self._collision_size,
            rate_hz=self.rate_hz,
            time=self._time[:k].copy(),
            step=self._step[:k].copy(),
            pos=self._pos[:k].copy(),
            quat=self._quat[:k].copy(),
            vel=self._vel[:k].copy(),
            thrust=self._thrust[:k].copy(),
            ref_pos=self._ref[:k].copy(),
            min_separation=self._sep[:k].copy(),
            plans=tuple(self._plans),
            events=tuple(self._events),
        )


def _check_crossings(
    crossings: list[tuple[int, int, np.ndarray]], n: int
) -> tuple[tuple[int, int, np.ndarray], ...]:
    """Validate crossings as (i, j, point) with drone indices < n and a (2,) or (3,) point in m."""
    out = []
    for c in crossings:
        try:
            i, j, point = c
        except (TypeError, ValueError):
            raise ValueError(f"crossings: expected (i, j, point) tuples, got {c!r}") from None
        p = np.array(point, dtype=float)
        if not (0 <= int(i) < n and 0 <= int(j) < n) or p.shape not in ((2,), (3,)):
            raise ValueError(f"crossings: expected indices < {n} and a (2,)/(3,) point, got {c!r}")
        out.append((int(i), int(j), p))
    return tuple(out)


def synthetic_trace(
    n_drones: int = 4,
    duration: float = 10.0,
    rate_hz: float = 100.0,
    replan_period: float = 0.4,
    seed: int = 0,
    physics_hz: float = 500.0,
) -> MissionTrace:
    """A mission-like trace without physics, for tests and benchmarks of the recording.

    N drones on a circle of radius 4 m at 1.5 m fly to their antipodes along smoothstep profiles
    (arriving one after another), with a little attitude wobble, hover thrust, a tracking offset,
    one plan per drone every `replan_period` s (some rejected), one arrival event per drone and a
    resync. Filled through a `TraceBuffer` at physics rate, exactly as the mission does.
    """
    rng = np.random.default_rng(seed)
    ang = 2 * np.pi * np.arange(n_drones) / n_drones
    starts = np.stack([4 * np.cos(ang), 4 * np.sin(ang), np.full(n_drones, 1.5)], axis=1)
    goals = starts * np.array([-1.0, -1.0, 1.0])
    tasks = np.full(n_drones, min(n_drones - 1, 5), dtype=np.int64)
    crossings = [(i, j, np.zeros(2)) for i in range(n_drones) for j in range(i + 1, n_drones)]
    buf = TraceBuffer("synthetic", starts, goals, tasks, crossings, 0.4, 0.1, rate_hz, capacity=64)
    arrive = duration * (0.6 + 0.35 * np.arange(1, n_drones + 1) / n_drones)  # (N,) s

    def state(t: float) -> tuple[np.ndarray, np.ndarray]:
        s = np.clip(t / arrive, 0.0, 1.0)
        blend = s * s * (3 - 2 * s)  # smoothstep 0 -> 1
        pos = starts + blend[:, None] * (goals - starts)
        lift = 0.3 * np.sin(np.pi * s) * np.sin(ang + 1.0)
        pos = pos + np.stack([0 * s, 0 * s, lift], axis=1)
        dblend = 6 * s * (1 - s) / arrive
        vel = dblend[:, None] * (goals - starts)
        return pos, vel

    dt = 1.0 / physics_hz
    n_steps = int(round(duration * physics_hz))
    next_plan = np.zeros(n_drones)
    arrived = np.zeros(n_drones, dtype=bool)
    for step in range(n_steps + 1):
        t = step * dt
        if buf.due(t):
            pos, vel = state(t)
            tilt = 0.05 * np.sin(3 * t + ang)
            quat = np.stack(
                [np.cos(tilt / 2), np.sin(tilt / 2), 0 * tilt, 0 * tilt], axis=1
            )  # w, x, y, z
            thrust = np.full((n_drones, 4), 0.265 * 9.81 / 4) + 0.01 * rng.standard_normal(
                (n_drones, 4)
            )
            ref = pos + 0.01 * np.sin(5 * t + ang)[:, None]
            diff = pos[:, None] - pos[None]
            dist = np.linalg.norm(diff, axis=2) + np.diag(np.full(n_drones, np.inf))
            buf.append(t, step, pos, quat, vel, thrust, ref, float(dist.min()))
        for i in np.flatnonzero(t >= next_plan):
            ts = np.linspace(t, t + 1.5, 16)
            pts = np.stack([state(float(tt))[0][i] for tt in ts])
            iters = int(rng.integers(1, 6))
            rejected = bool(rng.random() < 0.1)
            buf.add_plan(
                PlanRecord(t, int(i), pts, iters, iters - 1, 0.02 * iters, rejected, "ok", step)
            )
            if rejected:
                buf.add_event(EventRecord(t, int(i), "rejected_plan", "conflict", step))
            next_plan[i] += replan_period
        for i in np.flatnonzero(~arrived & (t >= arrive)):
            arrived[i] = True
            buf.add_event(EventRecord(t, int(i), "arrival", f"reached goal at {t:.2f} s", step))
        if step == n_steps // 3:
            buf.add_event(EventRecord(t, 0, "resync", "tracking error 0.31 m > 0.3 m", step))
    return buf.finish()


class Watch(typing.Protocol):
    """A live view of a mission (:mod:`mjswarm.review.live`): told of the start, steps and end."""

    def started(self, trace: TraceBuffer, swarm: Swarm) -> None:
        """Before the first step: the buffer that collects the mission, the swarm flying it."""

    def stepped(self, t: float) -> None:
        """After every physics step, at sim time ``t`` (s)."""

    def finished(self, trace: MissionTrace, result: dict[str, Any]) -> None:
        """Once, with the whole trace and ``MissionResult.to_dict()``."""
