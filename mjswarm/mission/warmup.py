"""Load the compiled (numba) kernels once per process, before anything is timed.

numba compiles a kernel at its first call, or loads it from its on-disk cache: milliseconds each
from the cache, seconds when the cache is cold (a fresh install). Without this, a process's first
replan would pay for them inside its measured CPU time (``compute: measured``), and its first
mission inside its wall clock. One tiny deterministic plan among one neighbour runs the planner's
kernels; a sample, the controller and the monitors run the rest. It changes no result: the
kernels are pure.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

_warm = False  # this process has loaded them


def warm_kernels() -> None:
    """Call every compiled kernel once in this process (a no-op after the first call)."""
    global _warm
    if _warm:
        return
    _warm = True
    from mjswarm.atomica import plan  # noqa: PLC0415
    from mjswarm.atomica.params import PlannerParams  # noqa: PLC0415
    from mjswarm.curves import separation  # noqa: PLC0415 - loaded on first use, like the kernels
    from mjswarm.curves.trajectory import Trajectory  # noqa: PLC0415
    from mjswarm.flight.control import Reference, SE3Controller  # noqa: PLC0415
    from mjswarm.mission import monitor  # noqa: PLC0415 - loaded on first use, like the kernels

    own = Trajectory.hover(np.zeros(3), 0.0, 1.0)
    path = np.linspace([1.0, 1.0, 1.0], [0.6, 0.2, 1.0], 15)  # two continuous segments, near
    other = Trajectory(np.array([0.0, 0.5, 1.5]), np.stack((path[:8], path[7:])))
    plan(own, 0.0, np.array([2.0, 0.0, 0.0]), [other], PlannerParams(2, 1.0, 0.1),
         max_iterations=2)  # fmt: skip
    other.sample(np.linspace(0.0, 2.0, 5), 4)
    separation.box_gap(own, other)  # the commit check's cull, and the planner's exact fallback
    separation.hull_separated_from(own, [other], 0.0, 0.4)  # the commit check's one pass
    separation.box_distance(other, np.zeros(3), np.ones(3))
    pos, zeros = np.eye(2, 3), np.zeros((2, 3))
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (2, 1))
    goals = np.zeros((2, 3))
    goals.setflags(write=False)  # a scenario's goals are read-only: their own specialisation
    _, dist, speed, err = monitor.distances(pos, zeros, goals, zeros)
    monitor.health(SimpleNamespace(pos=pos, quat=quat, vel=zeros, omega=zeros), 0.0)
    flags = np.zeros(2, dtype=bool)
    monitor.arrivals(dist.copy(), dist, speed, flags.copy(), 0.1, 0.1, flags.copy())
    monitor.excursions(err, flags.copy(), 0.3, flags.copy())
    counters = np.zeros((8, 2), dtype=np.int32)[:, 0]  # MuJoCo's warning counters: a view
    limits = np.array([0.0, 0.1, 0.1, 0.1, 0.3])
    for n in (1, 2):  # the swarm's state is a view of qpos, qvel: C-ordered for one drone only
        qpos, qvel = np.hstack((pos, quat))[:n], np.zeros((n, 6))
        live = (qpos[:, :3], qvel[:, :3], qpos[:, 3:], qvel[:, 3:])  # pos, vel, quat, omega
        ref = Reference(*np.zeros((5, n, 3)), np.zeros(n))
        SE3Controller(n)(*live, ref)
        flags = np.zeros(n, dtype=bool)
        arrays = (np.ones(n), flags, flags.copy(), flags.copy(), flags.copy())
        measured = (np.zeros(n), np.zeros(n), np.zeros(n))  # dist, speed, err
        monitor.step_monitors(
            *live, goals[:n], ref.pos, counters, np.arange(2), 0, limits, *arrays, *measured
        )
    monitor.take_reference(np.zeros((5, 2, 4, 3)), np.zeros(2, dtype=int), np.zeros((5, 2, 3)))
