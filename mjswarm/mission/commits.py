"""The commit protocol of a mission in progress: replans due, their requests, publication.

Each drone replans at its own knots from its committed trajectory (DESIGN §6); a plan is
published δ_opt after its start, unless (decentralized protocol) it conflicts with a commit
published after the planner's snapshot: then it is discarded and the drone keeps its commit.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from mjswarm import atomica, stop
from mjswarm.curves import separation
from mjswarm.curves.trajectory import Trajectory
from mjswarm.mission import planpool
from mjswarm.mission.drones import PendingPlan
from mjswarm.review.trace import EventKind
from mjswarm.scenario import Protocol

# Told of every commit as it is published: (drone, sim time s, t_s s from which it differs from
# the drone's previous commit, the commit). The first commits (hovers) come at time 0.
CommitHook = Callable[[int, float, float, Trajectory], None]


class CommitProtocol:
    """The planning events of :class:`~mjswarm.mission.loop.Mission`: plan, publish, check."""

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
        d.pending = PendingPlan(self.t + d.params.delta_opt, t_s, commit, changed, snapshot, res)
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
