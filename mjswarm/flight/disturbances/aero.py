"""Aerodynamic forces on N drones, vectorised: downwash, rotor and body drag, ground effect.

Pure functions of the swarm's state; the coefficients come from ``models/cf2_aero.yaml`` (sources
per line there), overridden field by field by a scenario's ``environment:`` block. The model forms
are those of gym-pybullet-drones (``BaseAviary._downwash``, ``_drag``, ``_groundEffect``):

- downwash (DSL experiments): a drone Δz below another and Δxy beside it is pushed down by
  ``c1 (r/4Δz)² exp(-½ (Δxy/β)²)`` N with ``β = c2 Δz + c3`` (used as |β|, floored). Guard
  added here: Δz in (r/4Δz)² is floored at ``downwash_min_dz`` (0.1 m). Unguarded, the fit
  diverges as Δz → 0: two drones side by side 0.45 m apart, one 8 mm higher, gave the lower one
  0.17 N (half its weight) in the 4-drone base task, and 1 mm higher would give ~100 N;
- rotor drag (Förster 2015): ``F_b = -k ⊙ v_b · Σω`` on the air-relative velocity in the body frame,
  Σω the sum of the rotor speeds (rad/s, from thrust = k_f ω²); body drag ``-c ⊙ v_b ‖v_b‖``;
- ground effect (after Shi et al. 2019): each rotor's thrust f gains ``f · C (r/4h)²`` at height h.

Differences from gym-pybullet-drones, all deliberate: downwash acts along world −z (the wake falls
vertically; gym applies it along the lower drone's body z, the same at hover); drag uses the
body-frame air-relative velocity (gym multiplies world velocity components by body-axis
coefficients) so that wind enters; the ground-effect gain is capped at 4/15 instead of clipping the
height (the same cap at gym's clip height).

:func:`wrench_kernel` computes all three in one compiled loop over the drones for the 500 Hz
loop; tests/aero_reference.py states the same laws in numpy, and the tests hold the kernel to
them within round-off.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numba
import numpy as np

from mjswarm.errors import ConfigError, read_yaml
from mjswarm.flight.vehicle import MODELS_DIR

AERO_FILE: Path = MODELS_DIR / "cf2_aero.yaml"
RPM_TO_RAD_S: float = 2.0 * math.pi / 60.0  # (rad/s) per rpm


@dataclass(frozen=True)
class AeroCoefficients:
    """The vehicle's aerodynamic numbers (one line each in ``models/cf2_aero.yaml``)."""

    prop_radius: float  # m
    thrust_coeff_rpm: float  # N/rpm²
    downwash: tuple[float, float, float]  # c1 N, c2 1, c3 m
    downwash_range: float  # m
    downwash_min_width: float  # m
    downwash_min_dz: float  # m
    rotor_drag: tuple[float, float, float]  # kg/rad, body x, y, z
    body_drag: tuple[float, float, float]  # N/(m/s)², body x, y, z
    ground_effect: float  # 1
    ground_effect_max_gain: float  # 1
    dryden_min_airspeed: float  # m/s

    @property
    def thrust_coeff(self) -> float:
        """k_f in N/(rad/s)²: rotor thrust f = k_f ω²."""
        return self.thrust_coeff_rpm / RPM_TO_RAD_S**2


@functools.cache
def default_coefficients() -> AeroCoefficients:
    """The bundled coefficients (models/cf2_aero.yaml), loaded once; ConfigError if malformed."""
    raw = read_yaml(AERO_FILE, "aerodynamic coefficients")
    names = [f for f in AeroCoefficients.__dataclass_fields__]
    if not isinstance(raw, dict) or sorted(raw) != sorted(names):
        raise ConfigError(f"{AERO_FILE}: expected exactly the fields {names}")
    values: dict[str, Any] = {}
    for key, value in raw.items():
        vec = value if isinstance(value, list) else [value]
        if not all(isinstance(x, int | float) and math.isfinite(x) for x in vec):
            raise ConfigError(f"{AERO_FILE}: {key}: expected finite numbers, got {value!r}")
        values[key] = tuple(float(x) for x in vec) if isinstance(value, list) else float(value)
    return AeroCoefficients(**values)


@numba.njit(cache=True, nogil=True)
def wrench_kernel(
    pos: np.ndarray,
    vel: np.ndarray,
    quat: np.ndarray,
    thrusts: np.ndarray,
    wind: np.ndarray,
    rotor_positions: np.ndarray,
    on: np.ndarray,
    dw: np.ndarray,
    drag: np.ndarray,
    ge: np.ndarray,
    force: np.ndarray,
    torque: np.ndarray,
    downwash: np.ndarray,
) -> None:
    """All three effects in one loop over drones (compiled with numba).

    ``on`` = (downwash, drag, ground effect) flags; ``dw`` = (c1, c2, c3, r, range, min width,
    min Δz);
    ``drag`` = (k_f, rotor x, y, z, body x, y, z); ``ge`` = (r, C, max gain). Writes force,
    torque and downwash (N, 3), world frame.
    """
    n = pos.shape[0]
    for i in range(n):
        w, x, y, z = quat[i, 0], quat[i, 1], quat[i, 2], quat[i, 3]
        r00, r01, r02 = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
        r10, r11, r12 = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
        r20, r21, r22 = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
        fx = fy = fz = tx = ty = tz = 0.0
        push = 0.0
        if on[0]:
            for j in range(n):
                dz = pos[j, 2] - pos[i, 2]
                dxy = math.hypot(pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1])
                if j != i and dz > 0.0 and dxy < dw[4]:
                    width = max(abs(dw[1] * dz + dw[2]), dw[5])
                    magnitude = dw[0] * (dw[3] / (4.0 * max(dz, dw[6]))) ** 2
                    push += magnitude * math.exp(-0.5 * (dxy / width) ** 2)
            fz -= push
        downwash[i, 0] = 0.0
        downwash[i, 1] = 0.0
        downwash[i, 2] = -push
        if on[1]:
            ax, ay, az = vel[i, 0] - wind[0], vel[i, 1] - wind[1], vel[i, 2] - wind[2]
            bx = r00 * ax + r10 * ay + r20 * az  # Rᵀ (v - w)
            by = r01 * ax + r11 * ay + r21 * az
            bz = r02 * ax + r12 * ay + r22 * az
            omega = 0.0
            for k in range(4):
                omega += math.sqrt(max(thrusts[i, k], 0.0) / drag[0])
            speed = math.sqrt(bx * bx + by * by + bz * bz)
            gx = -(drag[1] * omega + drag[4] * speed) * bx
            gy = -(drag[2] * omega + drag[5] * speed) * by
            gz = -(drag[3] * omega + drag[6] * speed) * bz
            fx += r00 * gx + r01 * gy + r02 * gz
            fy += r10 * gx + r11 * gy + r12 * gz
            fz += r20 * gx + r21 * gy + r22 * gz
        if on[2] and r22 > 0.0:
            for k in range(4):
                px, py, pz = rotor_positions[k, 0], rotor_positions[k, 1], rotor_positions[k, 2]
                ox = r00 * px + r01 * py + r02 * pz
                oy = r10 * px + r11 * py + r12 * pz
                oz = r20 * px + r21 * py + r22 * pz
                h = pos[i, 2] + oz
                gain = ge[2]
                if h > 0.0:
                    gain = min(ge[1] * (ge[0] / (4.0 * h)) ** 2, ge[2])
                extra = thrusts[i, k] * gain
                ex, ey, ez = extra * r02, extra * r12, extra * r22
                fx += ex
                fy += ey
                fz += ez
                tx += oy * ez - oz * ey
                ty += oz * ex - ox * ez
                tz += ox * ey - oy * ex
        force[i, 0], force[i, 1], force[i, 2] = fx, fy, fz
        torque[i, 0], torque[i, 1], torque[i, 2] = tx, ty, tz
