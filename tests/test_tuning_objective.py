import pytest

from mjswarm.atomica.params import DEFAULT_BACKEND
from tuning.campaign.objective import (
    EvalSpec,
    is_mission,
    penalty_from,
    planner_of,
    resolve,
    reward,
    run_spec,
)
from tuning.campaign.settings import Settings
from tuning.synthetic import true_time

THETA = {"m": 3, "T": 1.0, "delta_opt": 0.1}


def spec(objective, task=0, index=0):
    return EvalSpec(index=index, params=THETA, task=task, seed=1, objective=objective)


def test_synthetic_success_reward_is_minus_mission_time():
    rec = run_spec(spec("synthetic", task=2))
    assert rec.status == "ok"
    assert rec.mission_time == pytest.approx(true_time(spec("synthetic").planner_params, 2))
    assert reward(rec, penalty=-99.0) == -rec.mission_time


def test_failures_get_the_penalty():
    failed = run_spec(spec("tuning.synthetic:always_fail"))
    crashed = run_spec(spec("tuning.synthetic:crash", task=1))
    assert failed.status == "failed" and failed.reason == "collision"
    assert crashed.status == "crashed" and "synthetic crash" in crashed.reason
    assert reward(failed, -42.0) == -42.0 and reward(crashed, -42.0) == -42.0


def test_penalty_is_slightly_worse_than_the_worst_success():
    pen = penalty_from([-10.0, -12.0, -20.0])
    assert -21.0 <= pen < -20.0
    assert penalty_from([-5.0]) < -5.0
    assert penalty_from([]) is None


def test_unknown_objective_names_the_argument():
    with pytest.raises(ValueError, match="objective"):
        resolve("nonsense")
    with pytest.raises(ValueError, match="objective"):
        resolve("tuning.synthetic:missing")


@pytest.mark.parametrize(
    ("objective", "planner"),
    [("mission", DEFAULT_BACKEND), ("mission-qp", "qp"), ("mission-ipopt", "ipopt"),
     ("mission-socp", "socp")],  # fmt: skip
)
def test_mission_objectives_fly_the_base_task_with_their_planner(objective, planner):
    rec = run_spec(spec(objective, task=0))
    assert rec.status == "ok", rec.reason
    assert rec.result["planner"] == planner and rec.result["scenario"] == "task0"
    assert rec.mission_time > 0 and rec.cpu_s > 0
    assert planner_of(objective) == planner


def test_a_study_of_the_socp_objective_is_fixed_by_its_coefficients_too():
    """Its identity holds the socp section; every other study's is what it was (ipopt, qp)."""
    socp = Settings(approach="average", objective="mission-socp").identity()
    default = Settings(approach="average").identity()
    assert set(socp["compute_profile"]) - set(default["compute_profile"]) == {"socp"}
    assert {"ipopt", "qp"} <= set(default["compute_profile"]) and "socp" not in default[
        "compute_profile"
    ]


@pytest.mark.parametrize(
    ("stored", "module"),
    [
        ("tuning.objective:evaluate_mission", "tuning.campaign.objective"),
        ("tuning.objective:evaluate_mission_ipopt", "tuning.campaign.objective"),
        ("tuning.evaluate:fly_job", "tuning.paper.evaluate"),
        ("tuning.synthetic:evaluate", "tuning.synthetic"),
    ],
)
def test_objectives_stored_before_the_package_layout_still_resolve(stored, module):
    assert resolve(stored).__module__ == module
    assert is_mission(stored) == stored.startswith("tuning.objective:")
