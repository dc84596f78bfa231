"""The table as a campaign objective: ``table:FILE`` looks a mission up instead of flying it.

:func:`evaluate` has the evaluation signature of every objective (``fn(params, task, seed,
record_path) -> dict``) and returns the row of the grid point nearest to θ as a MissionResult-like
dict: success, reason, T_m, the modelled compute, the grid point (``table_point``) and the
evaluation CPU the row cost when it was flown (``charged_cpu_s``: the campaign charges that, not
the microseconds of the look-up). The seed changes nothing: the base tasks have no start jitter.
A campaign snaps θ to the grid before it stores an evaluation (:func:`grid_point`), so its models
see the θ that was looked up.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path
from typing import Any

from mjswarm.atomica.params import PlannerParams
from tuning.tabular.data import Table, load

CHARGED_CPU = "charged_cpu_s"  # result key: the CPU (s) an evaluation is charged


@cache
def _load(path: str, mtime_ns: int, size: int) -> Table:
    return load(path)


def table_of(path: str | Path) -> Table:
    """The table in ``path``, loaded once per process and file version (ValueError if bad)."""
    p = Path(path)
    try:
        stat = p.stat()
    except OSError:
        raise ValueError(f"table {path}: no such file") from None
    return _load(str(p), stat.st_mtime_ns, stat.st_size)


def grid_point(path: str | Path, params: PlannerParams) -> PlannerParams:
    """The grid point of the table in ``path`` nearest to θ."""
    return table_of(path).grid.nearest(params)


def evaluate(
    params: PlannerParams, task: int, seed: int, record_path: str | Path | None, table: str
) -> dict[str, Any]:
    """The row of θ's nearest grid point on ``task`` as a result dict (see module docstring)."""
    tab = table_of(table)
    row = tab.row(params, task)
    return {
        "scenario": f"task{task}",
        "seed": seed,
        "success": row["success"],
        "reason": row["reason"],
        "detail": f"table {tab.digest}",
        "mission_time": row["mission_time"],
        "compute_time": row["compute_time"],
        "compute_profile": tab.meta.get("profile_name"),
        "planner": tab.meta.get("planner"),
        "table_point": row["params"],
        CHARGED_CPU: row["cpu_s"],
    }
