"""The exact marginal likelihood of the campaign GPs from one dense Cholesky, analytic gradient.

What is fitted is gpytorch's ``ExactMarginalLogLikelihood`` (Gaussian log-density of the training
targets plus the log-densities of every registered prior, divided by n); only the way it and its
gradient are computed differ. Autograd through gpytorch's structured operators costs about 20
passes over the n × n covariance and the backward of a Cholesky factor; here the gradient of the
Gaussian term with respect to the covariance is the closed form

    ∂/∂K [½ yᵀK⁻¹y + ½ log|K|] = W = ½ (K⁻¹ − α αᵀ),  α = K⁻¹y,

from one factorisation and the inverse it gives (``torch.cholesky_inverse``), and W is contracted
with the kernel's derivatives by hand. Both campaign models have the same covariance,

    K_ij = B[t_i, t_j] · k(‖(x_i − x_j)/ℓ‖) + δ_ij σ²[t_i],  k(r) = (1 + √3 r) e^{−√3 r}

(Matérn ν = 3/2 with ARD lengthscales ℓ, task covariance B, noise per task σ²), the multi-task GP
with its ICM task covariance and the single-task GP with B = its outputscale and one task, so

    ∂/∂σ²_τ = Σ_{t_i = τ} W_ii,  ∂/∂B_ab = Σ_{t_i = a, t_j = b} W_ij k_ij,
    ∂/∂ℓ_d = 3/ℓ_d³ Σ_ij W_ij B_{t_i t_j} e^{−√3 r_ij} (x_id − x_jd)².

Autograd carries those few numbers to the raw parameters (constraints, the task covariance's
factor) and adds the priors. Measured on one thread, one loss and gradient: 30 ms at 500
observations of six tasks through gpytorch's autograd, 1.8 s at 2,100.
"""

from __future__ import annotations

import math

import torch
from botorch.models import MultiTaskGP, SingleTaskGP
from botorch.optim.closures import ForwardBackwardClosure
from botorch.optim.utils import get_parameters
from gpytorch.kernels import MaternKernel, ScaleKernel
from gpytorch.means import ZeroMean
from gpytorch.mlls import ExactMarginalLogLikelihood
from linear_operator.utils.cholesky import psd_safe_cholesky

SQRT3 = math.sqrt(3.0)


class _MaternTaskNLL(torch.autograd.Function):
    """½ yᵀK⁻¹y + ½ log|K| + ½ n log 2π of the covariance of the module docstring.

    Inputs: the squared coordinate differences (D, n, n), task pair index t_i·T + t_j (n, n),
    one-hot tasks (n, T), lengthscales (D,), task covariance (T, T), noise (T,), targets (n,).
    """

    @staticmethod
    def forward(
        ctx: torch.autograd.function.FunctionCtx,
        sq_diff: torch.Tensor,
        pair: torch.Tensor,
        one_hot: torch.Tensor,
        lengthscale: torch.Tensor,
        task_cov: torch.Tensor,
        noise: torch.Tensor,
        y: torch.Tensor,
    ) -> torch.Tensor:
        inv_sq = lengthscale.square().reciprocal().tolist()
        r = sq_diff[0] * inv_sq[0]
        for sq, scale in zip(sq_diff[1:], inv_sq[1:], strict=True):
            r.add_(sq, alpha=scale)
        decay = torch.exp(r.sqrt_() * -SQRT3)
        kx = r.mul_(SQRT3).add_(1.0).mul_(decay)
        task_block = task_cov.reshape(-1)[pair]
        cov = kx * task_block
        cov.diagonal().add_(one_hot @ noise)
        chol, info = torch.linalg.cholesky_ex(cov)
        if info:
            chol = psd_safe_cholesky(cov)  # adds jitter, as gpytorch does, or raises NotPSDError
        alpha = torch.cholesky_solve(y.unsqueeze(-1), chol).squeeze(-1)
        ctx.save_for_backward(sq_diff, one_hot, lengthscale, decay, kx, task_block, chol, alpha)
        logdet_half = torch.log(torch.diagonal(chol)).sum()
        return 0.5 * (y @ alpha) + logdet_half + 0.5 * len(y) * math.log(2.0 * math.pi)

    @staticmethod
    def backward(ctx: torch.autograd.function.FunctionCtx, grad: torch.Tensor) -> tuple:
        sq_diff, one_hot, lengthscale, decay, kx, task_block, chol, alpha = ctx.saved_tensors
        w = torch.cholesky_inverse(chol).addr_(alpha, alpha, alpha=-1.0).mul_(0.5 * grad)
        grad_noise = one_hot.T @ torch.diagonal(w)
        grad_task_cov = one_hot.T @ kx.mul_(w) @ one_hot  # kx is not needed any more
        weight = w.mul_(task_block).mul_(decay).reshape(-1)
        grad_ls = 3.0 * (sq_diff.flatten(1) @ weight) / lengthscale.pow(3)
        return None, None, None, grad_ls, grad_task_cov, grad_noise, None


def _covariance_parts(model: torch.nn.Module) -> tuple[torch.Tensor, ...]:
    """The inputs x (n, D), tasks (n,), lengthscales (D,), task covariance (T, T), noise (T,)."""
    if isinstance(model, MultiTaskGP):
        data_kernel, task_kernel = model.covar_module.kernels
        inputs = model.train_inputs[0]
        task = inputs[:, model._task_feature].long()
        task_cov = task_kernel.covar_matrix.to_dense()
        noise = model.likelihood.noise_covar.noise.reshape(-1).expand(task_cov.shape[0])
    elif isinstance(model, SingleTaskGP) and isinstance(model.covar_module, ScaleKernel):
        data_kernel = model.covar_module.base_kernel
        inputs = model.train_inputs[0]
        task = torch.zeros(inputs.shape[0], dtype=torch.long)
        task_cov = model.covar_module.outputscale.reshape(1, 1)
        noise = model.likelihood.noise.reshape(1)
    else:
        raise TypeError(f"dense likelihood: no covariance of {type(model).__name__}")
    if not (isinstance(data_kernel, MaternKernel) and data_kernel.nu == 1.5):
        raise TypeError("dense likelihood: the data kernel must be Matérn 3/2")
    if not isinstance(model.mean_module, ZeroMean):
        raise TypeError("dense likelihood: the mean must be zero")
    dims = data_kernel.active_dims
    x = inputs if dims is None else inputs[:, dims]
    return x, task, data_kernel.lengthscale.reshape(-1), task_cov, noise


class DenseLikelihood:
    """−(log N(y; 0, K) + Σ log prior) / n of ``mll``'s model on its training data (a callable).

    What depends only on the training inputs (squared differences, task pairs) is computed once,
    so each call of a fit costs one covariance, its factor and, in the backward pass, its inverse.
    """

    def __init__(self, mll: ExactMarginalLogLikelihood) -> None:
        self.model = mll.model
        x, task, _, task_cov, _ = _covariance_parts(self.model)
        x = x.detach()
        n_tasks = task_cov.shape[0]
        self.sq_diff = torch.stack([(col.unsqueeze(1) - col).square() for col in x.T])
        self.pair = task.unsqueeze(1) * n_tasks + task
        self.one_hot = torch.nn.functional.one_hot(task, n_tasks).to(x.dtype)

    def __call__(self) -> torch.Tensor:
        """The loss at the model's current hyperparameters (differentiable)."""
        _, _, lengthscale, task_cov, noise = _covariance_parts(self.model)
        y = self.model.train_targets
        value = -_MaternTaskNLL.apply(
            self.sq_diff, self.pair, self.one_hot, lengthscale, task_cov, noise, y
        )
        for _, module, prior, closure, _ in self.model.named_priors():
            value = value + prior.log_prob(closure(module)).sum()
        return -value / y.shape[-1]


def dense_closure(mll: ExactMarginalLogLikelihood) -> ForwardBackwardClosure:
    """The fused loss-and-gradient closure of :class:`DenseLikelihood` for ``fit_gpytorch_mll``."""
    return ForwardBackwardClosure(
        forward=DenseLikelihood(mll), parameters=get_parameters(mll, requires_grad=True)
    )
