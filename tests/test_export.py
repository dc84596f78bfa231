"""The export's parts: power basis, float32 evaluation, refit, checks, files, cflib packing."""

from __future__ import annotations

import ast
import math

import numpy as np
import pytest
import yaml

from mjswarm.curves import bernstein
from mjswarm.curves.trajectory import DEGREE, Trajectory
from mjswarm.export import crazyswarm
from mjswarm.export.cflib_bytes import poly4d_bytes
from mjswarm.export.checks import (
    CHECKS,
    Limits,
    check_accel,
    check_durations,
    check_float32,
    check_memory,
    check_pieces,
    check_refit,
    check_speed,
    measure,
    refusals,
)
from mjswarm.export.firmware import MAX_PIECES, MEMORY_BYTES, PIECE_BYTES, PIECE_FLOATS
from mjswarm.export.pipeline import export_references
from mjswarm.export.poly import (
    bernstein_to_power,
    evaluate32,
    evaluate64,
    locate32,
    poly4d_pieces,
    power_coefficients,
)
from mjswarm.export.reference import Commit, active_span, flown_reference
from mjswarm.export.refit import Refit, refit
from mjswarm.flight.vehicle import default_vehicle

LIMITS = Limits.for_vehicle(default_vehicle())


def _rest_to_rest(p0, p1, t0: float, t1: float) -> Trajectory:
    """One degree-7 piece from rest at p0 to rest at p1 (C³ ends: four equal points each)."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    ctrl = np.array([p0] * 4 + [p1] * 4)[None]
    return Trajectory(np.array([t0, t1]), ctrl)


def _wiggle(seed: int = 0, pieces: int = 12, h: float = 0.4) -> Trajectory:
    """A C⁰ random curve around 1.5 m altitude, pieces h s long (starts and ends anywhere)."""
    rng = np.random.default_rng(seed)
    ctrl = rng.uniform(-0.3, 0.3, (pieces, DEGREE + 1, 3)) + np.array([0.0, 0.0, 1.5])
    ctrl[1:, 0] = ctrl[:-1, -1]
    return Trajectory(np.arange(pieces + 1) * h, ctrl)


def _zigzag(points, h: float = 1.0) -> Trajectory:
    """Rest-to-rest pieces through ``points`` (m), ``h`` s each: C³ like a flown reference."""
    pts = np.asarray(points, dtype=float)
    ctrl = np.stack([np.array([a] * 4 + [b] * 4) for a, b in zip(pts[:-1], pts[1:], strict=True)])
    return Trajectory(np.arange(len(pts)) * h, ctrl)


ZIGZAG = [[0, 0, 1.5], [1, 1, 1.5], [2, -1, 1.5], [3, 1, 1.6], [4, -1, 1.4], [5, 0, 1.5]]


def _figures(traj: Trajectory, drone: int = 7, pos_error: float = 0.0):
    fit = Refit(traj, pos_error, 0.0, 0.0, 0)
    return measure(drone, fit, poly4d_pieces(traj))


def _failing(fig) -> set[str]:
    return {c.__name__ for c in CHECKS if c(fig, LIMITS) is not None}


# ---------------------------------------------------------------------- power basis
def test_bernstein_to_power_matrix_reproduces_the_basis():
    u = np.linspace(0.0, 1.0, 11)
    power = np.vander(u, DEGREE + 1, increasing=True) @ bernstein_to_power(DEGREE)
    np.testing.assert_allclose(power, bernstein.basis(DEGREE, u), atol=1e-13)


def test_power_coefficients_in_local_time_equal_the_bernstein_form_and_derivatives():
    traj = _wiggle(seed=3)
    traj = Trajectory(traj.knots * 0.7 + 2.0, traj.ctrl)  # uneven absolute start, h = 0.28 s
    h, coef = power_coefficients(traj)
    for k in range(traj.n_segments):
        local = np.linspace(0.0, h[k], 9)[:-1]  # the curve is only C⁰ at the knots
        want = traj.sample(traj.knots[k] + local, 3)  # (4, 8, 3)
        c = coef[k]  # (3, 8), constant first
        for r in range(4):
            got = np.stack([np.polyval(np.polyder(c[a][::-1], r), local) for a in range(3)], 1)
            scale = max(1.0, float(np.max(np.abs(want[r]))))
            np.testing.assert_allclose(got, want[r], atol=1e-9 * scale, err_msg=f"piece {k} r {r}")


def test_poly4d_rows_are_duration_then_x_y_z_yaw_coefficients_with_zero_yaw():
    traj = _wiggle(seed=1, pieces=3)
    rows = poly4d_pieces(traj)
    h, coef = power_coefficients(traj)
    assert rows.dtype == np.float32 and rows.shape == (3, PIECE_FLOATS)
    np.testing.assert_array_equal(rows[:, 0], h.astype(np.float32))
    np.testing.assert_array_equal(rows[:, 1:9], coef[:, 0].astype(np.float32))
    np.testing.assert_array_equal(rows[:, 17:25], coef[:, 2].astype(np.float32))
    assert not rows[:, 25:].any()


def test_float32_horner_follows_the_float64_fit_to_micrometres():
    traj = _wiggle(seed=2)
    t = (np.arange(2000) + 0.5) * traj.t_end / 2000  # off the knots (the curve is C⁰ there)
    f32 = evaluate32(poly4d_pieces(traj), t, 2)
    f64 = evaluate64(traj, t, 2)
    assert np.max(np.abs(f32[0] - f64[0])) < 5e-5
    assert np.max(np.abs(f32[1] - f64[1])) < 5e-3


def test_piece_lookup_is_the_firmwares_and_holds_the_end_with_zero_derivatives():
    rows = poly4d_pieces(_rest_to_rest([0, 0, 1], [1, 0, 1], 0.0, 0.5))
    rows = np.concatenate((rows, poly4d_pieces(_rest_to_rest([1, 0, 1], [1, 2, 1], 0.0, 1.0))))
    piece, local, done = locate32(rows[:, 0], np.array([0.0, 0.5, 0.75, 1.5, 3.0]))
    assert piece.tolist() == [0, 0, 1, 1, 1]  # a piece is closed on the right
    np.testing.assert_allclose(local, [0.0, 0.5, 0.25, 1.0, 1.0], atol=1e-7)
    assert done.tolist() == [False, False, False, False, True]
    after = evaluate32(rows, np.array([3.0]), 2)
    np.testing.assert_allclose(after[0, 0], [1, 2, 1], atol=1e-6)
    assert not after[1:].any()


# ---------------------------------------------------------------------- reference and refit
def test_flown_reference_is_each_commit_from_its_takeover():
    hover = Trajectory.hover(np.array([0.0, 0.0, 1.5]), 0.0, 1.0)
    a = hover.splice(_rest_to_rest([0, 0, 1.5], [2, 0, 1.5], 0.5, 2.5), 0.5)
    b = a.splice(_rest_to_rest(a.sample(1.5, 0)[0], [2, 1, 1.5], 1.5, 3.5), 1.5)
    b = b.drop_before(1.0)  # the mission forgets old segments; the log still has them
    flown = flown_reference([Commit(0.0, 0.0, hover), Commit(0.3, 0.5, a), Commit(1.2, 1.5, b)])
    t = np.linspace(0.0, 4.0, 81)
    want = np.where((t < 1.5)[:, None], a.sample(t, 0)[0], b.sample(t, 0)[0])
    np.testing.assert_allclose(flown.sample(t, 0)[0], want, atol=1e-12)
    assert active_span(flown) == (0.0, 3.5)


def test_refit_is_c3_at_its_joints_and_matches_the_ends():
    ref = _rest_to_rest([-4, 0, 1.5], [4, 1, 1.5], 0.3, 6.3)
    ref = Trajectory.hover(np.array([-4.0, 0.0, 1.5]), 0.0, 0.3).splice(ref, 0.3)
    fit = refit(ref, 0.0, 6.3, 0.02)
    tr = fit.trajectory
    assert 2 <= fit.pieces <= MAX_PIECES and fit.pos_error < 1e-3
    for r in range(4):
        d = bernstein.derivative_ctrl(tr.ctrl, r, tr.durations[:, None, None])
        jumps = np.abs(d[1:, 0] - d[:-1, -1]) / (1.0 + np.abs(d[1:, 0]))
        assert np.max(jumps) < 1e-6, f"derivative {r} jumps at a joint"
    ends = tr.sample(np.array([0.0, 6.3]), 3)
    np.testing.assert_allclose(ends[0], [[-4, 0, 1.5], [4, 1, 1.5]], atol=1e-9)
    np.testing.assert_allclose(ends[1:], 0.0, atol=1e-6)


def test_a_drone_that_never_moves_exports_two_hover_pieces():
    ref = Trajectory.hover(np.array([1.0, 2.0, 1.5]), 0.0, 3.0)
    (d,) = export_references([ref], np.array([[1.0, 2.0, 1.5]]), LIMITS)
    assert d.figures.pieces == 2 and d.figures.pos_error < 1e-9 and d.figures.speed < 1e-9
    np.testing.assert_allclose(evaluate32(d.rows, np.array([0.0, 0.7, 5.0]), 0)[0],
                               [[1.0, 2.0, 1.5]] * 3, atol=1e-6)  # fmt: skip


def test_refit_halves_pieces_until_the_bound_holds():
    ref = _zigzag(ZIGZAG, h=1.3)  # its knots are not on the uniform start grid
    coarse = refit(ref, 0.0, ref.t_end, tol=1.0)
    fine = refit(ref, 0.0, ref.t_end, tol=1e-5)
    assert fine.pieces > coarse.pieces and fine.pieces <= MAX_PIECES
    assert fine.pos_error < coarse.pos_error


# ---------------------------------------------------------------------- checks
def test_a_smooth_export_passes_every_check():
    fig = _figures(_two(_rest_to_rest([-4, 0, 1.5], [4, 0, 1.5], 0.0, 8.0)))
    assert refusals([fig], LIMITS) == []
    assert fig.bytes == 2 * PIECE_BYTES and fig.float32_error < 1e-5


def _cut(traj: Trajectory, breaks) -> Trajectory:
    """The same one-piece curve cut at ``breaks`` (s)."""
    br = np.asarray(breaks, dtype=float)
    return Trajectory(br, traj.pieces_on(br))


def _many_pieces() -> Trajectory:
    return _cut(_rest_to_rest([0, 0, 1.5], [3, 0, 1.5], 0.0, 8.0), np.arange(33) * 0.25)


def _short_piece() -> Trajectory:
    return _cut(_rest_to_rest([0, 0, 1.5], [1, 0, 1.5], 0.0, 2.0), [0.0, 1.0, 1.005, 2.0])


def _two(traj: Trajectory) -> Trajectory:
    """``traj`` (one piece) cut in two halves: an export must have two pieces at least."""
    return _cut(traj, [traj.t_start, 0.5 * (traj.t_start + traj.t_end), traj.t_end])


CASES = {
    "check_memory": (_many_pieces, "32 pieces (4224 bytes)"),
    "check_durations": (_short_piece, "a piece of 5.0 ms"),
    "check_pieces": (lambda: _rest_to_rest([0, 0, 1.5], [1, 0, 1.5], 0.0, 2.0), "1 piece"),
    "check_speed": (lambda: _two(_rest_to_rest([0, 0, 1.5], [8, 0, 1.5], 0.0, 4.0)), "speed"),
    "check_accel": (
        lambda: _two(_rest_to_rest([0, 0, 1.5], [0.5, 0, 1.5], 0.0, 0.6)),
        "acceleration",
    ),
    "check_float32": (  # far from the origin: float32 has ~8 mm steps at 100 km
        lambda: _two(_rest_to_rest([1e5, 0, 1.5], [1e5 + 3, 0, 1.5], 0.0, 4.0)),
        "float32 evaluation",
    ),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_each_check_refuses_its_case_in_one_line_naming_the_drone(name):
    make, words = CASES[name]
    fig = _figures(make(), drone=7)
    assert _failing(fig) == {name}
    (line,) = refusals([fig], LIMITS)
    assert line.startswith("drone 7: ") and words in line and "\n" not in line


def test_refit_check_refuses_a_refit_off_the_reference_by_more_than_the_bound():
    ref = _zigzag(ZIGZAG, h=1.5)  # too many turns for 2 pieces
    fit = refit(ref, 0.0, ref.t_end, 0.02, max_pieces=2)
    fig = measure(3, fit, poly4d_pieces(fit.trajectory))
    assert fit.pos_error > 0.02
    line = check_refit(fig, LIMITS)
    assert line is not None and line.startswith("drone 3: refit off") and "20 mm" in line
    assert check_refit(fig, Limits(LIMITS.speed_max, LIMITS.accel_max, bound=1.0)) is None


def test_check_limits_are_the_firmwares_and_the_vehicles():
    v = default_vehicle()
    assert (LIMITS.max_pieces, LIMITS.memory_bytes, LIMITS.min_duration) == (31, 4096, 0.01)
    assert (LIMITS.bound, LIMITS.float32_bound) == (0.02, 0.001)
    assert (LIMITS.speed_max, LIMITS.accel_max) == (v.speed_max, v.accel_max)
    assert MAX_PIECES * PIECE_BYTES <= MEMORY_BYTES < (MAX_PIECES + 1) * PIECE_BYTES
    assert set(CHECKS) == {
        check_memory, check_pieces, check_durations, check_speed, check_accel, check_refit,
        check_float32,
    }  # fmt: skip


# ---------------------------------------------------------------------- files
def test_csv_read_back_as_uav_trajectory_reads_it_gives_the_same_float32_pieces(tmp_path):
    rows = poly4d_pieces(_wiggle(seed=6, pieces=5))
    path = tmp_path / "cf0.csv"
    crazyswarm.write_csv(path, rows)
    header = path.read_text().splitlines()[0].split(",")
    assert header[0] == "Duration" and header[1] == "x^0" and header[-1] == "yaw^7"
    data = np.loadtxt(path, delimiter=",", skiprows=1)  # as crazyflie_py's loadcsv
    assert data.shape == (5, PIECE_FLOATS)
    np.testing.assert_array_equal(data.astype(np.float32).view(np.uint32), rows.view(np.uint32))
    assert math.isclose(data[:, 0].sum(), float(rows[:, 0].astype(np.float64).sum()))


def test_crazyflies_yaml_lists_every_robot_with_uri_and_initial_position():
    starts = np.array([[-4.0, 0.0, 1.5], [0.25, -4.0, 1.5]])
    doc = yaml.safe_load(crazyswarm.swarm_yaml(starts))
    assert doc["fileversion"] == 3
    assert list(doc["robots"]) == ["cf0", "cf1"]
    for i, (name, robot) in enumerate(doc["robots"].items()):
        assert robot["uri"].startswith("radio://") and robot["enabled"] is True
        assert robot["initial_position"] == [starts[i, 0], starts[i, 1], 0.0], name
        assert robot["type"] in doc["robot_types"]
    assert doc["robots"]["cf0"]["uri"] != doc["robots"]["cf1"]["uri"]


def test_fly_script_uploads_each_csv_and_starts_absolute_trajectories():
    starts = np.array([[-4.0, 0.0, 1.5], [4.0, 0.0, 1.5]])
    tree = ast.parse(crazyswarm.fly_script("task2", starts))
    calls = {n.func.attr: n for n in ast.walk(tree) if isinstance(n, ast.Call)
             and isinstance(n.func, ast.Attribute)}  # fmt: skip
    assert {"uploadTrajectory", "startTrajectory", "takeoff", "goTo", "land"} <= set(calls)
    relative = {k.arg: k.value for k in calls["startTrajectory"].keywords}["relative"]
    assert isinstance(relative, ast.Constant) and relative.value is False
    assigns = {t.id: n.value for n in tree.body if isinstance(n, ast.Assign) for t in n.targets}
    assert ast.literal_eval(assigns["STARTS"]) == {"cf0": [-4.0, 0.0, 1.5], "cf1": [4.0, 0.0, 1.5]}


def test_cflib_trajectory_memory_packs_the_csv_float32_values_bit_for_bit(tmp_path):
    pytest.importorskip("cflib")
    from mjswarm.export.cflib_bytes import cflib_bytes

    rows = poly4d_pieces(_wiggle(seed=7, pieces=MAX_PIECES))
    path = tmp_path / "cf0.csv"
    crazyswarm.write_csv(path, rows)
    read = crazyswarm.read_csv(path)
    packed = cflib_bytes(read)
    assert len(packed) == MAX_PIECES * PIECE_BYTES <= MEMORY_BYTES
    assert packed == poly4d_bytes(rows)
    back = np.frombuffer(packed, dtype="<f4").reshape(MAX_PIECES, PIECE_FLOATS)
    np.testing.assert_array_equal(back[:, -1].view(np.uint32), rows[:, 0].view(np.uint32))
    np.testing.assert_array_equal(back[:, :-1].view(np.uint32), rows[:, 1:].view(np.uint32))
