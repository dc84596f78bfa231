"""Scenarios: what one mission flies, split by job into the modules below; the public names.

- :mod:`~mjswarm.scenario.schema`: the typed options and :class:`Scenario`, validation, YAML I/O;
- :mod:`~mjswarm.scenario.geometry`: path crossings and base-task assignment (DESIGN §7);
- :mod:`~mjswarm.scenario.generators`: the base task files and random circle scenarios;
- :mod:`~mjswarm.scenario.encounters`: the hard encounter families of the soak benchmark.

Its command line (``python -m mjswarm.scenario``) is :mod:`mjswarm.cli.scenario`.
"""

from mjswarm.scenario.generators import base_task, base_task_path, circle_scenario
from mjswarm.scenario.geometry import (
    ANTIPARALLEL_DEG,
    CROSSING_TOL,
    assign_base_tasks,
    crossing_counts,
    path_crossings,
)
from mjswarm.scenario.schema import (
    SCENARIO_DIR,
    TIMEOUT_CONSTANT,
    TIMEOUT_FACTOR,
    Protocol,
    RecordingOptions,
    Scenario,
    SimOptions,
    load_scenario,
    parse_scenario,
    write_scenario,
)

__all__ = [
    "ANTIPARALLEL_DEG",
    "CROSSING_TOL",
    "SCENARIO_DIR",
    "TIMEOUT_CONSTANT",
    "TIMEOUT_FACTOR",
    "Protocol",
    "RecordingOptions",
    "Scenario",
    "SimOptions",
    "assign_base_tasks",
    "base_task",
    "base_task_path",
    "circle_scenario",
    "crossing_counts",
    "load_scenario",
    "parse_scenario",
    "path_crossings",
    "write_scenario",
]
