"""Confirmation flights (tuning.confirm): the shortlist, the choice, resume, the stored profile."""

import dataclasses
import sqlite3

import numpy as np
import pytest

from mjswarm.atomica.params import ParamSet, PlannerParams, parse_param_set
from mjswarm.errors import ConfigError
from tuning.approaches.average import AverageApproach
from tuning.approaches.random import RandomApproach
from tuning.approaches.single import SingleTaskApproach
from tuning.campaign import confirm
from tuning.campaign.executor import InProcessExecutor, noting
from tuning.campaign.loop import Campaign, Data, Settings, confirm_seed
from tuning.space import encode
from tuning.synthetic import true_time

CHEAP = dict(fit_maxiter=20, polish=1, init_per_task=2, confirm=4)  # confirmation on


class Spy(InProcessExecutor):
    """The in-process executor, keeping every spec it was given."""

    def __init__(self) -> None:
        super().__init__()
        self.specs = []

    def run(self, specs, on_done=None, feed=None):
        self.specs += list(specs)
        return super().run(specs, on_done, feed and noting(feed, self.specs.extend))


def campaign(tmp_path, approach, iterations, executor=None, name="s", **kw):
    settings = Settings(approach=approach.name, **{**CHEAP, **kw})
    return Campaign(approach, settings, tmp_path / "db.sqlite", name, iterations,
                    executor or InProcessExecutor(), progress=False)  # fmt: skip


def rows(path, study):
    with sqlite3.connect(path) as db:
        return db.execute(
            "SELECT idx, m, T, delta_opt, task, seed, status, result FROM evaluations "
            "WHERE study = ? ORDER BY idx",
            (study,),
        ).fetchall()


def mean_true(theta: PlannerParams, tasks) -> float:
    return float(np.mean([true_time(theta, t) for t in tasks]))


@pytest.mark.parametrize("approach", [AverageApproach(), RandomApproach()])
def test_the_confirmed_recommendation_is_the_best_flown_candidate_and_never_worse_than_the_rule(
    tmp_path, approach
):
    camp = campaign(tmp_path, approach, 8, objective="synthetic")
    summary = camp.run()
    flown = summary["confirmation"]
    assert flown[0]["source"] == "rule"
    assert flown[0]["params"] == parse_param_set(summary["rule"], "rule").shared.as_dict()
    thetas = [tuple(f["params"].values()) for f in flown]
    assert len(set(thetas)) == len(thetas) <= camp.settings.confirm
    chosen = [f for f in flown if f["chosen"]]
    assert len(chosen) == 1
    assert chosen[0]["mean_reward"] == max(f["mean_reward"] for f in flown)
    recommended = parse_param_set(summary["recommended"], "recommended").shared
    assert recommended.as_dict() == chosen[0]["params"]
    # Noise-free objective: the flights are the truth, so the confirmation cannot lose.
    rule = parse_param_set(summary["rule"], "rule").shared
    assert mean_true(recommended, range(6)) <= mean_true(rule, range(6))
    # Every candidate on every task, one seed per task shared by all candidates.
    stored = rows(camp.storage, confirm.study_name("s", summary["evaluations"]))
    assert len(stored) == 6 * len(flown)
    for _, _, _, _, task, seed, status, _ in stored:
        assert seed == confirm_seed(0, task) and status == "ok"


def test_single_task_campaigns_confirm_each_task_on_that_task_only(tmp_path):
    camp = campaign(tmp_path, SingleTaskApproach(), 1, objective="synthetic")
    summary = camp.run()
    flown = summary["confirmation"]
    assert sorted({f["task"] for f in flown}) == list(range(6))
    recommended = parse_param_set(summary["recommended"], "recommended")
    for task in range(6):
        mine = [f for f in flown if f["task"] == task]
        assert mine[0]["source"] == "rule" and len(mine[0]["mission_times"]) == 1
        best = max(mine, key=lambda f: f["mean_reward"])
        assert best["chosen"] and sum(f["chosen"] for f in mine) == 1
        assert recommended.for_task(task).as_dict() == best["params"]


def test_a_confirmation_killed_mid_way_resumes_with_the_same_flights_and_choice(tmp_path):
    camp = campaign(tmp_path, AverageApproach(), 6, objective="synthetic-noisy")
    first = camp.run()
    name = confirm.study_name("s", first["evaluations"])
    before, parent = rows(camp.storage, name), rows(camp.storage, "s")
    with sqlite3.connect(camp.storage) as db:  # what a kill leaves: flights still running
        db.execute("UPDATE evaluations SET status = 'running', result = NULL "
                   "WHERE study = ? AND idx % 3 = 0", (name,))  # fmt: skip
    spy = Spy()
    again = campaign(tmp_path, AverageApproach(), 6, executor=spy, objective="synthetic-noisy")
    second = again.run()
    assert sorted(s.index for s in spy.specs) == [r[0] for r in before if r[0] % 3 == 0]
    assert rows(camp.storage, name) == before and rows(camp.storage, "s") == parent
    assert second["recommended"] == first["recommended"]
    assert second["confirmation"] == first["confirmation"]


def test_a_campaign_extended_later_is_confirmed_again_after_its_new_budget(tmp_path):
    first = campaign(tmp_path, AverageApproach(), 4, objective="synthetic").run()
    second = campaign(tmp_path, AverageApproach(), 8, objective="synthetic").run()
    assert second["evaluations"] == first["evaluations"] + 4
    with sqlite3.connect(tmp_path / "db.sqlite") as db:
        names = {n for (n,) in db.execute("SELECT name FROM studies")}
    assert names == {"s", confirm.study_name("s", first["evaluations"]),
                     confirm.study_name("s", second["evaluations"])}  # fmt: skip


def test_without_confirmation_the_rule_is_the_recommendation_and_nothing_more_flies(tmp_path):
    spy = Spy()
    summary = campaign(tmp_path, AverageApproach(), 4, executor=spy, objective="synthetic",
                       confirm=0).run()  # fmt: skip
    assert summary["confirmation"] is None and summary["recommended"] == summary["rule"]
    assert len(spy.specs) == summary["evaluations"]


def test_the_confirmation_is_not_part_of_a_study_s_settings():
    """It changes no decision, so studies stored before it existed resume, with any --confirm."""
    assert "confirm" not in Settings(approach="average").identity()
    assert (
        Settings(approach="average", confirm=2).identity()
        == Settings(approach="average").identity()
    )
    with pytest.raises(ConfigError, match="--confirm"):
        Settings(approach="average", confirm=-1)


def test_a_resumed_evaluation_flies_under_the_study_s_compute_profile(tmp_path):
    kw = dict(objective="synthetic", compute_profile="pi4", confirm=0)
    camp = campaign(tmp_path, AverageApproach(), 2, **kw)
    camp.run()
    with sqlite3.connect(camp.storage) as db:
        db.execute("UPDATE evaluations SET status = 'running' WHERE study = 's' AND idx = 3")
    spy = Spy()
    campaign(tmp_path, AverageApproach(), 2, executor=spy, **kw).run()
    (spec,) = spy.specs
    assert spec.index == 3 and spec.compute_profile == "pi4"
    assert spec == dataclasses.replace(camp._spec(3, spec.planner_params, spec.task))


def test_the_shortlist_keeps_the_rule_first_and_ranks_distinct_evaluated_theta():
    a, b, c = (PlannerParams(m=m, T=1.0, delta_opt=0.05) for m in (2, 3, 4))
    x = np.array([encode(p) for p in (a, a, b, b, c)])
    data = Data(x=x, task=np.array([0, 1, 0, 1, 0]), y=np.array([-5.0, -6, -4, -4, -1]),
                penalty=None)  # fmt: skip
    shortlist = confirm.shortlist(ParamSet(shared=a), None, data, (0, 1), 3)
    # c was flown on one task only: without a model it has no mean over both, so it is not ranked
    assert [cand.source for cand in shortlist] == ["rule", "evaluated"]
    assert np.array_equal(shortlist[1].x, encode(b)) and shortlist[1].tasks == (0, 1)
    per_task = confirm.shortlist(ParamSet(per_task={0: c, 1: b}), None, data, (0, 1), 2)
    assert [(cand.group, cand.source) for cand in per_task] == [
        (0, "rule"), (0, "evaluated"), (1, "rule"), (1, "evaluated")]  # fmt: skip
    assert np.array_equal(per_task[1].x, encode(b)) and np.array_equal(per_task[3].x, encode(a))


def test_a_rule_set_flown_before_its_confirmation_is_kept_under_its_own_name(tmp_path, capsys):
    import time

    from tuning.paper import plans
    from tuning.paper import reproduce as rr
    from tuning.paper.evalstore import StoredMission

    repro = rr.Reproduction(tmp_path / "results", plans.SCALES["tiny"])
    plan = plans.CAMPAIGNS[0]
    rule = {"params": {"m": 4, "T": 1.5, "delta_opt": 0.1}}
    confirmed = {"params": {"m": 5, "T": 1.2, "delta_opt": 0.05}}
    repro.add_campaign_set(plan, {"recommended": rule, "rule": rule})  # flown unconfirmed
    repro.evaluation.add_mission(StoredMission(plan.name, 2, 0, 0, 1, 2, "ok", None, 9.5, None,
                                               1.0, 1.0, time.time()))  # fmt: skip
    repro.add_campaign_set(plan, {"recommended": confirmed, "rule": rule})
    sets = repro.evaluation.sets()
    assert sets[plan.name] == confirmed and sets[plans.rule_set_name(plan.name)] == rule
    (kept,) = repro.evaluation.missions()
    assert kept.set_name == plans.rule_set_name(plan.name) and kept.mission_time == 9.5
    assert "kept as 'average-rule'" in capsys.readouterr().err
    # A recommendation that differs from a confirmed stored set keeps the stored one (flown).
    other = {"params": {"m": 6, "T": 1.0, "delta_opt": 0.05}}
    repro.add_campaign_set(plan, {"recommended": other, "rule": rule})
    assert repro.evaluation.sets()[plan.name] == confirmed


def test_a_campaign_with_progress_lines_survives_failed_evaluations(tmp_path):
    """The progress line of a failed evaluation names its status (it has no mission time)."""
    import subprocess
    import sys

    res = subprocess.run(
        [sys.executable, "-m", "tuning.average", "--objective", "tuning.synthetic:fail_first",
         "--iterations", "2", "--init-per-task", "2", "--workers", "1", "--executor",
         "inprocess", "--confirm", "2", "--fit-maxiter", "10"],
        cwd=tmp_path, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert "failed (collision)" in res.stderr
