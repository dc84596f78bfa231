"""The recording feed of a mission in progress: trace buffers, events, plans, the live view."""

from __future__ import annotations

import logging
import time
from dataclasses import replace
from typing import Any

import numpy as np

from mjswarm.mission.drones import PendingPlan
from mjswarm.mission.result import MissionResult
from mjswarm.mission.thresholds import PLAN_POINTS
from mjswarm.review.record import write_recording
from mjswarm.review.trace import EnvironmentBuffer, EventKind, EventRecord, PlanRecord, TraceBuffer
from mjswarm.scenario import path_crossings

LOG = logging.getLogger("mjswarm.mission.loop")


class RecordingFeed:
    """What :class:`~mjswarm.mission.loop.Mission` gives its recording and its watch."""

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

    def _event(self, drone: int | None, kind: EventKind, text: str) -> None:
        if self.trace is not None:
            self.trace.add_event(EventRecord(self.t, drone, kind.value, text))

    def _record_plan(self, i: int, pend: PendingPlan, rejected: bool) -> None:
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

    def _finish_recording(
        self, res: MissionResult, success: bool, reason: str | None, detail: str
    ) -> None:
        """Write the recording (once) and tell the watch (once) of the finished mission ``res``."""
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
