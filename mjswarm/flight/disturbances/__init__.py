"""Disturbances in the 500 Hz loop: the effects of a scenario's ``environment:`` block, per step.

:class:`Disturbances` is built once per mission from the validated options
(:mod:`mjswarm.scenario.environment`) and the vehicle's coefficients (``models/cf2_aero.yaml``).
:class:`mjswarm.flight.sim.Swarm` calls it twice per physics step, vectorised over the drones:

1. ``observe(pos, vel)`` → the state the controller sees (sensing noise and latency);
2. ``apply(xfrc, pos, vel, quat, thrusts)`` after the controller: wind for this step, then the
   sum of downwash, drag (on the air-relative velocity) and ground effect written into MuJoCo's
   ``xfrc_applied`` of the drone bodies (world-frame force and torque at the CoM).

Wind acts through drag (a force needs the air to push on something): with ``wind`` and no
``drag`` entry, drag is on with the vehicle's coefficients. Randomness (gusts, sensing noise,
commit losses) comes from per-effect streams of ``numpy.random.SeedSequence([seed, effect])`` with
the effect's ``seed`` or, if null, the mission seed. Disturbances with no effect are never built:
the undisturbed physics does not call any of this.
"""

from __future__ import annotations

import math
from typing import Any, TypeVar

import numpy as np

from mjswarm.flight.disturbances.aero import AeroCoefficients, default_coefficients, wrench_kernel
from mjswarm.flight.disturbances.sensing import CommitLink, StateSensor
from mjswarm.flight.disturbances.wind import WindField, dryden_lengths
from mjswarm.flight.vehicle import VehicleParams
from mjswarm.scenario.environment import EnvironmentOptions

__all__ = ["Disturbances", "CommitLink", "StateSensor", "WindField"]

T = TypeVar("T")
_STREAM = {"wind": 1, "sensing": 2, "commits": 3}  # SeedSequence keys of the random streams


def _pick(value: T | None, default: T) -> T:
    """The scenario's value, or the vehicle's where the scenario left it null."""
    return default if value is None else value


class Disturbances:
    """The disturbances of one mission, stepped with the physics.

    Args:
        options: the scenario's environment block (at least one effect on).
        n: drones.
        vehicle: their parameters (rotor positions).
        dt: s, physics step.
        seed: the mission seed (for effects whose own seed is null).
        coefficients: aerodynamic numbers; default the bundled cf2 ones.

    Attributes (after each ``apply``): ``wind`` (3,) m/s, ``downwash`` (N, 3) N, ``force`` (N, 3) N
    total applied force, all world frame.
    """

    def __init__(
        self,
        options: EnvironmentOptions,
        n: int,
        vehicle: VehicleParams,
        dt: float,
        seed: int,
        coefficients: AeroCoefficients | None = None,
    ) -> None:
        if not options.enabled:
            raise ValueError("options: no effect is on; fly without disturbances")
        self.options = options
        self.n = n
        self.dt = dt
        c = default_coefficients() if coefficients is None else coefficients
        self.coefficients = c
        self.rotor_positions = np.ascontiguousarray(vehicle.rotor_positions, dtype=float)
        self.wind = np.zeros(3)
        self.downwash = np.zeros((n, 3))
        self.force = np.zeros((n, 3))
        self._torque = np.zeros((n, 3))

        dw = options.downwash
        self._downwash = None
        if dw is not None:
            self._downwash = (
                _pick(dw.coefficients, c.downwash),
                _pick(dw.prop_radius, c.prop_radius),
                _pick(dw.horizontal_range, c.downwash_range),
                c.downwash_min_width,
                c.downwash_min_dz,
            )
        wind = options.wind
        self._wind: WindField | None = None
        if wind is not None:
            airspeed = _pick(
                wind.airspeed, max(float(np.linalg.norm(wind.mean)), c.dryden_min_airspeed)
            )
            self._wind = WindField(
                np.array(wind.mean),
                wind.sigma,
                _pick(wind.length, dryden_lengths(wind.altitude)),
                float(airspeed),
                dt,
                self._rng("wind", wind.seed, seed),
            )
            self.wind = self._wind.mean.copy()
        drag = options.drag
        self._drag = None
        if drag is not None or wind is not None:
            rotor = c.rotor_drag if drag is None or drag.rotor is None else drag.rotor
            body = c.body_drag if drag is None or drag.body is None else drag.body
            self._drag = (rotor, body)
        ge = options.ground_effect
        self._ground = None
        if ge is not None:
            self._ground = (
                c.prop_radius,
                _pick(ge.coefficient, c.ground_effect),
                _pick(ge.max_gain, c.ground_effect_max_gain),
            )
        self._start_sensing(options, seed)
        effects = (self._downwash, self._drag, self._ground)
        self.applies_forces = any(x is not None for x in effects)
        self._on = np.array([x is not None for x in effects])
        self._dw = np.zeros(7)
        if self._downwash is not None:
            self._dw = np.array([*self._downwash[0], *self._downwash[1:]], dtype=float)
        rotor, body = self._drag if self._drag is not None else ((0.0,) * 3, (0.0,) * 3)
        self._drag_arr = np.array([c.thrust_coeff, *rotor, *body], dtype=float)
        self._ge = np.array(self._ground if self._ground is not None else (0.0,) * 3, dtype=float)

    def _start_sensing(self, options: EnvironmentOptions, seed: int) -> None:
        """The state sensor and the commit link of the ``sensing`` entry (None where it is off)."""
        n, dt = self.n, self.dt
        sensing = options.sensing
        self.sensor: StateSensor | None = None
        self.commit_link: CommitLink | None = None
        if sensing is not None:
            delay = int(round(sensing.latency / dt))
            if sensing.position_noise > 0 or sensing.velocity_noise > 0 or delay > 0:
                rng = self._rng("sensing", sensing.seed, seed)
                self.sensor = StateSensor(
                    n, sensing.position_noise, sensing.velocity_noise, delay, rng
                )
            if sensing.commit_delay > 0 or sensing.commit_drop > 0:
                rng = self._rng("commits", sensing.seed, seed)
                self.commit_link = CommitLink(n, sensing.commit_delay, sensing.commit_drop, rng)

    @staticmethod
    def _rng(effect: str, own: int | None, mission: int) -> np.random.Generator:
        seed = mission if own is None else own
        return np.random.default_rng(np.random.SeedSequence([int(seed), _STREAM[effect]]))

    def observe(self, pos: np.ndarray, vel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The controller's view of (N, 3) m positions and (N, 3) m/s velocities."""
        if self.sensor is None:
            return pos, vel
        return self.sensor(pos, vel)

    def apply(
        self,
        xfrc: np.ndarray,
        pos: np.ndarray,
        vel: np.ndarray,
        quat: np.ndarray,
        thrusts: np.ndarray,
    ) -> None:
        """Advance the wind one step and write this step's wrenches into ``xfrc`` (N, 6) N, N·m.

        Args:
            xfrc: (N, 6) view of the drone bodies' ``data.xfrc_applied`` (force, torque; world).
            pos: (N, 3) m.
            vel: (N, 3) m/s, world frame.
            quat: (N, 4) w, x, y, z.
            thrusts: (N, 4) N rotor thrusts acting during this step.
        """
        if self._wind is not None:
            self.wind = self._wind.next()
        if not self.applies_forces:
            return
        wrench_kernel(
            pos,
            vel,
            quat,
            thrusts,
            self.wind,
            self.rotor_positions,
            self._on,
            self._dw,
            self._drag_arr,
            self._ge,
            self.force,
            self._torque,
            self.downwash,
        )
        xfrc[:, :3] = self.force
        xfrc[:, 3:] = self._torque

    def resolved(self) -> dict[str, Any]:
        """The block as flown: every null field replaced by the number used (for results)."""
        out = self.options.to_dict()
        if self._downwash is not None:
            coeffs, radius, reach, _, _ = self._downwash
            out["downwash"].update(coefficients=list(coeffs), prop_radius=radius)
            out["downwash"]["horizontal_range"] = reach
        if "wind" in out:
            wind = self._wind
            assert wind is not None
            out["wind"]["length"] = [g.length for g in wind.gusts]
            out["wind"]["airspeed"] = wind.gusts[0].airspeed
        if self._drag is not None:
            out["drag"] = {"rotor": list(self._drag[0]), "body": list(self._drag[1])}
        if self._ground is not None:
            out["ground_effect"] = {"coefficient": self._ground[1], "max_gain": self._ground[2]}
        return out

    def describe(self) -> str:
        """One line naming the effects that are on (for logs)."""
        return "environment: " + ", ".join(self.options.effects())


def disturbances_for(
    options: EnvironmentOptions, n: int, vehicle: VehicleParams, dt: float, seed: int
) -> Disturbances | None:
    """The disturbances if any effect is on, else None (the undisturbed physics)."""
    if not options.enabled:
        return None
    if not math.isfinite(dt) or dt <= 0:
        raise ValueError(f"dt: expected a finite number > 0 (s), got {dt!r}")
    return Disturbances(options, n, vehicle, dt, seed)
