"""Acquisition over the small mixed domain: one batched screen of a dense grid, then a short polish.

The domain is 6 values of m × [0, 1]² of encoded (T, δ_opt). A decision evaluates its acquisition
on the whole grid (6·r² points, r per continuous axis) in one batch through the exact posterior
(:class:`~tuning.posterior.ExactPosterior`: one triangular solve for all points), keeps the best
grid point of each m, and polishes the best ``polish`` of them by L-BFGS-B on (T, δ_opt) with m
fixed and torch gradients (``maxiter`` iterations). Everything is deterministic: the same data
give the same decision, bit for bit, with no random restarts. The grid resolution falls with the
number of observations n so that a screen costs about ``SCREEN_FLOPS`` floating-point operations
(r = 33 up to ~500 observations, 12 at 2,100; never below 9).

Acquisition values use BoTorch's analytic LogEI (``_log_ei_helper``, the numerically stable
log h(z)) and GP-UCB on the posterior of a scalarisation Σ_t w_t f_t in original units.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import cache

import numpy as np
import torch
from botorch.acquisition.analytic import _log_ei_helper
from scipy.optimize import minimize

from tuning.model import DTYPE, GPModel
from tuning.space import DIM, M_ENCODED

Score = Callable[[torch.Tensor], torch.Tensor]  # (b, 3) encoded θ → (b,) acquisition values
SCREEN_FLOPS = 4e9  # flops of one grid screen (triangular solve n²·points)
MIN_RES, MAX_RES = 9, 33  # grid points per continuous axis
LCB_KAPPA = 2.0  # recommendation: posterior standard deviations below the mean (see recommend)


def resolution(n_obs: int) -> int:
    """Grid points per continuous axis for a model of ``n_obs`` observations."""
    r = math.isqrt(int(SCREEN_FLOPS / (len(M_ENCODED) * max(n_obs, 1) ** 2)))
    return int(min(MAX_RES, max(MIN_RES, r)))


@cache
def grid(res: int) -> torch.Tensor:
    """All m values × a res × res grid of encoded (T, δ_opt) → (6·res², 3)."""
    lin = torch.linspace(0.0, 1.0, res, dtype=DTYPE)
    return torch.cartesian_prod(torch.tensor(M_ENCODED, dtype=DTYPE), lin, lin)


def maximise(
    score: Score, n_obs: int, polish: int = 3, maxiter: int = 25
) -> tuple[np.ndarray, float]:
    """Maximise ``score`` over the domain; returns the maximiser (3,) and its value.

    Args:
        score: differentiable acquisition on (b, 3) encoded points.
        n_obs: observations of the model (sets the grid resolution).
        polish: best-per-m grid points refined by gradient.
        maxiter: L-BFGS-B iterations of the polish.
    """
    pts = grid(resolution(n_obs))
    with torch.no_grad():
        values = score(pts)
    starts = []
    for m in M_ENCODED:
        rows = torch.nonzero(pts[:, 0] == m).reshape(-1)
        best = rows[torch.argmax(values[rows])]
        starts.append((float(values[best]), int(best)))
    starts.sort(key=lambda s: -s[0])
    chosen = [i for _, i in starts[: max(1, polish)]]
    x0 = pts[chosen].clone()
    v0 = values[chosen].clone()
    x1, v1 = _polish(score, x0, maxiter) if maxiter > 0 else (x0, v0)
    better = v1 > v0
    xs = torch.where(better[:, None], x1, x0)
    vs = torch.where(better, v1, v0)
    k = int(torch.argmax(vs))
    return xs[k].numpy().copy(), float(vs[k])


def _polish(score: Score, x0: torch.Tensor, maxiter: int) -> tuple[torch.Tensor, torch.Tensor]:
    """L-BFGS-B on the continuous columns of the (k, 3) starts, m fixed; all starts at once."""
    m_col = x0[:, :1]
    k = len(x0)

    def fun(z: np.ndarray) -> tuple[float, np.ndarray]:
        zt = torch.tensor(z.reshape(k, DIM - 1), dtype=DTYPE, requires_grad=True)
        value = score(torch.cat([m_col, zt], dim=1))
        total = -value.sum()
        (grad,) = torch.autograd.grad(total, zt)
        return float(total.detach()), grad.numpy().reshape(-1).astype(float)

    res = minimize(
        fun,
        x0[:, 1:].numpy().reshape(-1),
        jac=True,
        method="L-BFGS-B",
        bounds=[(0.0, 1.0)] * (k * (DIM - 1)),
        options={"maxiter": int(maxiter)},
    )
    x1 = torch.cat([m_col, torch.tensor(res.x.reshape(k, DIM - 1), dtype=DTYPE)], dim=1)
    with torch.no_grad():
        return x1, score(x1)


def scalar_posterior(
    model: GPModel, weights: np.ndarray
) -> Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor]]:
    """Xs (b, 3) → mean and standard deviation (b,) of Σ_t weights[t]·f_t, original units."""
    w, offset = model.std_weights(weights)
    exact = model.exact()

    def post(xs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, var = exact.scalarised(xs, w)
        return mean + offset, var.sqrt()

    return post


def log_ei(model: GPModel, weights: np.ndarray, best_f: float) -> Score:
    """Analytic LogEI of Σ_t weights[t]·f_t over ``best_f`` (original units)."""
    post = scalar_posterior(model, weights)

    def score(xs: torch.Tensor) -> torch.Tensor:
        mean, sd = post(xs)
        return _log_ei_helper((mean - best_f) / sd) + sd.log()

    return score


def ucb(model: GPModel, weights: np.ndarray, beta: float) -> Score:
    """GP-UCB μ + √β·σ of Σ_t weights[t]·f_t (original units)."""
    post = scalar_posterior(model, weights)
    root = math.sqrt(beta)

    def score(xs: torch.Tensor) -> torch.Tensor:
        mean, sd = post(xs)
        return mean + root * sd

    return score


def recommend(
    model: GPModel, weights: np.ndarray, evaluated: np.ndarray, kappa: float = LCB_KAPPA
) -> np.ndarray:
    """Recommended encoded θ (3,) for Σ_t weights[t]·f_t given the evaluated θ (k, 3).

    Rule: let x_e be the evaluated θ of highest posterior mean μ, and x_L the θ of highest lower
    confidence bound μ − κσ over the domain and the evaluated θ. Recommend x_L if μ(x_L) ≥ μ(x_e),
    else x_e. So the recommendation is never worse in posterior mean than the best evaluated
    point, and it lies where the posterior is confident (σ small), not in a corner the data never
    visited, where σ is large.
    """
    post = scalar_posterior(model, weights)
    evaluated = torch.tensor(np.asarray(evaluated, dtype=float).reshape(-1, DIM), dtype=DTYPE)

    def lcb(xs: torch.Tensor) -> torch.Tensor:
        mean, sd = post(xs)
        return mean - kappa * sd

    x_dom, v_dom = maximise(lcb, len(model.y))
    with torch.no_grad():
        mean_e, sd_e = post(evaluated)
        lcb_e = mean_e - kappa * sd_e
        x_e = evaluated[int(torch.argmax(mean_e))]
        k = int(torch.argmax(lcb_e))
        x_l = torch.tensor(x_dom, dtype=DTYPE) if v_dom > float(lcb_e[k]) else evaluated[k]
        mean_l = post(x_l[None])[0][0]
        pick = x_l if float(mean_l) >= float(mean_e.max()) else x_e
    return pick.numpy().copy()
