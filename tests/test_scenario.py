"""Scenario schema, validation, circle generator, path crossings and base-task assignment."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import example, given, settings
from hypothesis import strategies as st

from mjswarm.atomica.params import (
    DEFAULT_PARAMS,
    ParamSet,
    PlannerLimits,
    PlannerParams,
    load_param_file,
)
from mjswarm.cli.scenario import main
from mjswarm.errors import ConfigError
from mjswarm.scenario import (
    CROSSING_TOL,
    SCENARIO_DIR,
    Protocol,
    RecordingOptions,
    Scenario,
    SimOptions,
    assign_base_tasks,
    base_task,
    base_task_path,
    circle_scenario,
    crossing_counts,
    load_scenario,
    parse_scenario,
    path_crossings,
    write_scenario,
)

# DESIGN §7 table: drones, crossings per drone, base task per drone.
PAPER_SINGLE = Path(__file__).resolve().parent.parent / "tuning" / "defaults" / "paper_single.yaml"

BASE_TABLE = {
    0: (1, [0], [0]),
    1: (2, [1, 1], [1, 1]),
    2: (2, [1, 1], [2, 2]),
    3: (3, [2, 1, 1], [3, 1, 1]),
    4: (4, [3, 3, 3, 3], [4, 4, 4, 4]),
    5: (6, [5] * 6, [5] * 6),
}


def paths(*segments: tuple[tuple[float, float], tuple[float, float]], z: float = 1.5):
    starts = np.array([[a[0], a[1], z] for a, _ in segments], dtype=float)
    goals = np.array([[b[0], b[1], z] for _, b in segments], dtype=float)
    return starts, goals


def write(tmp_path: Path, data: object, name: str = "sc.yaml") -> Path:
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
    return path


def two_drones(**extra: object) -> dict:
    data = {
        "drones": [
            {"start": [-4.0, 0.0, 1.5], "goal": [4.0, 0.0, 1.5]},
            {"start": [0.0, -4.0, 1.5], "goal": [0.0, 4.0, 1.5]},
        ]
    }
    data.update(extra)
    return data


# ---------------------------------------------------------------- base tasks


@pytest.mark.parametrize("task", sorted(BASE_TABLE))
def test_base_task_files_match_design_table(task: int) -> None:
    n, counts, tasks = BASE_TABLE[task]
    sc = base_task(task)
    assert sc.name == f"task{task}"
    assert sc.n_drones == n
    np.testing.assert_array_equal(crossing_counts(sc.starts, sc.goals), counts)
    np.testing.assert_array_equal(sc.tasks(), tasks)
    assert np.all(sc.starts[:, 2] == 1.5) and np.all(sc.goals[:, 2] == 1.5)
    assert sc.resolve_params() == [DEFAULT_PARAMS] * n


def test_each_base_task_assigns_its_own_index_to_its_most_crossed_drone() -> None:
    for task in BASE_TABLE:
        assert int(base_task(task).tasks().max()) == task


def test_task5_all_diameters_cross_at_the_centre() -> None:
    sc = base_task(5)
    crossings = path_crossings(sc.starts, sc.goals)
    assert len(crossings) == 15  # every pair of the six
    for _i, _j, point in crossings:
        np.testing.assert_allclose(point, [0.0, 0.0, 1.5], atol=1e-9)
    # Drones k and k+3 fly the same diameter in opposite directions: colinear overlap.
    for k in range(3):
        np.testing.assert_allclose(sc.starts[k], sc.goals[k + 3], atol=1e-12)


def test_base_task_path_rejects_unknown_tasks() -> None:
    assert base_task_path(2) == SCENARIO_DIR / "task2.yaml"
    for bad in (-1, 6, 1.0, True):
        with pytest.raises(ValueError, match="task"):
            base_task_path(bad)  # type: ignore[arg-type]


# ---------------------------------------------------------------- crossing geometry


def test_proper_crossing_reports_the_intersection_point() -> None:
    s, g = paths(((0, 0), (4, 2)), ((0, 2), (4, 0)))
    [(i, j, p)] = path_crossings(s, g)
    assert (i, j) == (0, 1)
    np.testing.assert_allclose(p, [2.0, 1.0, 1.5])


def test_crossing_altitude_is_the_mean_of_both_paths_there() -> None:
    s = np.array([[-1.0, 0.0, 1.0], [0.0, -1.0, 2.0]])
    g = np.array([[1.0, 0.0, 3.0], [0.0, 1.0, 2.0]])
    [(_, _, p)] = path_crossings(s, g)
    np.testing.assert_allclose(p, [0.0, 0.0, 2.0])  # (2.0 + 2.0) / 2


@pytest.mark.parametrize(
    "segments",
    [
        (((0, 0), (4, 0)), ((0, 1), (4, 1))),  # parallel
        (((0, 0), (1, 0)), ((2, 0), (3, 0))),  # colinear, disjoint
        (((0, 0), (1, 1)), ((2, 0), (1.6, 0.5))),  # lines cross outside the segments
        (((0, 0), (4, 0)), ((2, 1e-3), (2, 3))),  # misses by 1 mm
    ],
)
def test_disjoint_paths_do_not_cross(segments) -> None:
    s, g = paths(*segments)
    assert path_crossings(s, g) == []


def test_colinear_overlap_counts_with_midpoint_of_overlap() -> None:
    s, g = paths(((0, 0), (4, 0)), ((6, 0), (2, 0)))
    [(_, _, p)] = path_crossings(s, g)
    np.testing.assert_allclose(p, [3.0, 0.0, 1.5])


@pytest.mark.parametrize(
    ("segments", "point"),
    [
        ((((0, 0), (4, 0)), ((2, 0), (2, 3))), (2, 0)),  # starts on the other's path
        ((((0, 0), (4, 0)), ((2, 3), (2, 0))), (2, 0)),  # ends on the other's path
        ((((0, 0), (4, 0)), ((4, 0), (4, 3))), (4, 0)),  # one's goal is the other's start
        ((((0, 0), (4, 0)), ((2, 0), (2, 0))), (2, 0)),  # hovering drone on the path
    ],
)
def test_touching_at_an_endpoint_counts_as_crossing(segments, point) -> None:
    s, g = paths(*segments)
    [(_, _, p)] = path_crossings(s, g)
    np.testing.assert_allclose(p[:2], point, atol=1e-9)


def test_touch_is_robust_to_rounding_either_side() -> None:
    for eps in (-1e-12, 0.0, 1e-12, 0.5 * CROSSING_TOL):
        s, g = paths(((0, 0), (4, 0)), ((2, eps), (2, 3)))
        assert len(path_crossings(s, g)) == 1, eps


@settings(max_examples=60, deadline=None)
@given(
    pts=st.lists(st.tuples(*[st.floats(-10, 10, allow_nan=False)] * 4), min_size=2, max_size=6),
    seed=st.integers(0, 1000),
)
@example(pts=[(0.0, 0.0, 0.0, 1e-6), (0.0, -1.0, 5.96e-08, 0.0)], seed=0)  # a sub-tolerance path
def test_crossing_counts_ignore_drone_order_and_direction(pts, seed) -> None:
    s, g = paths(*[((a, b), (c, d)) for a, b, c, d in pts])
    counts = crossing_counts(s, g)
    rng = np.random.default_rng(seed)
    perm = rng.permutation(len(s))
    np.testing.assert_array_equal(crossing_counts(s[perm], g[perm]), counts[perm])
    np.testing.assert_array_equal(crossing_counts(g, s), counts)


def test_crossing_functions_reject_bad_arrays() -> None:
    with pytest.raises(ValueError, match="starts"):
        path_crossings(np.zeros((2, 2)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="goals"):
        crossing_counts(np.zeros((2, 3)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="goals"):
        assign_base_tasks(np.zeros((1, 3)), np.array([[np.nan, 0, 0]]))


# ---------------------------------------------------------------- assignment


@pytest.mark.parametrize(("angle_deg", "task"), [(90.0, 1), (140.0, 1), (160.0, 2), (180.0, 2)])
def test_single_crossing_is_head_on_above_150_degrees(angle_deg: float, task: int) -> None:
    a = math.radians(angle_deg)
    s, g = paths(
        ((-2, 0), (2, 0)),
        ((-2 * math.cos(a), -2 * math.sin(a)), (2 * math.cos(a), 2 * math.sin(a))),
    )
    np.testing.assert_array_equal(assign_base_tasks(s, g), [task, task])


def test_crossing_counts_above_four_saturate_at_task_5() -> None:
    # One horizontal path crossed by six vertical ones.
    segs = [((-7, 0), (7, 0))] + [((x, -1), (x, 1)) for x in (-6, -4, -2, 2, 4, 6)]
    s, g = paths(*segs)
    assert assign_base_tasks(s, g)[0] == 5
    assert list(assign_base_tasks(s, g)[1:]) == [1] * 6


def paper_figure_scenario(tmp_path: Path) -> Path:
    """Six drones like the paper's scenario figure: purple crosses blue and brown only."""
    drones = [
        {"start": [-6.0, 0.0, 1.5], "goal": [6.0, 0.0, 1.5]},  # 0 purple
        {"start": [-3.0, -3.0, 1.5], "goal": [-3.0, 3.0, 1.5]},  # 1 blue
        {"start": [3.0, 3.0, 1.5], "goal": [3.0, -3.0, 1.5]},  # 2 brown
        {"start": [-6.0, 6.0, 1.5], "goal": [6.0, 6.0, 1.5]},  # 3 orange
        {"start": [6.0, -6.0, 1.5], "goal": [-6.0, -6.0, 1.5]},  # 4 green
        {"start": [5.0, 2.0, 1.5], "goal": [5.0, 4.0, 1.5]},  # 5 red
    ]
    write(tmp_path, load_param_file(PAPER_SINGLE).to_yaml_dict(), "p.yaml")
    return write(tmp_path, {"drones": drones, "params_file": "p.yaml"})


def test_paper_figure_drone_crossing_two_paths_loads_task_3(tmp_path: Path) -> None:
    sc = load_scenario(paper_figure_scenario(tmp_path))
    np.testing.assert_array_equal(sc.tasks(), [3, 1, 1, 0, 0, 0])
    table = load_param_file(PAPER_SINGLE)
    resolved = sc.resolve_params()
    assert resolved[0] == table.for_task(3) == PlannerParams(4, 0.798, 0.075)
    assert resolved[3] == resolved[4] == table.for_task(0)
    assert resolved[1] == table.for_task(1)


def test_per_task_params_file_holds_table_1() -> None:
    ps = load_param_file(PAPER_SINGLE)
    assert ps.per_task is not None and sorted(ps.per_task) == list(range(6))
    assert ps.for_task(5) == PlannerParams(4, 1.175, 0.025)


# ---------------------------------------------------------------- circle generator


@pytest.mark.parametrize("n", [1, 2, 6, 12])
def test_circle_scenario_spacing_and_geometry(n: int) -> None:
    limits = PlannerLimits()
    sc = circle_scenario(n, radius=10.0, seed=3)
    assert sc.name == f"circle{n}-r10-s3" and sc.n_drones == n
    for pts in (sc.starts, sc.goals):
        np.testing.assert_allclose(np.linalg.norm(pts[:, :2], axis=1), 10.0)
        np.testing.assert_array_equal(pts[:, 2], 1.5)
        d = np.linalg.norm(pts[:, None] - pts[None], axis=-1) + np.eye(n) * 1e9
        assert d.min() >= limits.d_min + 0.5
    assert np.all(np.linalg.norm(sc.goals - sc.starts, axis=1) >= limits.d_min + 0.5)


def test_circle_scenario_is_reproducible_from_seed() -> None:
    a, b, c = circle_scenario(8, seed=5), circle_scenario(8, seed=5), circle_scenario(8, seed=6)
    np.testing.assert_array_equal(a.starts, b.starts)
    np.testing.assert_array_equal(a.goals, b.goals)
    assert not np.array_equal(a.starts, c.starts)
    assert a.sim.seed == 5


def test_circle12_file_is_the_generator_output_for_seed_0() -> None:
    sc = load_scenario(SCENARIO_DIR / "circle12.yaml")
    ref = circle_scenario(12, radius=10.0, seed=0)
    assert sc.name == ref.name
    np.testing.assert_array_equal(sc.starts, ref.starts)
    np.testing.assert_array_equal(sc.goals, ref.goals)


@pytest.mark.parametrize(
    ("kwargs", "arg"),
    [
        ({"n_drones": 0}, "n_drones"),
        ({"n_drones": 200, "radius": 10.0}, "n_drones"),
        ({"n_drones": 2, "radius": -1.0}, "radius"),
        ({"n_drones": 2, "radius": math.nan}, "radius"),
        ({"n_drones": 2, "seed": -1}, "seed"),
        ({"n_drones": 2, "margin": -0.1}, "margin"),
    ],
)
def test_circle_scenario_rejects_bad_arguments(kwargs: dict, arg: str) -> None:
    with pytest.raises(ValueError, match=arg):
        circle_scenario(**kwargs)


# ---------------------------------------------------------------- scenario object


def test_resolve_params_precedence(tmp_path: Path) -> None:
    own = {"m": 5, "T": 1.2, "delta_opt": 0.05}
    data = two_drones(params={"m": 3, "T": 1.058, "delta_opt": 0.125})
    data["drones"][1]["params"] = own
    sc = load_scenario(write(tmp_path, data))
    file_level, per_drone = PlannerParams(3, 1.058, 0.125), PlannerParams(5, 1.2, 0.05)
    assert sc.resolve_params() == [file_level, per_drone]
    cli = PlannerParams(2, 0.5, 0.02)
    assert sc.resolve_params(cli) == [cli, cli]
    per_task = ParamSet(per_task={1: cli})
    assert sc.resolve_params(per_task) == [cli, cli]
    with pytest.raises(ConfigError, match="base task 1"):
        sc.resolve_params(ParamSet(per_task={0: cli}))
    assert load_scenario(write(tmp_path, two_drones())).resolve_params() == [DEFAULT_PARAMS] * 2


def test_timeout_is_explicit_or_derived_from_longest_path(tmp_path: Path) -> None:
    sc = load_scenario(write(tmp_path, two_drones(limits={"v_max": 1.0})))
    assert sc.timeout() == pytest.approx(3 * 8.0 / 1.0 + 10.0)
    sc2 = load_scenario(write(tmp_path, two_drones(simulation={"timeout": 7})))
    assert sc2.timeout() == 7.0


def test_with_options_replaces_sim_options_and_validates() -> None:
    sc = base_task(1)
    sc2 = sc.with_options(seed=4, protocol="sequential", deterministic_iterations=3)
    assert sc2.sim.seed == 4 and sc2.sim.protocol is Protocol.SEQUENTIAL
    assert sc2.sim.deterministic_iterations == 3
    assert sc.sim == SimOptions()  # original untouched
    np.testing.assert_array_equal(sc2.starts, sc.starts)
    with pytest.raises(ValueError, match="bogus"):
        sc.with_options(bogus=1)
    with pytest.raises(ConfigError, match="simulation.seed"):
        sc.with_options(seed=-1)


def test_scenario_arrays_are_read_only() -> None:
    sc = base_task(0)
    with pytest.raises(ValueError):
        sc.starts[0, 0] = 1.0


def test_start_jitter_is_seeded_and_bounded() -> None:
    sc = base_task(5).with_options(start_jitter=0.1, seed=2)
    a, b = sc.initial_positions(), sc.initial_positions()
    np.testing.assert_array_equal(a, b)
    off = a - sc.starts
    assert np.all(np.abs(off[:, :2]) <= 0.1) and np.all(off[:, 2] == 0) and np.any(off != 0)
    assert not np.array_equal(a, sc.with_options(seed=3).initial_positions())
    np.testing.assert_array_equal(base_task(5).initial_positions(), base_task(5).starts)


def test_start_jitter_too_large_for_spacing_is_rejected() -> None:
    with pytest.raises(ConfigError, match="start_jitter"):
        base_task(5).with_options(start_jitter=2.0)


def test_full_schema_loads_into_typed_options(tmp_path: Path) -> None:
    data = two_drones(
        name="demo",
        limits={"v_max": 1.5, "d_min": 0.5},
        simulation={
            "seed": 3,
            "timeout": None,
            "wall_limit": 60,
            "motor_lag": True,
            "start_jitter": 0.05,
            "protocol": "sequential",
            "compute_scale": 2.0,
            "deterministic_iterations": 4,
        },
        recording={"enabled": False, "path": "out.rrd", "rate_hz": 50},
    )
    sc = load_scenario(write(tmp_path, data))
    assert sc.name == "demo"
    assert sc.limits == PlannerLimits(v_max=1.5, d_min=0.5)
    assert sc.sim == SimOptions(3, None, 60.0, True, 0.05, Protocol.SEQUENTIAL, 2.0, 4)
    assert sc.recording == RecordingOptions(False, "out.rrd", 50.0)
    assert load_scenario(write(tmp_path, two_drones(), "stem.yaml")).name == "stem"


def test_written_scenario_reads_back_identically(tmp_path: Path) -> None:
    data = two_drones(params={"m": 3, "T": 1.0, "delta_opt": 0.1}, simulation={"seed": 9})
    data["drones"][0]["params"] = {"m": 6, "T": 1.9, "delta_opt": 0.2}
    sc = load_scenario(write(tmp_path, data))
    write_scenario(tmp_path / "out.yaml", sc, comment="round trip")
    back = load_scenario(tmp_path / "out.yaml")
    assert back.to_yaml_dict() == sc.to_yaml_dict()
    assert back.resolve_params() == sc.resolve_params()


def test_parse_scenario_resolves_params_file_against_base_dir(tmp_path: Path) -> None:
    (tmp_path / "sub").mkdir()
    write(tmp_path / "sub", {"params": {"m": 2, "T": 0.5, "delta_opt": 0.02}}, "p.yaml")
    sc = parse_scenario(two_drones(params_file="p.yaml"), "inline", base_dir=tmp_path / "sub")
    assert sc.resolve_params() == [PlannerParams(2, 0.5, 0.02)] * 2


def test_start_equal_to_goal_is_allowed() -> None:
    sc = parse_scenario({"drones": [{"start": [0, 0, 1.5], "goal": [0, 0, 1.5]}]}, "x.yaml")
    assert sc.n_drones == 1 and sc.tasks()[0] == 0


# ---------------------------------------------------------------- bad input


def drone(start=(-4.0, 0.0, 1.5), goal=(4.0, 0.0, 1.5), **extra) -> dict:
    return {"start": list(start), "goal": list(goal), **extra}


BAD = {
    "malformed_yaml": ("drones: [start: [1, 2", "malformed YAML"),
    "not_a_mapping": ("- 1\n- 2\n", "expected a mapping"),
    "unknown_top_field": ({"drones": [drone()], "speed": 3}, "speed"),
    "unknown_drone_field": ({"drones": [drone(colour="red")]}, "drones[0]: unknown field"),
    "unknown_sim_field": ({"drones": [drone()], "simulation": {"sed": 1}}, "simulation"),
    "unknown_limits_field": ({"drones": [drone()], "limits": {"vmax": 1}}, "limits"),
    "unknown_recording_field": ({"drones": [drone()], "recording": {"fps": 1}}, "recording"),
    "missing_drones": ({"name": "x"}, "missing field(s) ['drones']"),
    "zero_drones": ({"drones": []}, "drones: expected a list of at least 1"),
    "missing_goal": ({"drones": [{"start": [0, 0, 1]}]}, "drones[0]: missing"),
    "short_start": ({"drones": [drone(start=(0, 0))]}, "drones[0].start"),
    "string_coordinate": ({"drones": [drone(goal=(0, "a", 1))]}, "drones[0].goal[1]"),
    "bool_coordinate": ({"drones": [drone(goal=(0, True, 1))]}, "drones[0].goal[1]"),
    "nan_coordinate": ("drones:\n  - {start: [0, .nan, 1], goal: [1, 1, 1]}\n", "start[1]"),
    "inf_coordinate": ("drones:\n  - {start: [0, 0, 1], goal: [.inf, 1, 1]}\n", "goal[0]"),
    "starts_too_close": (
        {"drones": [drone(start=(0, 0, 1)), drone(start=(0.3, 0, 1), goal=(4, 3, 1))]},
        "drones[0].start and drones[1].start",
    ),
    "goals_too_close": (
        {"drones": [drone(goal=(0, 0, 1)), drone(start=(0, 3, 1), goal=(0, 0.1, 1))]},
        "drones[0].goal and drones[1].goal",
    ),
    "params_out_of_domain": (
        {"drones": [drone()], "params": {"m": 9, "T": 1.0, "delta_opt": 0.1}},
        "params.m",
    ),
    "drone_params_out_of_domain": (
        {"drones": [drone(params={"m": 3, "T": 5.0, "delta_opt": 0.1})]},
        "drones[0].params.T",
    ),
    "drone_params_nan": (
        "drones:\n  - {start: [0, 0, 1], goal: [1, 1, 1], "
        "params: {m: 3, T: 1.0, delta_opt: .nan}}\n",
        "drones[0].params.delta_opt",
    ),
    "missing_params_file": ({"drones": [drone()], "params_file": "nope.yaml"}, "params_file"),
    "params_and_params_file": (
        {
            "drones": [drone()],
            "params": {"m": 3, "T": 1.0, "delta_opt": 0.1},
            "params_file": "p.yaml",
        },
        "at most one of 'params' and 'params_file'",
    ),
    "negative_limit": ({"drones": [drone()], "limits": {"d_min": -0.4}}, "limits.d_min"),
    "negative_seed": ({"drones": [drone()], "simulation": {"seed": -1}}, "simulation.seed"),
    "float_seed": ({"drones": [drone()], "simulation": {"seed": 1.5}}, "simulation.seed"),
    "zero_timeout": ({"drones": [drone()], "simulation": {"timeout": 0}}, "simulation.timeout"),
    "bad_protocol": ({"drones": [drone()], "simulation": {"protocol": "x"}}, "simulation.protocol"),
    "string_motor_lag": (
        {"drones": [drone()], "simulation": {"motor_lag": "yes"}},
        "simulation.motor_lag",
    ),
    "zero_iterations": (
        {"drones": [drone()], "simulation": {"deterministic_iterations": 0}},
        "simulation.deterministic_iterations",
    ),
    "zero_rate": ({"drones": [drone()], "recording": {"rate_hz": 0}}, "recording.rate_hz"),
    "empty_name": ({"drones": [drone()], "name": ""}, "name"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_gives_one_line_config_error_naming_file_and_field(
    tmp_path: Path, case: str
) -> None:
    data, expected = BAD[case]
    path = write(tmp_path, data)
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    message = str(info.value)
    assert message.startswith(str(path)), message
    assert expected in message, message
    assert "\n" not in message


def test_per_task_file_missing_a_drones_task_is_rejected(tmp_path: Path) -> None:
    write(tmp_path, {"per_task": {0: {"m": 3, "T": 1.0, "delta_opt": 0.1}}}, "p.yaml")
    path = write(tmp_path, two_drones(params_file="p.yaml"))
    with pytest.raises(ConfigError, match=r"params_file: no parameters for base task 1"):
        load_scenario(path)


def test_bad_params_file_content_names_both_files(tmp_path: Path) -> None:
    write(tmp_path, {"params": {"m": 1, "T": 1.0, "delta_opt": 0.1}}, "p.yaml")
    path = write(tmp_path, two_drones(params_file="p.yaml"))
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    assert str(path) in str(info.value) and "p.yaml" in str(info.value) and ".m" in str(info.value)


def test_missing_scenario_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read scenario file"):
        load_scenario(tmp_path / "absent.yaml")


def test_direct_construction_checks_shapes() -> None:
    with pytest.raises(ValueError, match="goals"):
        Scenario("x", np.zeros((2, 3)), np.zeros((1, 3)), (None, None))
    with pytest.raises(ValueError, match="drone_params"):
        Scenario("x", np.zeros((1, 3)), np.zeros((1, 3)), ())


# ---------------------------------------------------------------- command line


def test_cli_check_and_circle(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check", str(base_task_path(3))]) == 0
    assert "task 3" in capsys.readouterr().out
    out = tmp_path / "c.yaml"
    assert main(["circle", "4", "--radius", "6", "--seed", "1", "-o", str(out)]) == 0
    np.testing.assert_array_equal(
        load_scenario(out).goals, circle_scenario(4, radius=6.0, seed=1).goals
    )


def test_cli_bad_input_exits_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = write(tmp_path, {"drones": []})
    assert main(["check", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(bad) in err
    assert main(["circle", "0"]) == 2
