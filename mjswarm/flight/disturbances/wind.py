"""Wind: a steady vector plus Dryden turbulence (MIL-F-8785C), exact in discrete time, seeded.

The gust components u (along the mean wind's horizontal direction, x if there is none), v
(lateral) and w (vertical) are filtered white noise with the Dryden spectra, T = L / V:

    H_u(s) ∝ 1 / (1 + T_u s),     H_v,w(s) ∝ (1 + √3 T s) / (1 + T s)².

Each filter is discretised exactly for the physics step (Van Loan: state transition and the
integrated process-noise covariance), started from its stationary distribution and scaled so that
its stationary standard deviation is exactly σ: the gusts have the specified variance at every
time, whatever dt. The field is spatially uniform (every drone feels the same gust), a
simplification like RotorPy's. Default scale lengths are the MIL-F-8785C low-altitude ones:
L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2 with h in ft.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import cholesky, expm, solve_continuous_lyapunov

try:
    import numba
except ImportError:  # pragma: no cover - numba is a declared dependency; numpy path remains
    numba = None

FT_PER_M: float = 1.0 / 0.3048
BLOCK_STEPS: int = 500  # gust samples generated at once (1 s at 500 Hz)


def dryden_lengths(altitude: float) -> tuple[float, float, float]:
    """MIL-F-8785C low-altitude scale lengths (L_u, L_v, L_w) in m at ``altitude`` m."""
    h_ft = altitude * FT_PER_M
    l_uv = h_ft / (0.177 + 0.000823 * h_ft) ** 1.2 / FT_PER_M
    return l_uv, l_uv, altitude


def _run_filter(
    ad: np.ndarray, c: np.ndarray, x: np.ndarray, noise: np.ndarray, out: np.ndarray
) -> np.ndarray:
    """Outputs y_k = c·x_k into ``out`` for x_{k+1} = Ad x_k + noise_k; returns the next state."""
    n = x.shape[0]
    for s in range(noise.shape[0]):
        y = 0.0
        for a in range(n):
            y += c[a] * x[a]
        out[s] = y
        nxt = noise[s].copy()
        for a in range(n):
            for b in range(n):
                nxt[a] += ad[a, b] * x[b]
        x = nxt
    return x


if numba is not None:
    _run_filter = numba.njit(cache=True, nogil=True)(_run_filter)


def _filter(kind: str, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous state space (A, B, C) of a Dryden shaping filter with time constant t (s)."""
    if kind == "u":
        return np.array([[-1.0 / t]]), np.array([[1.0]]), np.array([1.0])
    a = np.array([[0.0, 1.0], [-1.0 / t**2, -2.0 / t]])
    return a, np.array([[0.0], [1.0]]), np.array([1.0 / t**2, math.sqrt(3.0) / t])


class DrydenGust:
    """One gust component at the physics rate: exact discretisation, stationary start."""

    def __init__(self, kind: str, sigma: float, length: float, airspeed: float, dt: float):
        self.length, self.airspeed = float(length), float(airspeed)  # m, m/s
        a, b, c = _filter(kind, length / airspeed)
        n = a.shape[0]
        p = solve_continuous_lyapunov(a, -b @ b.T)  # stationary state covariance
        self.c = c * (sigma / math.sqrt(float(c @ p @ c))) if sigma > 0 else c * 0.0
        van_loan = expm(np.block([[-a, b @ b.T], [np.zeros((n, n)), a.T]]) * dt)
        self.ad = van_loan[n:, n:].T
        qd = self.ad @ van_loan[:n, n:]
        self.ld = cholesky(0.5 * (qd + qd.T), lower=True)
        self.lp = cholesky(p, lower=True)
        self.n = n


class WindField:
    """Spatially uniform wind w(t) = mean + gust(t) (m/s, world frame), sampled per physics step.

    Args:
        mean: (3,) m/s steady wind.
        sigma: (σ_u, σ_v, σ_w) m/s gust standard deviations (0: no turbulence in that component).
        length: (L_u, L_v, L_w) m Dryden scale lengths.
        airspeed: m/s, V of the filters (T = L / V).
        dt: s, physics step.
        rng: the seeded generator of the gusts.
    """

    def __init__(
        self,
        mean: np.ndarray,
        sigma: tuple[float, float, float],
        length: tuple[float, float, float],
        airspeed: float,
        dt: float,
        rng: np.random.Generator,
    ) -> None:
        self.mean = np.asarray(mean, dtype=float)
        self.turbulent = any(s > 0 for s in sigma)
        horizontal = math.hypot(self.mean[0], self.mean[1])
        ux, uy = (self.mean[0] / horizontal, self.mean[1] / horizontal) if horizontal else (1, 0)
        self.axes = np.array([[ux, uy, 0.0], [-uy, ux, 0.0], [0.0, 0.0, 1.0]])  # u, v, w rows
        comps = zip("uvw", sigma, length, strict=True)
        self.gusts = [DrydenGust(k, s, ln, airspeed, dt) for k, s, ln in comps]
        self.rng = rng
        self.state = [g.lp @ rng.standard_normal(g.n) for g in self.gusts]
        self.block = np.zeros((0, 3))
        self.index = 0

    def _refill(self) -> None:
        """Generate the next BLOCK_STEPS gust samples (u, v, w) → world-frame (K, 3) m/s."""
        out = np.empty((BLOCK_STEPS, 3))
        for k, g in enumerate(self.gusts):
            noise = self.rng.standard_normal((BLOCK_STEPS, g.n)) @ g.ld.T
            col = np.empty(BLOCK_STEPS)
            self.state[k] = _run_filter(g.ad, g.c, self.state[k], noise, col)
            out[:, k] = col
        self.block = out @ self.axes
        self.index = 0

    def next(self) -> np.ndarray:
        """(3,) m/s wind for the next physics step."""
        if not self.turbulent:
            return self.mean
        if self.index >= len(self.block):
            self._refill()
        w = self.mean + self.block[self.index]
        self.index += 1
        return w
