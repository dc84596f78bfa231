"""The per-step checks of a mission in progress: failure, arrivals, tracking, progress, wall."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from mjswarm.mission import monitor
from mjswarm.mission.thresholds import (
    ARRIVAL_RADIUS,
    ARRIVAL_SPEED,
    DEADLOCK_PROGRESS,
    DEADLOCK_WINDOW,
    PROGRESS_PERIOD,
    TRACKING_ALARM,
)
from mjswarm.review.trace import EventKind


class StepChecks:
    """The monitors of :class:`~mjswarm.mission.loop.Mission`, run after every physics step."""

    def _monitors(self) -> tuple[bool, float, int, int]:
        """This step's monitors in one compiled pass (:func:`monitor.step_monitors`).

        Fills ``dist``, ``speed``, ``err`` and ``health``; on a sound step also ``best_dist``,
        ``fresh`` (new arrivals), ``alarm`` and ``fresh_alarm`` (new excursions). Returns (sound,
        separation m, new arrivals, new excursions); a step that is not sound (a check may fire,
        a contact in the collision pass among them) has its arrivals and tracking left to
        :meth:`_arrival_check` and :meth:`_tracking_check` once no failure was found.
        """
        live = self.live
        sound, sep, arrivals, excursions, finite, moving, tilted = monitor.step_monitors(
            live.pos, live.vel, live.quat, live.omega, self.sc.goals, self.ref[0],
            self.swarm.warning_counters, self.swarm.bad_warnings, self.swarm.data.ncon,
            self.step_limits, self.best_dist, self.arrived, self.alarm, self.fresh,
            self.fresh_alarm, self.dist, self.speed, self.err,
        )  # fmt: skip
        self.health = (bool(finite), bool(moving), int(tilted))
        return bool(sound), float(sep), int(arrivals), int(excursions)

    def _failure(self, state: Any, sep_now: float) -> tuple[str, str] | None:
        """(reason, detail) if the swarm collided or crashed, else None."""
        if self.faults is not None:  # a faulty drone's contact, fall or tilt is its fault's outcome
            return self.faults.failure(self, state, sep_now)
        finite, moving, tilted = self.health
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

    def _arrival_check(self) -> int:
        """Mark drones within ARRIVAL_RADIUS of their goal and slower than ARRIVAL_SPEED.

        Uses this step's ``dist`` (N,) m and ``speed`` (N,) m/s; returns the new arrivals
        (``fresh``).
        """
        return monitor.arrivals(
            self.best_dist, self.dist, self.speed, self.arrived, ARRIVAL_RADIUS, ARRIVAL_SPEED,
            self.fresh,
        )  # fmt: skip

    def _arrived(self, fresh: np.ndarray) -> None:
        """Mark the drones ``fresh`` (N,) bool as arrived now."""
        for i in np.flatnonzero(fresh):
            self.drones[i].arrival = self.t
            self.arrived[i] = True
            self.n_arrived += 1
            self._event(int(i), EventKind.ARRIVAL, f"reached its goal at {self.t:.2f} s")

    def _tracking_check(self) -> int:
        """Count excursions of this step's tracking error ``err`` beyond TRACKING_ALARM.

        Returns the excursions that began now (``fresh_alarm``). The drone keeps planning from
        its commit: the SE(3) controller tracks commits to millimetres, so an excursion means a
        physical disturbance, and re-anchoring the commit at the measured state would void the
        separation guarantee the others rely on.
        """
        return monitor.excursions(self.err, self.alarm, TRACKING_ALARM, self.fresh_alarm)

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

    def _wall_exceeded(self) -> bool:
        return time.monotonic() - self.wall_start - self.watch_wall > self.wall_limit
