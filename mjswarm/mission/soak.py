"""One soak mission as a picklable job: a hard encounter drawn from a seed, flown, its result."""

from __future__ import annotations

from mjswarm.atomica.params import DEFAULT_BACKEND
from mjswarm.mission.loop import run_mission
from mjswarm.scenario.encounters import draw, straight_time


def fly(job: dict) -> dict:
    """One soak mission (a picklable job for the tuning executors): its MissionResult dict.

    ``job``: family, seed, and optionally backend, compute, compute_profile, compute_scale,
    wall_limit.
    """
    sc = draw(job["family"], int(job["seed"]))
    options = {k: job[k] for k in ("compute", "compute_profile", "compute_scale") if k in job}
    sc = sc.with_options(planner=job.get("backend", DEFAULT_BACKEND), **options)
    result = run_mission(sc, wall_limit=job.get("wall_limit")).to_dict()
    result["straight_time"] = straight_time(sc)
    result["family"] = job["family"]
    return result
