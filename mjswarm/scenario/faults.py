"""The optional ``faults:`` block of a scenario: which drone breaks, how and when.

A list of entries, each ``{drone: i, kind: K, at: t}`` plus the kind's own fields:

- ``rotor``: ``rotor`` (0–3: M1 front-right, M2 back-right, M3 back-left, M4 front-left) and
  ``k`` in [0, 1]: that rotor gives k × the thrust commanded from ``at`` on (k = 0: a dead motor);
- ``silent``: its commit messages stop at ``at``, for ``duration`` s (null or absent: for good);
- ``frozen``: its planner stops at ``at`` for good;
- ``sensor``: ``mode`` ``offset`` (the position estimate is off by ``offset`` [x, y, z] m) or
  ``dropout`` (it holds its last value), for ``duration`` s.

Validation is that of the other blocks: one :class:`ConfigError` line naming the entry and the
field. What each fault does in flight is :mod:`mjswarm.mission.faults`; :func:`random_fault` draws
one reproducibly from a seed (soaks, ``--random-fault``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

import numpy as np

from mjswarm.errors import ConfigError
from mjswarm.scenario.checks import check_keys, int_at_least, is_number, require, short

ROTORS = 4  # rotors per drone
RANDOM_AT = (0.5, 0.6)  # random fault time: from 0.5 s to 0.6 × the drone's straight-path time
RANDOM_OFFSET = (0.05, 0.3)  # m, norm of a random horizontal sensor offset
RANDOM_SENSOR = (0.5, 2.0)  # s, duration of a random sensor fault
RANDOM_SILENCE = (1.0, 4.0)  # s, duration of a random silence (then the link returns)
_RANDOM_STREAM = 9  # SeedSequence key of the random-fault stream (apart from the mission's)


class FaultKind(StrEnum):
    """What breaks."""

    ROTOR = "rotor"  # one rotor's thrust scaled by k
    SILENT = "silent"  # its commit messages stop
    FROZEN = "frozen"  # its planner stops
    SENSOR = "sensor"  # its position estimate is off or held


class SensorMode(StrEnum):
    """How a sensor fault corrupts the position estimate."""

    OFFSET = "offset"  # estimate = true position + offset
    DROPOUT = "dropout"  # estimate held at its value when the fault struck


# Fields of each kind: (required, optional), besides drone, kind and at.
_FIELDS: dict[FaultKind, tuple[tuple[str, ...], tuple[str, ...]]] = {
    FaultKind.ROTOR: (("rotor", "k"), ()),
    FaultKind.SILENT: ((), ("duration",)),
    FaultKind.FROZEN: ((), ()),
    FaultKind.SENSOR: (("mode", "duration"), ("offset",)),
}
_COMMON = ("drone", "kind", "at")


@dataclass(frozen=True)
class Fault:
    """One fault: drone index, kind, start time ``at`` s, and the kind's fields (others None)."""

    drone: int
    kind: FaultKind
    at: float  # s of sim time at which it strikes
    rotor: int | None = None  # rotor: index 0–3 (M1..M4)
    k: float | None = None  # rotor: thrust factor in [0, 1]
    duration: float | None = None  # s; silent: None = for good; sensor: required
    mode: SensorMode | None = None  # sensor: offset | dropout
    offset: tuple[float, float, float] | None = None  # m, sensor offset (mode offset)

    @property
    def until(self) -> float:
        """s, when it ends (inf: never)."""
        return math.inf if self.duration is None else self.at + self.duration

    def to_dict(self) -> dict[str, Any]:
        """The entry as written in a file: only the fields it has (plain data)."""
        out: dict[str, Any] = {"drone": self.drone, "kind": self.kind.value, "at": self.at}
        for name in ("rotor", "k", "mode", "offset", "duration"):
            value = getattr(self, name)
            if isinstance(value, tuple):
                value = list(value)
            elif isinstance(value, StrEnum):
                value = value.value
            if value is not None:
                out[name] = value
        return out

    def describe(self) -> str:
        """One line: what breaks when."""
        what = {
            FaultKind.ROTOR: f"rotor {self.rotor} at k = {self.k}",
            FaultKind.SILENT: "commit messages stop",
            FaultKind.FROZEN: "planner stops",
            FaultKind.SENSOR: f"position estimate {self.mode}",
        }[self.kind]  # every entry is formatted: no format spec that None would refuse
        span = "" if self.duration is None else f" for {self.duration:g} s"
        return f"drone {self.drone}: {self.kind} fault at {self.at:g} s ({what}{span})"


def _number(raw: dict, name: str, where: str, lo: float, hi: float, expected: str) -> float:
    value = raw[name]
    ok = is_number(value) and math.isfinite(value) and lo <= value <= hi
    require(ok, f"{where}.{name}", expected, value)
    return float(value)


def parse_fault(raw: Any, where: str, n_drones: int) -> Fault:
    """Validate one fault entry; ConfigError naming ``where`` (e.g. ``file: faults[0]``)."""
    check_keys(raw, where, [*_COMMON, "rotor", "k", "mode", "offset", "duration"], _COMMON)
    kinds = " or ".join(k.value for k in FaultKind)
    require(raw["kind"] in FaultKind._value2member_map_, f"{where}.kind", kinds, raw["kind"])
    kind = FaultKind(raw["kind"])
    required, optional = _FIELDS[kind]
    check_keys(raw, f"{where} ({kind} fault)", [*_COMMON, *required, *optional],
               [*_COMMON, *required])  # fmt: skip
    drone = raw["drone"]
    ok = int_at_least(drone, 0) and drone < n_drones
    require(ok, f"{where}.drone", f"a drone index 0..{n_drones - 1}", drone)
    at = _number(raw, "at", where, 0.0, math.inf, "a finite time ≥ 0 (s)")
    fields: dict[str, Any] = {}
    if kind == FaultKind.ROTOR:
        rotor = raw["rotor"]
        ok = int_at_least(rotor, 0) and rotor < ROTORS
        require(ok, f"{where}.rotor", f"a rotor index 0..{ROTORS - 1} (M1..M4)", rotor)
        fields["rotor"] = int(rotor)
        fields["k"] = _number(raw, "k", where, 0.0, 1.0, "a thrust factor in [0, 1]")
    if raw.get("duration") is not None or kind == FaultKind.SENSOR:
        fields["duration"] = _number(raw, "duration", where, 0.0, math.inf, "a time > 0 (s)")
        require(fields["duration"] > 0, f"{where}.duration", "a time > 0 (s)", raw["duration"])
    if kind == FaultKind.SENSOR:
        modes = " or ".join(m.value for m in SensorMode)
        mode = raw["mode"]
        require(mode in SensorMode._value2member_map_, f"{where}.mode", modes, mode)
        fields["mode"] = SensorMode(mode)
        if fields["mode"] == SensorMode.OFFSET:
            off = raw.get("offset")
            ok = isinstance(off, list) and len(off) == 3
            ok = ok and all(is_number(x) and math.isfinite(x) for x in off)
            require(ok, f"{where}.offset", "a list of 3 finite numbers [x, y, z] (m)", off)
            fields["offset"] = tuple(float(x) for x in off)
        elif "offset" in raw:
            raise ConfigError(f"{where}.offset: not a field of mode dropout, got {short(raw)}")
    return Fault(drone=int(drone), kind=kind, at=at, **fields)


def parse_faults(raw: Any, where: str, n_drones: int) -> tuple[Fault, ...]:
    """Validate a ``faults:`` list (None: no fault); at most one fault per drone."""
    if raw is None:
        return ()
    require(isinstance(raw, list), f"{where}: faults", "a list of fault entries", raw)
    faults = tuple(parse_fault(e, f"{where}: faults[{k}]", n_drones) for k, e in enumerate(raw))
    check_fault_drones(faults, where)
    return faults


def check_fault_drones(faults: tuple[Fault, ...], where: str) -> None:
    """ConfigError if two faults name the same drone (one fault per drone)."""
    seen: dict[int, int] = {}
    for k, f in enumerate(faults):
        if f.drone in seen:
            raise ConfigError(
                f"{where}: faults[{k}].drone: drone {f.drone} already has faults[{seen[f.drone]}]"
                "; expected one fault per drone"
            )
        seen[f.drone] = k


def random_fault(
    starts: np.ndarray, goals: np.ndarray, v_max: float, seed: int, kind: str | None = None
) -> Fault:
    """One fault drawn from ``seed``: drone, kind (unless given), time and the kind's fields.

    The time is uniform from 0.5 s to 0.6 × the drone's straight start→goal time at ``v_max``
    m/s (at least 1 s): mid-flight. rotor: rotor uniform, k uniform in [0, 1]; silent: for
    1–4 s; sensor: offset (horizontal, 5–30 cm) or dropout, for 0.5–2 s. Values are rounded to
    ms and mm, so that a fault written out reads back the same.
    """
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), _RANDOM_STREAM]))
    drone = int(rng.integers(len(starts)))
    pick = FaultKind(kind) if kind is not None else FaultKind(rng.choice(list(FaultKind)))
    straight = float(np.linalg.norm(goals[drone] - starts[drone])) / v_max
    at = round(float(rng.uniform(RANDOM_AT[0], max(1.0, RANDOM_AT[1] * straight))), 3)
    raw: dict[str, Any] = {"drone": drone, "kind": pick.value, "at": at}
    if pick == FaultKind.ROTOR:
        raw.update(rotor=int(rng.integers(ROTORS)), k=round(float(rng.uniform(0.0, 1.0)), 3))
    elif pick == FaultKind.SILENT:
        raw["duration"] = round(float(rng.uniform(*RANDOM_SILENCE)), 3)
    elif pick == FaultKind.SENSOR:
        raw["duration"] = round(float(rng.uniform(*RANDOM_SENSOR)), 3)
        raw["mode"] = str(rng.choice([m.value for m in SensorMode]))
        angle = float(rng.uniform(0.0, 2.0 * math.pi))
        norm = float(rng.uniform(*RANDOM_OFFSET))
        if raw["mode"] == SensorMode.OFFSET:
            x, y = round(norm * math.cos(angle), 3), round(norm * math.sin(angle), 3)
            raw["offset"] = [x, y, 0.0]
    return parse_fault(raw, f"random fault of seed {seed}", len(starts))
