"""The SE(3) controller law drone by drone, compiled by numba (:mod:`mjswarm.flight.control`)."""

from __future__ import annotations

import math

import numba
import numpy as np


def se3_kernel(
    pos: np.ndarray,
    vel: np.ndarray,
    quat: np.ndarray,
    omega: np.ndarray,
    rpos: np.ndarray,
    rvel: np.ndarray,
    racc: np.ndarray,
    rjerk: np.ndarray,
    rsnap: np.ndarray,
    ryaw: np.ndarray,
    kmat: np.ndarray,
    gmat: np.ndarray,
    inv_t: np.ndarray,
    consts: np.ndarray,
    wrench: np.ndarray,
    thrusts: np.ndarray,
) -> bool:
    """The controller law drone by drone (compiled by numba): fills ``wrench`` and ``thrusts``.

    Same maths and constants as the numpy path: ``kmat`` (16, 3) maps [p, v, p_d, v_d, a_d, 1]
    to the desired specific force, ``gmat`` (42, 3) maps the moment features, ``inv_t`` (4, 4)
    maps a wrench row to rotor thrusts, ``consts`` = [mass kg, cos and tan of the tilt limit,
    vertical floor m/s², feed-forward flag, fmin N, fmax N]. ``wrench`` (N, 4) gets [T, M] in N
    and N·m, ``thrusts`` (N, 4) N the unsaturated ``wrench @ inv_t``. Returns True if any rotor
    leaves its range (the caller then runs the priority allocation).
    """
    mass, cos_tilt, tan_tilt, az_min, ff, fmin, fmax = consts[0:7]
    acc = np.empty(3)
    rot = np.empty((3, 3))
    rdt = np.empty((3, 3))
    feat = np.zeros(42)
    saturated = False
    for i in range(pos.shape[0]):
        _rotation(quat, i, rot)
        c = _desired_acc(i, pos, vel, rpos, rvel, racc, kmat, cos_tilt, tan_tilt, az_min, acc)
        _moment_features(i, rot, acc, c, ryaw, rjerk, rsnap, omega, ff, rdt, feat)
        if _wrench_thrusts(i, feat, gmat, mass, acc, rot, inv_t, fmin, fmax, wrench, thrusts):
            saturated = True
    return saturated


def _rotation(quat: np.ndarray, i: int, rot: np.ndarray) -> None:
    """Drone i's rotation matrix into ``rot`` (3, 3), from its quaternion (w, x, y, z)."""
    w, x, y, z = quat[i, 0], quat[i, 1], quat[i, 2], quat[i, 3]
    rot[0, 0] = w * w + x * x - y * y - z * z
    rot[1, 1] = w * w - x * x + y * y - z * z
    rot[2, 2] = w * w - x * x - y * y + z * z
    rot[0, 1] = 2.0 * (x * y - w * z)
    rot[1, 0] = 2.0 * (x * y + w * z)
    rot[0, 2] = 2.0 * (x * z + w * y)
    rot[2, 0] = 2.0 * (x * z - w * y)
    rot[1, 2] = 2.0 * (y * z - w * x)
    rot[2, 1] = 2.0 * (y * z + w * x)


def _desired_acc(
    i: int,
    pos: np.ndarray,
    vel: np.ndarray,
    rpos: np.ndarray,
    rvel: np.ndarray,
    racc: np.ndarray,
    kmat: np.ndarray,
    cos_tilt: float,
    tan_tilt: float,
    az_min: float,
    acc: np.ndarray,
) -> float:
    """Drone i's desired specific force into ``acc`` (3,) m/s² (floored, tilt capped); its norm."""
    for k in range(3):
        acc[k] = (
            pos[i, k] * kmat[k, k]
            + vel[i, k] * kmat[3 + k, k]
            + rpos[i, k] * kmat[6 + k, k]
            + rvel[i, k] * kmat[9 + k, k]
            + racc[i, k]
            + kmat[15, k]
        )
    c = math.sqrt(acc[0] * acc[0] + acc[1] * acc[1] + acc[2] * acc[2])
    if acc[2] < cos_tilt * c or acc[2] < az_min:  # floor the vertical, cap the tilt
        az = max(acc[2], az_min)
        acc[2] = az
        h2 = acc[0] * acc[0] + acc[1] * acc[1]
        lim = az * tan_tilt
        scale = lim / math.sqrt(max(h2, lim * lim))
        acc[0] *= scale
        acc[1] *= scale
        c = math.sqrt(acc[0] * acc[0] + acc[1] * acc[1] + acc[2] * acc[2])
    return c


def _moment_features(
    i: int,
    rot: np.ndarray,
    acc: np.ndarray,
    c: float,
    ryaw: np.ndarray,
    rjerk: np.ndarray,
    rsnap: np.ndarray,
    omega: np.ndarray,
    ff: float,
    rdt: np.ndarray,
    feat: np.ndarray,
) -> None:
    """Drone i's moment features into ``feat`` (42,): Q = Rdᵀ R, Ω, Ωd, Ω̇d and the Ω products.

    ``rdt`` (3, 3) receives Rdᵀ, the desired attitude from ``acc`` (norm ``c``) and the yaw.
    """
    cinv = 1.0 / c
    z1, z2, z3 = acc[0] * cinv, acc[1] * cinv, acc[2] * cinv
    cy, sy = math.cos(ryaw[i]), math.sin(ryaw[i])
    wy = z1 * sy - z2 * cy
    inv = 1.0 / math.sqrt(z3 * z3 + wy * wy)
    y1, y2, y3 = -(z3 * inv) * sy, (z3 * inv) * cy, wy * inv
    rdt[0, 0], rdt[0, 1], rdt[0, 2] = y2 * z3 - y3 * z2, y3 * z1 - y1 * z3, y1 * z2 - y2 * z1
    rdt[1, 0], rdt[1, 1], rdt[1, 2] = y1, y2, y3
    rdt[2, 0], rdt[2, 1], rdt[2, 2] = z1, z2, z3
    for r in range(3):  # Q = Rdᵀ R into the feature block
        for k in range(3):
            feat[5 * r + k] = rdt[r, 0] * rot[0, k] + rdt[r, 1] * rot[1, k] + rdt[r, 2] * rot[2, k]
    for k in range(18, 24):
        feat[k] = 0.0
    if ff:
        jb0 = rdt[0, 0] * rjerk[i, 0] + rdt[0, 1] * rjerk[i, 1] + rdt[0, 2] * rjerk[i, 2]
        jb1 = rdt[1, 0] * rjerk[i, 0] + rdt[1, 1] * rjerk[i, 1] + rdt[1, 2] * rjerk[i, 2]
        jb2 = rdt[2, 0] * rjerk[i, 0] + rdt[2, 1] * rjerk[i, 1] + rdt[2, 2] * rjerk[i, 2]
        sb0 = rdt[0, 0] * rsnap[i, 0] + rdt[0, 1] * rsnap[i, 1] + rdt[0, 2] * rsnap[i, 2]
        sb1 = rdt[1, 0] * rsnap[i, 0] + rdt[1, 1] * rsnap[i, 1] + rdt[1, 2] * rsnap[i, 2]
        k2 = jb2 * (cinv + cinv)
        ab0, ab1 = sb0 - jb0 * k2, sb1 - jb1 * k2
        # Ωd = (−jb_y, jb_x, 0)/c and Ω̇d = (−ab_y, ab_x, 0)/c, to the body frame: row @ Q
        for k in range(3):
            q0, q1 = feat[k], feat[5 + k]
            feat[18 + k] = -jb1 * cinv * q0 + jb0 * cinv * q1
            feat[21 + k] = -ab1 * cinv * q0 + ab0 * cinv * q1
    for k in range(3):
        feat[15 + k] = omega[i, k]
    for a in range(3):
        for b in range(6):
            feat[24 + 6 * a + b] = omega[i, a] * feat[15 + b]


def _wrench_thrusts(
    i: int,
    feat: np.ndarray,
    gmat: np.ndarray,
    mass: float,
    acc: np.ndarray,
    rot: np.ndarray,
    inv_t: np.ndarray,
    fmin: float,
    fmax: float,
    wrench: np.ndarray,
    thrusts: np.ndarray,
) -> bool:
    """Drone i's wrench [T, M] and unsaturated rotor thrusts; True if a rotor leaves its range."""
    for k in range(3):
        m = 0.0
        for f in range(42):
            m += feat[f] * gmat[f, k]
        wrench[i, 1 + k] = m
    wrench[i, 0] = mass * (acc[0] * rot[0, 2] + acc[1] * rot[1, 2] + acc[2] * rot[2, 2])
    saturated = False
    for r in range(4):
        f = 0.0
        for k in range(4):
            f += wrench[i, k] * inv_t[k, r]
        thrusts[i, r] = f
        if f > fmax or f < fmin:
            saturated = True
    return saturated


_step = numba.njit(cache=True, fastmath=False, nogil=True, inline="always")  # a step of the law
_rotation = _step(_rotation)
_desired_acc = _step(_desired_acc)
_moment_features = _step(_moment_features)
_wrench_thrusts = _step(_wrench_thrusts)
se3_kernel = numba.njit(cache=True, fastmath=False, nogil=True)(se3_kernel)
