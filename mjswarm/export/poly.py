"""Bernstein pieces → the firmware's ``poly4d``: power basis in local time, float32, Horner.

The Crazyflie firmware (``pptraj.h``/``pptraj.c``) stores a piece as four degree-7 polynomials
(x, y, z, yaw) in the power basis, constant term first, in the piece's *local* time
t ∈ [0, duration], all float32: 4·8 + 1 floats = 132 bytes. It evaluates them by Horner's rule in
float32 (``polyval``), derivatives by differentiating the coefficients in place
(``polyder``: p[i−1] = i·p[i]), and finds the piece of time t by subtracting the durations one by
one (``piecewise_eval``). :func:`horner32` and :func:`evaluate32` do the same operations in
numpy float32, so the fly-back and the checks see what the vehicle will fly.
"""

from __future__ import annotations

from functools import cache
from math import comb

import numpy as np

from mjswarm.curves.trajectory import DEGREE, Trajectory
from mjswarm.export.firmware import PIECE_FLOATS, PP_SIZE


@cache
def bernstein_to_power(n: int = DEGREE) -> np.ndarray:
    """(n+1, n+1) M with power coefficients c = M P in u ∈ [0, 1] of control points P.

    M[j, k] = C(n, k)·C(n − k, j − k)·(−1)^(j−k) for j >= k, else 0 (exact in float64 for n = 7).
    """
    m = np.zeros((n + 1, n + 1))
    for k in range(n + 1):
        for j in range(k, n + 1):
            m[j, k] = comb(n, k) * comb(n - k, j - k) * (-1) ** (j - k)
    m.setflags(write=False)
    return m


def power_coefficients(traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Durations (K,) s and float64 power coefficients (K, 3, PP_SIZE) in local time t (s).

    Piece k is p(t) = Σ_j coef[k, axis, j]·t^j for t ∈ [0, durations[k]]: the Bernstein form
    in u = t/h turned into powers of u (:func:`bernstein_to_power`), then scaled by h^−j.
    """
    h = traj.durations
    c_u = np.einsum("jk,mkd->mdj", bernstein_to_power(DEGREE), traj.ctrl)  # (K, 3, n+1)
    scale = h[:, None] ** -np.arange(PP_SIZE, dtype=float)[None, :]  # (K, n+1)
    return h, c_u * scale[:, None, :]


def poly4d_pieces(traj: Trajectory) -> np.ndarray:
    """(K, PIECE_FLOATS) float32 rows ``duration, x^0..x^7, y^0..y^7, z^0..z^7, yaw^0..yaw^7``.

    The Crazyswarm2 CSV row and the firmware's piece (as cflib packs it), yaw 0.
    """
    h, coef = power_coefficients(traj)
    rows = np.zeros((h.size, PIECE_FLOATS))
    rows[:, 0] = h
    rows[:, 1 : 1 + 3 * PP_SIZE] = coef.reshape(h.size, 3 * PP_SIZE)
    return rows.astype(np.float32)


def horner32(coef: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Evaluate float32 polynomials ``coef`` (..., PP_SIZE) at float32 ``t`` (...) like polyval.

    x = 0; for i = deg..0: x = x·t + p[i], every operation rounded to float32.
    """
    c = np.asarray(coef, dtype=np.float32)
    tt = np.asarray(t, dtype=np.float32)
    x = np.zeros(np.broadcast_shapes(c.shape[:-1], tt.shape), dtype=np.float32)
    for i in range(c.shape[-1] - 1, -1, -1):
        x = x * tt + c[..., i]
    return x


def polyder32(coef: np.ndarray) -> np.ndarray:
    """Derivative coefficients in float32 like pptraj.c's polyder: p[i−1] = i·p[i], p[deg] = 0."""
    c = np.asarray(coef, dtype=np.float32)
    out = np.zeros_like(c)
    for i in range(1, c.shape[-1]):
        out[..., i - 1] = np.float32(i) * c[..., i]
    return out


def locate32(durations: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Piece index, local float32 time and "finished" of float32 times ``t`` (S,) s.

    As piecewise_eval: walk the pieces subtracting each float32 duration while t > duration;
    past the last piece the trajectory holds the last piece's end (finished True).
    """
    d = np.asarray(durations, dtype=np.float32)
    local = np.asarray(t, dtype=np.float32).copy()
    piece = np.zeros(local.shape, dtype=np.intp)
    done = np.zeros(local.shape, dtype=bool)
    active = np.ones(local.shape, dtype=bool)
    for k in range(d.size):
        inside = active & (local <= d[k])
        piece[inside] = k
        active &= ~inside
        local[active] = local[active] - d[k]
    piece[active], done[active] = d.size - 1, True
    local[active] = d[-1]
    return piece, local, done


def evaluate32(rows: np.ndarray, t: np.ndarray, order: int = 4) -> np.ndarray:
    """Position and derivatives up to ``order`` of float32 pieces at trajectory times ``t``.

    Args:
        rows: (K, PIECE_FLOATS) float32, as :func:`poly4d_pieces`.
        t: (S,) s from the trajectory's start (evaluated as float32).
        order: highest derivative (4 = snap).

    Returns:
        (order+1, S, 3) float64 of the float32 values: m, m/s, m/s², ...; after the last piece
        the position holds its end and every derivative is 0 (the firmware's hover).
    """
    r = np.asarray(rows, dtype=np.float32)
    coef = r[:, 1 : 1 + 3 * PP_SIZE].reshape(-1, 3, PP_SIZE)
    piece, local, done = locate32(r[:, 0], t)
    out = np.empty((order + 1, local.size, 3))
    c = coef[piece]  # (S, 3, PP_SIZE)
    for k in range(order + 1):
        out[k] = horner32(c, local[:, None])
        if k > 0:
            out[k][done] = 0.0
        c = polyder32(c)
    return out


def evaluate64(traj: Trajectory, t: np.ndarray, order: int = 4) -> np.ndarray:
    """The float64 fit at trajectory times ``t`` (S,) s from its start: (order+1, S, 3)."""
    return traj.sample(traj.t_start + np.asarray(t, dtype=float), order)
