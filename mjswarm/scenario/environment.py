"""The optional ``environment:`` block of a scenario: which disturbances act, with which numbers.

Every effect is off unless its key is given; ``key: {}`` (or ``key: true``) turns it on with the
vehicle's published coefficients (``models/cf2_aero.yaml``), and any field overrides one of them.
A field left ``null`` means "the vehicle's value" (resolved by :mod:`mjswarm.flight.disturbances`),
so the numbers live in one place. With no block at all the physics is exactly the undisturbed one.
The physics of each effect is in :mod:`mjswarm.flight.disturbances`; ``scenarios/README.md`` has
the block.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mjswarm.errors import ConfigError, read_yaml
from mjswarm.resources import resolve
from mjswarm.scenario.checks import check_keys, int_at_least, is_number, require

# Field kinds: (test, what is expected). A vector kind takes a list of 3 numbers.
_KINDS: dict[str, tuple[Any, str]] = {
    "vec": (lambda x: is_number(x) and math.isfinite(x), "a list of 3 finite numbers"),
    "vec+": (lambda x: is_number(x) and math.isfinite(x) and x >= 0, "a list of 3 numbers ≥ 0"),
    "vec++": (lambda x: is_number(x) and math.isfinite(x) and x > 0, "a list of 3 numbers > 0"),
    "pos": (lambda x: is_number(x) and math.isfinite(x) and x > 0, "a finite number > 0"),
    "nonneg": (lambda x: is_number(x) and math.isfinite(x) and x >= 0, "a finite number ≥ 0"),
    "prob": (lambda x: is_number(x) and 0 <= x < 1, "a probability in [0, 1)"),
    "seed": (lambda x: int_at_least(x, 0), "null or an integer ≥ 0"),
}


def _field(kind: str, unit: str, default: Any = None) -> Any:
    return dataclasses.field(default=default, metadata={"kind": kind, "unit": unit})


def _validate(obj: Any, prefix: str) -> None:
    """Check and normalise every field of an options dataclass (vectors → float tuples)."""
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if value is None:
            continue
        kind, unit = f.metadata["kind"], f.metadata["unit"]
        test, expected = _KINDS[kind]
        where = f"{prefix}.{f.name}"
        suffix = f" ({unit})" if unit else ""
        if kind.startswith("vec"):
            ok = isinstance(value, list | tuple) and len(value) == 3 and all(map(test, value))
            require(ok, where, expected + suffix, value)
            object.__setattr__(obj, f.name, tuple(float(x) for x in value))
        else:
            require(test(value), where, expected + suffix, value)
            if kind != "seed":
                object.__setattr__(obj, f.name, float(value))


@dataclass(frozen=True)
class DownwashOptions:
    """Force on a drone in the wake of a drone above it (gym-pybullet-drones / DSL model)."""

    coefficients: tuple[float, float, float] | None = _field("vec", "c1 N, c2 1, c3 m")
    prop_radius: float | None = _field("pos", "m")
    horizontal_range: float | None = _field("pos", "m, wakes farther away are ignored")

    def __post_init__(self) -> None:
        _validate(self, "environment.downwash")


@dataclass(frozen=True)
class WindOptions:
    """Spatially uniform wind: a steady vector plus Dryden turbulence (MIL-F-8785C)."""

    mean: tuple[float, float, float] = _field("vec", "m/s, world frame", (0.0, 0.0, 0.0))
    sigma: tuple[float, float, float] = _field("vec+", "m/s, gust std u, v, w", (0.0, 0.0, 0.0))
    length: tuple[float, float, float] | None = _field("vec++", "m, Dryden scale lengths u, v, w")
    altitude: float = _field("pos", "m, sets the default scale lengths", 1.5)
    airspeed: float | None = _field("pos", "m/s, V of the Dryden filters")
    seed: int | None = _field("seed", "", None)

    def __post_init__(self) -> None:
        _validate(self, "environment.wind")


@dataclass(frozen=True)
class DragOptions:
    """Rotor drag (linear in air-relative velocity × rotor speed) and body (parasitic) drag."""

    rotor: tuple[float, float, float] | None = _field("vec+", "kg/rad, body x, y, z")
    body: tuple[float, float, float] | None = _field("vec+", "N/(m/s)², body x, y, z")

    def __post_init__(self) -> None:
        _validate(self, "environment.drag")


@dataclass(frozen=True)
class GroundEffectOptions:
    """Extra rotor thrust near the floor (per rotor, from its height)."""

    coefficient: float | None = _field("nonneg", "")
    max_gain: float | None = _field("nonneg", "fraction of rotor thrust")

    def __post_init__(self) -> None:
        _validate(self, "environment.ground_effect")


@dataclass(frozen=True)
class SensingOptions:
    """What the controller and the planner see: noisy, late states; late or lost commits."""

    position_noise: float = _field("nonneg", "m, std per axis", 0.0)
    velocity_noise: float = _field("nonneg", "m/s, std per axis", 0.0)
    latency: float = _field("nonneg", "s, age of the state the controller sees", 0.0)
    commit_delay: float = _field("nonneg", "s, until another drone's commit is seen", 0.0)
    commit_drop: float = _field("prob", "chance that a drone misses a published commit", 0.0)
    seed: int | None = _field("seed", "", None)

    def __post_init__(self) -> None:
        _validate(self, "environment.sensing")


_EFFECTS: dict[str, type] = {
    "downwash": DownwashOptions,
    "wind": WindOptions,
    "drag": DragOptions,
    "ground_effect": GroundEffectOptions,
    "sensing": SensingOptions,
}


@dataclass(frozen=True)
class EnvironmentOptions:
    """Disturbances of a scenario; each effect is None (off) or its options."""

    downwash: DownwashOptions | None = None
    wind: WindOptions | None = None
    drag: DragOptions | None = None
    ground_effect: GroundEffectOptions | None = None
    sensing: SensingOptions | None = None

    def __post_init__(self) -> None:
        for name, kind in _EFFECTS.items():
            value = getattr(self, name)
            if value is not None and not isinstance(value, kind):
                raise ConfigError(
                    f"environment.{name}: expected {kind.__name__} or None, got {value!r}"
                )

    @property
    def enabled(self) -> bool:
        """True if any effect is on."""
        return any(getattr(self, name) is not None for name in _EFFECTS)

    def effects(self) -> list[str]:
        """Names of the effects that are on, in schema order."""
        return [name for name in _EFFECTS if getattr(self, name) is not None]

    def to_dict(self) -> dict[str, Any]:
        """The block as plain data (only the effects that are on; lists for vectors)."""
        out: dict[str, Any] = {}
        for name in self.effects():
            fields = dataclasses.asdict(getattr(self, name))
            out[name] = {k: list(v) if isinstance(v, tuple) else v for k, v in fields.items()}
        return out


def parse_environment(raw: Any, where: str) -> EnvironmentOptions:
    """Validate an ``environment:`` mapping; ConfigError naming ``where`` and the field."""
    if raw is None:
        return EnvironmentOptions()
    check_keys(raw, f"{where}: environment", list(_EFFECTS))
    effects: dict[str, Any] = {}
    for name, kind in _EFFECTS.items():
        value = raw.get(name)
        if value is None or value is False:
            continue
        if value is True:
            value = {}
        names = [f.name for f in dataclasses.fields(kind)]
        check_keys(value, f"{where}: environment.{name}", names)
        try:
            effects[name] = kind(**value)
        except ConfigError as err:
            raise ConfigError(f"{where}: {err}") from None
    return EnvironmentOptions(**effects)


def load_environment(path: str | Path) -> EnvironmentOptions:
    """Read an environment file: the content of an ``environment:`` block at the top level.

    ``path`` may name a bundled environment (``wind``: ``scenarios/environments/wind.yaml``).
    """
    path = resolve(path, "scenarios", "environments", what="environment file")
    return parse_environment(read_yaml(path, "environment"), str(path))
