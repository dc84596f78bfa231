"""The approaches on >= 20 six-task functions the project did not design (tuning.testfunctions).

Small budgets, as in the issue: 4 initial points per task and 24 further evaluations (48 in all);
random search gets the same 48 evaluations (8 random θ flown on every task). Regrets are true
regrets on the functions, failures scored as worse than any success.
"""

from functools import cache

import numpy as np
import pytest

from tuning.approaches.average import AverageApproach
from tuning.approaches.single import SingleTaskApproach
from tuning.campaign.loop import Settings
from tuning.space import encode
from tuning.testfunctions import (
    random_search,
    regret_average,
    regret_per_task,
    suite,
    tune,
)

INIT, EVALS = 4, 48
FUNCS = suite()


def settings(approach, seed, **kw):
    return Settings(
        approach=approach, init_per_task=INIT, seed=seed, objective="synthetic", batch=2, **kw
    )


@cache
def results():
    out = []
    for k, fn in enumerate(FUNCS):
        avg = tune(fn, AverageApproach(), settings("average", k), EVALS - 6 * INIT)
        single = tune(fn, SingleTaskApproach(), settings("single", k), (EVALS - 6 * INIT) // 6)
        row = {
            "fn": fn,
            "average": regret_average(fn, encode(avg.shared)),
            "single": regret_per_task(fn, [encode(single.for_task(t)) for t in range(6)]).mean(),
        }
        row["random_average"], per_task = random_search(fn, EVALS, seed=k)
        row["random_single"] = per_task.mean()
        if fn.correlated:
            ind = tune(
                fn,
                SingleTaskApproach(),
                settings("single", k, model="independent"),
                (EVALS - 6 * INIT) // 6,
            )
            row["independent"] = regret_per_task(
                fn, [encode(ind.for_task(t)) for t in range(6)]
            ).mean()
        out.append(row)
    return out


def table(key):
    return [(r["fn"].name, round(r[key], 3), round(r[f"random_{key}"], 3)) for r in results()]


def test_suite_has_twenty_functions_of_three_families():
    assert len(FUNCS) >= 20
    assert {f.name.split(":")[0].split("-")[0] for f in FUNCS} == {"mtgp", "branin", "hartmann"}
    assert any(not f.correlated for f in FUNCS) and sum(f.correlated for f in FUNCS) >= 10


def test_test_functions_have_failure_regions_and_finite_optima():
    fails = [f for f in FUNCS if np.isnan(f._grid_times).any()]
    assert len(fails) >= 6
    assert all(np.isfinite(f.average_optimum()) for f in FUNCS)


@pytest.mark.slow
def test_average_recommendation_beats_random_search_on_80_percent():
    wins = [r["average"] < r["random_average"] for r in results()]
    assert np.mean(wins) >= 0.8, table("average")


@pytest.mark.slow
def test_single_task_recommendations_beat_random_search_on_80_percent():
    wins = [r["single"] < r["random_single"] for r in results()]
    assert np.mean(wins) >= 0.8, table("single")


@pytest.mark.slow
def test_mtgp_beats_independent_gps_on_correlated_families():
    rows = [r for r in results() if r["fn"].correlated]
    mtgp = np.mean([r["single"] for r in rows])
    independent = np.mean([r["independent"] for r in rows])
    assert mtgp < independent, [(r["fn"].name, r["single"], r["independent"]) for r in rows]
