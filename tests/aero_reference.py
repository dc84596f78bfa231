"""The aerodynamic laws of mjswarm.flight.disturbances.aero in numpy: the specification.

Downwash along world −z from the drones above, rotor and body drag on the body-frame
air-relative velocity, ground effect per rotor with a capped gain; the compiled
``wrench_kernel`` is held to these within round-off.
"""

from __future__ import annotations

import numpy as np


def downwash_force(
    pos: np.ndarray,
    coefficients: tuple[float, float, float],
    prop_radius: float,
    horizontal_range: float,
    min_width: float,
    min_dz: float,
) -> np.ndarray:
    """Downwash on each drone from every drone above it; (N, 3) N, world frame (only z ≠ 0).

    Args:
        pos: (N, 3) m positions.
        coefficients: (c1 N, c2, c3 m) of the model in the module docstring.
        prop_radius: m.
        horizontal_range: m; a drone farther than this beside another feels none of its wake.
        min_width: m, floor on the wake width |c2 Δz + c3|.
        min_dz: m, floor on Δz in the magnitude term c1 (r/4Δz)².
    """
    c1, c2, c3 = coefficients
    dz = pos[None, :, 2] - pos[:, None, 2]  # (N, N) [i, j]: height of j above i
    dxy = np.hypot(pos[None, :, 0] - pos[:, None, 0], pos[None, :, 1] - pos[:, None, 1])
    above = (dz > 0.0) & (dxy < horizontal_range)
    dz_safe = np.where(above, dz, 1.0)
    width = np.maximum(np.abs(c2 * dz_safe + c3), min_width)
    magnitude = c1 * (prop_radius / (4.0 * np.maximum(dz_safe, min_dz))) ** 2
    push = magnitude * np.exp(-0.5 * (dxy / width) ** 2)
    out = np.zeros_like(pos)
    out[:, 2] = -np.sum(np.where(above, push, 0.0), axis=1)
    return out


def rotor_speeds(thrusts: np.ndarray, thrust_coeff: float) -> np.ndarray:
    """(N, 4) rad/s rotor speeds from (N, 4) N rotor thrusts (f = k_f ω², k_f in N/(rad/s)²)."""
    return np.sqrt(np.maximum(thrusts, 0.0) / thrust_coeff)


def drag_force(
    air_vel: np.ndarray,
    rot: np.ndarray,
    omega_sum: np.ndarray,
    rotor: tuple[float, float, float],
    body: tuple[float, float, float],
) -> np.ndarray:
    """Rotor plus body drag; (N, 3) N, world frame.

    Args:
        air_vel: (N, 3) m/s velocity relative to the air (drone velocity minus wind), world frame.
        rot: (N, 3, 3) body → world rotations.
        omega_sum: (N,) rad/s, sum of each drone's four rotor speeds.
        rotor: kg/rad per body axis (F_b = -k ⊙ v_b Σω).
        body: N/(m/s)² per body axis (F_b = -c ⊙ v_b ‖v_b‖).
    """
    v_b = np.einsum("nji,nj->ni", rot, air_vel)  # Rᵀ v
    speed = np.linalg.norm(v_b, axis=1, keepdims=True)
    f_b = -(np.asarray(rotor) * omega_sum[:, None] + np.asarray(body) * speed) * v_b
    return np.einsum("nij,nj->ni", rot, f_b)


def ground_effect_wrench(
    pos: np.ndarray,
    rot: np.ndarray,
    thrusts: np.ndarray,
    rotor_positions: np.ndarray,
    prop_radius: float,
    coefficient: float,
    max_gain: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Extra rotor thrust near the floor (z = 0): ((N, 3) N force, (N, 3) N·m torque), world.

    Each rotor's thrust f (N) at height h (m) gains ``f · min(C (r/4h)², max_gain)`` along the
    body z axis, applied at the rotor (so unequal heights tilt the drone). A drone whose body z
    points down (tilted beyond 90°) gets none, as in gym-pybullet-drones.

    Args:
        pos: (N, 3) m.
        rot: (N, 3, 3) body → world.
        thrusts: (N, 4) N per rotor.
        rotor_positions: (4, 3) m in the body frame.
        prop_radius: m.
        coefficient: C.
        max_gain: cap on Δf / f.
    """
    arm = np.einsum("nij,rj->nri", rot, rotor_positions)  # (N, 4, 3) rotor offsets, world
    height = pos[:, None, 2] + arm[:, :, 2]  # (N, 4) m
    gain = np.full_like(height, max_gain)
    up = height > 0.0
    gain[up] = np.minimum(coefficient * (prop_radius / (4.0 * height[up])) ** 2, max_gain)
    z_b = rot[:, :, 2]  # (N, 3) body z in world
    extra = thrusts * gain * (z_b[:, 2:3] > 0.0)  # (N, 4) N
    force = extra.sum(axis=1)[:, None] * z_b
    torque = np.cross(arm, extra[:, :, None] * z_b[:, None, :]).sum(axis=1)
    return force, torque
