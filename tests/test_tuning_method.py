"""The average approach's methods (tuning.campaign.settings.Method): design, warp, race."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mjswarm.atomica.params import parse_param_set
from mjswarm.errors import ConfigError
from tuning.approaches.average import AverageApproach, imputed_table, race_point
from tuning.approaches.base import Data
from tuning.approaches.random import best_average
from tuning.campaign.executor import InProcessExecutor
from tuning.campaign.loop import Campaign, build_model
from tuning.campaign.objective import log_rewards, penalty_from
from tuning.campaign.settings import (
    CONFIRM_CANDIDATES,
    NEW_METHODS,
    STORED_METHOD,
    Method,
    Settings,
)
from tuning.space import M_VALUES, decode, encode, initial_design
from tuning.synthetic import true_time

CHEAP = dict(fit_maxiter=20, polish=1, objective="synthetic")
REPO = Path(__file__).resolve().parents[1]


def test_a_method_is_the_paper_or_levers_joined_by_plus():
    assert Method.named("paper") == Method(design="cycle", warp="none", race=False)
    assert Method.named("log+race") == Method(design="cycle", warp="log", race=True)
    assert Method.named(NEW_METHODS["average"]).design == "strata"
    for bad in ("", "fast", "log+log", "paper+log", "log+", "race+fast"):
        with pytest.raises(ConfigError, match="--method"):
            Settings(approach="average", method=bad)


def test_a_stored_study_keeps_the_papers_method_and_a_new_one_gets_the_default():
    settings = Settings(approach="average")
    assert settings.for_stored(None).method == NEW_METHODS["average"]
    assert settings.for_stored({"seed": 0}).method == STORED_METHOD == "paper"
    paper = Settings(approach="average", method="paper")
    assert "method" not in paper.identity()  # identical to a study stored before the option
    assert settings.for_stored(None).identity()["method"] == NEW_METHODS["average"]
    assert "method" not in Settings(approach="random").identity()
    single = Settings(approach="single")
    assert single.for_stored(None).levers.design == "strata"  # a new single-task study
    assert single.for_stored({"seed": 0}).levers == Method.named("paper")  # a stored one
    assert "method" not in Settings(approach="single", method="paper").identity()
    with pytest.raises(ConfigError, match="tuning.single"):
        Settings(approach="single", method="design+log")  # the single-task approach has no warp


def test_the_racing_methods_fly_no_confirmation_unless_asked():
    assert Settings(approach="average", method="paper").confirmations == CONFIRM_CANDIDATES
    assert Settings(approach="average", method="race").confirmations == 0
    assert Settings(approach="average", method="race", confirm=2).confirmations == 2
    assert Settings(approach="random").confirmations == CONFIRM_CANDIDATES
    assert Settings(approach="single", method="design").confirmations == CONFIRM_CANDIDATES
    assert Settings(approach="single", method="design+race").confirmations == 0


def test_the_strata_design_spans_m_on_every_task_where_the_cycle_cannot():
    tasks = list(range(6))
    for seed in range(5):
        cycle = initial_design(tasks, 3, seed, "cycle")
        strata = initial_design(tasks, 3, seed, "strata")
        assert max(p.m for p, _ in cycle) == 4  # the paper's design never reaches m ≥ 5
        for task in tasks:
            ms = sorted(p.m for p, t in strata if t == task)
            # one m from each third of M_VALUES: {2, 3}, {4, 5}, {6, 7}
            assert [(m - M_VALUES[0]) // 2 for m in ms] == [0, 1, 2], ms
        # the continuous columns are the same Latin hypercube under both rules
        assert [(p.T, p.delta_opt) for p, _ in cycle] == [(p.T, p.delta_opt) for p, _ in strata]
    with pytest.raises(ValueError, match="m_rule"):
        initial_design(tasks, 3, 0, "sorted")


def test_log_rewards_put_a_failure_just_below_the_worst_success_on_the_log_scale():
    times = [5.0, 30.0, None, 6.0]
    warped = log_rewards(times, [True, True, False, False], None)
    assert warped[0] == pytest.approx(-math.log(5.0))
    assert warped[2] == pytest.approx(penalty_from([-math.log(5.0), -math.log(30.0)]))
    assert warped[1] > warped[2] > -math.log(30.0) - 0.2 * (math.log(30.0) - math.log(5.0))
    assert log_rewards([None, 5.0], [True, True], -40.0)[0] == pytest.approx(-math.log(40.0))


def _data(points, times):
    x = np.array([encode(p) for p, _ in points])
    task = np.array([t for _, t in points])
    y = -np.log(np.array(times))
    return Data(x=x, task=task, y=y, penalty=None, reward=-np.array(times))


def test_a_race_flies_evaluated_theta_on_missing_tasks_until_none_beats_the_incumbent():
    tasks = (0, 1, 2)
    settings = Settings(approach="average", tasks=tasks, init_per_task=3, **CHEAP)
    points = list(initial_design(list(tasks), 3, 0, "strata"))  # nine θ, each on one task
    raced = []
    for _ in range(30):
        data = _data(points, [true_time(p, t) for p, t in points])
        model = build_model(data, settings, 1, None)[0]
        step = race_point(model, data, [])
        if step is None:
            break
        x, task = step
        flown_there = {
            int(t) for xx, t in zip(data.x, data.task, strict=True) if np.allclose(xx, x)
        }
        assert flown_there and task not in flown_there  # an evaluated θ, on a task it lacks
        points.append((decode(x), tasks[task]))
        raced.append(step)
    assert raced and step is None  # the race ends
    unique, table = imputed_table(model, data)
    flown = np.zeros(table.shape, dtype=bool)
    for xx, t in zip(data.x, data.task, strict=True):
        flown[[k for k, u in enumerate(unique) if np.allclose(u, xx)][0], t] = True
    complete = flown.all(axis=1)
    assert complete.any()
    # no θ missing a task beats the best complete θ on its observed-or-imputed average
    assert table[~complete].mean(axis=1).max() <= table[complete].mean(axis=1).max()
    best = best_average(data, len(tasks), complete=True)
    assert any(np.allclose(best, u) for u in unique[complete])


def test_a_racing_campaign_recommends_a_theta_it_flew_on_every_task(tmp_path):
    settings = Settings(approach="average", init_per_task=2, method="design+log+race", **CHEAP)
    camp = Campaign(AverageApproach(), settings, tmp_path / "db.sqlite", "s", 10,
                    InProcessExecutor(), progress=False)  # fmt: skip
    summary = camp.run()
    recommended = parse_param_set(summary["recommended"], "recommended").shared
    flown = {e.spec.task for e in camp.db.evaluations() if e.spec.planner_params == recommended}
    assert flown == set(settings.tasks)
    # and no evaluated θ flown on every task has a faster observed mean
    means = {}
    for e in camp.db.evaluations():
        means.setdefault(e.spec.planner_params, {})[e.spec.task] = e.record.mission_time
    complete = {p: np.mean(list(v.values())) for p, v in means.items() if len(v) == 6}
    assert min(complete.values()) == pytest.approx(complete[recommended])
    assert summary["confirmation"] is None  # the race flew it: no flights after the budget


def test_a_bad_method_flag_is_one_line_and_exit_2(tmp_path):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (env.get("PYTHONPATH"), str(REPO)) if p)
    cmd = [sys.executable, "-m", "tuning.average", "--study", "x", "--method", "fast"]
    res = subprocess.run(cmd, env=env, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert res.returncode == 2, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and "--method" in res.stderr


def test_a_racing_single_task_campaign_recommends_each_tasks_best_flown_theta(tmp_path):
    from tuning.approaches.single import SingleTaskApproach

    settings = Settings(approach="single", init_per_task=2, method="design+race", **CHEAP)
    camp = Campaign(SingleTaskApproach(), settings, tmp_path / "db.sqlite", "s", 2,
                    InProcessExecutor(), progress=False)  # fmt: skip
    summary = camp.run()
    recommended = parse_param_set(summary["recommended"], "recommended")
    for task in settings.tasks:
        mine = [e for e in camp.db.evaluations() if e.spec.task == task]
        best = min(mine, key=lambda e: e.record.mission_time)
        got, flown = recommended.for_task(task).as_dict(), best.spec.planner_params.as_dict()
        assert got == pytest.approx(flown, rel=1e-12)
    assert summary["confirmation"] is None
