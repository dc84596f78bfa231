"""The per-drone state of a mission in progress: its commit, planner counters, pending plan."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjswarm import atomica
from mjswarm.atomica.params import PlannerParams
from mjswarm.curves.trajectory import Trajectory


@dataclass
class PendingPlan:
    """A plan computed and waiting for its publication time."""

    publish: float  # s, sim time of publication (start of replan + δ_opt)
    t_s: float  # s, start of the new plan on the own knot grid
    commit: Trajectory  # old commit up to t_s spliced with the new plan
    changed: bool  # False if the plan is the guess (nothing accepted): commit unchanged
    snapshot: np.ndarray  # (N,) int, commit versions seen when planning
    result: atomica.PlanResult


@dataclass
class DroneState:
    """Mutable per-drone state of a mission in progress."""

    params: PlannerParams
    goal: np.ndarray  # (3,) m
    commit: Trajectory
    next_plan: float = 0.0  # s, sim time of the next replan
    pending: PendingPlan | None = None
    replans: int = 0
    rejected: int = 0
    iterations: int = 0
    accepted: int = 0
    starvation: int = 0
    arrival: float | None = None
    resyncs: int = 0
    cpu: float = 0.0  # s of CPU time in its replans
    compute: float = 0.0  # s charged by the compute model
    detour: np.ndarray | None = None  # (3,) m, goal of a detour in progress (None: none)
    detour_end: float = 0.0  # m, horizontal distance to the goal at which the detour ends
    detours: int = 0
