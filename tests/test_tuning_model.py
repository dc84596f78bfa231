import numpy as np
import pytest
import torch
from scipy.stats import norm

from tuning.approaches.average import imputed_table, incumbent
from tuning.campaign.loop import Data
from tuning.core.model import DTYPE, MultiTaskModel
from tuning.space import encode, initial_design
from tuning.synthetic import time_encoded


def synthetic_data(per_task, tasks=range(6), seed=0):
    design = initial_design(list(tasks), per_task, seed)
    x = np.array([encode(p) for p, _ in design])
    task = np.array([t for _, t in design])
    y = np.array([-time_encoded(xx, t) for xx, t in zip(x, task, strict=True)])
    return x, task, y


@pytest.fixture(scope="module")
def fitted():
    x, task, y = synthetic_data(12)
    return MultiTaskModel(x, task, y, n_tasks=6, rank=2, seed=0), Data(x, task, y, None)


def test_mtgp_recovers_high_correlation_of_correlated_tasks(fitted):
    corr = fitted[0].task_correlation()
    # tasks 0 and 1 are both almost pure latent h1; task 5 is mostly h2
    assert corr[0, 1] > 0.7
    assert corr[0, 1] > corr[0, 5]


def test_averaged_posterior_equals_hand_computation(fitted):
    model, _ = fitted
    x = torch.rand(5, 1, 3, dtype=DTYPE, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        raw = model.model.posterior(x.squeeze(1))  # standardised, all tasks
        avg = model.model.posterior(x, posterior_transform=model.average_transform())
    s, mu = model.scaler.std, model.scaler.mean
    for i in range(5):
        with torch.no_grad():
            one = model.model.posterior(x[i])
        cov_s = one.mvn.covariance_matrix.numpy()
        mean_s = one.mean.numpy().reshape(-1)
        hand_mean = np.mean(mean_s * s + mu)  # (1/T) Σ μ_t in original units
        hand_var = (s[:, None] * cov_s * s[None, :]).sum() / 36.0  # (1/T²) ΣΣ Σ_tt'
        assert float(avg.mean[i].reshape(())) == pytest.approx(hand_mean, rel=1e-9)
        assert float(avg.variance[i].reshape(())) == pytest.approx(hand_var, rel=1e-7)
        mean_o, cov_o = model.predict(x[i].numpy())
        assert mean_o[0] == pytest.approx(mean_s * s + mu)
        assert raw.mean[i].numpy() == pytest.approx(mean_s)
        assert cov_o[0].sum() / 36.0 == pytest.approx(hand_var, rel=1e-7)


def test_log_ei_of_average_matches_closed_form(fitted):
    from botorch.acquisition import LogExpectedImprovement

    model, data = fitted
    best = incumbent(model, data)
    # best_f as a float64 tensor: BoTorch keeps a Python float in torch's default dtype (float32),
    # an error of ~1e-7 · |best| in z that this comparison would otherwise measure
    best_f = torch.tensor(best, dtype=DTYPE)
    acq = LogExpectedImprovement(model.model, best_f, posterior_transform=model.average_transform())
    x = np.array([0.4, 0.3, 0.7])
    mean, cov = model.predict(x)
    m, sd = mean[0].mean(), np.sqrt(cov[0].sum() / 36.0)
    z = (m - best) / sd
    h = z * norm.cdf(z) + norm.pdf(z)
    with torch.no_grad():
        value = float(acq(torch.tensor(x[None, None, :], dtype=DTYPE)))
    # Conditioning: both sides take m and σ from the same posterior, summed in another order
    # (relative error ~ T·eps of the task means' magnitude); an error δz in z moves log EI by
    # (Φ(z)/h(z))·δz, and δσ/σ by as much again. 10³ eps covers the solves' and the sums'
    # rounding; a float32 best_f (off by ~6e-8·|best|) lies far outside.
    eps = np.finfo(float).eps
    dz = 1e3 * eps * (np.abs(mean[0]).max() + abs(best)) / sd
    assert value == pytest.approx(np.log(sd * h), abs=(norm.cdf(z) / h) * dz + 1e3 * eps)


def test_imputation_uses_observed_values_and_posterior_means(fitted):
    model, data = fitted
    unique, table = imputed_table(model, data)
    assert len(unique) == len(data.x)  # every design θ is distinct
    means = model.predict_mean(unique)
    for i, x in enumerate(unique):
        (j,) = np.flatnonzero(np.all(data.x == x, axis=1))
        for t in range(6):
            expected = data.y[j] if data.task[j] == t else means[i, t]
            assert table[i, t] == pytest.approx(expected)
    assert incumbent(model, data) == pytest.approx(table.mean(axis=1).max())


def test_pending_point_shrinks_variance_and_keeps_hyperparameters(fitted):
    model, _ = fitted
    x = np.array([[0.6, 0.9, 0.1]])
    pending = model.with_pending(x, np.array([3]))
    e3 = np.eye(6)[3]
    assert pending.predict_scalar(x, e3)[1][0] < 0.7 * model.predict_scalar(x, e3)[1][0]
    assert pending.predict_mean(x)[0, 3] == pytest.approx(model.predict_mean(x)[0, 3], abs=1e-6)


def test_stored_hyperparameters_reproduce_the_model(fitted):
    model, data = fitted
    again = MultiTaskModel(data.x, data.task, data.y, 6, 2, state=model.state_bytes(), fit=False)
    x = np.array([[0.2, 0.5, 0.5], [1.0, 0.0, 0.3]])
    assert np.array_equal(again.predict_mean(x), model.predict_mean(x))


def test_per_task_standardisation_handles_constant_tasks():
    x, task, _ = synthetic_data(4, tasks=range(2))
    model = MultiTaskModel(x, task, np.full(len(x), -3.0), n_tasks=2, seed=0)
    assert np.all(model.scaler.std == 1.0)
    assert np.allclose(model.predict_mean(x[:2]), -3.0, atol=1e-3)


def test_bad_inputs_raise_value_error():
    with pytest.raises(ValueError, match="rank"):
        MultiTaskModel(np.zeros((2, 3)), np.array([0, 1]), np.zeros(2), n_tasks=2, rank=3)
    with pytest.raises(ValueError, match="task"):
        MultiTaskModel(np.zeros((2, 3)), np.array([0, 2]), np.zeros(2), n_tasks=2)
