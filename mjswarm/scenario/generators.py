"""Ready-made scenarios: the six base task files and the paper's random circle scenarios."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from mjswarm.atomica.params import N_BASE_TASKS, PlannerLimits
from mjswarm.scenario.checks import is_number
from mjswarm.scenario.schema import (
    SCENARIO_DIR,
    Scenario,
    SimOptions,
    load_scenario,
)


def base_task_path(task: int) -> Path:
    """Path of ``scenarios/task{task}.yaml`` in the repository."""
    if isinstance(task, bool) or not isinstance(task, int | np.integer) or not 0 <= task < 6:
        raise ValueError(f"task: expected an integer 0..{N_BASE_TASKS - 1}, got {task!r}")
    return SCENARIO_DIR / f"task{int(task)}.yaml"


def base_task(task: int) -> Scenario:
    """The base task ``task`` (0..5) of DESIGN §7, loaded from its scenario file."""
    return load_scenario(base_task_path(task))


# ---------------------------------------------------------------------------------------------
# Random circle scenarios


def _check_circle(n_drones: int, radius: float, seed: int, altitude: float, margin: float) -> None:
    """Raise ValueError naming the first argument of :func:`circle_scenario` out of range."""
    if isinstance(n_drones, bool) or not isinstance(n_drones, int) or n_drones < 1:
        raise ValueError(f"n_drones: expected an integer ≥ 1, got {n_drones!r}")
    for name, value in (("radius", radius), ("altitude", altitude), ("margin", margin)):
        if not is_number(value) or not math.isfinite(value):
            raise ValueError(f"{name}: expected a finite number, got {value!r}")
    if radius <= 0:
        raise ValueError(f"radius: expected > 0 m, got {radius!r}")
    if margin < 0:
        raise ValueError(f"margin: expected ≥ 0 m, got {margin!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed: expected an integer ≥ 0, got {seed!r}")


def circle_scenario(
    n_drones: int,
    radius: float = 10.0,
    seed: int = 0,
    altitude: float = 1.5,
    limits: PlannerLimits = PlannerLimits(),  # noqa: B008 — frozen, so a shared default is safe
    margin: float = 0.5,
) -> Scenario:
    """The paper's test set: starts and goals drawn uniformly on a circle (paper §5.1).

    Starts are drawn one after another uniformly in angle, rejecting any closer than
    d_min + margin (chord distance) to an earlier start; goals likewise among goals, and each goal
    also at least d_min + margin from its own drone's start. Reproducible from ``seed``
    (``numpy.random.default_rng``), which is also the scenario's simulation seed.

    Args:
        n_drones: number of drones N ≥ 1.
        radius: circle radius (m).
        seed: RNG seed ≥ 0.
        altitude: z of every start and goal (m).
        limits: planner limits (d_min sets the spacing).
        margin: extra spacing beyond d_min (m).

    Raises:
        ValueError: naming the argument, also when N drones cannot be spaced on the circle.
    """
    _check_circle(n_drones, radius, seed, altitude, margin)
    spacing = limits.d_min + margin
    if spacing >= 2 * radius and n_drones > 1:
        raise ValueError(f"radius: {radius} m is too small for spacing {spacing:g} m")
    # Chord ≥ spacing ⇔ angular gap ≥ 2 asin(spacing / 2r); at most ⌊2π / gap⌋ points fit.
    gap = 2 * math.asin(min(1.0, spacing / (2 * radius)))
    capacity = math.floor(2 * math.pi / gap + 1e-9)
    # Random sequential placement jams well below the packing capacity; demand some slack.
    if n_drones > capacity // 2:
        raise ValueError(
            f"n_drones: {n_drones} drones do not fit on a circle of radius {radius:g} m at "
            f"spacing {spacing:g} m (at most {capacity // 2})"
        )
    rng = np.random.default_rng(seed)

    def chord(a: float, b: float) -> float:
        return 2 * radius * abs(math.sin((a - b) / 2))

    def draw(avoid_own: list[float] | None) -> list[float]:
        angles: list[float] = []
        attempts = 0
        while len(angles) < n_drones:
            attempts += 1
            if attempts > 100_000:
                raise ValueError(f"n_drones: could not place {n_drones} drones (seed {seed})")
            a = float(rng.uniform(0.0, 2 * math.pi))
            if any(chord(a, b) < spacing for b in angles):
                continue
            if avoid_own is not None and chord(a, avoid_own[len(angles)]) < spacing:
                continue
            angles.append(a)
        return angles

    start_angles = draw(None)
    goal_angles = draw(start_angles)

    def points(angles: list[float]) -> np.ndarray:
        a = np.array(angles)
        return np.stack([radius * np.cos(a), radius * np.sin(a), np.full_like(a, altitude)], 1)

    return Scenario(
        name=f"circle{n_drones}-r{radius:g}-s{seed}",
        starts=points(start_angles),
        goals=points(goal_angles),
        drone_params=(None,) * n_drones,
        limits=limits,
        sim=SimOptions(seed=seed),
    )
