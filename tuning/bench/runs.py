"""One benchmark run: an approach at one seed and budget on a table, and what it leaves behind.

A run is named ``<approach>/s<seed>/b<budget>``. The project's approaches run as real campaigns
(:class:`tuning.campaign.loop.Campaign` with ``--objective table:FILE``: the same store,
decisions, confirmation and recommendation as on MuJoCo, in-process) in a study file of their own,
so a killed run resumes. Optuna's samplers run ask-and-tell on the same rows: ``tpe``/``gp`` on
the average objective (one trial = one θ flown on every task, its value the mean over the tasks),
``tpe-single``/``gp-single`` one study per task (trials interleaved over the tasks). Optuna is
given the grid itself (m, and the indices of T and δ_opt on the grid, as ordered integers), so
its model, like the campaigns', sees the θ that was looked up. Ax runs the same two ways
(``ax``, ``ax-single``, an optional extra: :mod:`tuning.bench.axruns`), its proposals snapped to
the grid. A failed row counts for Optuna
and Ax as the campaign's failure reward would: slightly worse than the worst success that study
has seen on the task (:func:`tuning.bench.lookup.look_up`).

Every run returns a :class:`RunResult`: after each evaluation the oracle regrets (shared and per
task, :class:`tuning.tabular.truth.Truth`) and the CPU charged so far (the rows' recorded mission
CPU plus the decisions' CPU, each decision charged at its first evaluation); at the end the
regret of the recommendation (the inference regret) and the totals.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mjswarm.atomica.params import PlannerParams, parse_param_set
from tuning.bench.lookup import Evaluations, fly_trial
from tuning.tabular.objective import table_of
from tuning.tabular.truth import Truth

# the average approach's methods besides the default (tuning.campaign.settings.Method): the
# paper's, each lever alone and the default without each lever
ABLATION = ("paper", "design", "log", "race", "log+race", "design+race", "design+log")
# approach → (family, how it runs): "shared" approaches recommend one θ for every task, "per-task"
# ones one θ per task; each is scored by the regret of its own goal.
APPROACHES: dict[str, tuple[str, dict[str, Any]]] = {
    "average": ("shared", {"campaign": "average", "model": "mtgp"}),
    **{
        f"average-{method.replace('+', '-')}": (
            "shared",
            {"campaign": "average", "model": "mtgp", "method": method},
        )
        for method in ABLATION
    },
    "average-independent": ("shared", {"campaign": "average", "model": "independent"}),
    "average-independent-paper": (
        "shared",
        {"campaign": "average", "model": "independent", "method": "paper"},
    ),
    "random": ("shared", {"campaign": "random", "recommend": "average"}),
    "tpe-campaign": ("shared", {"campaign": "tpe"}),
    "tpe": ("shared", {"optuna": "tpe"}),
    "gp": ("shared", {"optuna": "gp"}),
    "ax": ("shared", {"ax": True}),
    "single": ("per-task", {"campaign": "single", "model": "mtgp"}),
    "single-paper": ("per-task", {"campaign": "single", "model": "mtgp", "method": "paper"}),
    "single-design": ("per-task", {"campaign": "single", "model": "mtgp", "method": "design"}),
    "single-independent": ("per-task", {"campaign": "single", "model": "independent"}),
    "random-single": ("per-task", {"campaign": "random", "recommend": "single"}),
    "tpe-single": ("per-task", {"optuna": "tpe", "per_task": True}),
    "gp-single": ("per-task", {"optuna": "gp", "per_task": True}),
    "ax-single": ("per-task", {"ax": True, "per_task": True}),
}


@dataclass(frozen=True)
class RunSpec:
    """What one run is: approach, seed, budget (evaluations), the table and the design size."""

    approach: str
    seed: int
    budget: int  # evaluations (one θ on one task each)
    table: str  # absolute path of the table file
    init_per_task: int = 18  # campaigns: initial design per task; Optuna: startup trials

    @property
    def key(self) -> str:
        """``<approach>/s<seed>/b<budget>``."""
        return f"{self.approach}/s{self.seed}/b{self.budget}"


@dataclass(frozen=True)
class RunResult:
    """Traces (one entry per evaluation) and final values of one run; regrets in s, CPU in s."""

    key: str
    approach: str
    family: str
    seed: int
    budget: int
    evaluations: int
    oracle_shared: list[float]  # regret of the best θ flown so far, one θ for all tasks
    oracle_per_task: list[float]  # regret of each task's best θ flown so far (NaN before)
    cpu_s: list[float]  # cumulative CPU charged (rows' mission CPU + decisions)
    inference: float  # regret of the final recommendation for the approach's own goal
    recommended: dict[str, Any]  # the recommendation (parameter-file form)
    mission_cpu_s: float  # s, mission CPU of the budget's evaluations (table rows)
    decision_cpu_s: float  # s, the optimiser's CPU (this host's)
    wall_s: float  # s, wall time of the run here

    @property
    def oracle(self) -> list[float]:
        """The oracle trace of the approach's own goal."""
        return self.oracle_shared if self.family == "shared" else self.oracle_per_task

    def to_dict(self) -> dict[str, Any]:
        """JSON form (NaN as None)."""
        out = dataclasses.asdict(self)
        for k in ("oracle_shared", "oracle_per_task", "cpu_s"):
            out[k] = [None if not math.isfinite(v) else v for v in out[k]]
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RunResult:
        """Inverse of :meth:`to_dict`."""
        data = dict(data)
        for k in ("oracle_shared", "oracle_per_task", "cpu_s"):
            data[k] = [math.nan if v is None else float(v) for v in data[k]]
        return cls(**data)


def check_approach(name: str) -> None:
    """ValueError unless ``name`` is a benchmark approach; ConfigError if its extra is missing."""
    if name not in APPROACHES:
        raise ValueError(f"--approaches: expected some of {', '.join(APPROACHES)}, got {name!r}")
    if "ax" in APPROACHES[name][1]:
        from tuning.bench.axruns import require

        require(name)


def inference_regret(truth: Truth, family: str, recommended: dict[str, Any]) -> float:
    """Regret (s) of a recommendation (parameter-file dict) for the goal of ``family``."""
    param_set = parse_param_set(recommended, "recommendation")
    tasks = truth.table.tasks
    per_task = {t: param_set.for_task(t) for t in tasks}
    if family == "shared":
        if param_set.shared is None:
            raise ValueError("a shared approach recommended one θ per task")
        return truth.shared_regret(param_set.shared)
    return truth.per_task_regret(per_task)


def run(spec: RunSpec, studies: Path) -> RunResult:
    """Run (or resume) ``spec``; campaign studies live in ``studies``."""
    family, how = APPROACHES[spec.approach]
    truth = Truth(table_of(spec.table))
    wall0 = time.perf_counter()
    if "campaign" in how:
        evals, cpu, recommended, mission, decision = _campaign(spec, how, studies)
    elif "ax" in how:
        from tuning.bench.axruns import run_ax  # the optional extra: only when an Ax run runs

        per_task = bool(how.get("per_task"))
        evals, cpu, recommended, mission, decision = run_ax(spec.key, spec.seed, spec.budget,
                                                            per_task, truth)  # fmt: skip
    else:
        evals, cpu, recommended, mission, decision = _optuna(spec, how, truth)
    shared, per_task = truth.oracle_traces(evals)
    return RunResult(
        key=spec.key,
        approach=spec.approach,
        family=family,
        seed=spec.seed,
        budget=spec.budget,
        evaluations=len(evals),
        oracle_shared=[float(v) for v in shared],
        oracle_per_task=[float(v) for v in per_task],
        cpu_s=[float(v) for v in cpu],
        inference=inference_regret(truth, family, recommended),
        recommended=recommended,
        mission_cpu_s=mission,
        decision_cpu_s=decision,
        wall_s=time.perf_counter() - wall0,
    )


def _campaign(
    spec: RunSpec, how: dict[str, Any], studies: Path
) -> tuple[Evaluations, np.ndarray, dict[str, Any], float, float]:
    from tuning.approaches.registry import make_approach  # torch: only when a campaign runs
    from tuning.campaign.executor import InProcessExecutor
    from tuning.campaign.loop import Campaign
    from tuning.campaign.settings import Settings

    tasks = table_of(spec.table).tasks
    name = how["campaign"]
    design = spec.init_per_task * len(tasks)
    per_iter = len(tasks) if name == "single" else 1
    iterations = max(0, (spec.budget - design) // per_iter)
    options = {k: how[k] for k in ("model", "recommend", "method") if k in how}
    rank = min(2, len(tasks))
    settings = Settings(
        approach=name,
        tasks=tasks,
        init_per_task=spec.init_per_task,
        rank=rank,
        seed=spec.seed,
        objective=f"table:{spec.table}",
        **options,
    )
    studies.mkdir(parents=True, exist_ok=True)
    storage = studies / f"{spec.key.replace('/', '_')}.db"
    executor = InProcessExecutor()
    campaign = Campaign(
        make_approach(name), settings, storage, "run", iterations, executor, progress=False
    )
    summary = campaign.run()
    stored = [e for e in campaign.db.evaluations() if e.record is not None]
    rounds = {r["round"]: r["optimiser_cpu_s"] for r in campaign.db.rounds()}
    charged = np.array([e.record.cpu_s for e in stored])
    first_of_round: dict[int, int] = {}
    for i, e in enumerate(stored):
        first_of_round.setdefault(e.round, i)
    for r, i in first_of_round.items():
        charged[i] += rounds.get(r, 0.0)
    evals = [(e.spec.planner_params, e.spec.task) for e in stored]
    mission = float(sum(e.record.cpu_s for e in stored))
    campaign.db.close()
    return evals, np.cumsum(charged), summary["recommended"], mission, summary["optimiser_cpu_s"]


def _sampler(kind: str, seed: int, startup: int) -> Any:
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    if kind == "tpe":
        return optuna.samplers.TPESampler(seed=seed, n_startup_trials=startup)
    return optuna.samplers.GPSampler(seed=seed, n_startup_trials=startup)


def _optuna(
    spec: RunSpec, how: dict[str, Any], truth: Truth
) -> tuple[Evaluations, np.ndarray, dict[str, Any], float, float]:
    import optuna

    table = truth.table
    tasks, grid = table.tasks, table.grid
    per_task = bool(how.get("per_task"))
    n_trials = spec.budget // len(tasks)
    startup = spec.init_per_task  # startup trials: the design size of a campaign
    groups = list(tasks) if per_task else [None]
    studies = {
        g: optuna.create_study(
            direction="minimize", sampler=_sampler(how["optuna"], spec.seed * 7 + i, startup)
        )
        for i, g in enumerate(groups)
    }
    seen: dict[int, list[float]] = {t: [] for t in tasks}  # rewards of successes per task
    evals: Evaluations = []
    charged: list[float] = []
    decision = mission = 0.0
    for _ in range(n_trials):
        for g in groups:
            c0 = time.process_time()
            trial = studies[g].ask()
            m = trial.suggest_int("m", min(grid.m_values), max(grid.m_values))
            # grid indices, not suggest_float(step=...): a step that does not divide the range
            # in floating point makes Optuna drop the range's last value (δ_opt 0.2 s, here)
            i_t = trial.suggest_int("T_index", 0, len(grid.t_values) - 1)
            i_d = trial.suggest_int("delta_opt_index", 0, len(grid.delta_values) - 1)
            spent = time.process_time() - c0
            theta = PlannerParams(m=m, T=grid.t_values[i_t], delta_opt=grid.delta_values[i_d])
            params = grid.nearest(theta)
            flown = tasks if g is None else [g]
            values, cpu = fly_trial(table, params, flown, seen, spent, evals, charged)
            mission += cpu
            c1 = time.process_time()
            studies[g].tell(trial, float(np.mean(values)))
            spent += time.process_time() - c1
            decision += spent
    if per_task:
        recommended = {"per_task": {t: _best(studies[t], grid) for t in tasks}}
    else:
        recommended = {"params": _best(studies[None], grid)}
    return evals, np.cumsum(charged), recommended, mission, decision


def _best(study: Any, grid: Any) -> dict[str, float]:
    """The study's best trial as θ on the grid."""
    p = study.best_params
    return {"m": int(p["m"]), "T": float(grid.t_values[p["T_index"]]),
            "delta_opt": float(grid.delta_values[p["delta_opt_index"]])}  # fmt: skip
