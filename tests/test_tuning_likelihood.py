"""The dense hyperparameter fit: gpytorch's likelihood, a bounded subset, and resumed studies."""

import glob
import json
import sqlite3
from pathlib import Path

import numpy as np
import pytest
import torch
from botorch.models import SingleTaskGP
from gpytorch.kernels import RBFKernel
from gpytorch.mlls import ExactMarginalLogLikelihood

from mjswarm.errors import ConfigError
from tuning import synthetic
from tuning.approaches.average import AverageApproach
from tuning.campaign.executor import InProcessExecutor
from tuning.campaign.loop import Campaign, Data, Settings, build_model
from tuning.campaign.settings import FIT_METHODS as SETTINGS_FIT_METHODS
from tuning.campaign.store import stored_settings
from tuning.core.likelihood import DenseLikelihood
from tuning.core.model import (
    DTYPE,
    FIT_METHODS,
    FIT_SUBSET,
    IndependentModel,
    MultiTaskModel,
    fit_subset,
)

ROOT = Path(__file__).resolve().parent.parent


def observations(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n synthetic six-task observations: a 3-per-task design, then uniform θ."""
    return synthetic.observations(n, per_task=3)


def gpytorch_loss_and_grads(gp) -> tuple[float, list[torch.Tensor]]:
    """gpytorch's own −mll/n and its autograd gradient (the reference)."""
    gp.train()
    gp.zero_grad()
    mll = ExactMarginalLogLikelihood(gp.likelihood, gp)
    inputs = gp.train_inputs
    extra = inputs if gp.likelihood.__class__.__name__.startswith("Hadamard") else ()
    loss = -mll(gp(*inputs), gp.train_targets, *extra)
    loss.backward()
    return float(loss), [p.grad.clone() for p in gp.parameters()]


def dense_loss_and_grads(gp) -> tuple[float, list[torch.Tensor]]:
    gp.train()
    gp.zero_grad()
    loss = DenseLikelihood(ExactMarginalLogLikelihood(gp.likelihood, gp))()
    loss.backward()
    return float(loss), [p.grad.clone() for p in gp.parameters()]


def perturbed(model: MultiTaskModel) -> MultiTaskModel:
    """Hyperparameters away from their initial values (other noise per task, ARD lengthscales)."""
    with torch.no_grad():
        model.model.likelihood.noise_covar.raw_noise.add_(torch.linspace(0.0, 3.0, 6))
        kernel = model.model.covar_module.kernels[0]
        kernel.lengthscale = kernel.lengthscale * torch.tensor([0.5, 1.0, 2.0], dtype=DTYPE)
        factor = model.model.covar_module.kernels[1].raw_covar_factor
        factor.mul_(torch.linspace(0.5, 1.5, factor.numel(), dtype=DTYPE).reshape(factor.shape))
    return model


@pytest.mark.parametrize("n", [30, 240])
def test_dense_likelihood_and_gradient_equal_gpytorchs_multitask(n):
    x, task, y = observations(n)
    gp = perturbed(MultiTaskModel(x, task, y, 6, fit=False)).model
    ref, ref_grads = gpytorch_loss_and_grads(gp)
    loss, grads = dense_loss_and_grads(gp)
    assert loss == pytest.approx(ref, rel=1e-12, abs=1e-12)
    for g, r in zip(grads, ref_grads, strict=True):
        torch.testing.assert_close(g, r, rtol=1e-9, atol=1e-12)
    assert any(r.abs().max() > 1e-3 for r in ref_grads)  # not at a stationary point


def test_dense_likelihood_and_gradient_equal_gpytorchs_single_task():
    x, task, y = observations(120)
    model = IndependentModel(x, task, (y - y.mean()) / y.std(), 6, fit=False)
    for gp in model.models[:2]:
        with torch.no_grad():
            gp.covar_module.outputscale = torch.tensor(2.5, dtype=DTYPE)
            gp.likelihood.noise = torch.tensor([0.03], dtype=DTYPE)
        ref, ref_grads = gpytorch_loss_and_grads(gp)
        loss, grads = dense_loss_and_grads(gp)
        assert loss == pytest.approx(ref, rel=1e-12)
        for g, r in zip(grads, ref_grads, strict=True):
            torch.testing.assert_close(g, r, rtol=1e-9, atol=1e-12)


def test_dense_likelihood_refuses_a_covariance_it_does_not_compute():
    x = torch.rand(10, 3, dtype=DTYPE)
    gp = SingleTaskGP(x, x.sum(-1, keepdim=True), covar_module=RBFKernel())
    with pytest.raises(TypeError, match="no covariance"):
        DenseLikelihood(ExactMarginalLogLikelihood(gp.likelihood, gp))


def test_a_dense_fit_sees_a_bounded_subset_spread_over_the_campaign():
    assert fit_subset(FIT_SUBSET, "dense") is None and fit_subset(5000, "autograd") is None
    rows = fit_subset(2100, "dense")
    assert len(rows) == len(np.unique(rows)) == FIT_SUBSET
    assert rows[0] == 0 and rows[-1] == 2099  # from the initial design to the latest round
    assert np.diff(rows).max() - np.diff(rows).min() <= 1
    with pytest.raises(ValueError, match="fit_method"):
        fit_subset(10, "exact")


def test_a_dense_fit_past_the_subset_conditions_on_every_observation():
    x, task, y = observations(FIT_SUBSET + 160)
    model = MultiTaskModel(x, task, y, 6, max_iter=15, fit_method="dense")
    assert model.model.train_inputs[0].shape[0] == len(y)  # the posterior holds them all
    assert model.exact().chol.shape == (len(y), len(y))
    fresh = MultiTaskModel(x, task, y, 6, fit=False)
    fitted, initial = model.components()[1], fresh.components()[1]
    assert not torch.equal(fitted, initial)  # the subset's fit reached the full model
    # The fitted hyperparameters explain the held-out observations better than the initial ones.
    assert nll_per_point(model) < nll_per_point(fresh)


def nll_per_point(model: MultiTaskModel) -> float:
    gp = model.model
    gp.train()
    with torch.no_grad():
        value = float(DenseLikelihood(ExactMarginalLogLikelihood(gp.likelihood, gp))())
    gp.eval()
    return value


def test_dense_and_autograd_fits_reach_the_same_hyperparameters():
    x, task, y = observations(150)
    a = MultiTaskModel(x, task, y, 6, max_iter=60, fit_method="autograd")
    d = MultiTaskModel(x, task, y, 6, max_iter=60, fit_method="dense")
    (ca,), na = a.components()
    (cd,), nd = d.components()
    torch.testing.assert_close(cd.lengthscale, ca.lengthscale, rtol=1e-3, atol=1e-4)
    torch.testing.assert_close(cd.task_cov, ca.task_cov, rtol=1e-3, atol=1e-4)
    torch.testing.assert_close(nd, na, rtol=1e-2, atol=1e-6)


def test_the_settings_check_their_fit_methods_without_torch():
    assert SETTINGS_FIT_METHODS == FIT_METHODS
    with pytest.raises(ConfigError, match="--fit-method"):
        Settings(approach="average", fit_method="exact")


def test_a_study_keeps_the_fit_it_was_stored_with():
    new = Settings(approach="average")
    assert new.for_stored(None).fit_method == "dense"
    assert new.for_stored(None).identity()["fit_method"] == "dense"
    old = new.for_stored({"seed": 0})  # stored before the setting existed
    assert old.fit_method == "autograd" and "fit_method" not in old.identity()
    assert new.for_stored({"fit_method": "dense"}).fit_method == "dense"
    explicit = Settings(approach="average", fit_method="dense")
    assert explicit.for_stored({"seed": 0}).fit_method == "dense"  # the store refuses it
    assert "fit_method" not in Settings(approach="random").identity()


def test_every_committed_study_resumes_with_the_fit_it_was_decided_with():
    studies = 0
    for path in glob.glob(str(ROOT / "docs/**/*.db"), recursive=True):
        with sqlite3.connect(f"file:{path}?mode=ro", uri=True) as db:
            if "studies" not in {r[0] for r in db.execute("SELECT name FROM sqlite_master")}:
                continue
            for name, approach, raw in db.execute("SELECT name, approach, settings FROM studies"):
                stored = json.loads(raw)
                assert stored_settings(path, name) == stored
                if "confirms" in stored or approach == "random":
                    continue
                settings = Settings(approach=approach).for_stored(stored)
                # Stored before the option: the autograd fit, and no fit_method in the identity.
                assert settings.hyperfit == stored.get("fit_method", "autograd")
                assert settings.identity().get("fit_method") == stored.get("fit_method")
                studies += 1
    assert studies >= 10, "the committed studies are missing"


def test_a_campaign_resumes_with_its_stored_fit_and_refuses_another(tmp_path):
    def campaign(name, iterations, **kw):
        settings = Settings(approach="average", objective="synthetic", init_per_task=1,
                            fit_maxiter=10, polish=1, **kw)  # fmt: skip
        return Campaign(AverageApproach(), settings, tmp_path / "db.sqlite", name, iterations,
                        InProcessExecutor(), progress=False)  # fmt: skip

    campaign("old", 1, fit_method="autograd").run()  # a study stored without the setting
    assert "fit_method" not in stored_settings(tmp_path / "db.sqlite", "old")
    resumed = campaign("old", 2)
    assert resumed.settings.hyperfit == "autograd"
    assert resumed.run()["evaluations"] == 8
    campaign("new", 1).run()
    assert stored_settings(tmp_path / "db.sqlite", "new")["fit_method"] == "dense"
    with pytest.raises(ConfigError, match="fit_method"):
        campaign("new", 2, fit_method="autograd")
    with pytest.raises(ConfigError, match="fit_method"):
        campaign("old", 2, fit_method="dense")


def test_build_model_refits_dense_by_default():
    x, task, y = observations(60)
    model, refit = build_model(Data(x, task, y, None), Settings(approach="average"), 1, None)
    assert refit and model.fit_method == "dense"
