"""The detour policy of a mission in progress: drones stalled in a standoff change altitude."""

from __future__ import annotations

import numpy as np

from mjswarm.mission.thresholds import (
    ALTITUDE_BAND,
    DETOUR_END,
    DETOUR_LAYERS,
    PROGRESS_PERIOD,
    STALL_PROGRESS,
    STALL_WINDOW,
)
from mjswarm.review.trace import EventKind


class DetourPolicy:
    """Detours of :class:`~mjswarm.mission.loop.Mission`, decided on its progress samples."""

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
