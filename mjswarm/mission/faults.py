"""Faults in flight: a scenario's ``faults:`` block acting on a mission, and what came of it.

:class:`FaultFlight` is built by the mission only when the scenario has faults (a mission without
any runs none of this). The mission calls it at five points:

1. :meth:`~FaultFlight.before_step` at the top of every step: strikes the faults whose time has
   come, ends those whose duration is over, keeps wrecks where they lie;
2. :meth:`~FaultFlight.silenced` when a drone publishes: a silent drone's plan reaches no one;
3. :meth:`~FaultFlight.observe` after every step: separation among healthy drones and from
   faulty ones;
4. :meth:`~FaultFlight.failure` on the full check path: contact, floor and tilt drone by drone —
   a faulty drone's are fault outcomes and the mission goes on, a healthy drone's end it;
5. :meth:`~FaultFlight.judge` and :meth:`~FaultFlight.outcome` when the result is built.

What each kind does (a drone is *faulty* from its fault's time on, *healthy* otherwise):

- ``rotor``: that rotor gives k × the thrust the controller commands; the controller does not
  know. The drone keeps planning from its commit (plans start from the commit, not the measured
  state), so the others keep avoiding where it should be, not where it is.
- ``silent``: from ``at`` (for ``duration`` s, or for good) nothing it publishes reaches anyone.
  A plan takes effect only when published (as after the commit check), so its plans are
  discarded unpublished and it flies its last published commit to its end and holds there,
  which the others keep in their constraints. It goes on planning; when its link returns, its
  next plan is published as usual.
- ``frozen``: its planner stops for good (a pending plan is lost); it flies its last commit to
  its end and holds there.
- ``sensor``: for ``duration`` s the controller sees its position off by ``offset`` or held at
  its value when the fault struck (``dropout``; the velocity estimate stays); the monitors see
  the truth.

A faulty drone tilted past 90° or touching the floor has fallen: its motors are cut, its planner
stopped; on the floor it is a wreck (out of the collision pass, kept at rest where it landed).
Its last commit stays in the others' constraints (they are not told).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np

from mjswarm.flight.sim import Swarm
from mjswarm.mission import monitor
from mjswarm.review.trace import EventKind
from mjswarm.scenario.faults import Fault, FaultKind, SensorMode

EVENT_TOL = 1e-9  # s, a fault due within this of a step strikes at that step
SAME_TOL = 1e-12  # m, two computations of one distance agree within this
_ENDING = (FaultKind.SILENT, FaultKind.SENSOR)  # kinds that may end before the mission does
MAX_CONTACTS = 50  # contact events with faulty drones kept in the outcome (all are counted)

EventSink = Callable[[int | None, EventKind, str], None]  # the mission's event log


class Flight(Protocol):
    """What a fault touches of a mission in progress (:class:`mjswarm.mission.loop.Mission`)."""

    t: float  # s, sim time
    drones: Sequence[Any]  # each with pending, next_plan, arrival
    due: np.ndarray  # (N,) s, next planning event per drone
    arrived: np.ndarray  # (N,) bool, out of the mission's waiting: arrived, or out by a fault
    n_arrived: int  # drones in ``arrived``
    swarm: Swarm


def _pair_distances(pos: np.ndarray) -> np.ndarray:
    """(N, N) m centre distances, inf on the diagonal."""
    d = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1)
    d[np.diag_indices(len(pos))] = math.inf
    return d


class FaultFlight:
    """The faults of one mission in progress and their outcomes.

    Args:
        faults: the scenario's faults (one per drone at most).
        swarm: the swarm flown (its ``rotor_scale`` and ``observer`` are set here).
        collision_size: m, centre distance below which two drones touch.
        max_tilt_cos: cos of the tilt beyond which a drone has fallen.
        event: the mission's event log (drone, kind, text).
    """

    def __init__(
        self,
        faults: Sequence[Fault],
        swarm: Swarm,
        collision_size: float,
        max_tilt_cos: float,
        event: EventSink,
    ) -> None:
        self.faults = tuple(faults)
        self.swarm = swarm
        self.n = swarm.n
        self.collision_size = collision_size
        self.max_tilt_cos = max_tilt_cos
        self.event = event
        self.struck = np.zeros(self.n, dtype=bool)  # (N,) faulty from the fault's time on
        self.silent = np.zeros(self.n, dtype=bool)  # (N,) messages lost now
        self.sensing = np.zeros(self.n, dtype=bool)  # (N,) sensor fault on now
        self.held = np.full((self.n, 3), math.nan)  # (N, 3) m, held estimates (dropout)
        self.wrecks: dict[int, np.ndarray] = {}  # drone → (7,) qpos where it lies
        self.fates: dict[int, tuple[str, float, str]] = {}  # drone → (outcome, time s, reason)
        self.unpublished = np.zeros(self.n, dtype=int)  # plans lost to silence
        self.touching: set[tuple[int, int]] = set()  # pairs with a faulty drone in contact now
        self.contacts: list[tuple[float, int, int]] = []  # (time s, i, j) contact events
        self.n_contacts = 0
        self.healthy_min = math.inf  # m, smallest distance between healthy drones
        self.faulty_min = math.inf  # m, smallest distance from a faulty drone to another
        starts = [(f.at, 0, f) for f in self.faults]
        ends = [(f.until, 1, f) for f in self.faults if f.kind in _ENDING and f.duration]
        self.schedule = sorted(starts + ends, key=lambda e: (e[0], e[1], e[2].drone))
        self.next_time = self.schedule[0][0] if self.schedule else math.inf

    # ------------------------------------------------------------------ every step
    def before_step(self, m: Flight) -> None:
        """Strike or end the faults due at ``m.t``; keep the wrecks where they lie."""
        if m.t + EVENT_TOL >= self.next_time:
            while self.schedule and self.schedule[0][0] <= m.t + EVENT_TOL:
                _, end, fault = self.schedule.pop(0)
                (self._end if end else self._strike)(m, fault)
            self.next_time = self.schedule[0][0] if self.schedule else math.inf
        data = self.swarm.data
        for i, qpos in self.wrecks.items():
            data.qpos[7 * i : 7 * i + 7] = qpos
            data.qvel[6 * i : 6 * i + 6] = 0.0

    def observe(self, pos: np.ndarray, sep_now: float) -> None:
        """Track healthy and faulty separation from this step's (N, 3) m positions.

        ``sep_now`` (m) is the smallest distance of all pairs; only the faulty drones' rows are
        computed unless the closest pair has a faulty drone and may hide a healthy minimum.
        """
        if sep_now >= self.collision_size and not self.swarm.data.ncon:
            self.touching.clear()  # the quiet path: nobody touches
        if not self.struck.any():
            self.healthy_min = min(self.healthy_min, sep_now)
            return
        faulty = np.flatnonzero(self.struck)
        rows = np.linalg.norm(pos[faulty, None, :] - pos[None, :, :], axis=-1)
        rows[np.arange(len(faulty)), faulty] = math.inf
        nearest = float(rows.min()) if rows.size else math.inf
        self.faulty_min = min(self.faulty_min, nearest)
        if sep_now < nearest - SAME_TOL:  # the closest pair is healthy
            self.healthy_min = min(self.healthy_min, sep_now)
        elif sep_now < self.healthy_min:
            healthy = np.flatnonzero(~self.struck)
            if len(healthy) > 1:
                self.healthy_min = min(self.healthy_min, float(_pair_distances(pos[healthy]).min()))

    # ------------------------------------------------------------------ planning
    def silenced(self, i: int) -> bool:
        """True if drone i's publication now reaches no one (it is then counted)."""
        if not self.silent[i]:
            return False
        self.unpublished[i] += 1
        return True

    # ------------------------------------------------------------------ checks
    def failure(self, m: Flight, state: Any, sep_now: float) -> tuple[str, str] | None:
        """(reason, detail) if a healthy drone collided or crashed; faulty drones' are outcomes.

        The order is the mission's: state, contacts, separation, floor, tilt.
        """
        finite, moving, _ = monitor.health(state, self.max_tilt_cos)
        if not finite:
            return "crash", "non-finite state"
        if self.swarm.flagged() or not moving:
            return "crash", "MuJoCo reported a simulation instability"
        pairs, floor = self.swarm.contacts()
        touching: set[tuple[int, int]] = set()
        for i, j in pairs:
            if not (self.struck[i] or self.struck[j]):
                return "collision", f"drones {i} and {j} touched at t={m.t:.2f} s"
            touching.add((i, j))
        if sep_now < self.collision_size:
            dist = _pair_distances(state.pos)
            for i, j in zip(*np.nonzero(np.triu(dist < self.collision_size)), strict=True):
                if not (self.struck[i] or self.struck[j]):
                    return "collision", f"separation {dist[i, j]:.3f} m below the vehicle size"
                touching.add((int(i), int(j)))
        self._touch(m.t, touching)
        for i in floor:
            if not self.struck[i]:
                return "crash", f"drone {i} hit the floor at t={m.t:.2f} s"
            if i not in self.wrecks:
                self._fell(m, i, "hit the floor")
                self._wreck(i, state.pos[i])
        q = state.quat
        cos_tilt = 1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2)
        for i in np.flatnonzero(cos_tilt < self.max_tilt_cos):
            if not self.struck[i]:
                return "crash", f"drone {i} tilted beyond 90°"
            self._fell(m, int(i), "tilted beyond 90°")
        return None

    def _touch(self, t: float, touching: set[tuple[int, int]]) -> None:
        """Count the pairs with a faulty drone that began touching now."""
        for i, j in sorted(touching - self.touching):
            self.n_contacts += 1
            if len(self.contacts) < MAX_CONTACTS:
                self.contacts.append((t, i, j))
            self.event(i if self.struck[i] else j, EventKind.FAULT, f"drones {i} and {j} touched")
        self.touching = touching

    # ------------------------------------------------------------------ fault actions
    def _strike(self, m: Flight, f: Fault) -> None:
        i = f.drone
        self.struck[i] = True
        self.event(i, EventKind.FAULT, f"struck: {f.describe()}")
        if f.kind == FaultKind.ROTOR:
            if self.swarm.rotor_scale is None:
                self.swarm.rotor_scale = np.ones((self.n, 4))
            self.swarm.rotor_scale[i, f.rotor] = f.k
        elif f.kind == FaultKind.FROZEN:
            self._stop_planner(m, i)
            self._retire(m, i, "held", "planner stopped: holds at the end of its last commit")
        elif f.kind == FaultKind.SILENT:
            self.silent[i] = True
            if f.duration is None:
                self._retire(m, i, "held", "silent for good: holds at the end of its last commit")
        elif f.kind == FaultKind.SENSOR:
            self.sensing[i] = True
            self.held[i] = math.nan
            self.swarm.observer = self._sensed

    def _end(self, m: Flight, f: Fault) -> None:
        i = f.drone
        if f.kind == FaultKind.SILENT:
            self.silent[i] = False
            self.event(i, EventKind.FAULT, "link back: its plans are published again")
        elif f.kind == FaultKind.SENSOR:
            self.sensing[i] = False
            if not self.sensing.any():
                self.swarm.observer = None
            self.event(i, EventKind.FAULT, "position estimate back")

    def _sensed(self, pos: np.ndarray, vel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The controller's view under the sensor faults on now: (N, 3) m, (N, 3) m/s."""
        out = pos.copy()
        for f in self.faults:
            i = f.drone
            if f.kind != FaultKind.SENSOR or not self.sensing[i]:
                continue
            if f.mode == SensorMode.OFFSET:
                out[i] += np.asarray(f.offset)
            else:
                if math.isnan(self.held[i, 0]):
                    self.held[i] = pos[i]
                out[i] = self.held[i]
        return out, vel

    def _stop_planner(self, m: Flight, i: int) -> None:
        d = m.drones[i]
        d.pending = None
        d.next_plan = math.inf
        m.due[i] = math.inf

    def _retire(self, m: Flight, i: int, fate: str, reason: str) -> None:
        """Drone i is no longer waited for: ``fate`` at m.t (an arrived drone keeps its arrival)."""
        if fate != "fell" and m.drones[i].arrival is not None:
            return
        self.fates[i] = (fate, m.t, reason)
        if not m.arrived[i]:
            m.arrived[i] = True
            m.n_arrived += 1

    def _fell(self, m: Flight, i: int, how: str) -> None:
        """Faulty drone i has fallen (``how``): motors cut, planner stopped, not waited for."""
        if self.fates.get(i, ("",))[0] == "fell":
            return
        scale = self.swarm.rotor_scale
        if scale is None:
            scale = self.swarm.rotor_scale = np.ones((self.n, 4))
        scale[i] = 0.0
        self._stop_planner(m, i)
        self.event(i, EventKind.FAULT, f"fell: {how} at {m.t:.2f} s; motors cut")
        self._retire(m, i, "fell", how)

    def _wreck(self, i: int, pos: np.ndarray) -> None:
        """Take fallen drone i out of the collision pass, level and at rest at ``pos`` (3,) m."""
        self.wrecks[i] = np.array([*pos, 1.0, 0.0, 0.0, 0.0])
        self.swarm.disable_contacts(i)

    # ------------------------------------------------------------------ the result
    def judge(
        self, reason: str | None, detail: str, arrivals: Sequence[float | None]
    ) -> tuple[bool, str | None, str]:
        """(success, reason, detail) under faults.

        Success: every healthy drone reached its goal with no collision or crash of a healthy
        drone, and some drone arrived. A mission that ended in deadlock or timeout with only
        faulty drones still waited for is a success; the detail says what held them.
        """
        healthy = np.flatnonzero(~self.struck)
        healthy_ok = all(arrivals[i] is not None for i in healthy)
        if reason not in (None, "deadlock", "timeout") or not healthy_ok:
            return False, reason, detail
        if all(a is None for a in arrivals):
            return False, "fault", "no drone reached its goal: " + self._fates_text()
        if all(a is not None for a in arrivals):
            return True, None, detail
        head = "healthy drones reached their goals"
        if reason is not None:
            head += f"; faulty drones still flying ({reason}: {detail})"
        return True, None, f"{head}; {self._fates_text()}"

    def _fates_text(self) -> str:
        parts = [f"drone {i} {f} at {t:.2f} s ({why})" for i, (f, t, why) in self.fates.items()]
        return "; ".join(parts) if parts else "faulty drones did not arrive"

    def outcome(self, arrivals: Sequence[float | None]) -> dict[str, Any]:
        """The ``faults`` entry of the mission result: each fault flown and what came of it."""
        flown = []
        for f in self.faults:
            i = f.drone
            entry: dict[str, Any] = {**f.to_dict(), "struck": bool(self.struck[i])}
            fate = self.fates.get(i)
            if not self.struck[i]:
                entry.update(outcome="not struck", time=None, reason="the mission ended before")
            elif arrivals[i] is not None:
                entry.update(outcome="arrived", time=arrivals[i], reason="reached its goal")
            elif fate is not None:
                entry.update(outcome=fate[0], time=fate[1], reason=fate[2])
            else:
                entry.update(outcome="flying", time=None, reason="neither arrived nor fell")
            if f.kind == FaultKind.SILENT:
                entry["unpublished"] = int(self.unpublished[i])
            flown.append(entry)
        healthy = [int(i) for i in np.flatnonzero(~self.struck)]
        times = [arrivals[i] for i in healthy if arrivals[i] is not None]
        return {
            "flown": flown,
            "healthy": healthy,
            "healthy_arrived": len(times),
            "healthy_time": max(times) if times else None,
            "healthy_min_separation": _finite(self.healthy_min),
            "faulty_min_separation": _finite(self.faulty_min),
            "faulty_contacts": self.n_contacts,
            "contacts": [{"time": t, "drones": [i, j]} for t, i, j in self.contacts],
        }


def _finite(x: float) -> float | None:
    """x, or None for inf (JSON has no infinity)."""
    return x if math.isfinite(x) else None
