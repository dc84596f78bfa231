"""Scenarios: the YAML schema, validation, random circle scenarios and base-task assignment.

A scenario fixes who flies where (starts, goals), with which planner parameters θ and limits, and
how the episode is run (seed, timeout, protocol, recording). Files are loaded with
``yaml.safe_load`` and validated into frozen objects; every problem raises :class:`ConfigError`
with a one-line message naming the file, the field path and what was expected. See
``scenarios/README.md`` for the schema.

Base-task assignment (DESIGN §7, paper §5.2): a drone's task is set by how many other straight
start→goal paths cross its own, projected on the ground plane (x, y). Two paths *cross* when their
closed ground-plane segments come within :data:`CROSSING_TOL` of each other. So a colinear overlap
counts (e.g. a swap), and so does a touch at an endpoint: a path that ends on another path, starts
on it, or shares an endpoint with it (one drone's goal is another's start) is an interaction the
two drones must resolve, and counting it errs on the side of the more careful parameter set. A
drone with start == goal in the ground plane is a point that crosses every path through it.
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

from mjswarm.cli import OneLineParser, bad_input, check_outputs
from mjswarm.compute import ComputeMode, resolve_profile
from mjswarm.errors import ConfigError, read_yaml
from mjswarm.params import (
    DEFAULT_BACKEND,
    DEFAULT_PARAMS,
    N_BASE_TASKS,
    PLANNER_BACKENDS,
    ParamSet,
    PlannerLimits,
    PlannerParams,
    load_param_file,
    params_from_mapping,
)

SCENARIO_DIR: Path = Path(__file__).resolve().parents[1] / "scenarios"  # repo-root/scenarios
CROSSING_TOL: float = 1e-6  # m, ground-plane distance at which two paths count as touching
ANTIPARALLEL_DEG: float = 150.0  # deg, angle above which a single crossing is head-on (task 2)
TIMEOUT_FACTOR: float = 3.0  # derived timeout = factor × longest straight-path time + constant
TIMEOUT_CONSTANT: float = 10.0  # s


class Protocol(StrEnum):
    """How drones commit plans (DESIGN §6)."""

    DECENTRALIZED = "decentralized"  # MADER-style check against plans published since the snapshot
    SEQUENTIAL = "sequential"  # one after another, each seeing all earlier commits


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _positive(value: Any) -> bool:
    return _is_number(value) and math.isfinite(value) and value > 0


def _non_negative(value: Any) -> bool:
    return _is_number(value) and math.isfinite(value) and value >= 0


def _int_at_least(value: Any, lo: int) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= lo


def _short(value: Any, limit: int = 60) -> str:
    """One-line repr of a value for error messages."""
    text = repr(value).replace("\n", " ")
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _require(ok: bool, where: str, expected: str, value: Any) -> None:
    if not ok:
        raise ConfigError(f"{where}: expected {expected}, got {_short(value)}")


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

    def __post_init__(self) -> None:
        d = self.deterministic_iterations
        checks = (
            ("seed", _int_at_least(self.seed, 0), "an integer ≥ 0"),
            ("timeout", self.timeout is None or _positive(self.timeout),
             "null or a finite number > 0 (s)"),
            ("wall_limit", _positive(self.wall_limit), "a finite number > 0 (s)"),
            ("motor_lag", isinstance(self.motor_lag, bool), "true or false"),
            ("start_jitter", _non_negative(self.start_jitter), "a finite number ≥ 0 (m)"),
            ("protocol", any(self.protocol == p.value for p in Protocol),
             " or ".join(p.value for p in Protocol)),
            ("compute_scale", _positive(self.compute_scale), "a finite number > 0"),
            ("deterministic_iterations", d is None or _int_at_least(d, 1),
             "null or an integer ≥ 1"),
            ("planner", self.planner in PLANNER_BACKENDS, " or ".join(PLANNER_BACKENDS)),
            ("compute", any(self.compute == c.value for c in ComputeMode),
             " or ".join(c.value for c in ComputeMode)),
            ("compute_profile", self.compute_profile is None
             or (isinstance(self.compute_profile, str) and bool(self.compute_profile.strip())),
             "null, a profile name or a file path"),
        )  # fmt: skip
        for name, ok, expected in checks:
            _require(ok, f"simulation.{name}", expected, getattr(self, name))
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
            ("rate_hz", _positive(self.rate_hz), "a finite number > 0 (Hz)"),
        )
        for name, ok, expected in checks:
            _require(ok, f"recording.{name}", expected, getattr(self, name))
        object.__setattr__(self, "rate_hz", float(self.rate_hz))


def _as_points(value: Any, name: str) -> np.ndarray:
    """Validate an (N, 3) array of finite coordinates; ValueError naming ``name``."""
    arr = np.array(value, dtype=float, copy=True)
    if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] < 1:
        raise ValueError(f"{name}: expected an (N, 3) array with N ≥ 1, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected finite coordinates")
    return arr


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

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"name: expected a non-empty string, got {_short(self.name)}")
        starts = _as_points(self.starts, "starts")
        goals = _as_points(self.goals, "goals")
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
        ):
            value = getattr(self, name)
            if not (isinstance(value, kind) or (name == "param_set" and value is None)):
                raise ValueError(f"{name}: expected {kind.__name__}, got {_short(value)}")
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

    def timeout(self, horizon: float | None = None) -> float:
        """Sim-time limit (s): ``sim.timeout`` or 3 × (longest straight path / v) + 10 s.

        v is v_max, or, for a planning horizon T (s, the shortest flown), min(v_max, a_max·T/2):
        every plan ends at rest within its horizon, so a short horizon caps the cruise speed
        (a drone must be able to stop within T) and the limit must leave room for it.
        """
        if self.sim.timeout is not None:
            return float(self.sim.timeout)
        longest = float(np.max(np.linalg.norm(self.goals - self.starts, axis=1)))
        speed = self.limits.v_max
        if horizon is not None:
            speed = min(speed, 0.5 * self.limits.a_max * float(horizon))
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
        return out


# ---------------------------------------------------------------------------------------------
# Parsing


def _check_keys(raw: Any, where: str, allowed: Sequence[str], required: Sequence[str] = ()) -> None:
    if not isinstance(raw, dict):
        raise ConfigError(f"{where}: expected a mapping, got {_short(raw)}")
    unknown = sorted(str(k) for k in raw if k not in allowed)
    if unknown:
        raise ConfigError(f"{where}: unknown field(s) {unknown}; expected some of {list(allowed)}")
    missing = [k for k in required if k not in raw]
    if missing:
        raise ConfigError(f"{where}: missing field(s) {missing}")


def _point(raw: Any, where: str) -> list[float]:
    ok = isinstance(raw, list) and len(raw) == 3
    _require(ok, where, "a list of 3 numbers [x, y, z] (m)", raw)
    for k, x in enumerate(raw):
        _require(_is_number(x) and math.isfinite(x), f"{where}[{k}]", "a finite number (m)", x)
    return [float(x) for x in raw]


def _options(raw: Any, where: str, kind: type, prefix: str) -> Any:
    """Build SimOptions/RecordingOptions from a mapping; errors name ``where`` and the field."""
    if raw is None:
        return kind()
    names = [f.name for f in dataclasses.fields(kind)]
    _check_keys(raw, f"{where}: {prefix}", names)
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
    top = ["name", "drones", "params", "params_file", "limits", "simulation", "recording"]
    _check_keys(raw, where, top, required=["drones"])
    assert isinstance(raw, dict)
    name = raw.get("name", Path(where).stem or "scenario")
    _require(isinstance(name, str) and name != "", f"{where}: name", "a non-empty string", name)

    drones = raw["drones"]
    ok = isinstance(drones, list) and len(drones) >= 1
    _require(ok, f"{where}: drones", "a list of at least 1 drone", drones)
    starts, goals, own = [], [], []
    for k, drone in enumerate(drones):
        at = f"{where}: drones[{k}]"
        _check_keys(drone, at, ["start", "goal", "params"], required=["start", "goal"])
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
        _require(ok, f"{where}: params_file", "a path relative to the scenario file", pf)
        path = (base_dir or Path.cwd()) / pf
        try:
            param_set = load_param_file(path)
        except ConfigError as err:
            raise ConfigError(f"{where}: params_file: {err}") from None

    limits = PlannerLimits()
    if raw.get("limits") is not None:
        names = [f.name for f in dataclasses.fields(PlannerLimits)]
        _check_keys(raw["limits"], f"{where}: limits", names)
        for key, value in raw["limits"].items():
            ok = _is_number(value) and math.isfinite(value) and value > 0
            _require(ok, f"{where}: limits.{key}", "a finite number > 0", value)
        limits = PlannerLimits(**{k: float(v) for k, v in raw["limits"].items()})

    sim = _options(raw.get("simulation"), where, SimOptions, "simulation")
    if sim.compute_profile is not None:
        sim = dataclasses.replace(
            sim, compute_profile=_profile_spec(sim.compute_profile, base_dir, where)
        )
    recording = _options(raw.get("recording"), where, RecordingOptions, "recording")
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
    )


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file; every problem raises ConfigError naming the file."""
    path = Path(path)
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


def base_task_path(task: int) -> Path:
    """Path of ``scenarios/task{task}.yaml`` in the repository."""
    if isinstance(task, bool) or not isinstance(task, int | np.integer) or not 0 <= task < 6:
        raise ValueError(f"task: expected an integer 0..{N_BASE_TASKS - 1}, got {task!r}")
    return SCENARIO_DIR / f"task{int(task)}.yaml"


def base_task(task: int) -> Scenario:
    """The base task ``task`` (0..5) of DESIGN §7, loaded from its scenario file."""
    return load_scenario(base_task_path(task))


# ---------------------------------------------------------------------------------------------
# Random circle scenarios


def circle_scenario(
    n_drones: int,
    radius: float = 10.0,
    seed: int = 0,
    altitude: float = 1.5,
    limits: PlannerLimits = PlannerLimits(),  # noqa: B008 — frozen, so a shared default is safe
    margin: float = 0.5,
) -> Scenario:
    """The paper's test set: starts and goals drawn uniformly on a circle (paper §5.1).

    Starts are drawn one after another uniformly in angle, rejecting any closer than
    d_min + margin (chord distance) to an earlier start; goals likewise among goals, and each goal
    also at least d_min + margin from its own drone's start. Reproducible from ``seed``
    (``numpy.random.default_rng``), which is also the scenario's simulation seed.

    Args:
        n_drones: number of drones N ≥ 1.
        radius: circle radius (m).
        seed: RNG seed ≥ 0.
        altitude: z of every start and goal (m).
        limits: planner limits (d_min sets the spacing).
        margin: extra spacing beyond d_min (m).

    Raises:
        ValueError: naming the argument, also when N drones cannot be spaced on the circle.
    """
    if isinstance(n_drones, bool) or not isinstance(n_drones, int) or n_drones < 1:
        raise ValueError(f"n_drones: expected an integer ≥ 1, got {n_drones!r}")
    for name, value in (("radius", radius), ("altitude", altitude), ("margin", margin)):
        if not _is_number(value) or not math.isfinite(value):
            raise ValueError(f"{name}: expected a finite number, got {value!r}")
    if radius <= 0:
        raise ValueError(f"radius: expected > 0 m, got {radius!r}")
    if margin < 0:
        raise ValueError(f"margin: expected ≥ 0 m, got {margin!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed: expected an integer ≥ 0, got {seed!r}")
    spacing = limits.d_min + margin
    if spacing >= 2 * radius and n_drones > 1:
        raise ValueError(f"radius: {radius} m is too small for spacing {spacing:g} m")
    # Chord ≥ spacing ⇔ angular gap ≥ 2 asin(spacing / 2r); at most ⌊2π / gap⌋ points fit.
    gap = 2 * math.asin(min(1.0, spacing / (2 * radius)))
    capacity = math.floor(2 * math.pi / gap + 1e-9)
    # Random sequential placement jams well below the packing capacity; demand some slack.
    if n_drones > capacity // 2:
        raise ValueError(
            f"n_drones: {n_drones} drones do not fit on a circle of radius {radius:g} m at "
            f"spacing {spacing:g} m (at most {capacity // 2})"
        )
    rng = np.random.default_rng(seed)

    def chord(a: float, b: float) -> float:
        return 2 * radius * abs(math.sin((a - b) / 2))

    def draw(avoid_own: list[float] | None) -> list[float]:
        angles: list[float] = []
        attempts = 0
        while len(angles) < n_drones:
            attempts += 1
            if attempts > 100_000:
                raise ValueError(f"n_drones: could not place {n_drones} drones (seed {seed})")
            a = float(rng.uniform(0.0, 2 * math.pi))
            if any(chord(a, b) < spacing for b in angles):
                continue
            if avoid_own is not None and chord(a, avoid_own[len(angles)]) < spacing:
                continue
            angles.append(a)
        return angles

    start_angles = draw(None)
    goal_angles = draw(start_angles)

    def points(angles: list[float]) -> np.ndarray:
        a = np.array(angles)
        return np.stack([radius * np.cos(a), radius * np.sin(a), np.full_like(a, altitude)], 1)

    return Scenario(
        name=f"circle{n_drones}-r{radius:g}-s{seed}",
        starts=points(start_angles),
        goals=points(goal_angles),
        drone_params=(None,) * n_drones,
        limits=limits,
        sim=SimOptions(seed=seed),
    )


# ---------------------------------------------------------------------------------------------
# Path crossings and base tasks


def _cross2(u: np.ndarray, v: np.ndarray) -> float:
    return float(u[0] * v[1] - u[1] * v[0])


def _point_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[float, np.ndarray]:
    """Distance (m) from 2-D point p to segment ab and the closest point of ab."""
    r = b - a
    rr = float(r @ r)
    t = 0.0 if rr == 0 else min(1.0, max(0.0, float((p - a) @ r) / rr))
    q = a + t * r
    return float(np.linalg.norm(p - q)), q


def _segment_crossing(
    a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray, tol: float
) -> np.ndarray | None:
    """Where closed 2-D segments ab and cd meet (within ``tol`` m), or None.

    Orientation tests use signed distances to the other segment's line, so a value within ``tol``
    counts as zero (colinear / touching) instead of taking a random sign from rounding. Returns the
    crossing point for a proper crossing, the midpoint of the overlap for colinear segments and the
    touching point otherwise.
    """
    r, s = b - a, d - c
    la, lc = float(np.linalg.norm(r)), float(np.linalg.norm(s))
    if la <= tol or lc <= tol:  # at least one degenerate (point) path
        p, seg = (a, (c, d)) if la <= tol else (c, (a, b))
        dist, q = _point_segment(p, *seg)
        return (p + q) / 2 if dist <= tol else None
    d1, d2 = _cross2(r, c - a) / la, _cross2(r, d - a) / la  # c, d relative to line ab
    d3, d4 = _cross2(s, a - c) / lc, _cross2(s, b - c) / lc  # a, b relative to line cd
    if abs(d1) <= tol and abs(d2) <= tol:  # colinear: overlap of the projections on ab
        u = r / la
        tc, td = float((c - a) @ u), float((d - a) @ u)
        lo, hi = max(0.0, min(tc, td)), min(la, max(tc, td))
        if lo > hi + tol:
            return None
        return a + u * (lo + hi) / 2
    if (d1 > tol and d2 < -tol or d1 < -tol and d2 > tol) and (
        d3 > tol and d4 < -tol or d3 < -tol and d4 > tol
    ):
        return a + r * (_cross2(c - a, s) / _cross2(r, s))
    best: tuple[float, np.ndarray] | None = None
    for p, seg in ((a, (c, d)), (b, (c, d)), (c, (a, b)), (d, (a, b))):
        dist, q = _point_segment(p, *seg)
        if dist <= tol and (best is None or dist < best[0]):
            best = (dist, (p + q) / 2)
    return None if best is None else best[1]


def _check_paths(starts: Any, goals: Any) -> tuple[np.ndarray, np.ndarray]:
    s = _as_points(starts, "starts")
    g = _as_points(goals, "goals")
    if s.shape != g.shape:
        raise ValueError(f"goals: expected shape {s.shape} like starts, got {g.shape}")
    return s, g


def _z_at(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Altitude (m) of 3-D path a→b where its ground projection is closest to 2-D point p."""
    r = b[:2] - a[:2]
    rr = float(r @ r)
    t = 0.0 if rr == 0 else min(1.0, max(0.0, float((p - a[:2]) @ r) / rr))
    return float(a[2] + t * (b[2] - a[2]))


def path_crossings(starts: np.ndarray, goals: np.ndarray) -> list[tuple[int, int, np.ndarray]]:
    """Pairs of drones whose straight start→goal paths cross in the ground plane.

    Args:
        starts: (N, 3) m.
        goals: (N, 3) m.

    Returns:
        ``(i, j, point)`` for every crossing pair i < j, with ``point`` (3,) m: the crossing in x, y
        (midpoint of the overlap for colinear paths, the contact for touching ones) and z the mean
        of both paths' altitudes there. Touching and colinear overlap count (module docstring).
    """
    s, g = _check_paths(starts, goals)
    out: list[tuple[int, int, np.ndarray]] = []
    n = len(s)
    for i in range(n):
        for j in range(i + 1, n):
            p = _segment_crossing(s[i, :2], g[i, :2], s[j, :2], g[j, :2], CROSSING_TOL)
            if p is not None:
                z = (_z_at(p, s[i], g[i]) + _z_at(p, s[j], g[j])) / 2
                out.append((i, j, np.array([p[0], p[1], z])))
    return out


def crossing_counts(starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """(N,) int: how many other paths cross each drone's path (``starts``, ``goals`` (N, 3) m)."""
    s, _ = _check_paths(starts, goals)
    counts = np.zeros(len(s), dtype=int)
    for i, j, _p in path_crossings(starts, goals):
        counts[i] += 1
        counts[j] += 1
    return counts


def assign_base_tasks(starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """(N,) int base task per drone (DESIGN §7); ``starts``, ``goals`` (N, 3) m.

    0 crossings → 0; 1 → 2 if the two ground-plane directions are more than 150° apart (head-on,
    a degenerate point path is never head-on), else 1; 2 → 3; 3 → 4; 4 or more → 5.
    """
    s, g = _check_paths(starts, goals)
    crossings = path_crossings(s, g)
    partners: list[list[int]] = [[] for _ in range(len(s))]
    for i, j, _p in crossings:
        partners[i].append(j)
        partners[j].append(i)
    cos_limit = math.cos(math.radians(ANTIPARALLEL_DEG))
    tasks = np.zeros(len(s), dtype=int)
    for i, others in enumerate(partners):
        k = len(others)
        if k == 0:
            tasks[i] = 0
        elif k == 1:
            u, v = (g[i] - s[i])[:2], (g[others[0]] - s[others[0]])[:2]
            nu, nv = float(np.linalg.norm(u)), float(np.linalg.norm(v))
            head_on = nu > CROSSING_TOL and nv > CROSSING_TOL and (u @ v) / (nu * nv) < cos_limit
            tasks[i] = 2 if head_on else 1
        else:
            tasks[i] = min(k + 1, N_BASE_TASKS - 1)
    return tasks


# ---------------------------------------------------------------------------------------------
# Command line: write random circle scenarios, inspect a scenario's crossings and tasks


def _describe(sc: Scenario) -> str:
    tasks, counts = sc.tasks(), crossing_counts(sc.starts, sc.goals)
    lines = [f"{sc.name}: {sc.n_drones} drone(s), timeout {sc.timeout():.1f} s"]
    for k in range(sc.n_drones):
        s, g = sc.starts[k], sc.goals[k]
        lines.append(
            f"  drone {k}: ({s[0]:.2f}, {s[1]:.2f}, {s[2]:.2f}) -> ({g[0]:.2f}, {g[1]:.2f}, "
            f"{g[2]:.2f})  crossings {counts[k]}  task {tasks[k]}"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m mjswarm.scenario``: ``check FILE...`` or ``circle N [--radius R] [--seed S]``."""
    prog = "python -m mjswarm.scenario"
    parser = OneLineParser(prog=prog, description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    check = sub.add_parser("check", help="validate scenario files, print crossings and tasks")
    check.add_argument("files", nargs="+", type=Path)
    circle = sub.add_parser("circle", help="write or print a random circle scenario")
    circle.add_argument("n", type=int, help="number of drones")
    circle.add_argument("--radius", type=float, default=10.0, help="m (default 10)")
    circle.add_argument("--seed", type=int, default=0)
    circle.add_argument("--altitude", type=float, default=1.5, help="m (default 1.5)")
    circle.add_argument("-o", "--output", type=Path, help="scenario file to write")
    args = parser.parse_args(argv)
    try:
        if args.command == "check":
            for f in args.files:
                print(_describe(load_scenario(f)))
            return 0
        check_outputs([("--output", args.output)])
        sc = circle_scenario(args.n, args.radius, args.seed, args.altitude)
        if args.output is None:
            print(_describe(sc))
        else:
            comment = (
                f"Random circle scenario: python -m mjswarm.scenario circle {args.n} "
                f"--radius {args.radius:g} --seed {args.seed} --altitude {args.altitude:g}"
            )
            write_scenario(args.output, sc, comment=comment)
            print(f"wrote {args.output}")
        return 0
    except ValueError as err:  # ConfigError included
        return bad_input(prog, str(err))


if __name__ == "__main__":
    raise SystemExit(main())
