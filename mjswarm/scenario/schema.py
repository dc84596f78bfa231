"""The scenario schema: typed options and Scenario, validation, YAML parsing and writing.

A scenario fixes who flies where (starts, goals), with which planner parameters θ and limits, and
how the episode is run (seed, timeout, protocol, recording). Files are loaded with
``yaml.safe_load`` and validated into frozen objects; every problem raises :class:`ConfigError`
with a one-line message naming the file, the field path and what was expected. See
``scenarios/README.md`` for the schema.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from mjswarm.atomica.compute import ComputeMode, resolve_profile
from mjswarm.atomica.params import (
    DEFAULT_BACKEND,
    DEFAULT_PARAMS,
    PLANNER_BACKENDS,
    ParamSet,
    PlannerLimits,
    PlannerParams,
    load_param_file,
    params_from_mapping,
)
from mjswarm.errors import ConfigError, read_yaml
from mjswarm.resources import data_dir, resolve
from mjswarm.scenario.checks import (
    check_keys,
    int_at_least,
    is_number,
    non_negative,
    positive,
    require,
    short,
)
from mjswarm.scenario.environment import EnvironmentOptions, parse_environment
from mjswarm.scenario.faults import Fault, check_fault_drones, parse_faults
from mjswarm.scenario.geometry import assign_base_tasks, check_points

SCENARIO_DIR: Path = data_dir("scenarios")  # the bundled scenarios (mjswarm.resources)
TIMEOUT_FACTOR: float = 3.0  # derived timeout = factor × longest straight-path time + constant
TIMEOUT_CONSTANT: float = 10.0  # s


class Protocol(StrEnum):
    """How drones commit plans (DESIGN §6)."""

    DECENTRALIZED = "decentralized"  # MADER-style check against plans published since the snapshot
    SEQUENTIAL = "sequential"  # one after another, each seeing all earlier commits


@dataclass(frozen=True)
class SimOptions:
    """How one episode is run; validated on construction (ConfigError naming the field)."""

    seed: int = 0  # RNG seed of the episode (start jitter, anything random)
    timeout: float | None = None  # s of sim time; None → derived from the scenario
    wall_limit: float = 600.0  # s of wall clock per mission
    motor_lag: bool = False  # first-order motor dynamics (τ ≈ 0.03 s)
    start_jitter: float = 0.0  # m, uniform random offset of starts in x and y, 0 = off
    protocol: Protocol = Protocol.DECENTRALIZED
    compute_scale: float = 1.0  # onboard speed relative to the profile: budget = δ_opt × this
    deterministic_iterations: int | None = None  # fixed CCP iterations, no clock (tests)
    planner: str = DEFAULT_BACKEND  # ATOMICA subproblem solver, one of PLANNER_BACKENDS
    compute: ComputeMode = ComputeMode.MODELLED  # how CCP iterations are charged (DESIGN §6.1)
    compute_profile: str | None = None  # profile name or file (None: the shipped default)
    workers: int = 1  # processes planning the replans of one instant (the same outcome for any)

    def __post_init__(self) -> None:
        d = self.deterministic_iterations
        checks = (
            ("seed", int_at_least(self.seed, 0), "an integer ≥ 0"),
            ("timeout", self.timeout is None or positive(self.timeout),
             "null or a finite number > 0 (s)"),
            ("wall_limit", positive(self.wall_limit), "a finite number > 0 (s)"),
            ("motor_lag", isinstance(self.motor_lag, bool), "true or false"),
            ("start_jitter", non_negative(self.start_jitter), "a finite number ≥ 0 (m)"),
            ("protocol", any(self.protocol == p.value for p in Protocol),
             " or ".join(p.value for p in Protocol)),
            ("compute_scale", positive(self.compute_scale), "a finite number > 0"),
            ("deterministic_iterations", d is None or int_at_least(d, 1),
             "null or an integer ≥ 1"),
            ("planner", self.planner in PLANNER_BACKENDS, " or ".join(PLANNER_BACKENDS)),
            ("compute", any(self.compute == c.value for c in ComputeMode),
             " or ".join(c.value for c in ComputeMode)),
            ("compute_profile", self.compute_profile is None
             or (isinstance(self.compute_profile, str) and bool(self.compute_profile.strip())),
             "null, a profile name or a file path"),
            ("workers", int_at_least(self.workers, 1), "an integer ≥ 1"),
        )  # fmt: skip
        for name, ok, expected in checks:
            require(ok, f"simulation.{name}", expected, getattr(self, name))
        object.__setattr__(self, "protocol", Protocol(self.protocol))
        object.__setattr__(self, "compute", ComputeMode(self.compute))
        for name in ("timeout", "wall_limit", "start_jitter", "compute_scale"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, float(value))


@dataclass(frozen=True)
class RecordingOptions:
    """Whether and where a Rerun recording of the mission is written."""

    enabled: bool = True
    path: str | None = None  # .rrd file; None → the mission's default under recordings/
    rate_hz: float = 100.0  # Hz, sampling rate of recorded states

    def __post_init__(self) -> None:
        p = self.path
        checks = (
            ("enabled", isinstance(self.enabled, bool), "true or false"),
            ("path", p is None or (isinstance(p, str) and p != ""), "null or a non-empty path"),
            ("rate_hz", positive(self.rate_hz), "a finite number > 0 (Hz)"),
        )
        for name, ok, expected in checks:
            require(ok, f"recording.{name}", expected, getattr(self, name))
        object.__setattr__(self, "rate_hz", float(self.rate_hz))


def _check_spacing(
    points: np.ndarray, min_dist: float, where: str, field_name: str, why: str
) -> None:
    """Raise ConfigError if two of ``points`` (N, 3) m are closer than ``min_dist`` m."""
    n = len(points)
    if n < 2:
        return
    dist = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=-1)
    dist[np.arange(n), np.arange(n)] = np.inf
    i, j = np.unravel_index(int(np.argmin(dist)), dist.shape)
    if dist[i, j] < min_dist:
        i, j = min(i, j), max(i, j)
        raise ConfigError(
            f"{where}: drones[{i}].{field_name} and drones[{j}].{field_name} are "
            f"{dist[i, j]:.3g} m apart; expected ≥ {min_dist:.3g} m ({why})"
        )


@dataclass(frozen=True, eq=False)
class Scenario:
    """A validated mission: who flies where, with which θ, limits and options.

    Arrays are read-only float64 copies. Construction checks shapes and spacing (starts pairwise and
    goals pairwise ≥ d_min, starts also with room for the start jitter).
    """

    name: str
    starts: np.ndarray  # (N, 3) m
    goals: np.ndarray  # (N, 3) m
    drone_params: tuple[PlannerParams | None, ...]  # per-drone θ overrides, len N
    param_set: ParamSet | None = None  # from `params` or `params_file`
    limits: PlannerLimits = field(default_factory=PlannerLimits)
    sim: SimOptions = field(default_factory=SimOptions)
    recording: RecordingOptions = field(default_factory=RecordingOptions)
    source: str | None = None  # file it was loaded from (names it in error messages)
    environment: EnvironmentOptions = field(default_factory=EnvironmentOptions)  # off by default
    faults: tuple[Fault, ...] = ()  # injected in flight (mjswarm.mission.faults); none by default

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"name: expected a non-empty string, got {short(self.name)}")
        starts = check_points(self.starts, "starts")
        goals = check_points(self.goals, "goals")
        if goals.shape != starts.shape:
            raise ValueError(f"goals: expected shape {starts.shape} like starts, got {goals.shape}")
        params = tuple(self.drone_params)
        if len(params) != len(starts):
            raise ValueError(f"drone_params: expected {len(starts)} entries, got {len(params)}")
        for k, p in enumerate(params):
            if p is not None and not isinstance(p, PlannerParams):
                raise ValueError(f"drone_params[{k}]: expected PlannerParams or None")
        for name, kind in (
            ("param_set", ParamSet),
            ("limits", PlannerLimits),
            ("sim", SimOptions),
            ("recording", RecordingOptions),
            ("environment", EnvironmentOptions),
        ):
            value = getattr(self, name)
            if not (isinstance(value, kind) or (name == "param_set" and value is None)):
                raise ValueError(f"{name}: expected {kind.__name__}, got {short(value)}")
        starts.setflags(write=False)
        goals.setflags(write=False)
        object.__setattr__(self, "starts", starts)
        object.__setattr__(self, "goals", goals)
        object.__setattr__(self, "drone_params", params)
        where = self.source or f"scenario {self.name}"
        d_min = self.limits.d_min
        _check_spacing(starts, d_min, where, "start", "d_min")
        _check_spacing(goals, d_min, where, "goal", "d_min")
        if self.sim.start_jitter > 0:
            # Worst case: two starts each move √2 · jitter towards each other in the ground plane.
            room = d_min + 2.0 * math.sqrt(2.0) * self.sim.start_jitter
            _check_spacing(starts, room, where, "start", "d_min + 2√2 × simulation.start_jitter")
        self._check_param_coverage(where)
        self._check_faults(where)
        sensing = self.environment.sensing
        if sensing is not None and self.sim.protocol == Protocol.SEQUENTIAL:
            if sensing.commit_delay > 0 or sensing.commit_drop > 0:
                raise ConfigError(
                    f"{where}: environment.sensing.commit_delay/commit_drop: expected 0 with "
                    "simulation.protocol sequential (it has no messages to delay or drop)"
                )

    def _check_faults(self, where: str) -> None:
        """Faults are Fault entries naming drones of this scenario, one per drone."""
        faults = tuple(self.faults)
        for k, f in enumerate(faults):
            if not isinstance(f, Fault) or not 0 <= f.drone < self.n_drones:
                raise ConfigError(f"{where}: faults[{k}]: expected a Fault of a drone 0..N-1")
        check_fault_drones(faults, where)
        object.__setattr__(self, "faults", faults)

    def _check_param_coverage(self, where: str) -> None:
        """A per-task set must cover the base task of every drone that has no own θ."""
        ps = self.param_set
        if ps is None or ps.per_task is None:
            return
        tasks = self.tasks()
        for k, (task, own) in enumerate(zip(tasks, self.drone_params, strict=True)):
            if own is None and int(task) not in ps.per_task:
                have = sorted(ps.per_task)
                raise ConfigError(
                    f"{where}: params_file: no parameters for base task {int(task)} of "
                    f"drones[{k}] (file has tasks {have})"
                )

    @property
    def n_drones(self) -> int:
        """Number of drones N."""
        return int(self.starts.shape[0])

    def timeout(self, params: Sequence[PlannerParams] = ()) -> float:
        """Sim-time limit (s): ``sim.timeout`` or 3 × (longest straight path / v) + 10 s.

        v is v_max, capped by what the slowest θ flown allows: every plan ends at rest within
        its horizon T, so a drone cruises at most at a_max·T/2 (it must be able to stop within
        T); when δ_opt ≥ T − h, each plan starts where the last one came to rest (stop and go),
        about a_max·T/8 on average. The limit leaves room for that, so such a θ is slow, not
        timed out.
        """
        if self.sim.timeout is not None:
            return float(self.sim.timeout)
        longest = float(np.max(np.linalg.norm(self.goals - self.starts, axis=1)))
        speed = self.limits.v_max
        for p in params:
            stop_and_go = p.delta_opt >= p.T - p.h - 1e-9
            speed = min(speed, self.limits.a_max * p.T / (8.0 if stop_and_go else 2.0))
        return TIMEOUT_FACTOR * longest / speed + TIMEOUT_CONSTANT

    def tasks(self) -> np.ndarray:
        """(N,) int: base task of each drone from its straight-path crossings (DESIGN §7)."""
        return assign_base_tasks(self.starts, self.goals)

    def resolve_params(
        self, override: ParamSet | PlannerParams | None = None
    ) -> list[PlannerParams]:
        """θ per drone (len N).

        Precedence: ``override`` (e.g. the CLI's ``--params``) > per-drone params > the file's
        ``params``/``params_file`` > DEFAULT_PARAMS. A per-task set gives each drone its base
        task's θ; a missing task raises ConfigError.
        """
        if isinstance(override, PlannerParams):
            return [override] * self.n_drones
        if override is not None and not isinstance(override, ParamSet):
            raise ValueError(
                f"override: expected ParamSet, PlannerParams or None, got {override!r}"
            )
        tasks = self.tasks()
        out: list[PlannerParams] = []
        for k in range(self.n_drones):
            task = int(tasks[k])
            if override is not None:
                out.append(override.for_task(task, where=f"override for drones[{k}]"))
            elif self.drone_params[k] is not None:
                out.append(self.drone_params[k])  # type: ignore[arg-type]
            elif self.param_set is not None:
                out.append(self.param_set.for_task(task, where=f"{self.name}: drones[{k}]"))
            else:
                out.append(DEFAULT_PARAMS)
        return out

    def with_options(self, **changes: Any) -> Scenario:
        """Copy with simulation options replaced (``seed=3``, ``timeout=20.0``, ...); validated."""
        names = {f.name for f in dataclasses.fields(SimOptions)}
        unknown = sorted(set(changes) - names)
        if unknown:
            raise ValueError(
                f"{unknown[0]}: not a simulation option; expected one of {sorted(names)}"
            )
        return dataclasses.replace(self, sim=dataclasses.replace(self.sim, **changes))

    def with_environment(self, environment: EnvironmentOptions) -> Scenario:
        """Copy with the ``environment:`` block replaced (an empty one turns every effect off)."""
        return dataclasses.replace(self, environment=environment)

    def with_faults(self, faults: Sequence[Fault]) -> Scenario:
        """Copy with the ``faults:`` block replaced (empty: no fault); validated."""
        return dataclasses.replace(self, faults=tuple(faults))

    def initial_positions(self) -> np.ndarray:
        """(N, 3) m: starts offset by the seeded start jitter (uniform in x, y), or the starts."""
        if self.sim.start_jitter == 0:
            return self.starts.copy()
        rng = np.random.default_rng(self.sim.seed)
        offset = rng.uniform(-self.sim.start_jitter, self.sim.start_jitter, (self.n_drones, 2))
        out = self.starts.copy()
        out[:, :2] += offset
        return out

    def to_yaml_dict(self) -> dict[str, Any]:
        """The mapping of a scenario file that :func:`parse_scenario` reads back identically."""
        drones: list[dict[str, Any]] = []
        for k in range(self.n_drones):
            entry: dict[str, Any] = {
                "start": [float(x) for x in self.starts[k]],
                "goal": [float(x) for x in self.goals[k]],
            }
            if self.drone_params[k] is not None:
                entry["params"] = self.drone_params[k].as_dict()  # type: ignore[union-attr]
            drones.append(entry)
        out: dict[str, Any] = {"name": self.name, "drones": drones}
        if self.param_set is not None:
            if self.param_set.shared is None:
                raise ValueError("param_set: a per-task set cannot be written inline; use a file")
            out["params"] = self.param_set.shared.as_dict()
        if self.limits != PlannerLimits():
            out["limits"] = dataclasses.asdict(self.limits)
        sim = {
            f.name: getattr(self.sim, f.name)
            for f in dataclasses.fields(SimOptions)
            if getattr(self.sim, f.name) != f.default
        }
        if "protocol" in sim:
            sim["protocol"] = self.sim.protocol.value
        if "compute" in sim:
            sim["compute"] = self.sim.compute.value
        if sim:
            out["simulation"] = sim
        if self.recording != RecordingOptions():
            out["recording"] = dataclasses.asdict(self.recording)
        if self.environment.enabled:
            out["environment"] = self.environment.to_dict()
        if self.faults:
            out["faults"] = [f.to_dict() for f in self.faults]
        return out


# ---------------------------------------------------------------------------------------------
# Parsing


def _point(raw: Any, where: str) -> list[float]:
    ok = isinstance(raw, list) and len(raw) == 3
    require(ok, where, "a list of 3 numbers [x, y, z] (m)", raw)
    for k, x in enumerate(raw):
        require(is_number(x) and math.isfinite(x), f"{where}[{k}]", "a finite number (m)", x)
    return [float(x) for x in raw]


def _options(raw: Any, where: str, kind: type, prefix: str) -> Any:
    """Build SimOptions/RecordingOptions from a mapping; errors name ``where`` and the field."""
    if raw is None:
        return kind()
    names = [f.name for f in dataclasses.fields(kind)]
    check_keys(raw, f"{where}: {prefix}", names)
    try:
        return kind(**raw)
    except ConfigError as err:
        raise ConfigError(f"{where}: {err}") from None


def _profile_spec(spec: str, base_dir: Path | None, where: str) -> str:
    """A compute-profile name, or its file relative to the scenario file; checked now."""
    if "/" in spec or spec.endswith((".yaml", ".yml")):
        path = Path(spec)
        spec = str(path if path.is_absolute() else (base_dir or Path.cwd()) / path)
    try:
        resolve_profile(spec)
    except ConfigError as err:
        raise ConfigError(f"{where}: simulation.compute_profile: {err}") from None
    return spec


def parse_scenario(raw: object, where: str, base_dir: Path | None = None) -> Scenario:
    """Validate a parsed scenario mapping.

    Args:
        raw: the object ``yaml.safe_load`` returned.
        where: the source named in error messages (the file path); its stem is the default name.
        base_dir: directory that ``params_file`` is relative to (default: the current directory).

    Raises:
        ConfigError: naming ``where``, the field path and what was expected.
    """
    top = ["name", "drones", "params", "params_file", "limits", "simulation", "recording",
           "environment", "faults"]  # fmt: skip
    check_keys(raw, where, top, required=["drones"])
    assert isinstance(raw, dict)
    name = raw.get("name", Path(where).stem or "scenario")
    require(isinstance(name, str) and name != "", f"{where}: name", "a non-empty string", name)

    drones = raw["drones"]
    ok = isinstance(drones, list) and len(drones) >= 1
    require(ok, f"{where}: drones", "a list of at least 1 drone", drones)
    starts, goals, own = [], [], []
    for k, drone in enumerate(drones):
        at = f"{where}: drones[{k}]"
        check_keys(drone, at, ["start", "goal", "params"], required=["start", "goal"])
        starts.append(_point(drone["start"], f"{at}.start"))
        goals.append(_point(drone["goal"], f"{at}.goal"))
        own.append(
            params_from_mapping(drone["params"], f"{at}.params") if "params" in drone else None
        )

    if "params" in raw and "params_file" in raw:
        raise ConfigError(f"{where}: give at most one of 'params' and 'params_file'")
    param_set: ParamSet | None = None
    if "params" in raw:
        param_set = ParamSet(shared=params_from_mapping(raw["params"], f"{where}: params"))
    elif "params_file" in raw:
        pf = raw["params_file"]
        ok = isinstance(pf, str) and pf != ""
        require(ok, f"{where}: params_file", "a path relative to the scenario file", pf)
        path = (base_dir or Path.cwd()) / pf
        try:
            param_set = load_param_file(path)
        except ConfigError as err:
            raise ConfigError(f"{where}: params_file: {err}") from None

    limits = PlannerLimits()
    if raw.get("limits") is not None:
        names = [f.name for f in dataclasses.fields(PlannerLimits)]
        check_keys(raw["limits"], f"{where}: limits", names)
        for key, value in raw["limits"].items():
            ok = is_number(value) and math.isfinite(value) and value > 0
            require(ok, f"{where}: limits.{key}", "a finite number > 0", value)
        limits = PlannerLimits(**{k: float(v) for k, v in raw["limits"].items()})

    sim = _options(raw.get("simulation"), where, SimOptions, "simulation")
    if sim.compute_profile is not None:
        sim = dataclasses.replace(
            sim, compute_profile=_profile_spec(sim.compute_profile, base_dir, where)
        )
    recording = _options(raw.get("recording"), where, RecordingOptions, "recording")
    environment = parse_environment(raw.get("environment"), where)
    faults = parse_faults(raw.get("faults"), where, len(starts))
    return Scenario(
        name=name,
        starts=np.array(starts),
        goals=np.array(goals),
        drone_params=tuple(own),
        param_set=param_set,
        limits=limits,
        sim=sim,
        recording=recording,
        source=where,
        environment=environment,
        faults=faults,
    )


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file; every problem raises ConfigError naming the file.

    ``path`` may name a bundled scenario (``task3``; ``python -m mjswarm.scenario list``).
    """
    path = resolve(path, "scenarios", what="scenario file")
    raw = read_yaml(path, "scenario")
    return parse_scenario(raw, str(path), base_dir=path.parent)


def write_scenario(path: str | Path, scenario: Scenario, comment: str = "") -> None:
    """Write a scenario file that :func:`load_scenario` reads back identically (exact floats)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = scenario.to_yaml_dict()
    drones = data.pop("drones")
    lines = [f"# {line}" for line in comment.splitlines()]
    lines.append(yaml.safe_dump({"name": data.pop("name")}, sort_keys=False).strip())
    lines.append("drones:")
    for d in drones:
        lines.append(f"  - start: [{', '.join(repr(x) for x in d['start'])}]")
        lines.append(f"    goal: [{', '.join(repr(x) for x in d['goal'])}]")
        if "params" in d:
            flow = yaml.safe_dump(d["params"], default_flow_style=True, sort_keys=False)
            lines.append(f"    params: {flow.strip()}")
    text = "\n".join(lines) + "\n"
    if data:
        text += yaml.safe_dump(data, sort_keys=False)
    path.write_text(text)
