"""Fly a table: every (task, grid point) missing from the file, through the campaign's executor.

Each row is one :class:`~tuning.campaign.objective.EvalSpec` of a mission objective run by the
campaign's executor (:mod:`tuning.campaign.executor`), so it is what a campaign evaluation of that
θ would get: the same scenario, compute model and profile, planner backend and reward. The base
tasks fly without start jitter, so the mission seed changes nothing (a test checks it against a
campaign); rows are flown with seed :data:`TABLE_SEED`. The evaluation CPU of a row is its
worker's, as a campaign charges it; before the grid, every worker flies one warm-up mission whose
result is dropped, so that no row pays for a worker's imports and compiled kernels.

Every finished row is committed at once; a killed build rerun flies only the rows still missing
(those in flight when it died are flown again, and so are rows cut by the wall-clock limit or a
crash: :data:`RETRY_FREE`). A file is refused if its meta (grid, tasks,
profile by content, planner, library versions) differ from the build asked for.
"""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mjswarm.atomica.compute import resolve_profile
from mjswarm.atomica.params import DEFAULT_BACKEND, N_BASE_TASKS, PLANNER_BACKENDS, PlannerParams
from mjswarm.errors import ConfigError
from mjswarm.host import code_version, library_versions
from tuning.campaign.executor import Executor
from tuning.campaign.objective import EvalRecord, EvalSpec
from tuning.tabular.data import FORMAT, VERSION, connect, read_meta
from tuning.tabular.grid import Grid

TABLE_SEED = 0  # mission seed of every row (base tasks have no start jitter)
WARMUP = (PlannerParams(m=3, T=1.0, delta_opt=0.1), 0)  # θ and task of the warm-up missions
# Rows that are kept on a rerun: a mission's own outcome. A row cut by the wall-clock limit (the
# mission's "wall_limit", the executor's "hung") or by a crash says more of the machine's load at
# the time than of θ, and is flown again.
RETRY_FREE = (
    "SELECT task, i_m, i_t, i_d FROM rows WHERE status IN ('ok', 'failed') "
    "AND COALESCE(reason, '') != 'wall_limit'"
)
IDENTITY = (
    "format",
    "version",
    "grid",
    "tasks",
    "compute",
    "compute_profile",
    "planner",
    "libraries",
    "python",
)


def objective_of(planner: str) -> str:
    """The mission objective that flies ``planner`` (the default backend's is ``mission``)."""
    if planner not in PLANNER_BACKENDS:
        raise ConfigError(
            f"--planner: expected one of {', '.join(PLANNER_BACKENDS)}, got {planner!r}"
        )
    return "mission" if planner == DEFAULT_BACKEND else f"mission-{planner}"


@dataclass(frozen=True)
class Request:
    """What a table is: the grid, the tasks and what fixes each mission."""

    grid: Grid
    tasks: tuple[int, ...] = tuple(range(N_BASE_TASKS))
    compute_profile: str | None = None  # profile name or file (None: the shipped default)
    planner: str = DEFAULT_BACKEND
    eval_timeout: float | None = None  # s, wall-clock limit per mission

    def meta(self) -> dict[str, Any]:
        """The meta a table of this request has (identity keys, then provenance)."""
        from mjswarm.host import cpu_description  # noqa: PLC0415 - reads /proc once

        profile = resolve_profile(self.compute_profile)
        return {
            "format": FORMAT,
            "version": VERSION,
            "grid": self.grid.to_dict(),
            "tasks": list(self.tasks),
            "compute": "modelled",
            "compute_profile": profile.to_dict(self.planner),
            "profile_name": profile.name,
            "planner": self.planner,
            "objective": objective_of(self.planner),
            "seed": TABLE_SEED,
            "libraries": library_versions(),
            "python": platform.python_version(),
            "host": cpu_description(),
            "code_version": code_version(),
            "eval_timeout": self.eval_timeout,
            "created": time.time(),
        }


def missing(db_path: Path, request: Request) -> list[tuple[int, int, int, int]]:
    """(task, i_m, i_t, i_d) of the rows not in ``db_path`` yet (meta written or checked)."""
    db = connect(db_path)
    try:
        stored = read_meta(db)
        wanted = request.meta()
        if stored:
            diff = [k for k in IDENTITY if stored.get(k) != wanted.get(k)]
            if diff:
                raise ConfigError(
                    f"table {db_path} was built with other {', '.join(diff)}; "
                    "use another --out or the stored settings"
                )
        else:
            with db:
                db.executemany(
                    "INSERT INTO meta VALUES (?, ?)",
                    [(k, json.dumps(v)) for k, v in wanted.items()],
                )
        have = set(db.execute(RETRY_FREE))
    finally:
        db.close()
    return [(t, *p) for t in request.tasks for p in request.grid.points() if (t, *p) not in have]


def build(
    db_path: Path,
    request: Request,
    executor: Executor,
    on_row: Callable[[int, int], None] | None = None,
) -> int:
    """Fly the missing rows of ``db_path`` on ``executor``; returns how many were flown.

    ``on_row(done, total)`` is called after each stored row (progress).
    """
    todo = missing(db_path, request)
    if not todo:
        return 0
    objective = objective_of(request.planner)

    def spec(index: int, params: PlannerParams, task: int) -> EvalSpec:
        return EvalSpec(
            index=index,
            params=params.as_dict(),
            task=task,
            seed=TABLE_SEED,
            objective=objective,
            wall_limit=request.eval_timeout,
            compute="modelled",
            compute_profile=request.compute_profile,
        )

    warm = [spec(-1 - w, *WARMUP) for w in range(executor.workers)]
    executor.run(warm)
    specs = [spec(n, request.grid.params(*key[1:]), key[0]) for n, key in enumerate(todo)]
    db = connect(db_path)
    version_now = code_version()
    done = 0

    def store(record: EvalRecord) -> None:
        nonlocal done
        task, i, j, k = todo[record.index]
        params = request.grid.params(i, j, k)
        result = record.result or {}
        with db:
            db.execute(
                f"INSERT OR REPLACE INTO rows VALUES ({', '.join('?' * 16)})",
                (
                    task,
                    i,
                    j,
                    k,
                    params.m,
                    params.T,
                    params.delta_opt,
                    TABLE_SEED,
                    record.status,
                    int(record.success),
                    record.reason,
                    record.mission_time,
                    record.cpu_s,
                    record.wall_s,
                    result.get("compute_time"),
                    version_now,
                ),
            )
        done += 1
        if on_row is not None:
            on_row(done, len(todo))

    try:
        executor.run(specs, store)
    finally:
        db.close()
    return done


def check_tasks(tasks: Sequence[int]) -> tuple[int, ...]:
    """Distinct base tasks, or ConfigError naming --tasks."""
    out = tuple(tasks)
    if not out or len(set(out)) != len(out) or not all(0 <= t < N_BASE_TASKS for t in out):
        raise ConfigError(
            f"--tasks: expected distinct base tasks in 0..{N_BASE_TASKS - 1}, got {list(out)}"
        )
    return out
