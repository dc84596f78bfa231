"""The control-box shortcuts of the planner and the commit check change no answer.

A trajectory's control-point box bounds every restricted control hull from below, so a neighbour
culled by its box would have been culled on every interval, and a pair whose boxes are apart is
the pair the hull test accepts. Checked on random curves, near and far, against the full tests.
"""

from __future__ import annotations

import numpy as np
import pytest

from mjswarm.atomica import linearise
from mjswarm.atomica.params import DEFAULT_PARAMS, PlannerLimits
from mjswarm.curves import bernstein, separation
from mjswarm.curves.trajectory import DEGREE, Trajectory, common_intervals


def curve(rng: np.random.Generator, centre: np.ndarray, t0: float) -> Trajectory:
    """A random continuous curve of 1–4 segments within about 1.5 m of ``centre``."""
    m = int(rng.integers(1, 5))
    knots = t0 + np.cumsum(np.concatenate(([0.0], rng.uniform(0.2, 0.8, m))))
    ctrl = centre + rng.normal(scale=0.5, size=(m, DEGREE + 1, 3))
    ctrl[1:, 0] = ctrl[:-1, -1]
    return Trajectory(knots, ctrl)


def pairs(n: int, seed: int) -> list[tuple[Trajectory, Trajectory]]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        offset = rng.normal(size=3) * rng.choice([0.3, 1.5, 4.0])
        out.append((curve(rng, np.zeros(3), 0.0), curve(rng, offset, rng.uniform(-0.5, 0.5))))
    return out


@pytest.mark.parametrize("vertical_ratio", [1.0, 2.0])
def test_the_box_gap_bounds_every_hull_of_the_difference(vertical_ratio):
    scale = PlannerLimits(vertical_ratio=vertical_ratio).separation_scale
    for a, b in pairs(200, 1):
        t0, t1 = separation.window(a, b, 0.0)
        _, pa, pb = common_intervals(a, b, t0, t1)
        hulls = np.linalg.norm(bernstein.hull_closest_points((pa - pb) * scale), axis=-1)
        assert separation.box_gap(a, b, scale) <= hulls.min() + 1e-12


@pytest.mark.parametrize("d_min", [0.3, 0.8, 2.0])
def test_hull_separated_answers_as_the_hull_test_alone(d_min):
    scale = PlannerLimits(vertical_ratio=2.0).separation_scale
    shortcut = 0
    for a, b in pairs(150, 2):
        for s in (None, scale):
            full = separation._hull_test(a, b, 0.0, d_min, 3, 1e-6, s)
            assert separation.hull_separated(a, b, 0.0, d_min, scale=s) == full
            shortcut += separation.box_gap(a, b, s) > d_min - 1e-6 + separation.BOX_MARGIN
    assert 0 < shortcut < 300  # both paths were taken


def test_a_neighbour_out_of_reach_by_its_box_is_out_of_reach_on_every_interval():
    limits = PlannerLimits()
    params = DEFAULT_PARAMS
    m, h = params.m, params.h
    rng = np.random.default_rng(3)
    culled = 0
    for _ in range(200):
        p0 = rng.normal(size=3)
        nb = curve(rng, p0 + rng.normal(size=3) * rng.choice([1.0, 3.0, 6.0]), 0.0)
        t_s = float(rng.uniform(0.0, 0.5))
        kept = linearise.intervals([nb], t_s, m, h, p0, limits).slots
        reach = max(1.0, limits.separation_scale.max()) * limits.v_max * m * h + limits.d_min
        if separation.box_distance(nb, p0, limits.separation_scale) > reach + 1e-9 + 1e-6:
            culled += 1
            ks = np.unique(np.concatenate(([t_s], nb.knots[nb.knots > t_s], [t_s + m * h])))
            q = nb.pieces_on(ks[ks >= t_s])
            dist = np.linalg.norm(
                bernstein.hull_closest_points((q - p0) * limits.separation_scale), axis=1
            )
            assert np.all(dist > reach) and kept == 0
    assert culled > 0


def test_compiled_box_gap_gives_the_numpy_value(monkeypatch):
    """The per-axis gap kernel against the numpy expression, scaled or not, points included."""
    rng = np.random.default_rng(9)
    cases = []
    for trial in range(2000):
        lo_a, lo_b = rng.normal(size=3), 2.0 * rng.normal(size=3)
        hi_a, hi_b = lo_a + rng.random(3), lo_b + rng.random(3)
        if trial % 4 == 0:
            hi_b = lo_b  # a point
        scale = None if trial % 2 else np.array([1.0, 1.0, 1.3])
        args = (lo_a, hi_a, lo_b, hi_b, scale)
        cases.append((args, separation._boxes_apart(*args)))
    monkeypatch.setattr(bernstein, "HAVE_NUMBA", False)
    assert all(separation._boxes_apart(*args) == got for args, got in cases)


@pytest.mark.parametrize("scale", [None, np.array([1.0, 1.0, 1.3])])
def test_the_one_pass_box_cull_decides_as_box_distance_does(scale):
    """Limits exactly at a distance and one ulp either side, where the sum order could flip it."""
    rng = np.random.default_rng(17)
    trajs = [curve(rng, rng.normal(size=3) * 4.0, 0.0) for _ in range(40)]
    point = rng.normal(size=3)
    dists = [separation.box_distance(t, point, scale) for t in trajs]
    limits = [3.0, 0.0, *dists[:10]]
    limits += [np.nextafter(d, sign * np.inf) for d in dists[:10] for sign in (-1, 1)]
    for limit in limits:
        want = np.array([d > limit for d in dists])
        got = separation.beyond_boxes(trajs, point, limit, scale)
        assert got.dtype == bool and np.array_equal(got, want)
    assert separation.beyond_boxes([], point, 1.0, scale).shape == (0,)


@pytest.mark.parametrize("scale", [None, np.array([1.0, 1.0, 1.3])])
def test_the_one_pass_commit_check_answers_as_hull_separated_for_each(scale):
    rng = np.random.default_rng(19)
    for _ in range(60):
        a = curve(rng, np.zeros(3), 0.0)
        others = [curve(rng, rng.normal(size=3) * rng.choice([0.3, 1.5, 4.0]), 0.0)
                  for _ in range(int(rng.integers(0, 6)))]  # fmt: skip
        d_min = float(rng.choice([0.2, 0.6, 1.5]))
        want = all(separation.hull_separated(a, b, 0.1, d_min, scale=scale) for b in others)
        assert separation.hull_separated_from(a, others, 0.1, d_min, scale=scale) == want
        gaps = [separation.box_gap(a, b, scale) for b in others]
        for limit in [d_min, *gaps, *(np.nextafter(g, np.inf) for g in gaps)]:
            got = separation.beyond_boxes(others, a, limit, scale)
            assert np.array_equal(got, np.array([g > limit for g in gaps], dtype=bool))
