"""Exact GP posterior of a fitted model in closed form, batched over many points (one Cholesky).

A fitted model (:class:`~tuning.core.model.MultiTaskModel` or
:class:`~tuning.core.model.IndependentModel`)
exports its prior as a sum of separable components, k((x, s), (x', s')) = Σ_c B_c[s, s']·k_c(x, x'),
with k_c a unit-variance Matérn 3/2 ARD kernel of lengthscales ℓ_c and B_c a (T, T) task matrix
(multi-task GP: one component with the ICM task covariance; independent GPs: one component per task
with B_c = outputscale_c·e_c e_cᵀ), plus Gaussian noise per task. From these numbers this module
computes, in plain torch and in standardised units, the same posterior as GPyTorch's exact
prediction strategy (checked in tests to 1e-8): per-task means at b points with one matrix product,
and the mean and variance of any scalarisation Σ_t w_t f_t with one triangular solve of b
right-hand sides. It is differentiable in the test points, so the acquisition can polish candidates
by gradient. Nothing is approximated: the factorisation is of the full (n, n) training covariance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

DTYPE = torch.float64
_SQRT3 = math.sqrt(3.0)


def matern32(x1: torch.Tensor, x2: torch.Tensor, lengthscale: torch.Tensor) -> torch.Tensor:
    """Unit-variance Matérn ν = 3/2 ARD kernel between (a, 3) and (b, 3) points → (a, b)."""
    z1, z2 = x1 / lengthscale, x2 / lengthscale
    sq = (z1.pow(2).sum(-1, keepdim=True) - 2.0 * z1 @ z2.T + z2.pow(2).sum(-1)).clamp_min(1e-30)
    d = _SQRT3 * sq.sqrt()
    return (1.0 + d) * torch.exp(-d)


@dataclass(frozen=True)
class Component:
    """One separable prior term B[s, s']·k(x, x'): task matrix (T, T), lengthscales (3,)."""

    task_cov: torch.Tensor  # (T, T), standardised units²
    lengthscale: torch.Tensor  # (3,), encoded units


class ExactPosterior:
    """Posterior of a GP over (encoded θ, task) conditioned on standardised data; see module doc.

    Args:
        components: the prior's separable terms.
        noise: observation noise variance per task (T,), standardised units².
        x: training inputs (n, 3), encoded θ.
        task: training task indices (n,).
        y: standardised training targets (n,).
    """

    def __init__(
        self,
        components: list[Component],
        noise: torch.Tensor,
        x: torch.Tensor,
        task: torch.Tensor,
        y: torch.Tensor,
    ) -> None:
        self.components, self.noise = components, noise
        self.x, self.task, self.y = x, task.long(), y
        self.n_tasks = int(noise.shape[0])
        k = self._cross(x, task_rows=self.task)
        k = k + torch.diag(noise[self.task])
        self.chol = torch.linalg.cholesky(k)
        self.alpha = torch.cholesky_solve(y.unsqueeze(-1), self.chol).squeeze(-1)  # (n,)
        # per component: α_i·B_c[t_i, :] → (n, T), so that the means of all tasks are one product
        self._mean_weights = [self.alpha[:, None] * c.task_cov[self.task, :] for c in components]

    def _cross(self, xs: torch.Tensor, task_rows: torch.Tensor) -> torch.Tensor:
        """Prior covariance between (xs, task_rows) and the training points → (a, n)."""
        out = 0.0
        for c in self.components:
            out = out + c.task_cov[task_rows][:, self.task] * matern32(xs, self.x, c.lengthscale)
        return out

    def condition(self, x: torch.Tensor, task: torch.Tensor, y: torch.Tensor) -> ExactPosterior:
        """The same prior conditioned on extra observations (x (k, 3), task (k,), y (k,))."""
        return ExactPosterior(
            self.components,
            self.noise,
            torch.cat([self.x, x]),
            torch.cat([self.task, task.long()]),
            torch.cat([self.y, y]),
        )

    def means(self, xs: torch.Tensor) -> torch.Tensor:
        """Posterior means of all tasks at (b, 3) points → (b, T), standardised units."""
        out = 0.0
        for c, w in zip(self.components, self._mean_weights, strict=True):
            out = out + matern32(xs, self.x, c.lengthscale) @ w
        return out

    def kernels(self, xs: torch.Tensor) -> list[torch.Tensor]:
        """Data-kernel matrices (b, n) of each component between ``xs`` (b, 3) and the data."""
        return [matern32(xs, self.x, c.lengthscale) for c in self.components]

    def scalarised(
        self,
        xs: torch.Tensor,
        weights: torch.Tensor,
        kernels: list[torch.Tensor] | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and variance of Σ_t weights[t]·f_t at (b, 3) points → (b,), (b,); standardised.

        Args:
            xs: points (b, 3).
            weights: (T,) for all points, or (b, T), one scalarisation per point.
            kernels: :meth:`kernels` of ``xs`` if already computed.

        The variance is that of the latent function (no observation noise), as BoTorch's
        analytic acquisition functions use it.
        """
        kernels = self.kernels(xs) if kernels is None else kernels
        w = weights.expand(len(xs), self.n_tasks)  # (b, T)
        cross, prior, mean = 0.0, 0.0, 0.0
        for c, kc, mw in zip(self.components, kernels, self._mean_weights, strict=True):
            wb = w @ c.task_cov  # (b, T); B symmetric
            cross = cross + wb[:, self.task] * kc
            prior = prior + (w * wb).sum(-1)
            mean = mean + ((kc @ mw) * w).sum(-1)
        v = torch.linalg.solve_triangular(self.chol, cross.T, upper=False)  # (n, b)
        var = (prior - v.pow(2).sum(0)).clamp_min(1e-12)
        return mean, var
