"""The multi-task GP over (encoded θ, task) with per-task standardisation (DESIGN §9).

Model: BoTorch ``MultiTaskGP`` with ``ZeroMean``, a Matérn ν = 3/2 ARD data kernel on the three
encoded parameters (lengthscale prior as BoTorch's dimension-scaled default, which is otherwise
built for RBF / ν = 5/2), times a rank-``rank`` ICM task kernel, Gaussian noise per task, fitted by
maximum marginal likelihood with ``fit_gpytorch_mll``.

Task kernel: BoTorch's default ``PositiveIndexKernel`` (B = LLᵀ with L ≥ 0 elementwise, rank 2). We
keep it rather than the classic ``IndexKernel`` because mission times of the base tasks respond to θ
in the same direction (a horizon too short slows every task), so negative correlations would only be
overfitting at 18 points per task, and its Beta prior on correlations regularises small designs.

Standardisation is ours, per task (BoTorch's ``Standardize`` is global and ``StratifiedStandardize``
gives wrong all-task posteriors, botorch #2739): y_s = (y − μ_t)/s_t. Any linear functional of the
original-unit outputs, Σ_t w_t f_t + c, is then the scalarisation of the standardised outputs with
weights w_t·s_t and offset c + Σ_t w_t μ_t — that is how :meth:`MultiTaskModel.average_transform`
and :meth:`MultiTaskModel.task_transform` map back, exactly.

Baseline: :class:`IndependentModel` (``--model independent``) is one BoTorch ``SingleTaskGP`` per
task with the same Matérn data kernel (scaled by its own outputscale), zero mean, Gaussian noise and
standardisation, and no covariance between tasks — what the MTGP's transfer is measured against.

Fits (``fit_method``): ``dense`` maximises the same marginal likelihood with its analytic gradient
(:mod:`tuning.core.likelihood`), on every observation up to ``FIT_SUBSET`` and past it on that many,
spread evenly over the evaluation order (a subset-of-data estimate of the hyperparameters; the
posterior is then conditioned on every observation). One step then costs what it costs at
``FIT_SUBSET`` however long the campaign. ``autograd`` is gpytorch's autograd on every observation,
kept because studies stored before ``dense`` resume with the fits they were decided with.

Both models hand their fitted prior to :class:`~tuning.core.posterior.ExactPosterior`, which the
acquisition uses for batched, exact posteriors (:meth:`GPModel.exact`).
"""

from __future__ import annotations

import io
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from botorch.acquisition.objective import ScalarizedPosteriorTransform
from botorch.exceptions.warnings import OptimizationWarning
from botorch.fit import fit_gpytorch_mll
from botorch.models import MultiTaskGP, SingleTaskGP
from gpytorch.constraints import GreaterThan
from gpytorch.kernels import MaternKernel, ScaleKernel
from gpytorch.means import ZeroMean
from gpytorch.mlls import ExactMarginalLogLikelihood
from gpytorch.models import ExactGP as GP
from gpytorch.priors import LogNormalPrior
from threadpoolctl import threadpool_limits

from tuning.core.likelihood import dense_closure
from tuning.core.posterior import Component, ExactPosterior
from tuning.core.space import DIM

DTYPE = torch.float64
MODELS = ("mtgp", "independent")  # --model: multi-task GP, or one GP per task (baseline)
FIT_METHODS = ("dense", "autograd")  # --fit-method (see the module docstring)
FIT_SUBSET = 500  # dense: observations a hyperparameter fit sees at most


@dataclass(frozen=True)
class TaskScaler:
    """Per-task standardisation: y_s = (y − mean[t]) / std[t] (both (T,), units of y)."""

    mean: np.ndarray  # (T,)
    std: np.ndarray  # (T,)

    @classmethod
    def fit(cls, task: np.ndarray, y: np.ndarray, n_tasks: int) -> TaskScaler:
        """Statistics of each task's observations; tasks without spread get std 1."""
        task, y = np.asarray(task, dtype=int), np.asarray(y, dtype=float)
        mean, std = np.zeros(n_tasks), np.ones(n_tasks)
        for t in range(n_tasks):
            yt = y[task == t]
            if yt.size == 0:
                yt = y
            if yt.size:
                mean[t] = yt.mean()
            if yt.size > 1 and yt.std(ddof=1) > 1e-9 * max(1.0, abs(mean[t])):
                std[t] = yt.std(ddof=1)
        return cls(mean=mean, std=std)

    def forward(self, task: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Standardise ``y`` (n,) of tasks ``task`` (n,)."""
        return (np.asarray(y) - self.mean[task]) / self.std[task]


def _warning_handler(w: warnings.WarningMessage) -> bool:
    """Accept capped fits and line-search ends; retry (random restart) on other warnings.

    L-BFGS-B's ``ABNORMAL`` is a line search that found no further decrease, typical of
    noise-free data pushing the noise to its bound: the hyperparameters reached are kept (a
    restart from random values costs a full fit and lands at the same bound).
    """
    if not issubclass(w.category, OptimizationWarning):
        return True
    text = str(w.message).upper()
    return "LIMIT" in text or "TIMED OUT" in text or "ABNORMAL" in text


def data_kernel() -> MaternKernel:
    """Matérn 3/2 ARD kernel on the encoded θ (columns 0..2), dimension-scaled lengthscale prior."""
    prior = LogNormalPrior(loc=math.sqrt(2.0) + 0.5 * math.log(DIM), scale=math.sqrt(3.0))
    return MaternKernel(
        nu=1.5,
        ard_num_dims=DIM,
        active_dims=list(range(DIM)),
        lengthscale_prior=prior,
        lengthscale_constraint=GreaterThan(2.5e-2, transform=None, initial_value=prior.mode),
    )


def _validated(
    x: np.ndarray, task: np.ndarray, y: np.ndarray, n_tasks: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x = np.asarray(x, dtype=float).reshape(-1, DIM)
    task = np.asarray(task, dtype=int).reshape(-1)
    y = np.asarray(y, dtype=float).reshape(-1)
    if not (len(x) == len(task) == len(y)) or len(y) == 0:
        raise ValueError(
            f"x, task, y: expected equal non-zero lengths, got {len(x)}, {len(task)}, {len(y)}"
        )
    if task.min() < 0 or task.max() >= n_tasks:
        raise ValueError(f"task: expected indices in 0..{n_tasks - 1}")
    return x, task, y


def fit_subset(n: int, method: str) -> np.ndarray | None:
    """Indices of the observations a fit of ``method`` sees out of n (None: all of them)."""
    if method not in FIT_METHODS:
        raise ValueError(f"fit_method: expected one of {', '.join(FIT_METHODS)}, got {method!r}")
    if method == "autograd" or n <= FIT_SUBSET:
        return None
    return np.linspace(0, n - 1, FIT_SUBSET).round().astype(int)


def _fit(mll: ExactMarginalLogLikelihood, max_iter: int, method: str) -> None:
    with threadpool_limits(limits=1, user_api="blas"):  # scipy's L-BFGS-B on ~30 numbers
        fit_gpytorch_mll(
            mll,
            closure=dense_closure(mll) if method == "dense" else None,
            optimizer_kwargs={"options": {"maxiter": int(max_iter)}},
            warning_handler=_warning_handler,
        )


def _fitted(model: GP, gp_of: Callable[[np.ndarray], GP], n: int, max_iter: int, method: str) -> GP:
    """``model`` (of n observations) with its hyperparameters fitted by ``method``, in eval mode.

    ``gp_of(rows)`` builds the same GP on the observations ``rows``: a dense fit past
    ``FIT_SUBSET`` runs on that subset, from ``model``'s hyperparameters, and hands them back.
    """
    rows = fit_subset(n, method)
    if rows is None:
        _fit(ExactMarginalLogLikelihood(model.likelihood, model), max_iter, method)
    else:
        subset = gp_of(rows)
        subset.load_state_dict(model.state_dict())
        _fit(ExactMarginalLogLikelihood(subset.likelihood, subset), max_iter, method)
        model.load_state_dict(subset.state_dict())
    return model.eval()


class GPModel:
    """What the approaches need of a fitted model; subclasses define the GP and its prior."""

    n_tasks: int
    x: np.ndarray  # (n, 3) encoded θ
    task: np.ndarray  # (n,) model task index
    y: np.ndarray  # (n,) rewards (−s)
    scaler: TaskScaler
    _exact: ExactPosterior | None

    def components(self) -> tuple[list[Component], torch.Tensor]:
        """The prior as separable components and the noise per task (standardised units)."""
        raise NotImplementedError

    def state_bytes(self) -> bytes:
        """Hyperparameters serialised, for warm starts and storage."""
        raise NotImplementedError

    def exact(self) -> ExactPosterior:
        """Exact posterior of the observations (cached; one Cholesky)."""
        if self._exact is None:
            comps, noise = self.components()
            self._exact = ExactPosterior(
                comps,
                noise,
                torch.tensor(self.x, dtype=DTYPE),
                torch.tensor(self.task),
                torch.tensor(self.scaler.forward(self.task, self.y), dtype=DTYPE),
            )
        return self._exact

    def std_weights(self, weights: np.ndarray) -> tuple[torch.Tensor, float]:
        """Original-unit weights (T,) → standardised weights (T,) and offset (original units)."""
        weights = np.asarray(weights, dtype=float)
        return (
            torch.tensor(weights * self.scaler.std, dtype=DTYPE),
            float(weights @ self.scaler.mean),
        )

    def predict_mean(self, x: np.ndarray) -> np.ndarray:
        """Posterior means of all tasks at encoded θ ``x`` (k, 3) → (k, T), original units."""
        xs = torch.tensor(np.asarray(x, dtype=float).reshape(-1, DIM), dtype=DTYPE)
        with torch.no_grad():
            mean = self.exact().means(xs).numpy()
        return mean * self.scaler.std + self.scaler.mean

    def predict_scalar(self, x: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean and sd (k,) of Σ_t weights[t]·f_t at ``x`` (k, 3), original units."""
        xs = torch.tensor(np.asarray(x, dtype=float).reshape(-1, DIM), dtype=DTYPE)
        w, offset = self.std_weights(weights)
        with torch.no_grad():
            mean, var = self.exact().scalarised(xs, w)
        return mean.numpy() + offset, var.sqrt().numpy()

    def with_pending(self, x: np.ndarray, task: np.ndarray) -> PendingModel:
        """Kriging believer: conditioned on pending (x (k, 3), task (k,)) at their posterior means.

        Same hyperparameters and scaler, no refit: the posterior variance shrinks at pending points
        so that a batch spreads out, and the result is deterministic.
        """
        return PendingModel(self, x, task)


class PendingModel(GPModel):
    """A model conditioned on pending points at their believed (posterior-mean) values."""

    def __init__(self, base: GPModel, x: np.ndarray, task: np.ndarray) -> None:
        x = np.asarray(x, dtype=float).reshape(-1, DIM)
        task = np.asarray(task, dtype=int).reshape(-1)
        self.base, self.n_tasks, self.scaler = base, base.n_tasks, base.scaler
        believed = base.predict_mean(x)[np.arange(len(x)), task] if len(x) else np.zeros(0)
        self.x = np.vstack([base.x, x])
        self.task = np.concatenate([base.task, task])
        self.y = np.concatenate([base.y, believed])
        self._exact = None

    def components(self) -> tuple[list[Component], torch.Tensor]:
        """The base model's prior."""
        return self.base.components()

    def state_bytes(self) -> bytes:
        """The base model's hyperparameters."""
        return self.base.state_bytes()


class MultiTaskModel(GPModel):
    """A fitted (or conditioned) MultiTaskGP with its per-task scaler.

    Args:
        x: encoded θ of the observations, (n, 3) in [0, 1].
        task: model task index of each observation, (n,) in 0..n_tasks−1.
        y: rewards (−s), (n,).
        n_tasks: number of tasks of the model.
        rank: rank of the ICM task covariance.
        state: hyperparameters to start from (``state_bytes()`` of an earlier model) or None.
        fit: maximise the marginal likelihood (from ``state``); False = condition only.
        max_iter: cap on L-BFGS iterations of a fit.
        seed: torch seed for initialisation and fit restarts (determinism on resume).
        scaler: standardisation to use instead of fitting one to ``y``.
        fit_method: how hyperparameters are fitted (``FIT_METHODS``; module docstring).
    """

    def __init__(
        self,
        x: np.ndarray,
        task: np.ndarray,
        y: np.ndarray,
        n_tasks: int,
        rank: int = 2,
        state: bytes | None = None,
        fit: bool = True,
        max_iter: int = 100,
        seed: int = 0,
        scaler: TaskScaler | None = None,
        fit_method: str = "dense",
    ) -> None:
        x, task, y = _validated(x, task, y, n_tasks)
        if not 1 <= rank <= n_tasks:
            raise ValueError(f"rank: expected 1..{n_tasks}, got {rank}")
        self.n_tasks, self.rank, self.fit_method = n_tasks, rank, fit_method
        self.x, self.task, self.y = x, task, y
        self.scaler = scaler or TaskScaler.fit(task, y, n_tasks)
        torch.manual_seed(seed)
        self.model = self._gp(np.arange(len(y)))
        if state is not None:
            self.model.load_state_dict(torch.load(io.BytesIO(state), weights_only=True))
        self._exact = None
        if fit:
            self.fit(max_iter)
        self.model.eval()

    def _gp(self, rows: np.ndarray) -> MultiTaskGP:
        """The MultiTaskGP (in training mode) of the observations ``rows``."""
        y_s = self.scaler.forward(self.task[rows], self.y[rows])
        return MultiTaskGP(
            torch.tensor(np.column_stack([self.x[rows], self.task[rows]]), dtype=DTYPE),
            torch.tensor(y_s, dtype=DTYPE).unsqueeze(-1),
            task_feature=DIM,
            mean_module=ZeroMean(),
            covar_module=data_kernel(),
            rank=self.rank,
            all_tasks=list(range(self.n_tasks)),
            outcome_transform=None,
        )

    def fit(self, max_iter: int = 100) -> None:
        """Maximise the marginal likelihood from the current hyperparameters (≤ max_iter L-BFGS)."""
        self.model = _fitted(self.model, self._gp, len(self.y), max_iter, self.fit_method)
        self._exact = None

    def components(self) -> tuple[list[Component], torch.Tensor]:
        """The prior as separable components and the noise per task (standardised units)."""
        data_k, task_k = self.model.covar_module.kernels
        with torch.no_grad():
            comp = Component(
                task_cov=task_k.covar_matrix.to_dense().detach().clone(),
                lengthscale=data_k.lengthscale.detach().reshape(DIM).clone(),
            )
            noise = self.model.likelihood.noise_covar.noise.detach().reshape(-1).clone()
        return [comp], noise.expand(self.n_tasks).clone()

    def state_bytes(self) -> bytes:
        """Hyperparameters (state dict) serialised, for warm starts and storage."""
        buffer = io.BytesIO()
        torch.save(self.model.state_dict(), buffer)
        return buffer.getvalue()

    def average_transform(self) -> ScalarizedPosteriorTransform:
        """Posterior transform to the average over tasks in original units (weights 1/T)."""
        weights = np.full(self.n_tasks, 1.0 / self.n_tasks)
        return self.linear_transform(weights)

    def task_transform(self, t: int) -> ScalarizedPosteriorTransform:
        """Posterior transform to task ``t`` in original units."""
        weights = np.zeros(self.n_tasks)
        weights[t] = 1.0
        return self.linear_transform(weights)

    def linear_transform(
        self, weights: np.ndarray, offset: float = 0.0
    ) -> ScalarizedPosteriorTransform:
        """Σ_t weights[t]·f_t + offset (original units) as a transform of the standardised model."""
        weights = np.asarray(weights, dtype=float)
        return ScalarizedPosteriorTransform(
            weights=torch.tensor(weights * self.scaler.std, dtype=DTYPE),
            offset=float(offset + weights @ self.scaler.mean),
        )

    def predict(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posterior of all tasks at encoded θ ``x`` (k, 3), original units.

        Returns:
            mean (k, T) and the joint covariance across tasks at each point (k, T, T).
        """
        x = np.asarray(x, dtype=float).reshape(-1, DIM)
        means, covs = [], []
        with torch.no_grad():
            for row in x:
                post = self.model.posterior(torch.tensor(row[None, :], dtype=DTYPE))
                means.append(post.mean.reshape(-1).numpy())
                covs.append(post.mvn.covariance_matrix.numpy().reshape(self.n_tasks, self.n_tasks))
        s = self.scaler.std
        mean = np.array(means) * s + self.scaler.mean
        cov = np.array(covs) * s[None, :, None] * s[None, None, :]
        return mean, cov

    def task_correlation(self) -> np.ndarray:
        """Correlation matrix (T, T) of the fitted ICM task covariance."""
        task_kernel = self.model.covar_module.kernels[1]
        with torch.no_grad():
            cov = task_kernel.covar_matrix.to_dense().numpy()
        d = np.sqrt(np.diag(cov))
        return cov / np.outer(d, d)


class IndependentModel(GPModel):
    """One ``SingleTaskGP`` per task, no task covariance (the ``--model independent`` baseline).

    Args are those of :class:`MultiTaskModel` except ``rank`` (unused); every task needs at least
    one observation.
    """

    def __init__(
        self,
        x: np.ndarray,
        task: np.ndarray,
        y: np.ndarray,
        n_tasks: int,
        rank: int = 2,
        state: bytes | None = None,
        fit: bool = True,
        max_iter: int = 100,
        seed: int = 0,
        scaler: TaskScaler | None = None,
        fit_method: str = "dense",
    ) -> None:
        x, task, y = _validated(x, task, y, n_tasks)
        missing = sorted(set(range(n_tasks)) - set(task.tolist()))
        if missing:
            raise ValueError(
                f"task: independent GPs need observations of every task, not {missing}"
            )
        self.n_tasks, self.rank, self.fit_method = n_tasks, rank, fit_method
        self.x, self.task, self.y = x, task, y
        self.scaler = scaler or TaskScaler.fit(task, y, n_tasks)
        torch.manual_seed(seed)
        self._rows = [np.flatnonzero(task == t) for t in range(n_tasks)]
        self.models = [self._gp(rows) for rows in self._rows]
        if state is not None:
            states = torch.load(io.BytesIO(state), weights_only=True)
            for model, st in zip(self.models, states, strict=True):
                model.load_state_dict(st)
        self._exact = None
        if fit:
            self.fit(max_iter)
        for model in self.models:
            model.eval()

    def _gp(self, rows: np.ndarray) -> SingleTaskGP:
        """The SingleTaskGP (in training mode) of the observations ``rows`` (of one task)."""
        return SingleTaskGP(
            torch.tensor(self.x[rows], dtype=DTYPE),
            torch.tensor(self.scaler.forward(self.task[rows], self.y[rows]), dtype=DTYPE)
            .unsqueeze(-1),
            covar_module=ScaleKernel(data_kernel()),
            mean_module=ZeroMean(),
            outcome_transform=None,
        )

    def fit(self, max_iter: int = 100) -> None:
        """Maximise each task's marginal likelihood from the current hyperparameters."""
        self.models = [
            _fitted(model, lambda sub, rows=rows: self._gp(rows[sub]), len(rows), max_iter,
                    self.fit_method)  # fmt: skip
            for model, rows in zip(self.models, self._rows, strict=True)
        ]
        self._exact = None

    def components(self) -> tuple[list[Component], torch.Tensor]:
        """One component per task: outputscale·e_t e_tᵀ with that task's lengthscales."""
        comps, noise = [], []
        with torch.no_grad():
            for t, model in enumerate(self.models):
                cov = torch.zeros(self.n_tasks, self.n_tasks, dtype=DTYPE)
                cov[t, t] = model.covar_module.outputscale.detach().reshape(())
                lengthscale = model.covar_module.base_kernel.lengthscale.detach().reshape(DIM)
                comps.append(Component(task_cov=cov, lengthscale=lengthscale.clone()))
                noise.append(model.likelihood.noise.detach().reshape(()))
        return comps, torch.stack(noise)

    def state_bytes(self) -> bytes:
        """Hyperparameters of every task's GP (list of state dicts) serialised."""
        buffer = io.BytesIO()
        torch.save([model.state_dict() for model in self.models], buffer)
        return buffer.getvalue()


def make_model(kind: str, *args: object, **kwargs: object) -> GPModel:
    """A fitted model of ``kind`` (``mtgp`` or ``independent``) with MultiTaskModel's arguments."""
    if kind == "mtgp":
        return MultiTaskModel(*args, **kwargs)
    if kind == "independent":
        return IndependentModel(*args, **kwargs)
    raise ValueError(f"model: expected one of {', '.join(MODELS)}, got {kind!r}")
