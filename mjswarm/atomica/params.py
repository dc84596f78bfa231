"""ATOMICA tuning parameters θ = (m, T, δ_opt), planner limits, and parameter files.

The tuning domain and the paper's defaults live here and nowhere else (paper §4.4):
m ∈ {2..7} segments, T ∈ [0.3, 2.0] s horizon, δ_opt ∈ [0.01, 0.2] s compute budget.

A parameter file is YAML in one of two forms::

    params: {m: 3, T: 1.058, delta_opt: 0.125}      # one set for every drone

    per_task:                                      # one set per base task (0..5)
      0: {m: 3, T: 1.079, delta_opt: 0.071}
      1: {m: 4, T: 1.099, delta_opt: 0.153}

A per-task file must cover every base task a scenario's drones are assigned to.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from mjswarm.errors import ConfigError, read_yaml

M_RANGE: tuple[int, int] = (2, 7)  # segments per plan, inclusive
T_RANGE: tuple[float, float] = (0.3, 2.0)  # s, planning horizon
DELTA_RANGE: tuple[float, float] = (0.01, 0.2)  # s, compute budget per replan
N_BASE_TASKS: int = 6  # base tasks 0..5 (DESIGN §7)
# ATOMICA subproblem solvers: "ipopt" (the exact v/a balls: the reference) or "qp" (DAQP on a
# 92-facet inscribed polytope of the balls: ~10× cheaper per CCP iteration, ≤ 2.8 % conservative).
PLANNER_BACKENDS: tuple[str, ...] = ("ipopt", "qp", "socp")
# The default, chosen by benchmarks/soak.py: success first, then mission time (docs/compute.md).
DEFAULT_BACKEND: str = "qp"
FLOOR_Z: float = 0.25  # m, the lowest altitude the socp backend plans (the floor is at 0)


@dataclass(frozen=True)
class PlannerLimits:
    """Physical limits and cost weights of the ATOMICA problem (paper eq. 6)."""

    v_max: float = 2.0  # m/s, speed bound
    a_max: float = 3.0  # m/s², acceleration bound
    d_min: float = 0.4  # m, centre-to-centre separation between drones
    rho: float = 10.0  # terminal-distance weight, relative to the normalised snap energy
    eps: float = 0.1  # m, smoothing of the terminal distance √(‖e‖² + ε²) − ε
    # Separation shape: an ellipsoid of horizontal radius d_min and vertical radius
    # vertical_ratio·d_min (1: a sphere). Crazyswarm flies taller-than-wide shapes because of
    # downwash; with the environment's downwash on, a ratio of 2–3 keeps drones out of each
    # other's wake.
    vertical_ratio: float = 1.0

    @property
    def separation_scale(self) -> np.ndarray:
        """(3,) the map S with ‖S (p_i − p_j)‖ >= d_min the separation constraint."""
        return np.array([1.0, 1.0, 1.0 / self.vertical_ratio])

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ConfigError(f"limits.{name}: expected a finite number > 0, got {value!r}")


@dataclass(frozen=True)
class PlannerParams:
    """One θ: segments m, horizon T (s), compute budget δ_opt (s). Validated against the domain."""

    m: int
    T: float
    delta_opt: float

    def __post_init__(self) -> None:
        check_params(self.m, self.T, self.delta_opt, where="params")

    @property
    def h(self) -> float:
        """Segment duration T/m (s): the replanning period on the drone's own knot grid."""
        return self.T / self.m

    def as_dict(self) -> dict[str, float]:
        """Plain dict for YAML/JSON."""
        return {"m": int(self.m), "T": float(self.T), "delta_opt": float(self.delta_opt)}


def check_params(m: Any, T: Any, delta_opt: Any, where: str) -> None:
    """Raise ConfigError naming ``where`` if (m, T, δ_opt) is outside the tuning domain."""
    if isinstance(m, bool) or not isinstance(m, int) or not M_RANGE[0] <= m <= M_RANGE[1]:
        lo, hi = M_RANGE
        raise ConfigError(f"{where}.m: expected an integer in {lo}..{hi}, got {m!r}")
    for name, value, (lo, hi) in (("T", T, T_RANGE), ("delta_opt", delta_opt, DELTA_RANGE)):
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        if not ok or not math.isfinite(value) or not lo <= value <= hi:
            raise ConfigError(f"{where}.{name}: expected a number in [{lo}, {hi}], got {value!r}")


DEFAULT_PARAMS = PlannerParams(m=4, T=1.5, delta_opt=0.1)  # hand-tuned baseline


def params_from_mapping(raw: Any, where: str) -> PlannerParams:
    """Build PlannerParams from a {m, T, delta_opt} mapping; errors name ``where``."""
    if not isinstance(raw, dict):
        raise ConfigError(f"{where}: expected a mapping with m, T, delta_opt, got {raw!r}")
    keys = {"m", "T", "delta_opt"}
    unknown = set(raw) - keys
    if unknown:
        names = sorted(map(str, unknown))
        raise ConfigError(f"{where}: unknown field(s) {names}; expected {sorted(keys)}")
    missing = keys - set(raw)
    if missing:
        raise ConfigError(f"{where}: missing field(s) {sorted(missing)}")
    check_params(raw["m"], raw["T"], raw["delta_opt"], where)
    return PlannerParams(m=int(raw["m"]), T=float(raw["T"]), delta_opt=float(raw["delta_opt"]))


@dataclass(frozen=True)
class ParamSet:
    """Either one θ shared by all drones or one θ per base task (drones pick by assignment)."""

    shared: PlannerParams | None = None
    per_task: dict[int, PlannerParams] | None = None

    def __post_init__(self) -> None:
        if (self.shared is None) == (self.per_task is None):
            raise ConfigError("parameter set: give exactly one of a shared set or per-task sets")

    def for_task(self, task: int, where: str = "parameter set") -> PlannerParams:
        """θ for a drone assigned to base task ``task``."""
        if self.shared is not None:
            return self.shared
        assert self.per_task is not None
        if task not in self.per_task:
            have = sorted(self.per_task)
            raise ConfigError(f"{where}: no parameters for base task {task} (has {have})")
        return self.per_task[task]

    def to_yaml_dict(self) -> dict[str, Any]:
        """The parameter-file mapping (see module docstring)."""
        if self.shared is not None:
            return {"params": self.shared.as_dict()}
        assert self.per_task is not None
        return {"per_task": {int(t): p.as_dict() for t, p in sorted(self.per_task.items())}}


def parse_param_set(raw: Any, where: str) -> ParamSet:
    """Validate a parameter-file mapping (already parsed from YAML)."""
    if not isinstance(raw, dict):
        raise ConfigError(f"{where}: expected a mapping with 'params' or 'per_task'")
    unknown = set(raw) - {"params", "per_task"}
    if unknown:
        names = sorted(map(str, unknown))
        raise ConfigError(f"{where}: unknown field(s) {names}; expected 'params' or 'per_task'")
    if ("params" in raw) == ("per_task" in raw):
        raise ConfigError(f"{where}: give exactly one of 'params' or 'per_task'")
    if "params" in raw:
        return ParamSet(shared=params_from_mapping(raw["params"], f"{where}: params"))
    tasks = raw["per_task"]
    if not isinstance(tasks, dict) or not tasks:
        raise ConfigError(f"{where}: per_task: expected a non-empty mapping task -> θ")
    per_task: dict[int, PlannerParams] = {}
    for key, value in tasks.items():
        if isinstance(key, bool) or not isinstance(key, int) or not 0 <= key < N_BASE_TASKS:
            last = N_BASE_TASKS - 1
            raise ConfigError(
                f"{where}: per_task: task keys must be integers 0..{last}, got {key!r}"
            )
        per_task[key] = params_from_mapping(value, f"{where}: per_task.{key}")
    return ParamSet(per_task=per_task)


def load_param_file(path: str | Path) -> ParamSet:
    """Read and validate a parameter file; every problem raises ConfigError naming the file."""
    path = Path(path)
    raw = read_yaml(path, "parameter")
    return parse_param_set(raw, str(path))


def write_param_file(path: str | Path, param_set: ParamSet, comment: str = "") -> None:
    """Write a parameter file that :func:`load_param_file` reads back identically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    header = "".join(f"# {line}\n" for line in comment.splitlines())
    path.write_text(header + yaml.safe_dump(param_set.to_yaml_dict(), sort_keys=False))
