"""Missions: decentralized replanning in MuJoCo, outcomes, failures, determinism (DESIGN §6)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mjswarm.atomica.params import DEFAULT_PARAMS, ParamSet, PlannerParams, load_param_file
from mjswarm.mission import run_mission
from mjswarm.mission.result import MissionResult
from mjswarm.mission.thresholds import ARRIVAL_RADIUS
from mjswarm.scenario import (
    Protocol,
    Scenario,
    assign_base_tasks,
    base_task,
    circle_scenario,
    parse_scenario,
)

PAPER_SINGLE = Path(__file__).resolve().parent.parent / "tuning" / "defaults" / "paper_single.yaml"
TRACKING_MARGIN = 0.05  # m, physical separation may fall this far below d_min (tracking error)
DETERMINISTIC = 6  # CCP iterations per replan in deterministic mode


def fly(sc: Scenario, params=None, **kw) -> MissionResult:
    return run_mission(sc.with_options(deterministic_iterations=DETERMINISTIC), params, **kw)


def assert_safe_success(res: MissionResult, sc: Scenario) -> None:
    assert res.success, f"{sc.name}: {res.reason}: {res.detail}"
    assert res.invariant_violations == 0, f"{sc.name}: commits closer than d_min"
    if sc.n_drones > 1:
        assert res.min_separation >= sc.limits.d_min - TRACKING_MARGIN, res.min_separation
    assert all(a is not None and a <= res.mission_time for a in res.arrival_times)
    assert res.mission_time == pytest.approx(max(res.arrival_times))


@pytest.mark.parametrize("task", range(6))
def test_every_base_task_flies_safely_at_default_params(task: int) -> None:
    sc = base_task(task)
    res = fly(sc, DEFAULT_PARAMS, check_invariant=True)
    assert_safe_success(res, sc)
    straight = np.linalg.norm(sc.goals - sc.starts, axis=1).max() / sc.limits.v_max
    assert res.mission_time >= straight, "faster than v_max allows"
    assert res.replans > 0 and res.ccp_iterations > 0


def test_budget_mode_flies_a_base_task() -> None:
    sc = base_task(3)
    res = run_mission(sc, DEFAULT_PARAMS, check_invariant=True)
    assert_safe_success(res, sc)
    assert res.cpu_time > 0


def test_sequential_protocol_flies_a_swap() -> None:
    sc = base_task(2).with_options(protocol=Protocol.SEQUENTIAL)
    res = fly(sc, DEFAULT_PARAMS, check_invariant=True)
    assert_safe_success(res, sc)
    assert res.rejected_plans == 0, "the sequential protocol has no commit check to fail"


def test_twelve_drone_circle_of_the_paper_succeeds_without_contact() -> None:
    sc = circle_scenario(12, radius=10.0, seed=0)
    res = fly(sc, DEFAULT_PARAMS, check_invariant=True)
    assert_safe_success(res, sc)


def test_drones_load_the_parameters_of_their_base_task() -> None:
    per_task = load_param_file(PAPER_SINGLE)
    # The paper's scenario figure: the first drone's path crosses two others -> task 3.
    raw = {
        "name": "figure",
        "drones": [
            {"start": [-4.0, 0.0, 1.5], "goal": [4.0, 0.0, 1.5]},
            {"start": [-2.0, -3.0, 1.5], "goal": [-2.0, 3.0, 1.5]},
            {"start": [2.0, -3.0, 1.5], "goal": [2.0, 3.0, 1.5]},
            {"start": [-4.0, 5.0, 1.5], "goal": [4.0, 5.0, 1.5]},
        ],
    }
    sc = parse_scenario(raw, "figure")
    tasks = assign_base_tasks(sc.starts, sc.goals)
    assert tasks.tolist() == [3, 1, 1, 0]
    res = fly(sc, per_task)
    assert [d.task for d in res.drones] == tasks.tolist()
    for d, t in zip(res.drones, tasks, strict=True):
        assert d.params == per_task.for_task(int(t)).as_dict()


def test_unworkable_budget_ends_in_deadlock_long_before_timeout() -> None:
    sc = base_task(1).with_options(compute_scale=1e-4)  # no CCP iteration fits the budget
    res = run_mission(sc, PlannerParams(m=4, T=1.5, delta_opt=0.01))
    assert not res.success and res.reason == "deadlock", res.detail
    assert res.sim_time < 0.5 * sc.timeout()
    assert res.accepted_iterations == 0 and res.starvation == res.replans


def test_timeout_ends_the_mission() -> None:
    sc = base_task(0).with_options(timeout=1.0)
    res = fly(sc, DEFAULT_PARAMS)
    assert not res.success and res.reason == "timeout"
    assert res.sim_time == pytest.approx(1.0, abs=0.01)
    assert res.mission_time is None


def test_wall_clock_limit_ends_the_mission() -> None:
    sc = base_task(5)
    res = fly(sc, DEFAULT_PARAMS, wall_limit=0.5)
    assert not res.success and res.reason == "wall_limit"
    assert res.mission_time is None
    assert res.sim_time < 0.5 * sc.timeout(), "stopped by the wall clock, not the sim timeout"


def test_same_seed_and_deterministic_mode_give_identical_results() -> None:
    sc = base_task(4).with_options(start_jitter=0.02)
    a, b = (fly(sc, DEFAULT_PARAMS, seed=7).to_dict() for _ in range(2))
    for r in (a, b):
        r.pop("wall_time")
        r.pop("cpu_time")
        for d in r["drones"]:
            d.pop("cpu_time")
    assert a == b


def test_arrival_means_near_goal_and_slow() -> None:
    sc = base_task(0)
    res = fly(sc, DEFAULT_PARAMS)
    assert res.success
    # The drone cannot arrive before the straight-line distance minus the arrival radius allows.
    dist = float(np.linalg.norm(sc.goals[0] - sc.starts[0]))
    assert res.mission_time > (dist - ARRIVAL_RADIUS) / sc.limits.v_max


def test_per_task_set_missing_a_task_is_bad_input() -> None:
    partial = ParamSet(per_task={0: DEFAULT_PARAMS})
    with pytest.raises(ValueError, match="base task"):
        run_mission(base_task(1), partial)


@pytest.mark.parametrize("scenario", [base_task(5), circle_scenario(12, radius=10.0, seed=0)])
def test_qp_planner_backend_flies_safely(scenario: Scenario) -> None:
    res = fly(scenario.with_options(planner="qp"), DEFAULT_PARAMS, check_invariant=True)
    assert_safe_success(res, scenario)


def test_unknown_planner_backend_is_bad_input() -> None:
    with pytest.raises(ValueError, match="simulation.planner"):
        base_task(0).with_options(planner="simplex")


def test_a_mission_sets_the_older_objects_aside_from_the_collector_and_gives_them_back():
    import gc

    from mjswarm.mission import loop as mission_module

    seen = []
    orig = mission_module.Mission.run

    def run(self):
        seen.append(gc.get_freeze_count())
        return orig(self)

    try:
        mission_module.Mission.run = run
        assert gc.get_freeze_count() == 0
        assert run_mission(base_task(0), DEFAULT_PARAMS).success
        assert seen[-1] > 0 and gc.get_freeze_count() == 0  # frozen while it flew, then back
        gc.freeze()  # the caller's own freeze is left as it is
        mine = gc.get_freeze_count()
        assert run_mission(base_task(0), DEFAULT_PARAMS).success
        # not frozen further, not given back (frozen objects that die leave the count)
        assert 0.99 * mine < seen[-1] <= mine and 0.99 * mine < gc.get_freeze_count() <= mine
    finally:
        mission_module.Mission.run = orig
        gc.unfreeze()
