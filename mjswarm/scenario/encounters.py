"""Scenario families of hard encounters, drawn from a seed: the soak benchmark's population.

Each family stresses what the base tasks do not: many-way symmetric standoffs (every path
through one point), 3-D layouts, exact swaps, rotations, and drones meeting along the vertical.
All layouts keep starts (and goals) farther apart than d_min plus a margin.

- ``circle``: the paper's random circles, 2–24 drones, radius 3–15 m.
- ``antipodal``: N evenly spaced drones, each to the antipode: every path through the centre.
- ``box3d``: random starts and goals in a box, altitudes 0.5–3 m.
- ``swap``: pairs that exchange positions (random 3-D orientations).
- ``rotation``: drones on a tilted ring, each to the next one's start.
- ``vertical``: stacked pairs that swap altitude, and drones descending across another's path.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from mjswarm.atomica.params import PlannerLimits
from mjswarm.scenario import Scenario, SimOptions, circle_scenario

ALTITUDE = (0.5, 3.0)  # m, the band of 3-D layouts
MARGIN = 0.3  # m, spacing beyond d_min between starts (and between goals)
LIMITS = PlannerLimits()


def _scenario(name: str, starts: np.ndarray, goals: np.ndarray, seed: int) -> Scenario:
    n = len(starts)
    return Scenario(
        name=name,
        starts=np.asarray(starts, dtype=float),
        goals=np.asarray(goals, dtype=float),
        drone_params=(None,) * n,
        limits=LIMITS,
        sim=SimOptions(seed=seed),
    )


def _spread(points: list[np.ndarray], candidate: np.ndarray) -> bool:
    spacing = LIMITS.d_min + MARGIN
    return all(np.linalg.norm(candidate - p) >= spacing for p in points)


def circle(rng: np.random.Generator, seed: int) -> Scenario:
    """A random circle of 2–24 drones, radius 3–15 m (large enough to seat them)."""
    n = int(rng.integers(2, 25))
    spacing = LIMITS.d_min + 0.5
    # circle_scenario seats at most half the packing capacity 2π / (2 asin(s / 2r)).
    r_min = spacing / (2.0 * math.sin(math.pi / (2 * n + 2)))
    radius = float(rng.uniform(max(3.0, r_min), max(15.0, r_min)))
    return circle_scenario(n, radius, seed)


def antipodal(n: int, radius: float, seed: int, altitude: float = 1.5, phase: float = 0.0):
    """N drones evenly spaced on a circle, each to the antipode (paths meet at the centre)."""
    a = phase + 2.0 * math.pi * np.arange(n) / n
    starts = np.stack([radius * np.cos(a), radius * np.sin(a), np.full(n, altitude)], 1)
    goals = starts * np.array([-1.0, -1.0, 1.0])
    return _scenario(f"antipodal{n}-r{radius:g}-s{seed}", starts, goals, seed)


def antipodal_random(rng: np.random.Generator, seed: int) -> Scenario:
    """An antipodal circle of 6–24 drones, radius large enough to seat them, random phase."""
    n = int(rng.integers(6, 25))
    r_min = (LIMITS.d_min + MARGIN) / (2.0 * math.sin(math.pi / n))
    radius = float(rng.uniform(max(3.0, r_min), max(8.0, 1.3 * r_min)))
    return antipodal(n, radius, seed, float(rng.uniform(1.0, 2.5)), float(rng.uniform(0, math.pi)))


def box3d(rng: np.random.Generator, seed: int) -> Scenario:
    """2–16 drones with random starts and goals in a box, altitudes 0.5–3 m."""
    n = int(rng.integers(2, 17))
    half = float(rng.uniform(2.0, 6.0))
    lo = np.array([-half, -half, ALTITUDE[0]])
    hi = np.array([half, half, ALTITUDE[1]])

    def draw() -> np.ndarray:
        pts: list[np.ndarray] = []
        while len(pts) < n:
            p = rng.uniform(lo, hi)
            if _spread(pts, p):
                pts.append(p)
        return np.array(pts)

    starts = draw()
    while True:
        goals = draw()
        if np.all(np.linalg.norm(goals - starts, axis=1) > LIMITS.d_min + MARGIN):
            break
    return _scenario(f"box3d{n}-s{seed}", starts, goals, seed)


def swap(rng: np.random.Generator, seed: int) -> Scenario:
    """1–6 pairs exchanging positions along random 3-D directions about nearby centres."""
    pairs = int(rng.integers(1, 7))
    starts: list[np.ndarray] = []
    goals: list[np.ndarray] = []
    while len(starts) < 2 * pairs:
        centre = rng.uniform([-2.0, -2.0, 1.2], [2.0, 2.0, 2.3])
        d = rng.normal(size=3) * np.array([1.0, 1.0, 0.5])
        d *= float(rng.uniform(1.0, 3.0)) / np.linalg.norm(d)
        a, b = centre + d, centre - d
        if not (ALTITUDE[0] <= a[2] <= ALTITUDE[1] and ALTITUDE[0] <= b[2] <= ALTITUDE[1]):
            continue
        if _spread(starts, a) and _spread(starts + [a], b):
            starts += [a, b]
            goals += [b, a]
    return _scenario(f"swap{pairs}-s{seed}", np.array(starts), np.array(goals), seed)


def rotation(rng: np.random.Generator, seed: int) -> Scenario:
    """3–12 drones on a tilted ring, each flying to the next one's start."""
    n = int(rng.integers(3, 13))
    r_min = (LIMITS.d_min + MARGIN) / (2.0 * math.sin(math.pi / n))
    radius = float(rng.uniform(max(1.5, r_min), max(5.0, r_min)))
    tilt = float(rng.uniform(0.0, 0.25))
    a = float(rng.uniform(0, 2 * math.pi)) + 2.0 * math.pi * np.arange(n) / n
    z = 1.75 + radius * math.sin(tilt) * np.cos(a)
    starts = np.stack([radius * np.cos(a), radius * np.sin(a), np.clip(z, *ALTITUDE)], 1)
    shift = int(rng.integers(1, max(2, n // 2 + 1)))
    goals = np.roll(starts, -shift, axis=0)
    return _scenario(f"rotation{n}-k{shift}-s{seed}", starts, goals, seed)


def vertical_swap(offset: float = 0.0, seed: int = 0, low: float = 0.8, high: float = 2.6):
    """Two drones one above the other (horizontal offset m) that exchange altitudes."""
    starts = np.array([[0.0, 0.0, low], [offset, 0.0, high]])
    goals = np.array([[0.0, 0.0, high], [offset, 0.0, low]])
    return _scenario(f"vertical-swap-o{offset:g}-s{seed}", starts, goals, seed)


def vertical(rng: np.random.Generator, seed: int) -> Scenario:
    """Stacked pairs swapping altitude, plus drones descending across another's path."""
    starts: list[np.ndarray] = []
    goals: list[np.ndarray] = []
    for _ in range(int(rng.integers(1, 4))):
        while True:
            xy = rng.uniform(-3.0, 3.0, 2)
            off = rng.normal(0.0, 0.05, 2)
            a = np.array([*xy, rng.uniform(0.5, 1.2)])
            b = np.array([*(xy + off), rng.uniform(2.2, 3.0)])
            if _spread(starts, a) and _spread(starts, b) and _spread(goals, a) and _spread(
                goals, b
            ):
                starts += [a, b]
                goals += [b, a]
                break
    for _ in range(int(rng.integers(0, 3))):
        while True:
            xy = rng.uniform(-3.0, 3.0, 2)
            d = rng.normal(size=2)
            d *= float(rng.uniform(1.5, 3.0)) / np.linalg.norm(d)
            a = np.array([*(xy - d), rng.uniform(2.3, 3.0)])  # high, descending
            b = np.array([*(xy + d), rng.uniform(0.5, 1.0)])
            if _spread(starts, a) and _spread(goals, b):
                starts.append(a)
                goals.append(b)
                break
    return _scenario(f"vertical{len(starts)}-s{seed}", np.array(starts), np.array(goals), seed)


FAMILIES: dict[str, Callable[[np.random.Generator, int], Scenario]] = {
    "circle": circle,
    "antipodal": antipodal_random,
    "box3d": box3d,
    "swap": swap,
    "rotation": rotation,
    "vertical": vertical,
}


# Single encounters the soak flies besides its families, by name (seed: the scenario's seed).
CASES: dict[str, Callable[[int], Scenario]] = {
    # The 24-drone antipodal swap on which Ipopt ended in `crash` in the first soak.
    "antipodal24": lambda seed: antipodal(24, 4.0, seed),
}


def draw(family: str, seed: int) -> Scenario:
    """The scenario of ``family`` (or of a named case, CASES) drawn from ``seed`` (reproducible)."""
    if family in CASES:
        return CASES[family](seed)
    if family not in FAMILIES:
        raise ValueError(f"family: expected one of {sorted(FAMILIES)}, got {family!r}")
    rng = np.random.default_rng([seed, sorted(FAMILIES).index(family)])
    return FAMILIES[family](rng, seed)


def straight_time(scenario: Scenario) -> float:
    """s, the longest straight start→goal distance at v_max: a lower bound of the mission time."""
    dist = np.linalg.norm(scenario.goals - scenario.starts, axis=1)
    return float(dist.max() / scenario.limits.v_max)
