"""Acquisition over the small mixed domain: one batched screen of a dense grid, then a short polish.

The domain is 6 values of m × [0, 1]² of encoded (T, δ_opt). A decision has k objectives (the
average approach one, the single-task approach one per task), each an acquisition of a
scalarisation Σ_t w_t f_t of the posterior. It evaluates every objective on the whole grid (6·r²
points, r per continuous axis) in one batch through the exact posterior
(:class:`~tuning.core.posterior.ExactPosterior`: one kernel matrix, one triangular solve), keeps,
per
objective, the best grid point of each m, and polishes the best ``polish`` of them by L-BFGS-B on
(T, δ_opt) with m fixed and torch gradients (``maxiter`` iterations), all objectives' starts in one
run. Everything is deterministic: the same data give the same decision, bit for bit, with no random
restarts. The grid resolution falls with the number of observations n so that a screen costs about
``SCREEN_FLOPS`` floating-point operations (r = 33 up to ~500 observations, 12 at 2,100; never
below 9).

Acquisition values use BoTorch's analytic LogEI (``_log_ei_helper``, the numerically stable
log h(z)) and GP-UCB on the posterior of each scalarisation in original units.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from functools import cache

import numpy as np
import torch
from botorch.acquisition.analytic import _log_ei_helper
from scipy.optimize import minimize
from threadpoolctl import threadpool_limits

from tuning.core.model import DTYPE, GPModel
from tuning.core.space import DIM

Transform = Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]
SCREEN_FLOPS = 4e9  # flops of one grid screen (triangular solve n²·points)
MIN_RES, MAX_RES = 9, 33  # grid points per continuous axis
LCB_KAPPA = 2.0  # recommendation: posterior standard deviations below the mean (see recommend)


def resolution(n_obs: int, n_levels: int) -> int:
    """Grid points per continuous axis for a model of ``n_obs`` observations, ``n_levels`` of m."""
    r = math.isqrt(int(SCREEN_FLOPS / (n_levels * max(n_obs, 1) ** 2)))
    return int(min(MAX_RES, max(MIN_RES, r)))


@cache
def grid(res: int, levels: tuple[float, ...]) -> torch.Tensor:
    """All m ``levels`` (encoded) × a res × res grid of encoded (T, δ_opt) → (L·res², 3)."""
    lin = torch.linspace(0.0, 1.0, res, dtype=DTYPE)
    return torch.cartesian_prod(torch.tensor(levels, dtype=DTYPE), lin, lin)


class Objectives:
    """k acquisition objectives: ``transform(mean, sd, j)`` of scalarisation j's posterior.

    Args:
        model: the fitted (or pending-conditioned) model.
        weights: (k, T) scalarisation weights, original units.
        transform: acquisition value from mean (b,), sd (b,) in original units and the objective
            index (b,) of each point.
    """

    def __init__(self, model: GPModel, weights: np.ndarray, transform: Transform) -> None:
        weights = np.atleast_2d(np.asarray(weights, dtype=float))
        self.k = len(weights)
        rows = [model.std_weights(w) for w in weights]
        self.w = torch.stack([r[0] for r in rows])  # (k, T) standardised
        self.offset = torch.tensor([r[1] for r in rows], dtype=DTYPE)  # (k,)
        self.exact = model.exact()
        self.n_obs = len(model.y)
        self.transform = transform

    def posterior(
        self, xs: torch.Tensor, idx: torch.Tensor, kernels: list[torch.Tensor] | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and sd (b,) of objective idx[i]'s scalarisation at xs[i], original units."""
        mean, var = self.exact.scalarised(xs, self.w[idx], kernels)
        return mean + self.offset[idx], var.sqrt()

    def __call__(
        self, xs: torch.Tensor, idx: torch.Tensor, kernels: list[torch.Tensor] | None = None
    ) -> torch.Tensor:
        """Acquisition values (b,) of objective idx[i] at xs[i]."""
        mean, sd = self.posterior(xs, idx, kernels)
        return self.transform(mean, sd, idx)


def maximise(
    objectives: Objectives, levels: Sequence[float], polish: int = 3, maxiter: int = 10
) -> list[tuple[np.ndarray, float]]:
    """Maximise every objective over the domain; per objective the maximiser (3,) and its value.

    Args:
        objectives: the k objectives.
        levels: the encoded values of m (:attr:`tuning.core.space.Space.levels`).
        polish: best-per-m grid points refined by gradient, per objective.
        maxiter: L-BFGS-B iterations of the polish.
    """
    levels = tuple(levels)
    pts = grid(resolution(objectives.n_obs, len(levels)), levels)
    masks = [pts[:, 0] == m for m in levels]
    starts, start_idx = [], []
    with torch.no_grad():
        kernels = objectives.exact.kernels(pts)
        for j in range(objectives.k):
            values = objectives(pts, torch.full((len(pts),), j), kernels)
            per_m = []
            for mask in masks:
                rows = torch.nonzero(mask).reshape(-1)
                best = rows[torch.argmax(values[rows])]
                per_m.append((float(values[best]), int(best)))
            per_m.sort(key=lambda s: -s[0])
            starts += [i for _, i in per_m[: max(1, polish)]]
            start_idx += [j] * min(len(per_m), max(1, polish))
    idx = torch.tensor(start_idx)
    x0 = pts[starts].clone()
    with torch.no_grad():
        v0 = objectives(x0, idx)
    x1, v1 = _polish(objectives, x0, idx, maxiter) if maxiter > 0 else (x0, v0)
    better = v1 > v0
    xs = torch.where(better[:, None], x1, x0)
    vs = torch.where(better, v1, v0)
    out = []
    for j in range(objectives.k):
        rows = torch.nonzero(idx == j).reshape(-1)
        k = rows[torch.argmax(vs[rows])]
        out.append((xs[k].numpy().copy(), float(vs[k])))
    return out


def _polish(
    objectives: Objectives, x0: torch.Tensor, idx: torch.Tensor, maxiter: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """L-BFGS-B on the continuous columns of the (b, 3) starts, m fixed; all starts at once."""
    m_col = x0[:, :1]
    b = len(x0)

    def fun(z: np.ndarray) -> tuple[float, np.ndarray]:
        zt = torch.tensor(z.reshape(b, DIM - 1), dtype=DTYPE, requires_grad=True)
        total = -objectives(torch.cat([m_col, zt], dim=1), idx).sum()
        (grad,) = torch.autograd.grad(total, zt)
        return float(total.detach()), grad.numpy().reshape(-1).astype(float)

    with threadpool_limits(limits=1, user_api="blas"):  # tiny L-BFGS-B: BLAS threads only wait
        res = minimize(
            fun,
            x0[:, 1:].numpy().reshape(-1),
            jac=True,
            method="L-BFGS-B",
            bounds=[(0.0, 1.0)] * (b * (DIM - 1)),
            options={"maxiter": int(maxiter)},
        )
    x1 = torch.cat([m_col, torch.tensor(res.x.reshape(b, DIM - 1), dtype=DTYPE)], dim=1)
    with torch.no_grad():
        return x1, objectives(x1, idx)


def log_ei(model: GPModel, weights: np.ndarray, best_f: np.ndarray) -> Objectives:
    """Analytic LogEI of each scalarisation (weights (k, T)) over its best_f (k,)."""
    best = torch.tensor(np.atleast_1d(np.asarray(best_f, dtype=float)), dtype=DTYPE)

    def transform(mean: torch.Tensor, sd: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        return _log_ei_helper((mean - best[idx]) / sd) + sd.log()

    return Objectives(model, weights, transform)


def ucb(model: GPModel, weights: np.ndarray, beta: float) -> Objectives:
    """GP-UCB μ + √β·σ of each scalarisation (weights (k, T)), original units."""
    root = math.sqrt(beta)
    return Objectives(model, weights, lambda mean, sd, idx: mean + root * sd)


def recommend(
    model: GPModel,
    weights: np.ndarray,
    evaluated: np.ndarray,
    levels: Sequence[float],
    kappa: float = LCB_KAPPA,
) -> np.ndarray:
    """Recommended encoded θ (3,) for Σ_t weights[t]·f_t given the evaluated θ (k, 3).

    Rule: let x_e be the evaluated θ of highest posterior mean μ, and x_L the θ of highest lower
    confidence bound μ − κσ over the domain and the evaluated θ. Recommend x_L if μ(x_L) ≥ μ(x_e),
    else x_e. So the recommendation is never worse in posterior mean than the best evaluated
    point, and it lies where the posterior is confident (σ small), not in a corner the data never
    visited, where σ is large.
    """
    lcb = Objectives(model, weights, lambda mean, sd, idx: mean - kappa * sd)
    evaluated = torch.tensor(np.asarray(evaluated, dtype=float).reshape(-1, DIM), dtype=DTYPE)
    ((x_dom, v_dom),) = maximise(lcb, levels)
    with torch.no_grad():
        zeros = torch.zeros(len(evaluated), dtype=torch.long)
        mean_e, sd_e = lcb.posterior(evaluated, zeros)
        lcb_e = mean_e - kappa * sd_e
        x_e = evaluated[int(torch.argmax(mean_e))]
        k = int(torch.argmax(lcb_e))
        x_l = torch.tensor(x_dom, dtype=DTYPE) if v_dom > float(lcb_e[k]) else evaluated[k]
        mean_l = lcb.posterior(x_l[None], zeros[:1])[0][0]
        pick = x_l if float(mean_l) >= float(mean_e.max()) else x_e
    return pick.numpy().copy()
