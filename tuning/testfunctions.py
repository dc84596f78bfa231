"""Six-task test functions the project did not design, and an in-memory loop that tunes them.

Three families over the encoded θ ∈ {6 m values} × [0, 1]² (:mod:`tuning.space`), each member
drawn from a seed, giving "mission times" (s) per task, with NaN where a mission fails:

- ``mtgp``: a draw from a multi-task GP prior, f_t = Σ_r W_tr g_r + √v_t h_t with g_r, h_t
  independent Matérn-3/2 draws (random Fourier features, Student-t spectrum with 3 degrees of
  freedom, random lengthscales 0.15–0.5) and random W (T, 2), v: task correlations are random,
  strongly positive when ``correlated``;
- ``branin``: the Branin function on (T, δ_opt) rescaled to [−5, 10] × [0, 15] plus a quadratic
  penalty in m, each task shifted and scaled at random (correlated tasks), failing in a random disc;
- ``hartmann``: Hartmann-3 on (m, T, δ_opt) with per-task perturbed weights and shifts (correlated
  tasks), failing for short horizons (x_T < 0.12) on half the tasks.

:func:`tune` runs an approach's real decisions (:func:`tuning.campaign.loop.build_model`,
``propose``,
``recommend``) on one function without storage, and :func:`regret` scores a recommendation on the
true function.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import torch
from threadpoolctl import threadpool_limits

from tuning.campaign.loop import DECISION_THREADS, Data, Settings, build_model
from tuning.campaign.objective import penalty_from
from tuning.space import M_ENCODED, encode, initial_design, random_params

N_TASKS = 6
FAMILIES = ("mtgp", "branin", "hartmann")


@dataclass(frozen=True)
class TestFunction:
    """A six-task function: ``times(x (k, 3), task)`` → mission times (k,) s, NaN = failure."""

    name: str
    correlated: bool
    times: Callable[[np.ndarray, int], np.ndarray]

    @cached_property
    def _grid_times(self) -> np.ndarray:
        lin = np.linspace(0.0, 1.0, 41)
        m, t, d = np.meshgrid(np.array(M_ENCODED), lin, lin, indexing="ij")
        pts = np.stack([m.ravel(), t.ravel(), d.ravel()], axis=-1)
        return np.stack([self.times(pts, k) for k in range(N_TASKS)])  # (T, G)

    @cached_property
    def failure_time(self) -> float:
        """Score (s) of a failed mission: the worst success on the grid plus 10 % of the range."""
        g = self._grid_times
        return float(np.nanmax(g) + 0.1 * (np.nanmax(g) - np.nanmin(g)))

    def scored(self, x: np.ndarray, task: int) -> np.ndarray:
        """Times (k,) s with failures scored as :attr:`failure_time`."""
        out = self.times(np.atleast_2d(x), task)
        return np.where(np.isnan(out), self.failure_time, out)

    def optimum(self, task: int) -> float:
        """Best time (s) of ``task`` on a dense grid."""
        return float(np.nanmin(self._grid_times[task]))

    def average_optimum(self) -> float:
        """Best task-averaged time (s) of one shared θ on a dense grid (failures scored)."""
        g = np.where(np.isnan(self._grid_times), self.failure_time, self._grid_times)
        return float(g.mean(axis=0).min())


def _matern_features(rng: np.random.Generator, n: int = 400) -> Callable[[np.ndarray], np.ndarray]:
    """One draw of a unit-variance Matérn-3/2 GP on [0, 1]³ by random Fourier features."""
    lengthscale = rng.uniform(0.15, 0.5, size=3)
    z = rng.standard_normal((n, 3)) / lengthscale
    omega = z / np.sqrt(rng.chisquare(3.0, size=(n, 1)) / 3.0)  # Student-t, 2ν = 3
    phase = rng.uniform(0.0, 2 * np.pi, size=n)
    weight = rng.standard_normal(n) * np.sqrt(2.0 / n)
    return lambda x: np.cos(np.asarray(x) @ omega.T + phase) @ weight


def mtgp_draw(seed: int, correlated: bool) -> TestFunction:
    """A multi-task GP prior draw (see module docstring)."""
    rng = np.random.default_rng([seed, 101])
    shared = [_matern_features(rng) for _ in range(2)]
    own = [_matern_features(rng) for _ in range(N_TASKS)]
    sign = 1 if correlated else rng.choice([-1, 1], (N_TASKS, 2))
    w = rng.uniform(0.2, 1.0, size=(N_TASKS, 2)) * sign
    v = rng.uniform(0.01, 0.05, N_TASKS) if correlated else rng.uniform(0.2, 1.0, N_TASKS)
    base = rng.uniform(8.0, 14.0, N_TASKS)

    def times(x: np.ndarray, task: int) -> np.ndarray:
        g = [f(x) for f in shared]
        f_t = w[task, 0] * g[0] + w[task, 1] * g[1] + np.sqrt(v[task]) * own[task](x)
        return base[task] + 1.5 * f_t

    return TestFunction(f"mtgp{'-corr' if correlated else ''}:{seed}", correlated, times)


def branin_family(seed: int) -> TestFunction:
    """Shifted, scaled Branin tasks with a quadratic m term and a failure disc."""
    rng = np.random.default_rng([seed, 202])
    shift = rng.normal(0.0, 0.06, size=(N_TASKS, 2))
    scale = rng.uniform(0.8, 1.2, N_TASKS)
    m_opt = rng.uniform(0.2, 0.8) + rng.normal(0.0, 0.1, N_TASKS)
    centre, radius = rng.uniform(0.2, 0.8, 2), rng.uniform(0.1, 0.2)
    fails = rng.random(N_TASKS) < 0.5

    def times(x: np.ndarray, task: int) -> np.ndarray:
        x = np.atleast_2d(x)
        u = np.clip(x[:, 1:] + shift[task], 0.0, 1.0)
        a, b = 15.0 * u[:, 0] - 5.0, 15.0 * u[:, 1]
        br = (b - 5.1 / (4 * np.pi**2) * a**2 + 5 / np.pi * a - 6) ** 2
        br = br + 10 * (1 - 1 / (8 * np.pi)) * np.cos(a) + 10
        out = 8.0 + 2.0 * task + scale[task] * br / 30.0 + 3.0 * (x[:, 0] - m_opt[task]) ** 2
        hole = np.linalg.norm(x[:, 1:] - centre, axis=1) < radius
        return np.where(hole & fails[task], np.nan, out)

    return TestFunction(f"branin:{seed}", True, times)


_H_A = np.array([[3.0, 10, 30], [0.1, 10, 35], [3.0, 10, 30], [0.1, 10, 35]])
_H_P = 1e-4 * np.array(
    [[3689, 1170, 2673], [4699, 4387, 7470], [1091, 8732, 5547], [381, 5743, 8828]]
)
_H_ALPHA = np.array([1.0, 1.2, 3.0, 3.2])


def hartmann_family(seed: int) -> TestFunction:
    """Hartmann-3 tasks with perturbed weights and shifts; short horizons fail on half the tasks."""
    rng = np.random.default_rng([seed, 303])
    alpha = _H_ALPHA * rng.uniform(0.8, 1.2, size=(N_TASKS, 4))
    shift = rng.normal(0.0, 0.05, size=(N_TASKS, 3))
    fails = np.arange(N_TASKS) >= 3

    def times(x: np.ndarray, task: int) -> np.ndarray:
        x = np.atleast_2d(x)
        u = np.clip(x + shift[task], 0.0, 1.0)
        inner = np.einsum("ij,kij->ki", _H_A, (u[:, None, :] - _H_P[None]) ** 2)
        h = -(alpha[task] * np.exp(-inner)).sum(axis=1)  # in [−3.9, 0]
        out = 10.0 + task + 2.0 * h
        return np.where((x[:, 1] < 0.12) & fails[task], np.nan, out)

    return TestFunction(f"hartmann:{seed}", True, times)


def suite(n_mtgp: int = 8, n_branin: int = 6, n_hartmann: int = 6) -> list[TestFunction]:
    """The held-out suite: MTGP draws (half strongly correlated), Branin and Hartmann families."""
    out = [mtgp_draw(100 + i, correlated=i % 2 == 0) for i in range(n_mtgp)]
    out += [branin_family(200 + i) for i in range(n_branin)]
    out += [hartmann_family(300 + i) for i in range(n_hartmann)]
    return out


def tune(fn: TestFunction, approach: object, settings: Settings, iterations: int) -> object:
    """Run ``approach``'s decisions on ``fn`` in memory; returns its recommended ParamSet.

    Rounds of ``approach.batch_size(settings)`` points, each decided without overlap from all
    data, warm-started and refitted on evidence exactly as a campaign does.
    """
    return tune_final(fn, approach, settings, iterations).recommended


@dataclass(frozen=True)
class Tuned:
    """The end of an in-memory campaign: the rule's recommendation, its final model and data."""

    recommended: object  # ParamSet
    model: object  # GPModel
    data: Data


def tune_final(
    fn: TestFunction, approach: object, settings: Settings, iterations: int, noise: float = 0.0
) -> Tuned:
    """:func:`tune`, returning the final model and data too.

    ``noise``: standard deviation (s) of Gaussian noise added to every observed success, drawn
    from the evaluation's index and the settings' seed (0: the noise-free function).

    Decided on DECISION_THREADS torch and BLAS threads, as a campaign decides (thread counts
    move a decided θ in its last digits): the same decisions on a machine of any core count.
    """
    threads = torch.get_num_threads()
    torch.set_num_threads(DECISION_THREADS)
    try:
        with threadpool_limits(limits=DECISION_THREADS, user_api="blas"):
            return _tune_final(fn, approach, settings, iterations, noise)
    finally:
        torch.set_num_threads(threads)


def _tune_final(
    fn: TestFunction, approach: object, settings: Settings, iterations: int, noise: float
) -> Tuned:
    design = initial_design(list(range(N_TASKS)), settings.init_per_task, settings.seed)
    xs = [encode(p) for p, _ in design]
    tasks = [t for _, t in design]
    rng = np.random.default_rng([settings.seed, 7121])

    def observe(x: np.ndarray, t: int) -> float:
        time_s = float(fn.times(np.atleast_2d(x), t)[0])
        return time_s + noise * float(rng.standard_normal()) if noise else time_s

    raw = [observe(x, t) for x, t in zip(xs, tasks, strict=True)]
    state, n_fit, budget = None, 0, len(xs) + iterations * approach.per_iteration(settings)
    round_index = 1
    while True:
        ok = [-r for r in raw if np.isfinite(r)]
        first = [-r for r in raw[: len(design)] if np.isfinite(r)]
        penalty = penalty_from(first or ok) or 0.0
        y = np.array([-r if np.isfinite(r) else penalty for r in raw])
        data = Data(np.array(xs), np.array(tasks), y, penalty)
        model, refit = build_model(data, settings, round_index, state, n_fit)
        if len(xs) >= budget:
            return Tuned(approach.recommend(model, data, settings), model, data)
        state, n_fit = model.state_bytes(), len(xs) if refit else n_fit
        size = min(approach.batch_size(settings), budget - len(xs))
        for x, t in approach.propose(model, data, settings, round_index, size, []):
            xs.append(np.asarray(x))
            tasks.append(int(t))
            raw.append(observe(np.asarray(x), int(t)))
        round_index += 1


def random_search(fn: TestFunction, evaluations: int, seed: int) -> tuple[float, np.ndarray]:
    """Random θ each flown on every task, ``evaluations`` in all: true regrets of the best observed.

    Returns:
        Regret (s) of the θ of best observed average, and per-task regrets (T,) of each task's
        best observed θ.
    """
    rng = np.random.default_rng([seed, 4099])
    thetas = [encode(random_params(rng)) for _ in range(max(1, evaluations // N_TASKS))]
    table = np.array([[fn.scored(x, t)[0] for t in range(N_TASKS)] for x in thetas])
    avg = table.mean(axis=1).min() - fn.average_optimum()
    per_task = table.min(axis=0) - np.array([fn.optimum(t) for t in range(N_TASKS)])
    return float(avg), per_task


def regret_average(fn: TestFunction, x: np.ndarray) -> float:
    """True regret (s) of one shared encoded θ (3,) on the task average."""
    return float(np.mean([fn.scored(x, t)[0] for t in range(N_TASKS)]) - fn.average_optimum())


def regret_per_task(fn: TestFunction, xs: list[np.ndarray]) -> np.ndarray:
    """True regrets (T,) s of one encoded θ per task."""
    return np.array([fn.scored(x, t)[0] - fn.optimum(t) for t, x in enumerate(xs)])
