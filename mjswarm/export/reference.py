"""The reference each drone flew: its commits, each from the time it took over from the last.

A mission tells :class:`CommitLog` of every commit it publishes (``run_mission(on_commit=...)``):
drone i's commit v+1 equals commit v up to its plan start t_s (DESIGN §6: the old commit up to
t_s spliced with the new plan), so the reference the controller tracked is commit 0 spliced with
each later commit at its t_s, in publication order. :func:`flown_reference` builds that curve
exactly (copies of the commits' segments) and :func:`active_span` finds where it moves.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mjswarm.curves.trajectory import KNOT_TOL, Trajectory

REST_TOL = 1e-9  # m, control points this close to a segment's first count as not moving


@dataclass(frozen=True)
class Commit:
    """One published commit of one drone."""

    time: float  # s, sim time of publication
    t_s: float  # s, from here on it differs from the drone's previous commit
    trajectory: Trajectory  # the commit (absolute time)


@dataclass
class CommitLog:
    """Collects every commit of a mission, per drone; pass as ``run_mission(on_commit=log)``."""

    commits: dict[int, list[Commit]] = field(default_factory=dict)  # drone -> in publish order

    def __call__(self, drone: int, time: float, t_s: float, commit: Trajectory) -> None:
        """Record drone ``drone``'s commit published at ``time`` s, new from ``t_s`` s."""
        self.commits.setdefault(int(drone), []).append(Commit(float(time), float(t_s), commit))

    @property
    def n_drones(self) -> int:
        """Drones that published at least their first commit."""
        return len(self.commits)

    def references(self) -> list[Trajectory]:
        """Per drone (in index order) the reference it flew (:func:`flown_reference`)."""
        return [flown_reference(self.commits[i]) for i in sorted(self.commits)]


def flown_reference(commits: list[Commit]) -> Trajectory:
    """The curve a drone tracked: commit 0, then each later commit from its t_s on; exact.

    Args:
        commits: one drone's commits in publication order (the first is its start hover).

    Raises:
        ValueError: no commits.
    """
    if not commits:
        raise ValueError("commits: expected at least the first commit")
    flown = commits[0].trajectory
    for c in commits[1:]:
        traj = c.trajectory
        if traj.t_end <= c.t_s + KNOT_TOL:  # nothing new after t_s: it hovers where it ends
            new = Trajectory.hover(traj.final_position, c.t_s)
        else:
            new = traj.restrict(c.t_s, traj.t_end)
        flown = flown.splice(new, c.t_s)
    return flown


def active_span(reference: Trajectory, t0: float = 0.0) -> tuple[float, float]:
    """(t0, t1) s: from ``t0`` to the end of the reference's last moving segment.

    After t1 the reference hovers at its final point (a plan ends at rest). A reference that
    never moves after t0 gives t1 = t0.
    """
    ctrl = reference.ctrl
    moving = np.any(np.abs(ctrl - ctrl[:, :1]) > REST_TOL, axis=(1, 2))
    ends = reference.knots[1:][moving]
    ends = ends[ends > t0 + KNOT_TOL]
    return float(t0), float(ends[-1]) if ends.size else float(t0)
