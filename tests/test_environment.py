"""Disturbances: each effect against its source model, statistics, off = unchanged."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from aero_reference import downwash_force, drag_force, ground_effect_wrench, rotor_speeds
from scipy.optimize import brentq

from mjswarm.errors import ConfigError
from mjswarm.flight.control import Gains, Reference, quat_to_rotation
from mjswarm.flight.disturbances import Disturbances
from mjswarm.flight.disturbances.aero import default_coefficients, wrench_kernel
from mjswarm.flight.disturbances.sensing import CommitLink
from mjswarm.flight.disturbances.wind import WindField, dryden_lengths
from mjswarm.flight.sim import Swarm
from mjswarm.flight.vehicle import GRAVITY, default_vehicle
from mjswarm.mission import run_mission
from mjswarm.mission.result import MissionResult
from mjswarm.scenario import SCENARIO_DIR, base_task, load_scenario, parse_scenario
from mjswarm.scenario.environment import EnvironmentOptions, load_environment, parse_environment

REPO = Path(__file__).resolve().parent.parent
GOLDEN = Path(__file__).resolve().parent / "data" / "undisturbed_results.json"
DT = 0.002  # s, physics step
VEHICLE = default_vehicle()
MASS = VEHICLE.mass
GAINS = Gains()
AERO = default_coefficients()
DW_MODEL = (AERO.downwash, AERO.prop_radius, AERO.downwash_range, AERO.downwash_min_width,
            AERO.downwash_min_dz)  # fmt: skip


def env_of(block: dict, n: int, seed: int = 0) -> Disturbances:
    return Disturbances(parse_environment(block, "test"), n, VEHICLE, DT, seed)


def hover(starts: np.ndarray, block: dict, steps: int = 4000) -> tuple[Swarm, np.ndarray]:
    """Hold every drone at its start under ``block``; the swarm and the last rotor thrusts."""
    env = env_of(block, len(starts))
    swarm = Swarm(starts, disturbances=env)
    ref = Reference.hover(starts)
    for _ in range(steps):
        thrusts = swarm.step(ref)
    return swarm, thrusts


def comparable(res: MissionResult) -> dict:
    d = json.loads(json.dumps(res.to_dict()))
    d.pop("wall_time"), d.pop("cpu_time"), d.pop("environment")
    for drone in d["drones"]:
        drone.pop("cpu_time")
    return d


# ------------------------------------------------------------------ downwash
def test_a_drone_under_another_sinks_and_needs_the_models_extra_thrust() -> None:
    starts = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 2.0]])  # drone 1 hovers 1 m above drone 0
    swarm, thrusts = hover(starts, {"downwash": {}})
    model = DW_MODEL

    def push(sink: float) -> float:  # N, downward force at the sunk equilibrium
        pos = starts - np.array([[0.0, 0.0, sink], [0.0, 0.0, 0.0]])
        return -float(downwash_force(pos, *model)[0, 2])

    # Equilibrium: the z loop's restoring force m kz s balances the model's push at Δz = 1 + s.
    sink = brentq(lambda s: MASS * GAINS.kx[2] * s - push(s), 0.0, 0.5)
    pos = swarm.state().pos
    assert 1.0 - pos[0, 2] == pytest.approx(sink, rel=1e-3)
    assert thrusts[0].sum() == pytest.approx(MASS * GRAVITY + push(sink), rel=1e-3)
    assert push(sink) > 0.05  # gym-pybullet-drones: 2267.18 (r/4Δz)² ≈ 0.06 N at Δz ≈ 1.12 m
    assert pos[1] == pytest.approx(starts[1], abs=1e-9)  # the upper drone feels nothing
    assert thrusts[1].sum() == pytest.approx(MASS * GRAVITY, rel=1e-9)


def test_downwash_follows_the_published_formula_and_vanishes_beside_or_above() -> None:
    c1, c2, c3 = AERO.downwash
    r = AERO.prop_radius
    pos = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 1.5], [20.0, 0.0, 1.5]])  # 2: out of range
    f = downwash_force(pos, *DW_MODEL)
    beta = c2 * 1.5 + c3
    expected = c1 * (r / (4 * 1.5)) ** 2 * math.exp(-0.5 * (0.05 / beta) ** 2)
    assert f[0] == pytest.approx([0.0, 0.0, -expected], rel=1e-12)
    assert np.all(f[1:] == 0.0)  # above, or beside at the same height: no wake


def test_side_by_side_drones_feel_a_bounded_wake() -> None:
    # One drone 1 mm above another, 0.4 m beside: the fit's (r/4Δz)² would give ~100 N.
    pos = np.array([[0.0, 0.0, 1.5], [0.4, 0.0, 1.501]])
    f = downwash_force(pos, *DW_MODEL)[0, 2]
    c1, c2, c3 = AERO.downwash
    beta = abs(c2 * 0.001 + c3)
    floored = c1 * (AERO.prop_radius / (4 * AERO.downwash_min_dz)) ** 2
    assert -f == pytest.approx(floored * math.exp(-0.5 * (0.4 / beta) ** 2), rel=1e-9)
    assert -f < 0.05 * MASS * GRAVITY


def test_compiled_kernel_equals_the_numpy_reference_functions() -> None:
    rng = np.random.default_rng(3)
    n = 7
    pos = rng.uniform([-0.3, -0.3, 0.02], [0.3, 0.3, 1.5], (n, 3))
    vel = rng.normal(size=(n, 3))
    quat = rng.normal(size=(n, 4)) * [4, 1, 1, 1]
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    thrusts = rng.uniform(0.0, 0.15, (n, 4))
    wind = np.array([0.5, -1.0, 0.2])
    rot = quat_to_rotation(quat)
    rp = np.ascontiguousarray(VEHICLE.rotor_positions)
    dw = DW_MODEL
    drag = ((1e-6, 2e-6, 3e-6), (0.01, 0.02, 0.03))
    ge = (AERO.prop_radius, AERO.ground_effect, AERO.ground_effect_max_gain)
    omega = rotor_speeds(thrusts, AERO.thrust_coeff).sum(axis=1)
    f_ge, t_ge = ground_effect_wrench(pos, rot, thrusts, rp, *ge)
    want_f = downwash_force(pos, *dw) + drag_force(vel - wind, rot, omega, *drag) + f_ge
    args = (
        np.array([True, True, True]),
        np.array([*dw[0], *dw[1:]]),
        np.array([AERO.thrust_coeff, *drag[0], *drag[1]]),
        np.array(ge),
    )
    force, torque, down = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
    wrench_kernel(pos, vel, quat, thrusts, wind, rp, *args, force, torque, down)
    np.testing.assert_allclose(force, want_f, rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(torque, t_ge, rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(down, downwash_force(pos, *dw), rtol=1e-12, atol=0)


# ------------------------------------------------------------------ wind and drag
def test_steady_wind_gives_the_offset_the_position_gain_predicts() -> None:
    start = np.array([[0.0, 0.0, 1.5]])
    wind = 2.0  # m/s along +x
    swarm, thrusts = hover(start, {"wind": {"mean": [wind, 0.0, 0.0]}})
    st = swarm.state()
    rot = quat_to_rotation(st.quat)
    omega = rotor_speeds(thrusts, AERO.thrust_coeff).sum(axis=1)
    force = drag_force(st.vel - [wind, 0, 0], rot, omega, AERO.rotor_drag, AERO.body_drag)
    offset = st.pos[0] - start[0]
    # Lee SE(3) without an integrator: m kx e = F at steady state, downwind.
    assert offset[0] > 0
    assert offset[0] == pytest.approx(force[0, 0] / (MASS * GAINS.kx[0]), rel=1e-3)
    # The same from the hover rotor speed alone (Förster's k_xy · Σω · w): within 1 %.
    omega_hover = 4 * math.sqrt(VEHICLE.hover_thrust / AERO.thrust_coeff)
    simple = AERO.rotor_drag[0] * omega_hover * wind / (MASS * GAINS.kx[0])
    assert offset[0] == pytest.approx(simple, rel=0.01)
    assert abs(offset[1]) < 1e-9


def test_drag_makes_a_drone_lag_a_constant_velocity_reference_by_its_amount() -> None:
    v = np.array([[1.0, 0.0, 0.0]])  # m/s
    start = np.array([[0.0, 0.0, 1.5]])
    swarm = Swarm(start, disturbances=env_of({"drag": {}}, 1))
    zeros = np.zeros((1, 3))
    for k in range(4000):
        ref = Reference(start + v * k * DT, v, zeros, zeros, zeros, np.zeros(1))
        thrusts = swarm.step(ref)
    lag = (start + v * 4000 * DT - swarm.state().pos)[0, 0]  # reference at the state's time
    omega = rotor_speeds(thrusts, AERO.thrust_coeff).sum()
    assert lag > 0
    assert lag == pytest.approx(AERO.rotor_drag[0] * omega * 1.0 / (MASS * GAINS.kx[0]), rel=0.01)


# ------------------------------------------------------------------ ground effect
def test_ground_effect_lifts_a_low_hover_by_the_models_amount() -> None:
    h0 = 0.1  # m, rotor plane at the CoM (rotor_z = 0)
    swarm, thrusts = hover(np.array([[0.0, 0.0, h0]]), {"ground_effect": {}})
    c, r = AERO.ground_effect, AERO.prop_radius

    def gain(h: float) -> float:
        return min(c * (r / (4 * h)) ** 2, AERO.ground_effect_max_gain)

    # Equilibrium: commanded m (g − kz e), amplified by 1 + gain, carries the weight.
    rise = brentq(lambda e: (GRAVITY - GAINS.kx[2] * e) * (1 + gain(h0 + e)) - GRAVITY, 0, 0.1)
    z = swarm.state().pos[0, 2]
    assert z - h0 == pytest.approx(rise, rel=1e-3)
    assert rise > 0.01
    assert thrusts.sum() == pytest.approx(MASS * GRAVITY / (1 + gain(z)), rel=1e-4)


# ------------------------------------------------------------------ Dryden gusts
def _gusts(seed: int, steps: int, sigma=(0.4, 0.3, 0.2), length=(2.0, 2.0, 1.0)) -> np.ndarray:
    field = WindField(np.zeros(3), sigma, length, 1.0, DT, np.random.default_rng(seed))
    return np.array([field.next().copy() for _ in range(steps)])


def test_dryden_gusts_have_the_specified_standard_deviations() -> None:
    sigma = np.array([0.4, 0.3, 0.2])
    # 4 seeds × 400 s ≈ 800 time constants (T_u = 2 s): the relative standard error of a
    # standard deviation is ≈ √(T / 400 s) / 2 ≈ 2.5 %; tolerance ≈ 3 standard errors.
    runs = np.concatenate([_gusts(seed, 200_000) for seed in range(4)])
    np.testing.assert_allclose(runs.std(axis=0), sigma, rtol=0.08)
    mean = runs.mean(axis=0)
    assert np.all(np.abs(mean) < 0.25 * sigma), mean


def test_dryden_u_gust_decorrelates_over_its_time_constant() -> None:
    lag = int(1.0 / DT)  # T_u = L / V = 1 s
    rhos = []
    for seed in range(4):  # 4 × 800 s: standard error of each estimate ≈ 0.05, of the mean 0.025
        u = _gusts(seed, 400_000, sigma=(1.0, 0.0, 0.0), length=(1.0, 1.0, 1.0))[:, 0]
        rhos.append(np.corrcoef(u[:-lag], u[lag:])[0, 1])
    assert float(np.mean(rhos)) == pytest.approx(math.exp(-1.0), abs=0.08)


def test_dryden_gusts_are_reproducible_by_seed() -> None:
    a, b, c = _gusts(7, 2000), _gusts(7, 2000), _gusts(8, 2000)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)


def test_wind_seed_defaults_to_the_mission_seed() -> None:
    block = {"wind": {"sigma": [0.5, 0.5, 0.5]}}
    w = [env_of(block, 1, seed=s) for s in (0, 0, 1)]
    series = []
    for e in w:
        rows = []
        for _ in range(50):
            e.apply(np.zeros((1, 6)), np.zeros((1, 3)), np.zeros((1, 3)),
                    np.array([[1.0, 0, 0, 0]]), np.full((1, 4), 0.08))  # fmt: skip
            rows.append(e.wind.copy())
        series.append(np.array(rows))
    assert np.array_equal(series[0], series[1]) and not np.allclose(series[0], series[2])


def test_default_scale_lengths_are_mil_f_8785c_low_altitude() -> None:
    lu, lv, lw = dryden_lengths(1.5)
    h_ft = 1.5 / 0.3048
    assert lw == 1.5 and lu == lv
    assert lu == pytest.approx(h_ft / (0.177 + 0.000823 * h_ft) ** 1.2 * 0.3048, rel=1e-12)


# ------------------------------------------------------------------ sensing
def test_sensing_noise_has_the_specified_statistics() -> None:
    n, steps = 4, 20_000
    env = env_of({"sensing": {"position_noise": 0.01, "velocity_noise": 0.05, "seed": 3}}, n)
    pos, vel = np.ones((n, 3)), -np.ones((n, 3))
    seen = np.array([np.hstack(env.observe(pos, vel)) for _ in range(steps)])  # (S, N, 6)
    err = (seen - np.hstack([pos, vel])).reshape(-1, 6)
    sigma = np.repeat([0.01, 0.05], 3)
    std_err = 1.0 / math.sqrt(2 * len(err))  # relative standard error of a std estimate
    np.testing.assert_allclose(err.std(axis=0), sigma, rtol=5 * std_err)
    mean = err.mean(axis=0)
    assert np.all(np.abs(mean) < 5 * sigma / math.sqrt(len(err))), mean
    corr = np.corrcoef(err[:-1, 0], err[1:, 0])[0, 1]  # white: no correlation step to step
    assert abs(corr) < 5 / math.sqrt(len(err))


def test_sensing_latency_shows_the_state_of_that_many_steps_ago() -> None:
    env = env_of({"sensing": {"latency": 0.01}}, 2)  # 5 steps
    history = [np.full((2, 3), float(k)) for k in range(12)]
    seen = [env.observe(p, -p)[0].copy() for p in history]
    for k, s in enumerate(seen):
        np.testing.assert_array_equal(s, history[max(k - 5, 0)])


def test_commit_link_delivers_after_the_delay() -> None:
    link = CommitLink(3, delay=0.05, drop=0.0, rng=np.random.default_rng(0))
    link.publish(0, 1, t=1.0)
    assert link.view(1, 1.049)[0] == 0 and link.view(2, 1.049)[0] == 0
    assert link.view(1, 1.05)[0] == 1 and link.view(2, 1.05)[0] == 1
    assert link.view(0, 0.0)[0] == 1  # a drone knows its own commit at once


def test_commit_link_drops_messages_at_the_given_rate() -> None:
    p, count = 0.2, 4000
    link = CommitLink(2, delay=0.0, drop=p, rng=np.random.default_rng(1))
    lost = 0
    for v in range(1, count + 1):
        link.publish(0, v, t=float(v))
        lost += int(link.view(1, float(v))[0] != v)
    assert lost / count == pytest.approx(p, abs=5 * math.sqrt(p * (1 - p) / count))


def test_late_commits_cost_rejections_not_separation() -> None:
    sc = base_task(4).with_options(deterministic_iterations=6)
    late = sc.with_environment(parse_environment({"sensing": {"commit_delay": 0.2}}, "test"))
    res = run_mission(late, check_invariant=True)
    base = run_mission(sc)
    assert res.invariant_violations == 0
    assert res.min_separation > 2 * VEHICLE.collision_half_size[0]
    assert res.rejected_plans > base.rejected_plans


# ------------------------------------------------------------------ off = unchanged
# The golden file was flown on a CPU with AVX-512; a CPU of another class differs in the last bits
# (Ipopt's linear algebra, MuJoCo's kernels), and in a closed loop a last-bit difference can flip
# one CCP acceptance or one commit check. So the file is compared with tolerances sized from the
# drift measured between the AVX-512 machine that wrote it and an AVX2-only one:
# outcome and failure reason exact (a flip is a regression on any CPU); mission time within 2 %
# (measured: at most 0.9 %, task5 7.342 vs 7.274 s), each drone's arrival within 10 % (measured:
# at most 5.2 %, a task5 drone that gave way in another order: 7.342 vs 6.958 s); the smallest
# separation within 5 mm (measured: < 1e-8 m); iteration and replan counts within 10 % + 2
# (measured: at most 7.4 %, task3 54 vs 58 accepted). Bit-identity on one CPU is tested elsewhere
# (two processes, one of them loaded: test_compute.py).
TIME_RTOL = 0.02  # relative, mission time
ARRIVAL_RTOL = 0.10  # relative, each drone's arrival time
SEPARATION_ATOL = 0.005  # m
COUNT_RTOL, COUNT_ATOL = 0.10, 2  # counts of CCP iterations and replans
COUNTS = ("replans", "rejected_plans", "ccp_iterations", "accepted_iterations", "starvation")


def assert_close_to_golden(got: dict, want: dict) -> None:
    assert (got["success"], got["reason"], got["n_drones"]) == (
        want["success"], want["reason"], want["n_drones"]
    )
    for key in ("mission_time", "sim_time"):
        assert got[key] == pytest.approx(want[key], rel=TIME_RTOL), key
    for g, w in zip(got["arrival_times"], want["arrival_times"], strict=True):
        assert (g is None) == (w is None) and (w is None or g == pytest.approx(w, rel=ARRIVAL_RTOL))
    assert got["min_separation"] == pytest.approx(want["min_separation"], abs=SEPARATION_ATOL)
    for key in COUNTS:
        assert abs(got[key] - want[key]) <= COUNT_RTOL * want[key] + COUNT_ATOL, (
            key, got[key], want[key]
        )
    assert [d["task"] for d in got["drones"]] == [d["task"] for d in want["drones"]]
    assert [d["params"] for d in got["drones"]] == [d["params"] for d in want["drones"]]


@pytest.mark.parametrize("name", ["task0", "task1", "task2", "task3", "task4", "task5", "circle12"])
def test_without_environment_results_stay_close_to_those_before_issue_15(name: str) -> None:
    golden = json.loads(GOLDEN.read_text())["results"]
    sc = load_scenario(SCENARIO_DIR / f"{name}.yaml")
    # The golden file was flown with the Ipopt backend (then the default), before the compute
    # model added fields to the result: compare those fields.
    res = run_mission(sc.with_options(deterministic_iterations=6, planner="ipopt"))
    assert res.environment is None
    assert_close_to_golden(comparable(res), golden[sc.name])


def test_an_environment_of_zero_magnitude_flies_bit_identically() -> None:
    zero = {
        "wind": {"mean": [0, 0, 0]},
        "drag": {"rotor": [0, 0, 0], "body": [0, 0, 0]},
        "ground_effect": {"coefficient": 0},
        "sensing": {"position_noise": 0, "latency": 0},
    }
    sc = base_task(3).with_options(deterministic_iterations=6)
    res = run_mission(sc.with_environment(parse_environment(zero, "test")))
    assert res.environment is not None and set(res.environment) == set(zero)
    assert comparable(res) == comparable(run_mission(sc))


def test_mission_result_records_the_environment_as_flown() -> None:
    sc = base_task(0).with_options(deterministic_iterations=3)
    res = run_mission(sc.with_environment(parse_environment({"downwash": True}, "test")))
    assert res.environment == {
        "downwash": {
            "coefficients": list(AERO.downwash),
            "prop_radius": AERO.prop_radius,
            "horizontal_range": AERO.downwash_range,
        }
    }
    json.dumps(res.to_dict())


# ------------------------------------------------------------------ schema and CLI
def test_environment_block_round_trips_through_yaml(tmp_path: Path) -> None:
    from mjswarm.scenario import write_scenario

    env = parse_environment(
        {"wind": {"mean": [1, 2, 0], "sigma": [0.1, 0.1, 0.05], "seed": 4}, "downwash": {}}, "t"
    )
    sc = base_task(1).with_environment(env)
    write_scenario(tmp_path / "s.yaml", sc)
    back = load_scenario(tmp_path / "s.yaml")
    assert back.environment == env
    assert back.environment.wind.mean == (1.0, 2.0, 0.0)  # type: ignore[union-attr]
    assert base_task(1).environment == EnvironmentOptions()


def test_an_environment_file_loads(tmp_path: Path) -> None:
    path = tmp_path / "env.yaml"
    path.write_text("wind:\n  mean: [1.0, 0.0, 0.0]\ndrag: {}\n")
    env = load_environment(path)
    assert env.effects() == ["wind", "drag"]


BAD_BLOCKS = [
    ("3", "environment: expected a mapping"),
    ("{storm: {}}", "environment: unknown field(s) ['storm']"),
    ("{wind: {speed: 3}}", "environment.wind: unknown field(s) ['speed']"),
    ("{wind: {mean: [1, 2]}}", "environment.wind.mean: expected a list of 3 finite numbers"),
    ("{wind: {sigma: [0.1, -0.1, 0]}}", "environment.wind.sigma: expected a list of 3 numbers ≥ 0"),
    ("{wind: {seed: -1}}", "environment.wind.seed: expected null or an integer ≥ 0"),
    ("{downwash: 1}", "environment.downwash: expected a mapping"),
    ("{drag: {rotor: [1, .nan, 1]}}", "environment.drag.rotor[1]: expected a finite number"),
    ("{sensing: {commit_drop: 1.0}}", "environment.sensing.commit_drop: expected a probability"),
    ("{sensing: {latency: -0.01}}", "environment.sensing.latency: expected a finite number ≥ 0"),
    ("{ground_effect: {coefficient: true}}", "environment.ground_effect.coefficient: expected"),
]


@pytest.mark.parametrize(("block", "message"), BAD_BLOCKS)
def test_malformed_environment_blocks_are_one_line_and_exit_2(
    tmp_path: Path, block: str, message: str
) -> None:
    path = tmp_path / "bad.yaml"
    text = (SCENARIO_DIR / "task1.yaml").read_text() + f"\nenvironment: {block}\n"
    path.write_text(text)
    out = subprocess.run(
        [sys.executable, "-m", "mjswarm.scenario", "check", str(path)],
        cwd=REPO, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert out.returncode == 2
    assert out.stdout == ""
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and str(path) in lines[0], out.stderr


def test_commit_messages_with_the_sequential_protocol_are_rejected() -> None:
    raw = {
        "drones": [{"start": [0, 0, 1], "goal": [1, 0, 1]}],
        "simulation": {"protocol": "sequential"},
        "environment": {"sensing": {"commit_drop": 0.1}},
    }
    with pytest.raises(ConfigError, match="commit_delay/commit_drop: expected 0"):
        parse_scenario(raw, "s.yaml")


def test_options_built_in_code_are_validated_too() -> None:
    from mjswarm.scenario.environment import WindOptions

    with pytest.raises(ConfigError, match=r"environment\.wind\.mean"):
        WindOptions(mean=(1.0, math.inf, 0.0))
    assert dataclasses.replace(WindOptions(), mean=[1, 0, 0]).mean == (1.0, 0.0, 0.0)


# ------------------------------------------------------------------ recording
def test_recording_holds_the_wind_vector_and_the_downwash_per_drone(tmp_path: Path) -> None:
    from test_record import _rrd_verify, _temporal

    from mjswarm.review.record import drone_entity

    block = {"wind": {"mean": [1.0, 0.0, 0.0], "sigma": [0.2, 0.2, 0.1]}, "downwash": {}}
    sc = base_task(2).with_options(deterministic_iterations=3)
    path = tmp_path / "env.rrd"
    res = run_mission(sc.with_environment(parse_environment(block, "test")), record_path=path)
    assert _rrd_verify(path).returncode == 0
    steps, _, wind = _temporal(path, "/plots/environment/wind", "Scalars:scalars")
    poses, _, _ = _temporal(path, f"/world/drones/{drone_entity(0)}", "Transform3D:translation")
    assert len(steps) == len(poses) > 100
    w = np.array(wind)  # (K, 3) m/s
    assert w.shape == (len(steps), 3)
    assert w[:, 0].mean() == pytest.approx(1.0, abs=0.2) and w[:, 0].std() > 0.05
    _, _, arrows = _temporal(path, "/world/wind", "Arrows3D:vectors")
    np.testing.assert_allclose(np.array([a[0] for a in arrows]), w, rtol=1e-6)
    for i in range(res.n_drones):
        _, _, down = _temporal(
            path, f"/plots/environment/downwash/{drone_entity(i)}", "Scalars:scalars"
        )
        assert len(down) == len(steps) and all(v[0] <= 0.0 for v in down)


# ------------------------------------------------------------------ tuning CLIs
ENV_DIR = SCENARIO_DIR / "environments"


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", *args], cwd=REPO, capture_output=True, text=True, timeout=600
    )


@pytest.mark.parametrize("module", ["tuning.evaluate", "tuning.average", "tuning.single"])
def test_tuning_clis_reject_a_bad_environment_file_in_one_line(tmp_path: Path, module: str) -> None:
    bad = tmp_path / "env.yaml"
    bad.write_text("wind: {mean: [1, 2]}\n")
    study = ["--study", "s", "--storage", str(tmp_path / "d")]
    extra = [] if module == "tuning.evaluate" else study
    out = _cli(module, *extra, "--environment", str(bad), "--out", str(tmp_path / "o"))
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "environment.wind.mean" in lines[0], out.stderr


def test_every_shipped_environment_file_loads() -> None:
    files = sorted(ENV_DIR.glob("*.yaml"))
    assert {f.stem for f in files} >= {"downwash", "wind", "drag", "ground_effect", "sensing"}
    for f in files:
        assert load_environment(f).enabled, f


def test_evaluate_flies_its_jobs_under_the_environment(tmp_path: Path) -> None:
    from mjswarm.atomica.params import DEFAULT_PARAMS, ParamSet
    from tuning.paper.evaluate import plan_jobs

    env = load_environment(ENV_DIR / "wind.yaml")
    jobs = plan_jobs({"hand": ParamSet(shared=DEFAULT_PARAMS)}, [2], 1, 1, environment=env)
    assert jobs and all(job.scenario().environment == env for job in jobs)
    out = _cli(
        "tuning.evaluate", "--sizes", "2", "--scenarios", "1", "--trials", "1",
        "--deterministic", "3", "--environment", str(ENV_DIR / "wind.yaml"), "--json",
        "--out", str(tmp_path), "--quiet", "--params", "hand=tuning/defaults/hand_tuned.yaml",
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["environment"] == env.to_dict()
    assert summary["missions"] == 1


def test_campaign_settings_carry_the_environment_to_each_mission() -> None:
    from tuning.campaign.loop import Settings
    from tuning.campaign.objective import EvalSpec, run_spec

    block = load_environment(ENV_DIR / "wind.yaml").to_dict()
    settings = Settings(approach="average", environment=block)
    assert settings.identity()["environment"] == block
    assert "environment" not in Settings(approach="average").identity()
    with pytest.raises(ConfigError, match="--environment: only with the mission objectives"):
        Settings(approach="average", objective="synthetic", environment=block)
    spec = EvalSpec(0, {"m": 4, "T": 1.5, "delta_opt": 0.1}, task=0, seed=1, environment=block)
    record = run_spec(spec)
    assert record.status == "ok", record.reason
    assert record.result is not None and record.result["environment"]["wind"]["mean"] == [
        1.0, 0.5, 0.0,
    ]  # fmt: skip


def test_play_flies_under_an_environment_file() -> None:
    out = _cli(
        "mjswarm.play", str(SCENARIO_DIR / "task0.yaml"), "--environment",
        str(ENV_DIR / "downwash.yaml"), "--deterministic", "3", "--no-record", "--json",
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert list(json.loads(out.stdout)["environment"]) == ["downwash"]
