"""Trajectory: an absolute-time piecewise Bernstein curve of degree 7 that hovers outside its knots.

Before its first knot a trajectory sits at its first point, after its last knot at its final point,
with zero derivatives (a plan ends at rest, so the extension is dynamically feasible).
"""

from __future__ import annotations

import math

import numpy as np

from mjswarm.curves import bernstein

DEGREE = 7
KNOT_TOL = 1e-9  # s, knots closer than this are the same knot


def _evaluate(
    stack: np.ndarray,
    seg: np.ndarray,
    up: np.ndarray,
    down: np.ndarray,
    coef: np.ndarray,
    outside: np.ndarray,
    out: np.ndarray,
) -> None:
    """Fill out (R, K, 3) with derivatives 0..R−1 at K times, as Trajectory.sample's numpy path.

    Derivative r at time k is Σ_j ((C(n, j)·u^j)·(1 − u)^(n−j))·P_r[seg, j] with n = DEGREE − r,
    summed over j in order from 0 (np.einsum's order for these layouts), and zero outside the
    knots for r > 0. ``up``, ``down`` (K, DEGREE+1) are u^j and (1 − u)^j, ``coef`` the
    binomial table (:func:`bernstein.binomial_table`), ``stack`` the padded control points.
    """
    for r in range(out.shape[0]):
        n = DEGREE - r
        for k in range(out.shape[1]):
            s = seg[k]
            for d in range(3):
                acc = 0.0
                for j in range(n + 1):
                    acc += coef[n, j] * up[k, j] * down[k, n - j] * stack[r, s, j, d]
                out[r, k, d] = 0.0 if r > 0 and outside[k] else acc


if bernstein.HAVE_NUMBA:
    _evaluate = bernstein.numba.njit(cache=True, fastmath=False, nogil=True)(_evaluate)


_INSIDE, _BEFORE, _AFTER = 0, 1, 2  # where a piece lies: within the knots, before, after
_NO_MATRICES = np.empty((0, DEGREE + 1, DEGREE + 1))


def _clip01(x: float) -> float:
    """np.clip(x, 0.0, 1.0) for one float, as numpy computes it (NaN and −0 kept)."""
    if x < 0.0:
        return 0.0
    return 1.0 if x > 1.0 else x


def _durations(knots: np.ndarray, h: np.ndarray) -> int:
    """Fill h with knots[1:] − knots[:-1]; 0 if a knot is not finite, 1 if some h <= 0, else 2."""
    for i in range(knots.shape[0]):
        if not math.isfinite(knots[i]):
            return 0
    increasing = True
    for i in range(h.shape[0]):
        h[i] = knots[i + 1] - knots[i]
        increasing = increasing and h[i] > 0.0
    return 2 if increasing else 1


def _bounds(pts: np.ndarray, out: np.ndarray) -> None:
    """Fill out (2, 3) with the per-axis min and max of pts (K, 3) (finite: a trajectory's)."""
    for d in range(3):
        lo = hi = pts[0, d]
        for k in range(1, pts.shape[0]):
            x = pts[k, d]
            lo = x if x < lo else lo
            hi = x if x > hi else hi
        out[0, d], out[1, d] = lo, hi


def _locate(
    knots: np.ndarray,
    h: np.ndarray,
    ts: np.ndarray,
    seg: np.ndarray,
    u: np.ndarray,
    outside: np.ndarray,
) -> bool:
    """Fill seg, u, outside (K,) for times ts (K,) as Trajectory.sample's numpy path does.

    seg: the segment holding t (the last knot <= t, clipped to the segments), u its local time
    clipped to [0, 1], outside whether it was clipped. False (and nothing filled) if some t is
    not finite.
    """
    for k in range(ts.shape[0]):
        if not math.isfinite(ts[k]):
            return False
    last = h.shape[0] - 1
    for k in range(ts.shape[0]):
        t = ts[k]
        lo, hi = 0, knots.shape[0]  # searchsorted(knots, t, side="right"): knots <= t
        while lo < hi:
            mid = (lo + hi) // 2
            if knots[mid] <= t:
                lo = mid + 1
            else:
                hi = mid
        s = min(max(lo - 1, 0), last)
        x = (t - knots[s]) / h[s]
        seg[k], outside[k], u[k] = s, x < 0.0 or x > 1.0, _clip01(x)
    return True


def _piece_kinds(
    knots: np.ndarray,
    h: np.ndarray,
    const: np.ndarray,
    breaks: np.ndarray,
    t_start: float,
    t_end: float,
    seg: np.ndarray,
    u0: np.ndarray,
    u1: np.ndarray,
    full: np.ndarray,
    where: np.ndarray,
) -> bool:
    """Fill seg, u0, u1, full (a copied segment) and where (_INSIDE, _BEFORE, _AFTER) per piece.

    The same floating-point operations as Trajectory.pieces_on's numpy path, one piece at a
    time. Returns whether a partial piece lies within the knots: numpy's path restricts the
    partial pieces (all of them, as one batch) only then.
    """
    m = h.shape[0]
    restricted = False
    for k in range(breaks.shape[0] - 1):
        a, b = breaks[k], breaks[k + 1]
        s = min(max(np.searchsorted(knots, 0.5 * (a + b), side="right") - 1, 0), m - 1)
        hk = h[s]
        seg[k] = s
        u0[k] = _clip01((a - knots[s]) / hk)
        u1[k] = _clip01((b - knots[s]) / hk)
        full[k] = (u0[k] <= KNOT_TOL / hk and u1[k] >= 1.0 - KNOT_TOL / hk) or const[s]
        where[k] = _BEFORE if b <= t_start + KNOT_TOL else _INSIDE
        if a >= t_end - KNOT_TOL:  # numpy's path writes these last
            where[k] = _AFTER
        restricted = restricted or (not full[k] and where[k] == _INSIDE)
    return restricted


def _assemble_pieces(
    ctrl: np.ndarray,
    seg: np.ndarray,
    full: np.ndarray,
    where: np.ndarray,
    rm: np.ndarray,
    out: np.ndarray,
) -> None:
    """Fill out (Q, DEGREE+1, 3) with each piece's control points, as pieces_on's numpy path.

    Hover pieces before / after the knots get the first / last point, full ones a copy of
    their segment, the rest R·P (rm's rows are the partial pieces in order; each sum taken in
    order, as np.einsum does for these layouts).
    """
    row = 0
    for k in range(out.shape[0]):
        s = seg[k]
        if where[k] != _INSIDE:
            src = ctrl[0, 0] if where[k] == _BEFORE else ctrl[-1, -1]
            for i in range(DEGREE + 1):
                out[k, i] = src
        elif full[k]:
            out[k] = ctrl[s]
        else:
            for i in range(DEGREE + 1):
                for d in range(3):
                    acc = 0.0
                    for j in range(DEGREE + 1):
                        acc += rm[row, i, j] * ctrl[s, j, d]
                    out[k, i, d] = acc
        row += not full[k]


if bernstein.HAVE_NUMBA:
    _clip01 = bernstein.numba.njit(cache=True, nogil=True, inline="always")(_clip01)
    _locate = bernstein.numba.njit(cache=True, fastmath=False, nogil=True)(_locate)
    _durations = bernstein.numba.njit(cache=True, fastmath=False, nogil=True)(_durations)
    _bounds = bernstein.numba.njit(cache=True, fastmath=False, nogil=True)(_bounds)
    _piece_kinds = bernstein.numba.njit(cache=True, fastmath=False, nogil=True)(_piece_kinds)
    _assemble_pieces = bernstein.numba.njit(cache=True, fastmath=False, nogil=True)(
        _assemble_pieces
    )


class Trajectory:
    """Piecewise Bernstein curve in absolute time; hovers at its ends outside [t_start, t_end].

    Attributes:
        knots: (m+1,) s, strictly increasing.
        ctrl: (m, DEGREE+1, 3) m, control points of each segment.
    """

    __slots__ = ("knots", "ctrl", "_deriv", "_h", "_const", "_box", "_gap", "_stack")

    def __init__(self, knots: np.ndarray, ctrl: np.ndarray) -> None:
        """Validate and store ``knots`` (m+1,) s and ``ctrl`` (m, DEGREE+1, 3) m (read-only)."""
        k = np.array(knots, dtype=float)
        c = np.array(ctrl, dtype=float)
        if k.ndim != 1 or k.size < 2:
            raise ValueError(f"knots: expected a (m+1,) array with m >= 1, got shape {k.shape}")
        h = np.empty(k.size - 1)  # (m,) s, segment durations (private: never handed out)
        if bernstein.HAVE_NUMBA:
            knots_ok = _durations(k, h)  # np.diff's differences, and the two checks below
        else:
            finite = bool(np.isfinite(k).all())
            h[:] = np.diff(k)
            knots_ok = 0 if not finite else (1 if (h <= 0).any() else 2)
        if knots_ok == 0:
            raise ValueError("knots: expected finite times (s)")
        if knots_ok == 1:
            raise ValueError("knots: expected strictly increasing times (s)")
        if c.shape != (k.size - 1, DEGREE + 1, 3):
            raise ValueError(f"ctrl: expected shape ({k.size - 1}, {DEGREE + 1}, 3), got {c.shape}")
        if not bernstein.all_finite(c.reshape(-1)):
            raise ValueError("ctrl: expected finite control points (m)")
        k.setflags(write=False)
        c.setflags(write=False)
        self.knots = k
        self.ctrl = c
        self._deriv: list[np.ndarray] = []  # control points of derivatives 0, 1, ... (as used)
        self._h = h
        self._const: np.ndarray | None = None  # (m,) bool, segments with all points equal
        self._box: np.ndarray | None = None  # (2, 3) lo, hi of the control points
        self._gap: float | None = None  # continuity_gap, computed once
        self._stack: np.ndarray | None = None  # _deriv_stack, grown as used

    # ----------------------------------------------------------------- construction
    @staticmethod
    def hover(position: np.ndarray, t0: float, duration: float = 1.0) -> Trajectory:
        """One constant segment at ``position`` (3,) m on [t0, t0 + duration] s."""
        p = np.asarray(position, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"position: expected a finite (3,) array (m), got {position!r}")
        if not (np.isfinite(t0) and np.isfinite(duration) and duration > 0):
            raise ValueError(f"duration: expected a finite duration > 0 s, got {duration!r}")
        return Trajectory(np.array([t0, t0 + duration]), np.broadcast_to(p, (1, DEGREE + 1, 3)))

    # ----------------------------------------------------------------- properties
    @property
    def t_start(self) -> float:
        """First knot (s)."""
        return float(self.knots[0])

    @property
    def t_end(self) -> float:
        """Last knot (s); after it the trajectory hovers at :attr:`final_position`."""
        return float(self.knots[-1])

    @property
    def final_position(self) -> np.ndarray:
        """(3,) m, where the trajectory hovers after its last knot."""
        return self.ctrl[-1, -1].copy()

    @property
    def initial_position(self) -> np.ndarray:
        """(3,) m, where the trajectory hovers before its first knot."""
        return self.ctrl[0, 0].copy()

    @property
    def n_segments(self) -> int:
        """Number of polynomial segments m."""
        return int(self.ctrl.shape[0])

    @property
    def durations(self) -> np.ndarray:
        """(m,) s, segment durations."""
        return np.diff(self.knots)

    def __repr__(self) -> str:
        return f"Trajectory(m={self.n_segments}, t=[{self.t_start:.4f}, {self.t_end:.4f}] s)"

    def __reduce__(self) -> tuple[type[Trajectory], tuple[np.ndarray, np.ndarray]]:
        """Pickled as its knots and control points (caches are rebuilt on use, the same values).

        A plan request sent to another process (:mod:`mjswarm.mission.planpool`) stays small.
        """
        return (Trajectory, (self.knots, self.ctrl))

    # ----------------------------------------------------------------- evaluation
    def _constant(self) -> np.ndarray:
        """(m,) bool: segments whose control points are all equal (a hover), computed once."""
        if self._const is None:
            self._const = np.all(self.ctrl == self.ctrl[:, :1], axis=(1, 2))
        return self._const

    def box(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) (3,) m: the axis-aligned box of every control point, computed once.

        The curve and every restriction of it (hover extensions included) lie inside: restricted
        control points are convex combinations of a segment's (:mod:`bernstein`).
        """
        if self._box is None:
            pts = self.ctrl.reshape(-1, 3)
            if bernstein.HAVE_NUMBA:  # min and max are exact: the same box either way
                self._box = np.empty((2, 3))
                _bounds(pts, self._box)
            else:
                self._box = np.stack((pts.min(axis=0), pts.max(axis=0)))
            self._box.setflags(write=False)
        return self._box[0], self._box[1]

    def box_array(self) -> np.ndarray:
        """(2, 3) m: :meth:`box` as one read-only array, rows lo and hi."""
        if self._box is None:
            self.box()
        return self._box

    def _derivs(self, order: int) -> list[np.ndarray]:
        """Control points of derivatives 0..order of every segment, each computed once."""
        for r in range(len(self._deriv), order + 1):
            self._deriv.append(bernstein.derivative_ctrl(self.ctrl, r, self._h))
        return self._deriv

    def sample(self, t: np.ndarray | float, order: int = 4) -> np.ndarray:
        """Position and derivatives up to ``order`` at times ``t``, vectorised.

        Args:
            t: (K,) s, any times (outside the knots the trajectory hovers).
            order: highest derivative (4 = snap), 0..7.

        Returns:
            (order+1, K, 3): position (m), velocity (m/s), acceleration (m/s²), jerk (m/s³),
            snap (m/s⁴) ...; a scalar ``t`` gives (order+1, 3).
        """
        if isinstance(order, bool) or not isinstance(order, int) or not 0 <= order <= DEGREE:
            raise ValueError(f"order: expected an integer in 0..{DEGREE}, got {order!r}")
        tt = np.asarray(t, dtype=float)
        ts = np.atleast_1d(tt).ravel()
        if bernstein.HAVE_NUMBA:
            seg, u = np.empty(ts.size, dtype=np.intp), np.empty(ts.size)
            outside = np.empty(ts.size, dtype=np.bool_)
            if not _locate(self.knots, self._h, ts, seg, u, outside):
                raise ValueError("t: expected finite times (s)")
        else:  # the numpy path, which _locate reproduces (tested)
            if not np.all(np.isfinite(ts)):
                raise ValueError("t: expected finite times (s)")
            seg = np.clip(
                np.searchsorted(self.knots, ts, side="right") - 1, 0, self.n_segments - 1
            )
            u = (ts - self.knots[seg]) / self._h[seg]
            outside = (u < 0.0) | (u > 1.0)
            u = np.clip(u, 0.0, 1.0)
        out = np.empty((order + 1, ts.size, 3))
        if bernstein.HAVE_NUMBA:
            up, down = bernstein.powers(DEGREE, u)  # numpy's pow: the same bits as bases()
            table = bernstein.binomial_table(DEGREE)
            _evaluate(self._deriv_stack(order), seg, up, down, table, outside, out)
        else:  # the numpy path, which the kernel reproduces bit for bit (tested)
            der = self._derivs(order)
            for r, b in enumerate(bernstein.bases(DEGREE, u, order + 1)):  # b: (K, n+1-r)
                out[r] = np.einsum("kj,kjd->kd", b, der[r][seg])
                if r > 0:
                    out[r][outside] = 0.0
        return out[:, 0] if tt.ndim == 0 else out

    def _deriv_stack(self, order: int) -> np.ndarray:
        """(order+1, m, DEGREE+1, 3) the derivatives' control points, zero-padded, for _evaluate."""
        if self._stack is None or self._stack.shape[0] <= order:
            self._stack = bernstein.derivative_stack(self.ctrl, order, self._h)
        return self._stack

    # ----------------------------------------------------------------- editing
    def _pieces(self, t0: float, t1: float) -> tuple[np.ndarray, np.ndarray]:
        """Knots and control points of this curve (with hover extension) on [t0, t1]."""
        inner = self.knots[(self.knots > t0 + KNOT_TOL) & (self.knots < t1 - KNOT_TOL)]
        knots = np.concatenate(([t0], inner, [t1]))
        return knots, self.pieces_on(knots)

    def pieces_on(self, breaks: np.ndarray) -> np.ndarray:
        """Control points (Q, DEGREE+1, 3) m of this curve on each interval of ``breaks`` (Q+1,) s.

        Each interval must lie within one segment or within the hover extension (split at the
        knots first); hover parts are constant segments. Exact: segments that coincide with an
        interval are copied, others restricted by the constant matrices of :mod:`bernstein`.
        """
        br = np.asarray(breaks, dtype=float)
        if bernstein.HAVE_NUMBA and br.ndim == 1 and br.size >= 2:
            return self._pieces_compiled(np.ascontiguousarray(br))
        a, b = br[:-1], br[1:]
        mid = 0.5 * (a + b)
        seg = np.clip(np.searchsorted(self.knots, mid, side="right") - 1, 0, self.n_segments - 1)
        h = self._h[seg]
        u0 = np.clip((a - self.knots[seg]) / h, 0.0, 1.0)
        u1 = np.clip((b - self.knots[seg]) / h, 0.0, 1.0)
        out = np.empty((a.size, DEGREE + 1, 3))
        full = (u0 <= KNOT_TOL / h) & (u1 >= 1.0 - KNOT_TOL / h)
        full |= self._constant()[seg]  # constant: copy
        out[full] = self.ctrl[seg[full]]
        part = ~full
        before = b <= self.t_start + KNOT_TOL
        after = a >= self.t_end - KNOT_TOL
        # Restricted as one batch, or not at all if each such piece is a hover overwritten below
        # (the batch is kept whole: numpy sums a batch of one in another order than a larger one).
        if np.any(part & ~before & ~after):
            rm = bernstein.restriction_matrices(DEGREE, u0[part], u1[part])
            out[part] = np.einsum("bij,bjd->bid", rm, self.ctrl[seg[part]])
        out[before] = self.ctrl[0, 0]
        out[after] = self.ctrl[-1, -1]
        return out

    def _pieces_compiled(self, br: np.ndarray) -> np.ndarray:
        """pieces_on by two compiled passes around numpy's restriction matrices (same bits)."""
        q = br.size - 1
        seg, u0, u1 = np.empty(q, dtype=np.int64), np.empty(q), np.empty(q)
        full, where = np.empty(q, dtype=np.bool_), np.empty(q, dtype=np.int8)
        k0, k1 = self.knots[0], self.knots[-1]
        restricted = _piece_kinds(
            self.knots, self._h, self._constant(), br, k0, k1, seg, u0, u1, full, where
        )
        rm = _NO_MATRICES
        if restricted:  # the whole batch of partial pieces, as numpy's path restricts it
            rm = bernstein.restriction_matrices(DEGREE, u0[~full], u1[~full])
        out = np.empty((q, DEGREE + 1, 3))
        _assemble_pieces(self.ctrl, seg, full, where, rm, out)
        return out

    def restrict(self, t0: float, t1: float) -> Trajectory:
        """This curve on [t0, t1] s (hover extension included), exactly; knots inside are kept."""
        if not (np.isfinite(t0) and np.isfinite(t1) and t1 > t0 + KNOT_TOL):
            raise ValueError(f"t0, t1: expected finite times with t1 > t0, got {t0!r}, {t1!r}")
        knots, ctrl = self._pieces(float(t0), float(t1))
        return Trajectory(knots, ctrl)

    def splice(self, new: Trajectory, t_s: float) -> Trajectory:
        """This curve on [t_start, t_s] followed by ``new`` (which starts at t_s); exact.

        If t_s is after t_end, the hover gap [t_end, t_s] becomes a constant segment; if t_s is at
        or before t_start, the result is ``new``.
        """
        if not isinstance(new, Trajectory):
            raise ValueError(f"new: expected a Trajectory, got {type(new).__name__}")
        if not np.isfinite(t_s) or abs(new.t_start - t_s) > 1e-6:
            raise ValueError(f"new: expected to start at t_s={t_s!r}, starts at {new.t_start!r}")
        if t_s <= self.t_start + KNOT_TOL:
            return new
        old_knots, old_ctrl = self._pieces(self.t_start, float(t_s))
        knots = np.concatenate((old_knots[:-1], [new.t_start], new.knots[1:]))
        return Trajectory(knots, np.concatenate((old_ctrl, new.ctrl)))

    def drop_before(self, t: float) -> Trajectory:
        """Forget whole segments that end before ``t`` s (keeps at least the last segment)."""
        keep = int(np.searchsorted(self.knots[1:], float(t) - KNOT_TOL, side="left"))
        keep = min(keep, self.n_segments - 1)
        if keep == 0:
            return self
        return Trajectory(self.knots[keep:], self.ctrl[keep:])

    def continuity_gap(self) -> float:
        """Largest position jump between consecutive segments (m); 0 for a continuous curve."""
        if self._gap is None:
            jumps = self.ctrl[1:, 0] - self.ctrl[:-1, -1]
            self._gap = float(np.max(np.linalg.norm(jumps, axis=-1))) if jumps.size else 0.0
        return self._gap


def common_intervals(
    a: Trajectory, b: Trajectory, t0: float, t1: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Common refinement of two curves on [t0, t1]: intervals where both are single polynomials.

    Returns:
        breaks (Q+1,) s, control points of ``a`` (Q, DEGREE+1, 3) m and of ``b`` (Q, DEGREE+1, 3)
        m on each interval (hover extensions included).
    """
    if not (np.isfinite(t0) and np.isfinite(t1) and t1 > t0 + KNOT_TOL):
        raise ValueError(f"t0, t1: expected finite times with t1 > t0, got {t0!r}, {t1!r}")
    ks = np.concatenate((a.knots, b.knots))
    inner = np.unique(ks[(ks > t0 + KNOT_TOL) & (ks < t1 - KNOT_TOL)])
    if inner.size > 1:
        inner = inner[np.concatenate(([True], np.diff(inner) > KNOT_TOL))]
    breaks = np.concatenate(([t0], inner, [t1]))
    return breaks, a.pieces_on(breaks), b.pieces_on(breaks)
