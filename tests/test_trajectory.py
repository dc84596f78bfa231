"""Trajectory: sampling, hover extension, restriction, splicing, memory trimming, refinement."""

import numpy as np
import pytest

from mjswarm.curves import bernstein
from mjswarm.curves.trajectory import DEGREE, Trajectory, common_intervals


def random_traj(seed: int, m: int = 3, t0: float = 0.2) -> Trajectory:
    rng = np.random.default_rng(seed)
    knots = t0 + np.concatenate(([0.0], np.cumsum(rng.uniform(0.2, 0.6, m))))
    return Trajectory(knots, rng.normal(size=(m, DEGREE + 1, 3)))


def test_sample_matches_per_segment_bernstein_and_finite_differences():
    tr = random_traj(0)
    t = np.linspace(tr.t_start + 1e-3, tr.t_end - 1e-3, 37)
    s = tr.sample(t, order=4)
    assert s.shape == (5, 37, 3)
    for k, tk in enumerate(t):
        seg = np.searchsorted(tr.knots, tk, side="right") - 1
        h = tr.knots[seg + 1] - tr.knots[seg]
        u = (tk - tr.knots[seg]) / h
        np.testing.assert_allclose(s[0, k], bernstein.evaluate(tr.ctrl[seg], u), atol=1e-12)
    dt = 1e-6
    fd = (tr.sample(t + dt, 0)[0] - tr.sample(t - dt, 0)[0]) / (2 * dt)
    np.testing.assert_allclose(s[1], fd, rtol=1e-5, atol=1e-5)


def test_scalar_time_drops_the_sample_axis():
    tr = random_traj(1)
    assert tr.sample(0.5).shape == (5, 3)
    assert tr.sample(0.5, order=2).shape == (3, 3)


def test_hovers_outside_its_knots():
    tr = random_traj(2)
    s = tr.sample(np.array([tr.t_start - 5.0, tr.t_end + 0.1, tr.t_end + 100.0]))
    np.testing.assert_allclose(s[0, 0], tr.ctrl[0, 0])
    np.testing.assert_allclose(s[0, 1:], np.broadcast_to(tr.final_position, (2, 3)))
    np.testing.assert_allclose(s[1:], 0.0)


def test_hover_constructor():
    tr = Trajectory.hover(np.array([1.0, 2.0, 3.0]), 4.0, 0.5)
    assert (tr.t_start, tr.t_end) == (4.0, 4.5)
    np.testing.assert_allclose(tr.sample(np.array([4.2]))[0, 0], [1, 2, 3])
    np.testing.assert_allclose(tr.sample(np.array([4.2]))[1:], 0.0)


def test_restrict_is_exact_and_keeps_inner_knots():
    tr = random_traj(3)
    t0, t1 = tr.knots[0] + 0.1, tr.t_end + 0.7  # into the hover extension
    r = tr.restrict(t0, t1)
    assert r.t_start == pytest.approx(t0) and r.t_end == pytest.approx(t1)
    assert r.n_segments == tr.n_segments + 1
    t = np.linspace(t0, t1, 101)
    np.testing.assert_allclose(r.sample(t, 3), tr.sample(t, 3), atol=1e-8, rtol=1e-9)
    # Whole segments are copied bit for bit.
    np.testing.assert_array_equal(r.ctrl[1], tr.ctrl[1])


def test_splice_follows_old_then_new():
    old = random_traj(4)
    t_s = float(old.knots[2])
    new = random_traj(5, m=2, t0=t_s)
    sp = old.splice(new, t_s)
    t_old = np.linspace(old.t_start, t_s - 1e-9, 30)
    t_new = np.linspace(t_s + 1e-9, new.t_end + 1.0, 30)
    np.testing.assert_allclose(sp.sample(t_old, 2), old.sample(t_old, 2), atol=1e-8)
    np.testing.assert_allclose(sp.sample(t_new, 2), new.sample(t_new, 2), atol=1e-8)
    with pytest.raises(ValueError, match="new"):
        old.splice(new, t_s + 0.1)


def test_splice_after_the_end_inserts_a_hover_segment():
    old = Trajectory.hover(np.zeros(3), 0.0, 1.0)
    new = Trajectory.hover(np.zeros(3), 1.5, 1.0)
    sp = old.splice(new, 1.5)
    np.testing.assert_allclose(sp.knots, [0.0, 1.0, 1.5, 2.5])


def test_drop_before_forgets_only_finished_segments():
    tr = random_traj(6, m=4)
    d = tr.drop_before(float(tr.knots[2]) + 1e-3)
    np.testing.assert_array_equal(d.knots, tr.knots[2:])
    assert tr.drop_before(tr.t_end + 10).n_segments == 1
    assert tr.drop_before(tr.t_start - 1.0) is tr


def test_common_intervals_give_both_curves_on_each_interval():
    a = random_traj(7, m=3, t0=0.0)
    b = random_traj(8, m=4, t0=0.13)
    t0, t1 = 0.05, max(a.t_end, b.t_end) + 0.3
    br, ca, cb = common_intervals(a, b, t0, t1)
    assert set(np.round(br, 9)) >= set(np.round(a.knots[(a.knots > t0) & (a.knots < t1)], 9))
    for q in range(br.size - 1):
        s = np.linspace(0.01, 0.99, 7)  # inside: the random curves jump at their knots
        t = br[q] + (br[q + 1] - br[q]) * s
        np.testing.assert_allclose(bernstein.evaluate(ca[q], s), a.sample(t, 0)[0], atol=1e-9)
        np.testing.assert_allclose(bernstein.evaluate(cb[q], s), b.sample(t, 0)[0], atol=1e-9)


def test_continuity_gap_detects_jumps():
    tr = random_traj(9)
    assert tr.continuity_gap() > 0.1
    ctrl = np.zeros((2, DEGREE + 1, 3))
    assert Trajectory([0, 1, 2], ctrl).continuity_gap() == 0.0


@pytest.mark.parametrize(
    ("knots", "ctrl", "name"),
    [
        ([0.0, 1.0, 0.5], np.zeros((2, 8, 3)), "knots"),
        ([0.0, np.nan], np.zeros((1, 8, 3)), "knots"),
        ([0.0, 1.0], np.zeros((1, 7, 3)), "ctrl"),
        ([0.0, 1.0], np.full((1, 8, 3), np.inf), "ctrl"),
    ],
)
@pytest.mark.parametrize("compiled", [True, False])
def test_bad_input_raises_naming_the_argument(monkeypatch, knots, ctrl, name, compiled):
    monkeypatch.setattr(bernstein, "HAVE_NUMBA", compiled and bernstein.HAVE_NUMBA)
    with pytest.raises(ValueError, match=name):
        Trajectory(knots, ctrl)


@pytest.mark.parametrize("compiled", [True, False])
def test_knot_checks_name_their_fault_first_and_keep_the_durations(monkeypatch, compiled):
    monkeypatch.setattr(bernstein, "HAVE_NUMBA", compiled and bernstein.HAVE_NUMBA)
    with pytest.raises(ValueError, match="knots: expected finite"):  # before the order
        Trajectory([0.0, np.inf, 0.5], np.zeros((1, 8, 3)))
    with pytest.raises(ValueError, match="knots: expected strictly increasing"):  # before ctrl
        Trajectory([0.0, 1.0, 1.0], np.zeros((1, 8, 3)))
    knots = np.cumsum(np.random.default_rng(2).uniform(0.1, 1.0, 7))
    assert Trajectory(knots, np.zeros((6, 8, 3)))._h.tobytes() == np.diff(knots).tobytes()


def test_hover_rejects_bad_position_and_duration():
    with pytest.raises(ValueError, match="position"):
        Trajectory.hover(np.array([0.0, np.nan, 0.0]), 0.0)
    with pytest.raises(ValueError, match="duration"):
        Trajectory.hover(np.zeros(3), 0.0, -1.0)


def random_pieces(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Knots and control points of a random curve of 1–6 segments starting anywhere."""
    m = int(rng.integers(1, 7))
    knots = np.cumsum(np.concatenate(([rng.normal()], rng.uniform(0.05, 1.0, m))))
    return knots, rng.normal(size=(m, DEGREE + 1, 3))


def test_compiled_sampling_gives_the_numpy_paths_bits(monkeypatch):
    """Trajectory.sample's kernel against its numpy path: every order, inside and outside."""
    rng = np.random.default_rng(11)
    cases = []
    for trial in range(60):
        knots, ctrl = random_pieces(rng)
        m, ctrl = ctrl.shape[0], ctrl * 10.0 ** int(rng.integers(-2, 3))
        t = rng.uniform(knots[0] - 0.5, knots[-1] + 0.5, int(rng.choice([1, 2, 250])))
        t[: t.size // 2] = knots[rng.integers(0, m + 1, t.size // 2)]
        cases.append((knots, ctrl, t if trial % 7 else float(t[0]), int(rng.integers(0, 8))))
    compiled = [Trajectory(k, c).sample(t, r) for k, c, t, r in cases]
    monkeypatch.setattr(bernstein, "HAVE_NUMBA", False)
    for (k, c, t, r), got in zip(cases, compiled, strict=True):
        want = Trajectory(k, c).sample(t, r)
        assert got.shape == want.shape and got.tobytes() == want.tobytes()


def test_compiled_pieces_give_the_numpy_paths_bits(monkeypatch):
    """pieces_on's kernels against its numpy path: copies, restrictions, hovers at both ends."""
    rng = np.random.default_rng(12)
    cases = []
    for trial in range(80):
        knots, ctrl = random_pieces(rng)
        m = ctrl.shape[0]
        if trial % 4 == 0:
            ctrl[rng.integers(m)] = ctrl[0, 0]  # a constant segment is copied
        lo, hi = knots[0] - rng.uniform(0, 1), knots[-1] + rng.uniform(0, 1)
        if trial % 3 == 0:
            lo, hi = knots[0], knots[-1]  # no hover pieces
        inner = np.concatenate((knots, rng.uniform(lo, hi, int(rng.integers(0, 5)))))
        breaks = np.unique(np.concatenate(([lo, hi], inner[(inner > lo) & (inner < hi)])))
        cases.append((knots, ctrl, breaks, Trajectory(knots, ctrl).pieces_on(breaks)))
    monkeypatch.setattr(bernstein, "HAVE_NUMBA", False)
    for knots, ctrl, breaks, got in cases:
        assert got.tobytes() == Trajectory(knots, ctrl).pieces_on(breaks).tobytes()


@pytest.mark.parametrize("compiled", [True, False])
def test_sample_rejects_non_finite_times_naming_t(monkeypatch, compiled):
    monkeypatch.setattr(bernstein, "HAVE_NUMBA", compiled and bernstein.HAVE_NUMBA)
    traj = Trajectory.hover(np.zeros(3), 0.0, 1.0)
    for bad in (np.nan, np.inf, [0.5, -np.inf]):
        with pytest.raises(ValueError, match="^t: expected finite times"):
            traj.sample(bad)


def test_the_compiled_box_is_the_numpy_min_and_max(monkeypatch):
    rng = np.random.default_rng(5)
    cases = [Trajectory(*random_pieces(rng)) for _ in range(50)]
    cases.append(Trajectory.hover(np.array([1.0, -2.0, 0.5]), 0.0))
    boxes = [t.box_array().copy() for t in cases]
    monkeypatch.setattr(bernstein, "HAVE_NUMBA", False)
    for t, box in zip(cases, boxes, strict=True):
        fresh = Trajectory(t.knots, t.ctrl)
        assert fresh.box_array().tobytes() == box.tobytes()
        assert not fresh.box_array().flags.writeable
        lo, hi = fresh.box()
        assert np.array_equal(lo, t.ctrl.reshape(-1, 3).min(axis=0)) and np.array_equal(hi, box[1])
