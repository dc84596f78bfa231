"""Objective: one evaluation (θ, task, seed) → one mission → a record, and its reward (DESIGN §9).

An evaluation is a picklable :class:`EvalSpec`; running it anywhere (this process, a pool worker,
a Ray task) gives an :class:`EvalRecord` with status ``ok`` / ``failed`` (the mission failed) /
``crashed`` (exception or worker death) / ``hung`` (wall-clock limit). The reward is −mission time
(s) on success and the failure penalty otherwise (paper §4.3): the penalty is not part of the record
because it is a property of the study (fixed by the initial design unless given).

Objectives are named: ``mission`` (real MuJoCo missions of base task ``task``, imported lazily so
that tuning imports without MuJoCo), ``synthetic`` and friends (:mod:`tuning.synthetic`),
``table:FILE`` (a tabulated objective, :mod:`tuning.tabular.objective`: looked up, charged the
CPU the row cost when flown), or any ``module:function`` with the signature ``fn(params, task,
seed, record_path) -> dict``.
"""

from __future__ import annotations

import functools
import importlib
import math
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mjswarm.atomica.params import DEFAULT_BACKEND, PlannerParams

STATUSES = ("ok", "failed", "crashed", "hung")  # final statuses of an evaluation
TABLE_PREFIX = "table:"  # objective ``table:FILE``: the tabulated base tasks in FILE
CHARGED_CPU = "charged_cpu_s"  # result key of an objective that says what CPU (s) to charge

OBJECTIVES: dict[str, str] = {
    "mission": "tuning.campaign.objective:evaluate_mission",  # base-task missions, default backend
    "mission-qp": "tuning.campaign.objective:evaluate_mission_qp",  # the same with the QP backend
    "mission-ipopt": "tuning.campaign.objective:evaluate_mission_ipopt",  # ... the Ipopt backend
    "mission-socp": "tuning.campaign.objective:evaluate_mission_socp",  # ... the SOCP backend
    "synthetic": "tuning.synthetic:evaluate",
    "synthetic-noisy": "tuning.synthetic:evaluate_noisy",
    "synthetic-fail": "tuning.synthetic:evaluate_with_failures",
}

# Modules that held objectives before the tuning package was laid out by job: a study
# stores the objective it was created with, and a module:function stored then must still resolve.
MOVED_MODULES: dict[str, str] = {
    "tuning.objective": "tuning.campaign.objective",
    "tuning.evaluate": "tuning.paper.evaluate",
}

# The mission objectives (they take a wall-clock limit) and the planner backend each flies.
_MISSION_PLANNERS = {
    OBJECTIVES["mission"]: DEFAULT_BACKEND,
    OBJECTIVES["mission-qp"]: "qp",
    OBJECTIVES["mission-ipopt"]: "ipopt",
    OBJECTIVES["mission-socp"]: "socp",
}


@dataclass(frozen=True)
class EvalSpec:
    """What to evaluate: θ on base task ``task`` with ``seed``; picklable, runs anywhere."""

    index: int  # evaluation number within the study
    params: dict[str, float]  # θ as {m, T, delta_opt}
    task: int  # base task
    seed: int  # mission seed
    objective: str = "mission"  # objective name or module:function
    record_path: str | None = None  # .rrd path or None
    wall_limit: float | None = None  # s, per-evaluation wall-clock limit
    payload: Any = None  # picklable job for objectives of the form fn(payload) (e.g. evaluation)
    environment: dict[str, Any] | None = None  # environment block (mission objectives); None: off
    faults: bool = False  # one random fault from the mission seed (mission objectives; robust θ)
    compute: str = "modelled"  # compute model of a mission (mjswarm.atomica.compute.ComputeMode)
    compute_profile: str | None = None  # compute profile name or file; None: the shipped default

    @property
    def planner_params(self) -> PlannerParams:
        """θ as validated PlannerParams."""
        return PlannerParams(
            m=int(self.params["m"]), T=self.params["T"], delta_opt=self.params["delta_opt"]
        )


@dataclass(frozen=True)
class EvalRecord:
    """Outcome of one evaluation; ``result`` is the mission result dict (None if it crashed)."""

    index: int
    status: str  # one of STATUSES
    reason: str | None  # failure reason (mission's, "error: ...", "worker died", "time limit")
    result: dict[str, Any] | None = field(default=None)
    cpu_s: float = 0.0  # s, CPU time of the evaluation in its worker
    wall_s: float = 0.0  # s, wall time of the evaluation

    @property
    def success(self) -> bool:
        """True if the mission completed."""
        return self.status == "ok"

    @property
    def mission_time(self) -> float | None:
        """Mission time (s) of a successful evaluation."""
        if not self.success or self.result is None:
            return None
        return float(self.result["mission_time"])

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dict."""
        return asdict(self)


def target_of(objective: str) -> str:
    """The module:function named by ``objective`` (a registered name, or a path, old or new)."""
    target = OBJECTIVES.get(objective, objective)
    module_name, sep, func_name = target.partition(":")
    return f"{MOVED_MODULES.get(module_name, module_name)}{sep}{func_name}"


def is_table(objective: str) -> bool:
    """True for a tabulated objective ``table:FILE``."""
    return objective.startswith(TABLE_PREFIX)


def table_file(objective: str) -> str:
    """FILE of ``table:FILE``."""
    return objective[len(TABLE_PREFIX) :]


def snap(objective: str, params: PlannerParams) -> PlannerParams:
    """θ as ``objective`` evaluates it: a table's nearest grid point, else θ itself."""
    if not is_table(objective):
        return params
    from tuning.tabular.objective import grid_point  # lazy: only table campaigns read tables

    return grid_point(table_file(objective), params)


def resolve(objective: str) -> Callable[..., Any]:
    """The evaluation function named by ``objective`` (a name, ``table:FILE`` or module:function).

    A table is loaded (and checked) here: a missing or malformed file raises ValueError.
    """
    if is_table(objective):
        from tuning.tabular.objective import evaluate, table_of

        table_of(table_file(objective))
        return functools.partial(evaluate, table=table_file(objective))
    target = target_of(objective)
    module_name, sep, func_name = target.partition(":")
    if not sep or not module_name or not func_name:
        names = ", ".join(OBJECTIVES)
        raise ValueError(
            f"objective: expected one of {names} or module:function, got {objective!r}"
        )
    try:
        func = getattr(importlib.import_module(module_name), func_name)
    except (ImportError, AttributeError) as err:
        raise ValueError(f"objective: cannot import {target!r} ({err})") from None
    if not callable(func):
        raise ValueError(f"objective: {target!r} is not callable")
    return func


def evaluate_mission(
    params: PlannerParams,
    task: int,
    seed: int,
    record_path: str | Path | None,
    wall_limit: float | None = None,
    planner: str | None = None,
    environment: dict[str, Any] | None = None,
    compute: str = "modelled",
    compute_profile: str | None = None,
    faults: bool = False,
) -> dict[str, Any]:
    """One real mission of base task ``task`` with every drone at θ (MissionResult dict).

    ``planner``: the ATOMICA backend (None: the scenario's default, DEFAULT_BACKEND);
    ``compute``, ``compute_profile``: the compute model of the budget (mjswarm.atomica.compute);
    ``faults``: fly it with one fault drawn from ``seed`` (mjswarm.scenario.faults.random_fault).
    """
    from mjswarm.mission import run_mission  # lazy: tuning imports without MuJoCo
    from mjswarm.scenario import base_task
    from mjswarm.scenario.environment import parse_environment
    from mjswarm.scenario.faults import random_fault

    scenario = base_task(task).with_options(compute=compute, compute_profile=compute_profile)
    if planner is not None:
        scenario = scenario.with_options(planner=planner)
    if environment is not None:
        scenario = scenario.with_environment(parse_environment(environment, "environment"))
    if faults:
        drawn = random_fault(scenario.starts, scenario.goals, scenario.limits.v_max, seed)
        scenario = scenario.with_faults([drawn])
    result = run_mission(scenario, params, seed, record_path=record_path, wall_limit=wall_limit)
    return result.to_dict()


def _with_planner(planner: str) -> Callable[..., dict[str, Any]]:
    """:func:`evaluate_mission` with the ATOMICA backend fixed (objective ``mission-<planner>``)."""

    def evaluate(
        params: PlannerParams,
        task: int,
        seed: int,
        record_path: str | Path | None,
        wall_limit: float | None = None,
        environment: dict[str, Any] | None = None,
        **compute: Any,
    ) -> dict[str, Any]:
        return evaluate_mission(
            params, task, seed, record_path, wall_limit, planner, environment, **compute
        )  # compute: compute, compute_profile and faults, by name

    evaluate.__doc__ = f"One base-task mission with the {planner} backend (mission-{planner})."
    return evaluate


evaluate_mission_qp = _with_planner("qp")
evaluate_mission_ipopt = _with_planner("ipopt")
evaluate_mission_socp = _with_planner("socp")


def planner_of(objective: str) -> str | None:
    """The planner backend a mission objective flies (None: not a mission objective)."""
    return _MISSION_PLANNERS.get(target_of(objective))


def is_mission(objective: str) -> bool:
    """True for the objectives that fly a real mission (they take a wall limit, an environment)."""
    return target_of(objective) in _MISSION_PLANNERS


def run_spec(spec: EvalSpec) -> EvalRecord:
    """Run one evaluation in this process; exceptions become ``crashed`` records, never raise."""
    wall0, cpu0 = time.perf_counter(), time.process_time()
    try:
        func = resolve(spec.objective)
        args = (spec.planner_params, spec.task, spec.seed, spec.record_path)
        if spec.payload is not None:
            raw = func(spec.payload)
        elif is_mission(spec.objective):
            env = {} if spec.environment is None else {"environment": spec.environment}
            env.update({"faults": True} if spec.faults else {})
            compute = {"compute": spec.compute, "compute_profile": spec.compute_profile}
            raw = func(*args, wall_limit=spec.wall_limit, **env, **compute)
        else:
            raw = func(*args)
        result = dict(raw.to_dict() if hasattr(raw, "to_dict") else raw)
        charged = result.get(CHARGED_CPU)
        success = bool(result["success"])
        if success:
            t_m = result.get("mission_time")
            if t_m is None or not math.isfinite(float(t_m)):
                raise ValueError(f"successful result without a finite mission_time: {t_m!r}")
        status, reason = ("ok", None) if success else ("failed", str(result.get("reason")))
    except Exception as err:  # noqa: BLE001 - any evaluation error is a recorded failure
        last = traceback.format_exception_only(type(err), err)[-1].strip()
        status, reason, result, charged = "crashed", f"error: {last}", None, None
    return EvalRecord(
        index=spec.index,
        status=status,
        reason=reason,
        result=result,
        cpu_s=time.process_time() - cpu0 if charged is None else float(charged),
        wall_s=time.perf_counter() - wall0,
    )


def failure_record(spec: EvalSpec, status: str, reason: str, wall_s: float) -> EvalRecord:
    """Record of an evaluation that did not return (worker death, time limit)."""
    if status not in STATUSES[2:]:
        raise ValueError(f"status: expected crashed or hung, got {status!r}")
    return EvalRecord(index=spec.index, status=status, reason=reason, wall_s=wall_s)


def penalty_from(success_rewards: Sequence[float]) -> float | None:
    """Failure penalty slightly worse than the worst success (paper §4.3); None without successes.

    penalty = worst − 0.1·(best − worst), or worst − 0.1·|worst| (at least 0.1 below) if all equal.
    """
    if not success_rewards:
        return None
    worst, best = min(success_rewards), max(success_rewards)
    margin = 0.1 * (best - worst) if best > worst else max(0.1 * abs(worst), 0.1)
    return float(worst - margin)


def log_rewards(
    times: Sequence[float | None], design: Sequence[bool], penalty: float | None
) -> np.ndarray:
    """−ln T_m of each evaluation (T_m in s; None: failed), failures at a penalty on that scale.

    The penalty is :func:`penalty_from` the warped successes of the initial design (``design``
    true), else of all, so a failure sits just below the worst success on the model's own scale
    (a 30 s mission is 1.8 units below a 5 s one, not 25); an explicit ``penalty`` P (a reward,
    −s) becomes −ln(−P).
    """
    warped = [None if t is None else -math.log(t) for t in times]
    if penalty is not None:
        value = -math.log(max(-penalty, 1e-3))
    else:
        found = pooled_penalty(warped, design)
        value = 0.0 if found is None else found
    return np.array([value if w is None else w for w in warped], dtype=float)


def pooled_penalty(rewards: Sequence[float | None], design: Sequence[bool]) -> float | None:
    """:func:`penalty_from` the successes (reward not None) of the initial design, else of all.

    ``design``: whether each evaluation is of the initial design. None without any success.
    """
    for pool in ([r for r, d in zip(rewards, design, strict=True) if d], rewards):
        found = penalty_from([r for r in pool if r is not None])
        if found is not None:
            return found
    return None


def reward(record: EvalRecord, penalty: float | None) -> float | None:
    """−mission time (s) on success; ``penalty`` on any failure (None while it is undefined)."""
    t_m = record.mission_time
    return -t_m if t_m is not None else penalty
