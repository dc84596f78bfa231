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
"""

from __future__ import annotations

import io
import math
import warnings
from dataclasses import dataclass

import numpy as np
import torch
from botorch.acquisition.objective import ScalarizedPosteriorTransform
from botorch.exceptions.warnings import OptimizationWarning
from botorch.fit import fit_gpytorch_mll
from botorch.models import MultiTaskGP
from gpytorch.constraints import GreaterThan
from gpytorch.kernels import MaternKernel
from gpytorch.means import ZeroMean
from gpytorch.mlls import ExactMarginalLogLikelihood
from gpytorch.priors import LogNormalPrior

from tuning.space import DIM

DTYPE = torch.float64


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
    """Accept capped (warm-started) fits; retry on any other optimisation warning."""
    if not issubclass(w.category, OptimizationWarning):
        return True
    text = str(w.message)
    return "LIMIT" in text.upper() or "timed out" in text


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


class MultiTaskModel:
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
    ) -> None:
        x = np.asarray(x, dtype=float).reshape(-1, DIM)
        task = np.asarray(task, dtype=int).reshape(-1)
        y = np.asarray(y, dtype=float).reshape(-1)
        if not (len(x) == len(task) == len(y)) or len(y) == 0:
            raise ValueError(
                f"x, task, y: expected equal non-zero lengths, got {len(x)}, {len(task)}, {len(y)}"
            )
        if task.min() < 0 or task.max() >= n_tasks:
            raise ValueError(f"task: expected indices in 0..{n_tasks - 1}")
        if not 1 <= rank <= n_tasks:
            raise ValueError(f"rank: expected 1..{n_tasks}, got {rank}")
        self.n_tasks, self.rank = n_tasks, rank
        self.x, self.task, self.y = x, task, y
        self.scaler = scaler or TaskScaler.fit(task, y, n_tasks)
        y_s = self.scaler.forward(task, y)
        train_x = torch.tensor(np.column_stack([x, task]), dtype=DTYPE)
        train_y = torch.tensor(y_s, dtype=DTYPE).unsqueeze(-1)
        torch.manual_seed(seed)
        self.model = MultiTaskGP(
            train_x,
            train_y,
            task_feature=DIM,
            mean_module=ZeroMean(),
            covar_module=data_kernel(),
            rank=rank,
            all_tasks=list(range(n_tasks)),
            outcome_transform=None,
        )
        if state is not None:
            self.model.load_state_dict(torch.load(io.BytesIO(state), weights_only=True))
        if fit:
            mll = ExactMarginalLogLikelihood(self.model.likelihood, self.model)
            fit_gpytorch_mll(
                mll,
                optimizer_kwargs={"options": {"maxiter": int(max_iter)}},
                warning_handler=_warning_handler,
            )
        self.model.eval()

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

    def predict_mean(self, x: np.ndarray) -> np.ndarray:
        """Posterior means of all tasks at encoded θ ``x`` (k, 3) → (k, T), original units."""
        x = np.asarray(x, dtype=float).reshape(-1, DIM)
        with torch.no_grad():
            mean = self.model.posterior(torch.tensor(x, dtype=DTYPE)).mean.numpy()
        return mean.reshape(len(x), self.n_tasks) * self.scaler.std + self.scaler.mean

    def task_correlation(self) -> np.ndarray:
        """Correlation matrix (T, T) of the fitted ICM task covariance."""
        task_kernel = self.model.covar_module.kernels[1]
        with torch.no_grad():
            cov = task_kernel.covar_matrix.to_dense().numpy()
        d = np.sqrt(np.diag(cov))
        return cov / np.outer(d, d)

    def with_pending(self, x: np.ndarray, task: np.ndarray) -> MultiTaskModel:
        """Kriging believer: the model conditioned on pending (x (k,3), task (k,)) at their means.

        Same hyperparameters and scaler, no refit: the posterior variance shrinks at pending points
        so that a batch spreads out, and the result is deterministic.
        """
        x = np.asarray(x, dtype=float).reshape(-1, DIM)
        task = np.asarray(task, dtype=int).reshape(-1)
        if len(x) == 0:
            return self
        believed = self.predict_mean(x)[np.arange(len(x)), task]
        return MultiTaskModel(
            np.vstack([self.x, x]),
            np.concatenate([self.task, task]),
            np.concatenate([self.y, believed]),
            self.n_tasks,
            self.rank,
            state=self.state_bytes(),
            fit=False,
            scaler=self.scaler,
        )
