"""Vehicle parameters (models/cf2.yaml), the rotor allocation derived from them, and the MJCF.

``models/cf2.yaml`` is the one place for the numbers. This module loads it into a frozen
:class:`VehicleParams`, derives the allocation matrix that maps rotor thrusts to collective thrust
and body moments, and writes the vehicle's MJCF from the same numbers, so the controller and the
physics cannot disagree. ``python -m mjswarm.vehicle --write`` regenerates ``models/cf2.xml``.

Conventions: body frame x forward, y left, z up; rotors in firmware order M1 front-right, M2
back-right, M3 back-left, M4 front-left; wrench vector ``[T, Mx, My, Mz]`` in N and N·m.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mjswarm.errors import ConfigError, read_yaml
from mjswarm.resources import data_dir

MODELS_DIR = data_dir("models")  # the bundled models (mjswarm.resources)
DEFAULT_VEHICLE_FILE = MODELS_DIR / "cf2.yaml"
DEFAULT_MJCF_FILE = MODELS_DIR / "cf2.xml"
GRAVITY = 9.81  # m/s², MuJoCo's default |gravity|; the scene sets it explicitly

# Rotor position in units of the arm length, per corner name (body frame, x forward, y left).
CORNERS: dict[str, tuple[float, float]] = {
    "front_right": (1.0, -1.0),
    "back_right": (-1.0, -1.0),
    "back_left": (-1.0, 1.0),
    "front_left": (1.0, 1.0),
}
_FIELDS = (
    "name",
    "mass",
    "inertia",
    "arm",
    "rotor_z",
    "thrust_min",
    "thrust_max",
    "yaw_torque_coeff",
    "motor_order",
    "yaw_signs",
    "motor_tau",
    "collision_half_size",
    "speed_max",
    "accel_max",
)


@dataclass(frozen=True)
class VehicleParams:
    """One quadrotor's physical parameters (loaded from a vehicle YAML file)."""

    name: str
    mass: float  # kg
    inertia: tuple[float, float, float]  # kg·m², principal Ixx, Iyy, Izz about the CoM
    arm: float  # m, |x| = |y| of each rotor centre
    rotor_z: float  # m, rotor plane height above the CoM
    thrust_min: float  # N per rotor
    thrust_max: float  # N per rotor
    yaw_torque_coeff: float  # m, reaction torque per unit thrust
    motor_order: tuple[str, str, str, str]  # corner names of M1..M4
    yaw_signs: tuple[int, int, int, int]  # sign of each rotor's yaw torque on the body
    motor_tau: float  # s, first-order motor lag time constant
    collision_half_size: tuple[float, float, float]  # m, collision box half-extents
    speed_max: float  # m/s, fastest a trajectory sent to the vehicle may command
    accel_max: float  # m/s², largest acceleration a trajectory sent to the vehicle may command
    _cache: dict[str, np.ndarray] = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        where = f"vehicle {self.name!r}"
        _positive(self.mass, f"{where}: mass")
        _positive(self.arm, f"{where}: arm")
        _positive(self.motor_tau, f"{where}: motor_tau")
        _positive(self.yaw_torque_coeff, f"{where}: yaw_torque_coeff")
        _positive(self.speed_max, f"{where}: speed_max")
        _positive(self.accel_max, f"{where}: accel_max")
        _finite(self.rotor_z, f"{where}: rotor_z")
        for label, vec in (
            ("inertia", self.inertia),
            ("collision_half_size", self.collision_half_size),
        ):
            if len(vec) != 3:
                raise ConfigError(f"{where}: {label}: expected 3 numbers, got {list(vec)!r}")
            for value in vec:
                _positive(value, f"{where}: {label}")
        _finite(self.thrust_min, f"{where}: thrust_min")
        _finite(self.thrust_max, f"{where}: thrust_max")
        if not 0.0 <= self.thrust_min < self.thrust_max:
            raise ConfigError(
                f"{where}: thrust range: expected 0 <= thrust_min < thrust_max, "
                f"got {self.thrust_min!r}, {self.thrust_max!r}"
            )
        if 4 * self.thrust_max <= self.mass * GRAVITY:
            raise ConfigError(f"{where}: thrust_max: 4 rotors cannot lift mass {self.mass} kg")
        if sorted(self.motor_order) != sorted(CORNERS):
            raise ConfigError(
                f"{where}: motor_order: expected each of {sorted(CORNERS)} once, "
                f"got {list(self.motor_order)!r}"
            )
        if len(self.yaw_signs) != 4 or sorted(self.yaw_signs) != [-1, -1, 1, 1]:
            raise ConfigError(
                f"{where}: yaw_signs: expected two +1 and two -1, got {list(self.yaw_signs)!r}"
            )

    @property
    def rotor_positions(self) -> np.ndarray:
        """Rotor centres in the body frame, M1..M4; (4, 3) m."""
        if "rotor_positions" not in self._cache:
            xy = np.array([CORNERS[c] for c in self.motor_order]) * self.arm
            pos = np.column_stack([xy, np.full(4, self.rotor_z)])
            pos.setflags(write=False)
            self._cache["rotor_positions"] = pos
        return self._cache["rotor_positions"]

    @property
    def allocation(self) -> np.ndarray:
        """Matrix A with ``[T, Mx, My, Mz] = A @ f`` for rotor thrusts f; (4, 4).

        A thrust f along body z at rotor position (x, y) gives the moment (y f, -x f) about the
        CoM, plus the reaction torque ``sign · yaw_torque_coeff · f`` about z.
        """
        if "allocation" not in self._cache:
            pos = self.rotor_positions
            alloc = np.vstack(
                [
                    np.ones(4),
                    pos[:, 1],
                    -pos[:, 0],
                    np.asarray(self.yaw_signs, dtype=float) * self.yaw_torque_coeff,
                ]
            )
            alloc.setflags(write=False)
            self._cache["allocation"] = alloc
        return self._cache["allocation"]

    @property
    def allocation_inv(self) -> np.ndarray:
        """Inverse allocation: rotor thrusts ``f = A⁻¹ @ [T, Mx, My, Mz]``; (4, 4)."""
        if "allocation_inv" not in self._cache:
            inv = np.linalg.inv(self.allocation)
            inv.setflags(write=False)
            self._cache["allocation_inv"] = inv
        return self._cache["allocation_inv"]

    @property
    def inertia_matrix(self) -> np.ndarray:
        """Diagonal inertia matrix J; (3, 3) kg·m²."""
        return np.diag(self.inertia)

    @property
    def hover_thrust(self) -> float:
        """Per-rotor thrust that balances gravity, N."""
        return self.mass * GRAVITY / 4.0


def _finite(value: Any, where: str) -> None:
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    if not ok or not math.isfinite(value):
        raise ConfigError(f"{where}: expected a finite number, got {value!r}")


def _positive(value: Any, where: str) -> None:
    _finite(value, where)
    if value <= 0:
        raise ConfigError(f"{where}: expected a number > 0, got {value!r}")


def parse_vehicle(raw: Any, where: str) -> VehicleParams:
    """VehicleParams from a parsed vehicle YAML mapping; errors name ``where`` and the field."""
    if not isinstance(raw, dict):
        raise ConfigError(f"{where}: expected a mapping of vehicle parameters")
    unknown = set(raw) - set(_FIELDS)
    if unknown:
        raise ConfigError(f"{where}: unknown field(s) {sorted(map(str, unknown))}")
    missing = set(_FIELDS) - set(raw)
    if missing:
        raise ConfigError(f"{where}: missing field(s) {sorted(missing)}")
    for key in ("inertia", "motor_order", "yaw_signs", "collision_half_size"):
        if not isinstance(raw[key], list):
            raise ConfigError(f"{where}: {key}: expected a list, got {raw[key]!r}")
    if not isinstance(raw["name"], str) or not raw["name"].isidentifier():
        raise ConfigError(f"{where}: name: expected an identifier, got {raw['name']!r}")
    try:
        return VehicleParams(
            name=raw["name"],
            mass=raw["mass"],
            inertia=tuple(raw["inertia"]),
            arm=raw["arm"],
            rotor_z=raw["rotor_z"],
            thrust_min=raw["thrust_min"],
            thrust_max=raw["thrust_max"],
            yaw_torque_coeff=raw["yaw_torque_coeff"],
            motor_order=tuple(raw["motor_order"]),
            yaw_signs=tuple(raw["yaw_signs"]),
            motor_tau=raw["motor_tau"],
            collision_half_size=tuple(raw["collision_half_size"]),
            speed_max=raw["speed_max"],
            accel_max=raw["accel_max"],
        )
    except ConfigError as err:
        raise ConfigError(f"{where}: {err}") from None


def load_vehicle(path: str | Path | None = None) -> VehicleParams:
    """Read a vehicle YAML file (default models/cf2.yaml); problems raise ConfigError."""
    path = DEFAULT_VEHICLE_FILE if path is None else Path(path)
    raw = read_yaml(path, "vehicle")
    return parse_vehicle(raw, str(path))


@functools.cache
def default_vehicle() -> VehicleParams:
    """The bundled Crazyflie 2.1-class vehicle (models/cf2.yaml), loaded once."""
    return load_vehicle(DEFAULT_VEHICLE_FILE)


def _f(x: float) -> str:
    return format(float(x), ".9g")


def _v(values: Any) -> str:
    return " ".join(_f(x) for x in values)


def vehicle_mjcf(
    vehicle: VehicleParams | None = None,
    *,
    free_joint: bool = True,
    motor_lag: bool = False,
    visual: bool = True,
    actuators: bool = True,
) -> str:
    """MJCF text of one vehicle.

    Args:
        vehicle: parameters; default the bundled cf2.
        free_joint: True for a standalone model (one body with free joint and inertia, options,
            a hover keyframe); False for the copy attached into a scene: geoms and sites sit in
            the worldbody, and the scene puts the free joint and the inertia on the attachment
            frame, so each drone is exactly one body (cheaper kinematics).
        motor_lag: rotors as first-order lags (``general``, ``dyntype="filterexact"``, τ =
            ``motor_tau``) instead of ideal ``motor`` actuators.
        visual: include the visual geoms (arms, propellers). They never collide and carry no
            mass, but each costs kinematics time in every RK4 stage, so simulation scenes,
            recorded with Rerun rather than rendered by MuJoCo, leave them out.
        actuators: include the four rotor actuators. False (only with ``free_joint=False``)
            lets the scene actuate the drone by its wrench instead (see
            :mod:`mjswarm.flight.scene`).

    Returns:
        The MJCF document. Actuators ``m1``..``m4`` at sites ``m1``..``m4`` take rotor thrust in N.
    """
    if free_joint and not actuators:
        raise ValueError("actuators: a standalone vehicle (free_joint=True) needs its rotors")
    v = default_vehicle() if vehicle is None else vehicle
    lines = _preamble(v, free_joint, visual) + _worldbody(v, free_joint, visual)
    if actuators:
        lines += _actuators(v, free_joint, motor_lag)
    lines.append("</mujoco>")
    return "\n".join(lines) + "\n"


def _preamble(v: VehicleParams, free_joint: bool, visual: bool) -> list[str]:
    """The MJCF lines before the worldbody: header, compiler, options, defaults, materials."""
    lines = [
        f"<!-- Generated from models/{v.name}.yaml by python -m mjswarm.vehicle (write mode);"
        " do not edit. -->",
        f'<mujoco model="{v.name}">',
        '  <compiler angle="radian" autolimits="true"/>',
    ]
    if free_joint:
        lines.append(f'  <option integrator="RK4" timestep="0.002" gravity="0 0 {_f(-GRAVITY)}"/>')
    lines += [
        "  <default>",
        '    <default class="visual">',
        '      <geom contype="0" conaffinity="0" group="2" density="0"/>',
        "    </default>",
        '    <default class="collision">',
        '      <geom contype="1" conaffinity="1" group="3" density="0" rgba="0.5 0.5 0.5 0.3"/>',
        "    </default>",
        "  </default>",
    ]
    if visual:
        lines += [
            "  <asset>",
            '    <material name="frame" rgba="0.15 0.15 0.15 1"/>',
            '    <material name="prop_front" rgba="0.85 0.2 0.2 0.6"/>',
            '    <material name="prop_back" rgba="0.8 0.8 0.8 0.6"/>',
            "  </asset>",
        ]
    return lines


def _worldbody(v: VehicleParams, free_joint: bool, visual: bool) -> list[str]:
    """The worldbody: the collision box, the visual arms and propellers, the rotor sites."""
    hx, hy, hz = v.collision_half_size
    pos = v.rotor_positions
    prop_r = 0.7 * v.arm  # m, visual propeller radius
    lines = ["  <worldbody>"]
    ind = "      " if free_joint else "    "
    if free_joint:
        lines.append(f'    <body name="{v.name}">')
        lines.append('      <freejoint name="root"/>')
        lines.append(
            f'      <inertial pos="0 0 0" mass="{_f(v.mass)}" diaginertia="{_v(v.inertia)}"/>'
        )
    lines.append(
        f'{ind}<geom name="collision" class="collision" type="box" size="{_v((hx, hy, hz))}"/>'
    )
    for i, j in ((0, 2), (1, 3)) if visual else ():  # the two diagonal arms
        lines.append(
            f'{ind}<geom name="arm{i + 1}{j + 1}" class="visual" type="capsule" size="0.004"'
            f' fromto="{_v(pos[i])} {_v(pos[j])}" material="frame"/>'
        )
    for i in range(4):
        x, y, z = pos[i]
        side = "front" if x > 0 else "back"
        if visual:
            lines.append(
                f'{ind}<geom name="prop{i + 1}" class="visual" type="cylinder"'
                f' size="{_f(prop_r)} 0.0015" pos="{_v((x, y, z + 0.008))}"'
                f' material="prop_{side}"/>'
            )
        lines.append(f'{ind}<site name="m{i + 1}" pos="{_v((x, y, z))}" size="0.004"/>')
    if free_joint:
        lines.append("    </body>")
    lines.append("  </worldbody>")
    return lines


def _actuators(v: VehicleParams, free_joint: bool, motor_lag: bool) -> list[str]:
    """The four rotor actuators and, for a standalone vehicle, the hover keyframe."""
    lines = ["  <actuator>"]
    for i in range(4):
        gear = _v((0, 0, 1, 0, 0, v.yaw_signs[i] * v.yaw_torque_coeff))
        common = (
            f'name="m{i + 1}" site="m{i + 1}" gear="{gear}"'
            f' ctrlrange="{_f(v.thrust_min)} {_f(v.thrust_max)}"'
        )
        if motor_lag:
            lines.append(
                f'    <general {common} dyntype="filterexact" dynprm="{_f(v.motor_tau)}"'
                ' gainprm="1"/>'
            )
        else:
            lines.append(f"    <motor {common}/>")
    lines.append("  </actuator>")
    if free_joint:
        hover = _v([v.hover_thrust] * 4)
        act = f' act="{hover}"' if motor_lag else ""
        lines += [
            "  <keyframe>",
            f'    <key name="hover" qpos="0 0 0.5 1 0 0 0" ctrl="{hover}"{act}/>',
            "  </keyframe>",
        ]
    return lines
