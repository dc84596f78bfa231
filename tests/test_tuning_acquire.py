import numpy as np
import pytest
import torch

from tuning.approaches.average import incumbent
from tuning.campaign.loop import Data, Settings, build_model, innovation_score
from tuning.core.acquire import grid, log_ei, maximise, recommend, resolution, ucb
from tuning.core.model import DTYPE, IndependentModel, MultiTaskModel
from tuning.space import M_ENCODED, encode, initial_design
from tuning.synthetic import time_encoded


def synthetic_data(per_task, seed=0):
    design = initial_design(list(range(6)), per_task, seed)
    x = np.array([encode(p) for p, _ in design])
    task = np.array([t for _, t in design])
    y = np.array([-time_encoded(xx, t) for xx, t in zip(x, task, strict=True)])
    return x, task, y


@pytest.fixture(scope="module")
def models():
    x, task, y = synthetic_data(8)
    mtgp = MultiTaskModel(x, task, y, 6, 2, max_iter=30, seed=0)
    ind = IndependentModel(x, task, y, 6, max_iter=30, seed=0)
    return mtgp, ind, Data(x, task, y, None)


def test_exact_posterior_equals_gpytorch_for_the_multitask_gp(models):
    mtgp, _, _ = models
    xs = torch.rand(9, 3, dtype=DTYPE, generator=torch.Generator().manual_seed(3))
    with torch.no_grad():
        post = mtgp.model.posterior(xs.unsqueeze(1))
        mean, cov = post.mean.squeeze(1), post.mvn.covariance_matrix
        exact = mtgp.exact()
        w = torch.tensor([0.3, 0.1, 0.0, 0.2, 0.25, 0.15], dtype=DTYPE)
        m_s, v_s = exact.scalarised(xs, w)
    assert torch.allclose(exact.means(xs), mean, rtol=0, atol=1e-9)
    assert torch.allclose(m_s, mean @ w, rtol=0, atol=1e-9)
    assert torch.allclose(v_s, torch.einsum("i,bij,j->b", w, cov, w), rtol=1e-7, atol=1e-12)


def test_exact_posterior_equals_gpytorch_for_independent_gps(models):
    _, ind, _ = models
    xs = torch.rand(5, 3, dtype=DTYPE, generator=torch.Generator().manual_seed(4))
    for t in range(6):
        with torch.no_grad():
            post = ind.models[t].posterior(xs)
            mean, var = ind.exact().scalarised(xs, torch.eye(6, dtype=DTYPE)[t])
        assert torch.allclose(mean, post.mean.squeeze(-1), atol=1e-9)
        assert torch.allclose(var, post.variance.squeeze(-1), rtol=1e-7, atol=1e-12)


def test_independent_gps_share_nothing_between_tasks(models):
    _, ind, data = models
    x = np.array([[0.2, 0.4, 0.6]])
    shifted = data.y.copy()
    shifted[data.task == 0] -= 5.0  # only task 0 changes
    again = IndependentModel(
        data.x, data.task, shifted, 6, state=ind.state_bytes(), fit=False, scaler=ind.scaler
    )
    assert again.predict_mean(x)[0, 1:] == pytest.approx(ind.predict_mean(x)[0, 1:])
    assert again.predict_mean(x)[0, 0] < ind.predict_mean(x)[0, 0] - 1.0


def test_grid_screen_with_polish_finds_at_least_the_best_grid_point(models):
    mtgp, _, data = models
    w = np.full(6, 1 / 6)
    acq = log_ei(mtgp, w, [incumbent(mtgp, data)])
    ((x, value),) = maximise(acq, M_ENCODED)
    pts = grid(resolution(len(data), len(M_ENCODED)), M_ENCODED)
    with torch.no_grad():
        on_grid = acq(pts, torch.zeros(len(pts), dtype=torch.long))
    assert value >= float(on_grid.max()) - 1e-12
    assert x[0] in M_ENCODED and np.all((0 <= x) & (x <= 1))


def test_acquisition_is_deterministic(models):
    mtgp, _, _ = models
    acq = ucb(mtgp, np.eye(6), 2.0)
    first, second = maximise(acq, M_ENCODED), maximise(acq, M_ENCODED)
    assert all(np.array_equal(a[0], b[0]) for a, b in zip(first, second, strict=True))


@pytest.mark.parametrize("which", [0, 1])
def test_recommendation_is_never_worse_in_mean_than_the_best_evaluated_point(models, which):
    model = models[which]
    data = models[2]
    for weights in (np.full(6, 1 / 6), np.eye(6)[2], np.eye(6)[5]):
        x = recommend(model, weights, data.x, M_ENCODED)
        mean_rec, sd_rec = model.predict_scalar(x[None], weights)
        mean_ev, sd_ev = model.predict_scalar(data.x, weights)
        assert mean_rec[0] >= mean_ev.max() - 1e-9
        assert sd_rec[0] <= np.quantile(sd_ev, 0.9) + 1e-9  # where the data are, not a far corner


def test_recommendation_avoids_an_unvisited_corner_with_an_optimistic_mean():
    # data only in the centre; the posterior mean rises towards an unvisited corner
    rng = np.random.default_rng(0)
    x = np.column_stack([rng.choice(M_ENCODED[2:4], 30), rng.uniform(0.3, 0.6, (30, 2))])
    task = np.arange(30) % 2
    y = -10.0 + 2.0 * x[:, 1] + 0.01 * rng.standard_normal(30)  # better with larger T
    model = MultiTaskModel(x, task, y, 2, 1, max_iter=30, seed=0)
    rec = recommend(model, np.array([0.5, 0.5]), x, M_ENCODED)
    assert rec[1] < 0.8, rec  # not at T's far corner, where nothing was flown


def test_refit_only_on_evidence():
    x, task, y = synthetic_data(8)
    settings = Settings(approach="average", objective="synthetic")
    first, refit = build_model(Data(x, task, y, None), settings, 1, None)
    assert refit
    state, n = first.state_bytes(), len(y)
    # the same observations again: perfectly predicted, no evidence against the hyperparameters
    same = Data(np.vstack([x, x[:3]]), np.concatenate([task, task[:3]]), np.r_[y, y[:3]], None)
    assert innovation_score(build_model(same, settings, 2, state, n)[0], n) < settings.refit_z
    assert not build_model(same, settings, 2, state, n)[1]
    # observations far off the model's predictions
    far = Data(
        np.vstack([x, x[:6] * 0.5 + 0.25]),
        np.concatenate([task, task[:6]]),
        np.r_[y, y[:6] - 30.0],
        None,
    )
    assert build_model(far, settings, 2, state, n)[1]


def test_average_approach_never_repeats_a_flown_task_at_a_theta_while_another_is_left(models):
    from tuning.approaches.average import choose_task, flown_tasks

    mtgp, _, data = models
    x = data.x[0]
    first = choose_task(mtgp, data, x)
    taken = {first}
    while len(taken) < mtgp.n_tasks:  # passing over the flown tasks visits every task once
        nxt = choose_task(mtgp, data, x, taken)
        assert nxt not in taken
        taken.add(nxt)
    assert choose_task(mtgp, data, x, taken) == first  # all flown: the best by LogEI again
    pending = [(x.copy(), 5)]
    assert flown_tasks(x, data, pending) == {int(data.task[0]), 5}
    assert flown_tasks(x + 1e-3, data, []) == set()
