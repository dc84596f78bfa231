"""The linearised separation rows of one replan in the free variables (QP and SOCP backends).

Row (q, k) is a_q·(R_q A_s z)[k] >= its bound, for each neighbour interval q and control point k:
the half-spaces of :mod:`mjswarm.atomica.linearise` written on the solver's variables, in scaled
units. Both convex backends build them the same way.
"""

from __future__ import annotations

import numpy as np

from mjswarm.atomica.problem import NP, SEP_MARGIN, Subproblem
from mjswarm.curves import bernstein


class SeparationRows:
    """The linearised separation rows of one replan in the free variables w (QP and SOCP).

    Row (q, k) is a_q·(R_q A_s z)[k] >= its bound: R_q (the interval's restriction) varies, A_s
    (the segment's map) is constant, so R_q A_s and the fixed initial points' part are computed
    once per replan, and each CCP iteration only weights them by its directions a_q.
    """

    def __init__(self, sub: Subproblem, a_seg: np.ndarray, f_seg: np.ndarray) -> None:
        """Rows of sub's intervals; a_seg (Q, 8, nz), f_seg (Q, 8, 3): their segments' maps."""
        iv = sub.iv
        rmat, x_init = iv.rmat, sub.x_init
        if (
            bernstein.HAVE_NUMBA
            and a_seg.shape[2] > 1  # a single column is summed otherwise (a contiguous pair)
            and all(a.flags.c_contiguous for a in (rmat, a_seg, f_seg, x_init))
        ):
            self.q_lin = np.empty((rmat.shape[0], NP, a_seg.shape[2]))
            self.q_off = np.empty((rmat.shape[0], NP, 3))
            _restricted_rows(rmat, a_seg, f_seg, x_init, self.q_lin, self.q_off)
        else:  # the numpy path, which the kernel reproduces for these layouts (tested)
            self.q_lin = np.einsum("qij,qjn->qin", rmat, a_seg)  # (Q, 8, nz)
            self.q_off = np.einsum("qij,qjp,pd->qid", rmat, f_seg, x_init)  # (Q, 8, 3)
        self.nb_rel = (iv.nb_ctrl - sub.p0) / sub.length  # (Q, 8, 3)
        self.length = sub.length

    def matrix(self, a_dir: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """(8 Q, 3 nz) the rows' coefficients on w for directions a_dir (Q, 3), into ``out``."""
        nz = self.q_lin.shape[2]
        if out is None:
            out = np.empty((self.q_lin.shape[0] * NP, 3 * nz))
        if bernstein.HAVE_NUMBA:  # one product per entry: the same bits in any order
            _row_matrix(self.q_lin, a_dir, out)
        else:
            out[:] = np.einsum("qkn,qd->qkdn", self.q_lin, a_dir).reshape(-1, 3 * nz)
        return out

    def bounds(self, a_dir: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """(8 Q,) the rows' lower bounds: rhs (m) plus the solve's margin, in scaled units."""
        bound = (rhs + SEP_MARGIN) / self.length
        if bernstein.HAVE_NUMBA and all(
            a.flags.c_contiguous for a in (a_dir, self.nb_rel, self.q_off)
        ):
            out = np.empty(self.nb_rel.shape[0] * NP)
            _row_bounds(bound, self.nb_rel, self.q_off, a_dir, out)
            return out
        return (  # the numpy path, which the kernel reproduces for C-ordered arrays (tested)
            bound[:, None]
            + np.einsum("qkd,qd->qk", self.nb_rel, a_dir)
            - np.einsum("qkd,qd->qk", self.q_off, a_dir)
        ).ravel()


def _restricted_rows(
    rmat: np.ndarray,
    a_seg: np.ndarray,
    f_seg: np.ndarray,
    x_init: np.ndarray,
    q_lin: np.ndarray,
    q_off: np.ndarray,
) -> None:
    """q_lin = R·A_s (Q, 8, nz) and q_off = R·F_s·x_init (Q, 8, 3), summed as np.einsum sums them.

    For C-ordered operands (nz > 1) einsum's innermost loop runs along n (resp. d) and the
    reduction runs outside it in order: Σ_j from j = 0 (resp. j, then p), each term
    (resp. (r·f)·x) added to the running total.
    """
    for q in range(rmat.shape[0]):
        for i in range(rmat.shape[1]):
            for n in range(a_seg.shape[2]):
                acc = 0.0
                for j in range(rmat.shape[2]):
                    acc = rmat[q, i, j] * a_seg[q, j, n] + acc
                q_lin[q, i, n] = acc
            for d in range(3):
                acc = 0.0
                for j in range(rmat.shape[2]):
                    for p in range(f_seg.shape[2]):
                        acc = (rmat[q, i, j] * f_seg[q, j, p]) * x_init[p, d] + acc
                q_off[q, i, d] = acc


def _row_matrix(q_lin: np.ndarray, a_dir: np.ndarray, out: np.ndarray) -> None:
    """out[8q + k, nz·d + n] = q_lin[q, k, n]·a_dir[q, d] (SeparationRows.matrix)."""
    nz = q_lin.shape[2]
    for q in range(q_lin.shape[0]):
        for k in range(q_lin.shape[1]):
            r = q * q_lin.shape[1] + k
            for d in range(3):
                a = a_dir[q, d]
                for n in range(nz):
                    out[r, d * nz + n] = q_lin[q, k, n] * a


def _row_bounds(
    bound: np.ndarray, nb_rel: np.ndarray, q_off: np.ndarray, a_dir: np.ndarray, out: np.ndarray
) -> None:
    """out[8q + k] = (bound[q] + nb_rel[q, k]·a) − q_off[q, k]·a for a = a_dir[q].

    Each 3-vector dot as np.einsum("qkd,qd->qk") sums C-ordered operands
    (:func:`bernstein.einsum_dot3`).
    """
    for q in range(nb_rel.shape[0]):
        a0, a1, a2 = a_dir[q, 0], a_dir[q, 1], a_dir[q, 2]
        for k in range(nb_rel.shape[1]):
            x, y = nb_rel[q, k], q_off[q, k]
            nb = bernstein.einsum_dot3(x[0], x[1], x[2], a0, a1, a2)
            off = bernstein.einsum_dot3(y[0], y[1], y[2], a0, a1, a2)
            out[q * nb_rel.shape[1] + k] = (bound[q] + nb) - off


if bernstein.HAVE_NUMBA:
    _row_matrix = bernstein.numba.njit(cache=True, fastmath=False, nogil=True)(_row_matrix)
    _restricted_rows = bernstein.numba.njit(cache=True, fastmath=False, nogil=True)(
        _restricted_rows
    )
    _row_bounds = bernstein.numba.njit(cache=True, fastmath=False, nogil=True)(_row_bounds)
