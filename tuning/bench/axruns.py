"""Ax as a peer of the table benchmark: approaches ``ax`` and ``ax-single`` (an optional extra).

Ax (``pip install 'mjswarm[ax]'``, ax-platform ≥ 1.3.1) runs through its Client API (``from ax
import Client``, :mod:`ax.api`) with its default generation strategy (the Client's own choice,
``configure_generation_strategy()``'s ``"fast"``: the centre of the space, Sobol points, then
BoTorch's modular BO with its default surrogate and acquisition; ``--init-per-task`` does not
apply). ``ax`` has the shared goal: one Ax trial is one θ flown on every task of the table, its
value the mean mission time (s) over the tasks; ``ax-single`` runs one Ax experiment per task,
trials interleaved over the tasks (as ``tpe-single``). A failed row counts as the campaigns' failure
reward would, slightly worse than the worst success seen on that task
(:func:`tuning.bench.lookup.look_up`). Ax minimises the value.

Search space: m an integer range parameter over the grid's m values, T and δ_opt float range
parameters over the domain (s). Each proposal is snapped by the table's nearest-grid rule
(:meth:`tuning.tabular.grid.Grid.nearest`). When the grid point differs from the proposal, the
proposal's trial is marked FAILED (no data: Ax neither models it nor counts it towards its
initialisation nor keeps it pending) and the grid point is attached as a trial of its own
(``attach_trial``) that is completed with the looked-up value; so every observation Ax models is
a θ that was looked up, as for the campaigns and Optuna.

Recommendation: ``Client.get_best_parameterization()`` with model predictions (Ax ranks its
evaluated arms by its model, or by the raw values when its cross-validation finds the model fit
poor), mapped to the grid by the same rule (it is a grid point already: only grid points have data).
Ax ranks with the model it fitted for its last proposal, so the last trial's value is not in it
(Ax's own benchmarks score their inference trace the same way). The run's seed is the Client's
``random_seed`` (Ax generates every trial under it; the best-point call runs under it too), so the
same seed gives the same trials. The decision CPU is the process time (s) of the calls to Ax, as for
Optuna.
"""

from __future__ import annotations

import importlib.util
import logging
import time
from typing import Any

import numpy as np

from mjswarm.atomica.params import DELTA_RANGE, T_RANGE, PlannerParams
from mjswarm.errors import ConfigError
from tuning.bench.lookup import Evaluations, fly_trial
from tuning.tabular.data import Table
from tuning.tabular.grid import Grid
from tuning.tabular.truth import Truth

EXTRA = "ax"  # the optional dependency group of pyproject.toml
METRIC = "mission_time"  # s, the value Ax minimises


def available() -> bool:
    """Ax is installed."""
    return importlib.util.find_spec("ax") is not None


def require(approach: str) -> None:
    """ConfigError naming the extra unless Ax is installed."""
    if not available():
        raise ConfigError(
            f"--approaches: {approach} needs Ax, the optional extra {EXTRA!r} "
            f"(pip install 'mjswarm[{EXTRA}]')"
        )


def _client(grid: Grid, seed: int, name: str) -> Any:
    """A configured Ax Client over θ (m integer, T and δ_opt in s) minimising :data:`METRIC`."""
    from ax import Client, RangeParameterConfig
    from ax.utils.common.logger import set_stderr_log_level

    set_stderr_log_level(logging.WARNING)  # no line per trial
    client = Client(random_seed=seed)
    client.configure_experiment(
        parameters=[
            RangeParameterConfig("m", (min(grid.m_values), max(grid.m_values)), "int"),
            RangeParameterConfig("T", tuple(T_RANGE), "float"),
            RangeParameterConfig("delta_opt", tuple(DELTA_RANGE), "float"),
        ],
        name=name,
    )
    client.configure_optimization(objective=f"-{METRIC}")
    return client


def _theta(parameters: dict[str, Any]) -> PlannerParams:
    return PlannerParams(
        m=int(parameters["m"]), T=float(parameters["T"]), delta_opt=float(parameters["delta_opt"])
    )


def ask(client: Any, grid: Grid) -> tuple[int, PlannerParams]:
    """The next trial's index and its grid point θ (see the module docstring for the snap)."""
    ((index, proposed),) = client.get_next_trials(max_trials=1).items()
    params = grid.nearest(_theta(proposed))
    snapped = params.as_dict()
    if any(proposed[k] != v for k, v in snapped.items()):
        client.mark_trial_failed(index, failed_reason="snapped to the table's grid")
        index = client.attach_trial(parameters=snapped)
    return index, params


def best(client: Any, grid: Grid, seed: int) -> dict[str, float]:
    """Ax's model-chosen best parameterisation, mapped to the grid (parameter-file form)."""
    from ax.utils.common.random import with_rng_seed

    with with_rng_seed(seed):
        parameters = client.get_best_parameterization(use_model_predictions=True)[0]
    p = grid.nearest(_theta(parameters))
    return {"m": int(p.m), "T": float(p.T), "delta_opt": float(p.delta_opt)}


def run_ax(
    key: str, seed: int, budget: int, per_task: bool, truth: Truth
) -> tuple[Evaluations, np.ndarray, dict[str, Any], float, float]:
    """One run of ``budget`` evaluations on the table of ``truth``, named ``key``.

    Returns:
        The evaluations (θ, task), the cumulative CPU charged after each (s), the recommendation
        (parameter-file form), the mission CPU and the decision CPU (s).
    """
    table: Table = truth.table
    tasks, grid = table.tasks, table.grid
    groups = list(tasks) if per_task else [None]
    seeds = {g: seed * 7 + i for i, g in enumerate(groups)}
    clients = {g: _client(grid, seeds[g], f"{key}/{g}") for g in groups}
    seen: dict[int, list[float]] = {t: [] for t in tasks}  # rewards of successes per task
    evals: Evaluations = []
    charged: list[float] = []
    decision = mission = 0.0
    for _ in range(budget // len(tasks)):
        for g in groups:
            c0 = time.process_time()
            index, params = ask(clients[g], grid)
            spent = time.process_time() - c0
            flown = tasks if g is None else [g]
            values, cpu = fly_trial(table, params, flown, seen, spent, evals, charged)
            mission += cpu
            c1 = time.process_time()
            clients[g].complete_trial(index, raw_data={METRIC: float(np.mean(values))})
            decision += spent + time.process_time() - c1
    c2 = time.process_time()
    if per_task:
        recommended: dict[str, Any] = {
            "per_task": {t: best(clients[t], grid, seeds[t]) for t in tasks}
        }
    else:
        recommended = {"params": best(clients[None], grid, seeds[None])}
    decision += time.process_time() - c2
    return evals, np.cumsum(charged), recommended, mission, decision
