"""The mission: the episode's event loop, monitors, faults in flight, result, planning pool.

The public name is :func:`run_mission` (:mod:`mjswarm.mission.loop`).
"""

from mjswarm.mission.loop import run_mission

__all__ = ["run_mission"]
