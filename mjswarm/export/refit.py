"""Least-squares refit of a flown reference into few C³ degree-7 pieces (the firmware's budget).

The flown reference of a 10 s mission has ~50 pieces (one per replan period h); the Crazyflie's
trajectory memory holds 31. :func:`refit` fits a new piecewise Bernstein curve of degree 7 on its
own knots: least squares on position, velocity and acceleration samples of the reference, under
equality constraints that make position, velocity, acceleration and jerk continuous at every
joint and match the reference's state (rest) at both ends. Each fit is one equality-constrained
QP per axis, solved by DAQP through CasADi's ``conic`` (the QP solver of the planner's qp
backend, :mod:`mjswarm.atomica.qp`). Knots start uniform (:data:`START_PIECE` s apart, at least
:data:`MIN_PIECES`) and pieces whose position error is above the tolerance are halved, up to
:data:`~mjswarm.export.firmware.MAX_PIECES`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from mjswarm.atomica.qp import QP_SOLVER
from mjswarm.curves import bernstein
from mjswarm.curves.trajectory import DEGREE, Trajectory
from mjswarm.export.firmware import MAX_PIECES, MIN_PIECES

N = DEGREE  # degree of every piece
NP = DEGREE + 1  # control points per piece
START_PIECE = 0.5  # s, duration of the uniform pieces the refinement starts from
MIN_SPLIT = 0.05  # s, a piece shorter than this is not halved again
SAMPLE_DT = 0.005  # s, spacing of the least-squares samples (at least SAMPLES_MIN per piece)
SAMPLES_MIN = 24  # samples per piece, at least
CHECK_DT = 0.001  # s, spacing of the samples the errors are measured on
VEL_WEIGHT = 0.05  # s, weight of the velocity residual (m per m/s)
ACC_WEIGHT = 0.05**2  # s², weight of the acceleration residual (m per m/s²)
SNAP_WEIGHT = 1e-12  # regularisation by the snap energy (keeps the QP strictly convex)
EQ_TOL = 1e-7  # largest residual of a continuity row accepted, relative to its right-hand side
CONTINUITY = 3  # derivatives continuous at joints and matched at the ends: 0..3 (C³)
QP_OPTS: dict[str, Any] = {
    "daqp": {"primal_tol": 1e-12},
    "error_on_fail": False,
    "print_time": False,
}
_SOLVERS: dict[tuple[int, int], Any] = {}  # (variables, equality rows) -> conic


class RefitError(RuntimeError):
    """The QP solver failed on a refit, or its solution broke the continuity constraints."""


@dataclass(frozen=True, eq=False)  # eq=False: holds arrays
class Refit:
    """A refitted reference and how far it is from the reference it replaces."""

    trajectory: Trajectory  # the refit, knots from t0 (the export's time 0) to t1, absolute s
    pos_error: float  # m, largest ‖p_fit − p_ref‖ on [t0, t1] (CHECK_DT samples)
    vel_error: float  # m/s, largest ‖v_fit − v_ref‖
    acc_error: float  # m/s², largest ‖a_fit − a_ref‖
    iterations: int  # fits run by the refinement

    @property
    def pieces(self) -> int:
        """Number of pieces."""
        return self.trajectory.n_segments

    @property
    def durations(self) -> np.ndarray:
        """(K,) s, piece durations."""
        return self.trajectory.durations


def refit(
    reference: Trajectory,
    t0: float,
    t1: float,
    tol: float,
    max_pieces: int = MAX_PIECES,
) -> Refit:
    """Refit ``reference`` on [t0, t1] s into at most ``max_pieces`` C³ pieces.

    Starts from uniform knots and halves every piece whose largest position error exceeds
    ``tol`` m (the worst first, while fewer than ``max_pieces``), until none does or none can
    be halved. Whether the result is good enough is the checks' decision (:mod:`.checks`).

    Args:
        reference: the flown reference (absolute time); outside its knots it hovers.
        t0: s, start of the export (the mission's start, 0).
        t1: s, end of the export (the reference is at rest from there on), > t0.
        tol: m, position error that sends a piece to be halved.
        max_pieces: at most this many pieces (>= MIN_PIECES).

    Raises:
        RefitError: the QP solver failed.
        ValueError: t1 <= t0 or max_pieces < MIN_PIECES.
    """
    if not (math.isfinite(t0) and math.isfinite(t1) and t1 > t0):
        raise ValueError(f"t0, t1: expected finite times with t1 > t0, got {t0!r}, {t1!r}")
    if max_pieces < MIN_PIECES:
        raise ValueError(f"max_pieces: expected >= {MIN_PIECES}, got {max_pieces}")
    count = min(max_pieces, max(MIN_PIECES, math.ceil((t1 - t0) / START_PIECE - 1e-9)))
    knots = np.linspace(t0, t1, count + 1)
    iterations = 0
    while True:
        fit = Trajectory(knots, fit_pieces(reference, knots))
        iterations += 1
        worst = piece_errors(reference, fit)
        split = _to_split(worst, np.diff(knots), tol, max_pieces - (knots.size - 1))
        if not split.size:
            break
        mids = 0.5 * (knots[split] + knots[split + 1])
        knots = np.sort(np.concatenate((knots, mids)))
    pos, vel, acc = refit_errors(reference, fit)
    return Refit(fit, pos, vel, acc, iterations)


def _to_split(worst: np.ndarray, h: np.ndarray, tol: float, room: int) -> np.ndarray:
    """Indices of pieces to halve: error > tol, long enough, the worst first, ``room`` of them."""
    over = np.flatnonzero((worst > tol) & (h >= 2 * MIN_SPLIT))
    if room <= 0 or not over.size:
        return over[:0]
    return np.sort(over[np.argsort(-worst[over], kind="stable")][:room])


def fit_pieces(reference: Trajectory, knots: np.ndarray) -> np.ndarray:
    """Control points (K, NP, 3) m of the C³ least-squares fit of ``reference`` on ``knots``.

    Args:
        reference: the curve to fit (absolute time, hover outside its knots).
        knots: (K+1,) s, increasing, K >= 1.

    Raises:
        RefitError: the QP solver failed or broke the equality constraints.
    """
    knots = np.asarray(knots, dtype=float)
    h = np.diff(knots)
    a_ls, times = _design(knots)
    targets = reference.sample(times, 2)  # (3, S, 3): position, velocity, acceleration
    b_ls = np.concatenate((targets[0], VEL_WEIGHT * targets[1], ACC_WEIGHT * targets[2]))
    hess = a_ls.T @ a_ls + SNAP_WEIGHT * _snap_energy(h)
    a_eq, b_eq = _equalities(reference, knots)
    solver = _solver(hess.shape[0], a_eq.shape[0])
    out = np.empty((h.size, NP, 3))
    for d in range(3):
        sol = solver(h=hess, g=-(a_ls.T @ b_ls[:, d]), a=a_eq, lba=b_eq[:, d], uba=b_eq[:, d])
        if not solver.stats()["success"]:
            raise RefitError(f"QP solver {QP_SOLVER} failed: {solver.stats()['return_status']}")
        z = np.asarray(sol["x"]).ravel()
        residual = np.max(np.abs(a_eq @ z - b_eq[:, d]), initial=0.0)
        scale = max(1.0, float(np.max(np.abs(b_eq[:, d]), initial=0.0)))
        if not (np.all(np.isfinite(z)) and residual <= EQ_TOL * scale):
            raise RefitError(f"QP solver {QP_SOLVER}: continuity residual {residual:.2e}")
        out[:, :, d] = z.reshape(h.size, NP)
    return out


def _solver(n_x: int, rows: int) -> Any:
    """The cached DAQP conic instance for ``n_x`` variables and ``rows`` equality rows."""
    key = (n_x, rows)
    if key not in _SOLVERS:
        sp = {"h": ca.Sparsity.dense(n_x, n_x), "a": ca.Sparsity.dense(rows, n_x)}
        _SOLVERS[key] = ca.conic(f"export_refit_{n_x}_{rows}", QP_SOLVER, sp, QP_OPTS)
    return _SOLVERS[key]


def _design(knots: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rows (3S, K·NP) and their sample times (S,) s.

    Rows: position, weighted velocity and weighted acceleration at the S sample times; a
    piece's samples include its ends.
    """
    h = np.diff(knots)
    counts = np.maximum(SAMPLES_MIN, np.ceil(h / SAMPLE_DT).astype(int) + 1)
    rows = int(counts.sum())
    a = np.zeros((3, rows, h.size * NP))
    times = np.empty(rows)
    r = 0
    for k, (hk, c) in enumerate(zip(h, counts, strict=True)):
        u = np.linspace(0.0, 1.0, c)
        cols = slice(k * NP, (k + 1) * NP)
        b = bernstein.bases(N, u, 3)
        for order, weight in ((0, 1.0), (1, VEL_WEIGHT), (2, ACC_WEIGHT)):
            a[order, r : r + c, cols] = (
                weight * b[order] @ bernstein.derivative_matrix(N, order, hk)
            )
        times[r : r + c] = knots[k] + u * hk
        r += c
    return a.reshape(3 * rows, -1), times


def _snap_energy(h: np.ndarray) -> np.ndarray:
    """Block-diagonal (K·NP, K·NP) ∫‖snap‖² dt per axis, normalised per piece by h^7."""
    out = np.zeros((h.size * NP, h.size * NP))
    for k in range(h.size):
        out[k * NP : (k + 1) * NP, k * NP : (k + 1) * NP] = bernstein.energy_matrix(N, 4, 1.0)
    return out


def _equalities(reference: Trajectory, knots: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows (E, K·NP) and right-hand sides (E, 3) of C³ joints and the end states.

    Derivative r is written as h̄^r times its value (h̄ the mean piece duration), so that every
    row is O(1) in the control points: continuity (h̄/h_k)^r Δ^r P_k[end] = (h̄/h_k+1)^r
    Δ^r P_k+1[0]; the ends match the reference's derivatives 0..3 at t0 and t1.
    """
    h = np.diff(knots)
    k_n = h.size
    hbar = float(np.mean(h))
    ends = reference.sample(np.array([knots[0], knots[-1]]), CONTINUITY)  # (4, 2, 3)
    rows, rhs = [], []
    for r in range(CONTINUITY + 1):
        dm = bernstein.difference_matrix(N, r) * (math.factorial(N) / math.factorial(N - r))
        first, last = dm[0], dm[-1]  # derivative r at u = 0 and u = 1 (times h^r)
        for k in range(k_n - 1):
            row = np.zeros(k_n * NP)
            row[k * NP : (k + 1) * NP] = (hbar / h[k]) ** r * last
            row[(k + 1) * NP : (k + 2) * NP] = -((hbar / h[k + 1]) ** r) * first
            rows.append(row)
            rhs.append(np.zeros(3))
        start = np.zeros(k_n * NP)
        start[:NP] = (hbar / h[0]) ** r * first
        end = np.zeros(k_n * NP)
        end[-NP:] = (hbar / h[-1]) ** r * last
        rows += [start, end]
        rhs += [hbar**r * ends[r, 0], hbar**r * ends[r, 1]]
    return np.array(rows), np.array(rhs)


def piece_errors(reference: Trajectory, fit: Trajectory) -> np.ndarray:
    """(K,) m, the largest position error of each piece of ``fit`` (CHECK_DT samples)."""
    out = np.empty(fit.n_segments)
    for k in range(fit.n_segments):
        a, b = fit.knots[k], fit.knots[k + 1]
        t = np.linspace(a, b, max(2, math.ceil((b - a) / CHECK_DT) + 1))
        err = fit.sample(t, 0)[0] - reference.sample(t, 0)[0]
        out[k] = float(np.max(np.linalg.norm(err, axis=1)))
    return out


def refit_errors(reference: Trajectory, fit: Trajectory) -> tuple[float, float, float]:
    """Largest position (m), velocity (m/s) and acceleration (m/s²) error of ``fit``."""
    t = np.linspace(fit.t_start, fit.t_end, math.ceil((fit.t_end - fit.t_start) / CHECK_DT) + 1)
    diff = fit.sample(t, 2) - reference.sample(t, 2)
    worst = np.max(np.linalg.norm(diff, axis=2), axis=1)
    return float(worst[0]), float(worst[1]), float(worst[2])
