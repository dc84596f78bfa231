"""The approach contract (tuning.approaches.base.Approach), one suite run over every approach.

Each case is an approach of the registry with the GP model it runs with (the independent-GP
variant of the average approach included). The data are the approach's own initial design scored
on the synthetic objective; nothing is stored and nothing flies.
"""

from __future__ import annotations

import numpy as np
import pytest

from mjswarm.atomica.params import ParamSet
from tuning.approaches.base import Data
from tuning.approaches.registry import make_approach
from tuning.campaign.loop import build_model
from tuning.campaign.settings import APPROACHES, Settings
from tuning.space import M_ENCODED, decode, encode
from tuning.synthetic import true_time

TASKS = (0, 2, 5)
CASES = [
    ("average", "mtgp"),
    ("average", "independent"),
    ("single", "mtgp"),
    ("random", "mtgp"),
    ("tpe", "mtgp"),
]


@pytest.fixture(params=CASES, ids=[f"{a}-{m}" for a, m in CASES])
def case(request):
    name, model = request.param
    settings = Settings(approach=name, tasks=TASKS, init_per_task=2, model=model, batch=2,
                        fit_maxiter=20, polish=1, objective="synthetic")  # fmt: skip
    return make_approach(name), settings


def design_data(approach, settings) -> Data:
    design = approach.design(settings)
    position = {t: k for k, t in enumerate(settings.tasks)}
    x = np.array([encode(p) for p, _ in design])
    task = np.array([position[t] for _, t in design])
    y = np.array([-true_time(p, t) for p, t in design])
    return Data(x=x, task=task, y=y, penalty=None)


def model_of(approach, settings, data):
    if not approach.uses_model:
        return None
    return build_model(data, settings, 1, None)[0]


def test_every_campaign_approach_is_in_the_contract_suite():
    assert {name for name, _ in CASES} == set(APPROACHES)


def test_the_registry_names_each_approach_by_its_own_name(case):
    approach, settings = case
    assert approach.name == settings.approach
    assert isinstance(approach.uses_model, bool) and isinstance(approach.uses_data, bool)


def test_the_design_covers_every_task_equally_and_is_deterministic(case):
    approach, settings = case
    design = approach.design(settings)
    assert design == approach.design(settings)
    tasks = [t for _, t in design]
    assert sorted(tasks) == sorted(list(settings.tasks) * settings.init_per_task)


def test_budget_and_batch_are_positive_counts(case):
    approach, settings = case
    assert approach.per_iteration(settings) >= 1
    assert approach.batch_size(settings) >= 1


def test_propose_gives_size_points_in_the_domain_deterministically(case):
    approach, settings = case
    data = design_data(approach, settings)
    pending = [(data.x[0], int(data.task[0]))]
    size = approach.batch_size(settings)
    first = approach.propose(model_of(approach, settings, data), data, settings, 1, size, pending)
    again = approach.propose(model_of(approach, settings, data), data, settings, 1, size, pending)
    assert len(first) == size
    for (x, task), (x2, task2) in zip(first, again, strict=True):
        assert np.array_equal(x, x2) and task == task2
        assert x.shape == (3,) and np.all((0 <= x) & (x <= 1)), x
        assert 0 <= task < len(settings.tasks)
        assert encode(decode(x))[0] in M_ENCODED


def test_recommend_gives_a_set_for_every_tuned_task(case):
    approach, settings = case
    data = design_data(approach, settings)
    rec = approach.recommend(model_of(approach, settings, data), data, settings)
    assert isinstance(rec, ParamSet)
    if rec.shared is None:
        assert rec.per_task is not None and set(rec.per_task) == set(settings.tasks)
    else:
        assert rec.per_task is None
