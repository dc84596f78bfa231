"""Bernstein polynomial algebra on numpy arrays (no CasADi): the numerics under trajectories.

A segment of degree n on [t_l, t_l + h] is ``p(t) = Σ_k B_k^n(u) P_k`` with ``u = (t − t_l)/h``.
Every function is pure; the constant matrices are cached per degree.
Control points are stored with the point index on axis −2: ``(..., n+1, d)``.
"""

from __future__ import annotations

import math
from functools import cache
from itertools import combinations
from math import comb, factorial

import numpy as np

try:
    import numba
except ImportError:  # pragma: no cover - numba is a declared dependency; numpy path remains
    numba = None

HAVE_NUMBA = numba is not None


def _check_degree(n: int, name: str = "n") -> None:
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 0:
        raise ValueError(f"{name}: expected an integer >= 0, got {n!r}")


def basis(n: int, u: np.ndarray | float) -> np.ndarray:
    """Bernstein basis B_k^n(u), shape (K, n+1) for u (K,) in [0, 1] (a scalar gives (n+1,))."""
    _check_degree(n)
    uu = np.asarray(u, dtype=float)
    flat = np.atleast_1d(uu)[:, None]
    k = np.arange(n + 1)
    out = _coef(n) * flat**k * (1.0 - flat) ** (n - k)
    return out[0] if uu.ndim == 0 else out


def bases(n: int, u: np.ndarray, count: int) -> list[np.ndarray]:
    """The bases of degrees n, n−1, …, n−count+1 at u (K,): each (K, degree+1), as :func:`basis`.

    The powers u^k and (1 − u)^k are computed once for all of them (the same ufunc calls on
    the same values, so each basis equals :func:`basis`'s bit for bit).
    """
    _check_degree(n)
    if not 1 <= count <= n + 1:
        raise ValueError(f"count: expected 1 <= count <= n+1={n + 1}, got {count!r}")
    up, down = powers(n, u)
    out = []
    for d in range(n, n - count, -1):
        out.append(_coef(d) * up[:, : d + 1] * down[:, d::-1])
    return out


def powers(n: int, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(K, n+1) u^k and (1 − u)^k, k = 0..n, for u (K,): the factors of every basis <= n."""
    flat = np.asarray(u, dtype=float).reshape(-1, 1)
    k = np.arange(n + 1)
    return flat**k, (1.0 - flat) ** k


@cache
def _coef(n: int) -> np.ndarray:
    """(n+1,) binomial coefficients C(n, k), read-only."""
    coef = np.array([comb(n, i) for i in range(n + 1)], dtype=float)
    coef.setflags(write=False)
    return coef


@cache
def binomial_table(n: int) -> np.ndarray:
    """(n+1, n+1) C(d, k) for d, k <= n (0 past d), read-only: every basis coefficient <= n."""
    table = np.zeros((n + 1, n + 1))
    for d in range(n + 1):
        table[d, : d + 1] = _coef(d)
    table.setflags(write=False)
    return table


@cache
def difference_matrix(n: int, r: int) -> np.ndarray:
    """Forward-difference operator Δ^r as an (n+1−r, n+1) matrix (no n!/(n−r)! or h factors)."""
    _check_degree(n)
    if not 0 <= r <= n:
        raise ValueError(f"r: expected 0 <= r <= n={n}, got {r}")
    d = np.eye(n + 1)
    for _ in range(r):
        d = d[1:] - d[:-1]
    d.setflags(write=False)
    return d


def derivative_matrix(n: int, r: int, h: float = 1.0) -> np.ndarray:
    """M_r = n!/(n−r)! · h^(−r) · Δ^r, (n+1−r, n+1): control points of the r-th derivative."""
    if not (np.isfinite(h) and h > 0):
        raise ValueError(f"h: expected a finite duration > 0 s, got {h!r}")
    return factorial(n) / factorial(n - r) * h ** (-r) * difference_matrix(n, r)


def derivative_ctrl(ctrl: np.ndarray, r: int, h: float | np.ndarray = 1.0) -> np.ndarray:
    """Control points of the r-th time derivative of segment(s) ``ctrl`` (..., n+1, d).

    Args:
        ctrl: (..., n+1, d) control points (m).
        r: derivative order.
        h: segment duration(s) (s), scalar or broadcastable to ctrl.shape[:-2].

    Returns:
        (..., n+1−r, d) control points (m/s^r).
    """
    ctrl = np.asarray(ctrl, dtype=float)
    n = ctrl.shape[-2] - 1
    dm = difference_matrix(n, r)
    scale = derivative_scale(n, r, h)
    return np.einsum("ij,...jd->...id", dm, ctrl) * np.asarray(scale)[..., None, None]


def derivative_scale(n: int, r: int, h: float | np.ndarray) -> np.ndarray:
    """n!/(n−r)! · h^(−r) (s^−r), the factor of Δ^r in :func:`derivative_ctrl`, for h (s)."""
    return factorial(n) / factorial(n - r) * np.asarray(h, dtype=float) ** (-r)


def derivative_stack(ctrl: np.ndarray, order: int, h: np.ndarray) -> np.ndarray:
    """Control points of derivatives 0..order of segments ``ctrl`` (m, n+1, 3), zero-padded.

    Returns (order+1, m, n+1, 3): entry r holds :func:`derivative_ctrl` (ctrl, r, h) in its
    first n+1−r points, bit for bit (its scales and its einsum's order: Σ_j over all n+1
    points, in order), computed in one compiled pass where numba is.
    """
    n = ctrl.shape[-2] - 1
    if not (HAVE_NUMBA and ctrl.flags.c_contiguous and ctrl.dtype == float):
        # einsum sums in another order for other layouts (e.g. the copy of a broadcast hover)
        out = np.zeros((order + 1, *ctrl.shape))
        for r in range(order + 1):
            out[r, :, : n + 1 - r] = derivative_ctrl(ctrl, r, h)
        return out
    scales = np.stack([derivative_scale(n, r, h) for r in range(order + 1)])
    out = np.empty((order + 1, *ctrl.shape))
    _derivative_kernel(ctrl, _difference_table(n), scales, out)
    return out


@cache
def _difference_table(n: int) -> np.ndarray:
    """(n+1, n+1, n+1) Δ^r zero-padded to n+1 rows, r = 0..n (read-only)."""
    table = np.zeros((n + 1, n + 1, n + 1))
    for r in range(n + 1):
        table[r, : n + 1 - r] = difference_matrix(n, r)
    table.setflags(write=False)
    return table


def _derivative_kernel(
    ctrl: np.ndarray, table: np.ndarray, scales: np.ndarray, out: np.ndarray
) -> None:
    """out[r, s, i] = (Σ_j Δ^r[i, j]·ctrl[s, j]) · scales[r, s] for i <= n−r, else 0."""
    size = ctrl.shape[1]
    for r in range(out.shape[0]):
        for s in range(ctrl.shape[0]):
            for i in range(size):
                for d in range(ctrl.shape[2]):
                    if i >= size - r:
                        out[r, s, i, d] = 0.0
                        continue
                    acc = 0.0
                    for j in range(size):
                        acc += table[r, i, j] * ctrl[s, j, d]
                    out[r, s, i, d] = acc * scales[r, s]


@cache
def gram_matrix(n: int) -> np.ndarray:
    """G[a, b] = ∫_0^1 B_a^n B_b^n du = C(n,a) C(n,b) / ((2n+1) C(2n, a+b)), (n+1, n+1)."""
    _check_degree(n)
    g = np.array(
        [
            [comb(n, a) * comb(n, b) / ((2 * n + 1) * comb(2 * n, a + b)) for b in range(n + 1)]
            for a in range(n + 1)
        ]
    )
    g.setflags(write=False)
    return g


def energy_matrix(n: int, r: int, h: float = 1.0) -> np.ndarray:
    """H_r = h · M_rᵀ G M_r, (n+1, n+1): ∫‖p^(r)‖² dt over one segment = Σ_axes Pᵀ H_r P.

    Scales as h^(1−2r) (h^(−7) for snap): callers optimising over it should normalise.
    """
    m = derivative_matrix(n, r, h)
    return h * m.T @ gram_matrix(n - r) @ m


@cache
def _restriction_tables(n: int) -> tuple[np.ndarray, ...]:
    k, i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), np.arange(n + 1), indexing="ij")
    e1 = n - k - j  # power of (1 − u0)
    e2 = i - j  # power of u1
    e3 = k - i + j  # power of (1 − u1)
    valid = (e1 >= 0) & (e2 >= 0) & (e3 >= 0)
    coef = np.zeros((n + 1,) * 3)
    for kk, ii, jj in zip(k[valid], i[valid], j[valid], strict=True):
        coef[kk, ii, jj] = comb(n - kk, jj) * comb(kk, ii - jj)
    clip = np.clip
    return coef, j, clip(e1, 0, n), clip(e2, 0, n), clip(e3, 0, n)


def restriction_matrices(n: int, u0: np.ndarray, u1: np.ndarray) -> np.ndarray:
    """Matrices R (B, n+1, n+1) with ``R @ P`` = control points of the segment on [u0, u1].

    Exact blossom form: row k is the blossom at (u0 × (n−k), u1 × k); for 0 <= u0 <= u1 <= 1 the
    entries are non-negative and rows sum to 1 (convex combinations: the sub-hull lies in the hull).

    Args:
        n: degree.
        u0: (B,) start of the sub-interval, in segment units [0, 1].
        u1: (B,) end of the sub-interval, in segment units [0, 1].
    """
    _check_degree(n)
    u0 = np.atleast_1d(np.asarray(u0, dtype=float))
    u1 = np.atleast_1d(np.asarray(u1, dtype=float))
    if u0.shape != u1.shape or u0.ndim != 1:
        raise ValueError(f"u0, u1: expected equal (B,) shapes, got {u0.shape} and {u1.shape}")
    coef, j, e1, e2, e3 = _restriction_tables(n)
    b = u0.shape[0]
    # u0^p, (1 − u0)^p, u1^p, (1 − u1)^p as one power call (elementwise: the same values)
    powers = np.concatenate((u0, 1.0 - u0, u1, 1.0 - u1))[:, None] ** np.arange(n + 1)
    pu0, qu0, pu1, qu1 = powers[:b], powers[b : 2 * b], powers[2 * b : 3 * b], powers[3 * b :]
    if HAVE_NUMBA and n == KERNEL_DEGREE:
        return _restriction_kernel(coef, j, e1, e2, e3, pu0, qu0, pu1, qu1)
    terms = coef * pu0[:, j] * qu0[:, e1] * pu1[:, e2] * qu1[:, e3]
    return terms.sum(axis=-1)


KERNEL_DEGREE = 7  # the degree whose restrictions are compiled (trajectories, the planner)


def _restriction_kernel(
    coef: np.ndarray,
    j: np.ndarray,
    e1: np.ndarray,
    e2: np.ndarray,
    e3: np.ndarray,
    pu0: np.ndarray,
    qu0: np.ndarray,
    pu1: np.ndarray,
    qu1: np.ndarray,
) -> np.ndarray:
    """The restriction matrices from the power tables, as numpy's path computes them (degree 7).

    Each entry is Σ_l coef·u0^j·(1−u0)^e1·u1^e2·(1−u1)^e3, the product taken left to right.
    numpy's ``terms.sum(axis=-1)`` adds the 8 terms one after another for a batch of two or
    more, and pairwise ((t0+t1)+(t2+t3))+((t4+t5)+(t6+t7)) for a batch of one: so does this.
    """
    batch, size = pu0.shape[0], coef.shape[0]
    out = np.empty((batch, size, size))
    t = np.empty(size)
    for b in range(batch):
        for k in range(size):
            for i in range(size):
                for w in range(size):
                    t[w] = (
                        coef[k, i, w]
                        * pu0[b, j[k, i, w]]
                        * qu0[b, e1[k, i, w]]
                        * pu1[b, e2[k, i, w]]
                        * qu1[b, e3[k, i, w]]
                    )
                if batch == 1:
                    out[b, k, i] = ((t[0] + t[1]) + (t[2] + t[3])) + ((t[4] + t[5]) + (t[6] + t[7]))
                else:
                    acc = t[0]
                    for w in range(1, size):
                        acc += t[w]
                    out[b, k, i] = acc
    return out


def restriction_matrix(n: int, u0: float, u1: float) -> np.ndarray:
    """Single (n+1, n+1) restriction matrix for [u0, u1] (see :func:`restriction_matrices`)."""
    return restriction_matrices(n, np.array([u0]), np.array([u1]))[0]


def restrict(ctrl: np.ndarray, u0: float, u1: float) -> np.ndarray:
    """Control points (n+1, d) of segment ``ctrl`` (n+1, d) restricted to [u0, u1] ⊂ [0, 1]."""
    ctrl = np.asarray(ctrl, dtype=float)
    return restriction_matrix(ctrl.shape[-2] - 1, u0, u1) @ ctrl


@cache
def elevation_matrix(n: int, k: int = 1) -> np.ndarray:
    """E (n+k+1, n+1) with ``E @ P`` = the same polynomial as degree n+k control points."""
    _check_degree(n)
    _check_degree(k, "k")
    e = np.eye(n + 1)
    for d in range(n, n + k):
        step = np.zeros((d + 2, d + 1))
        for i in range(d + 2):
            a = i / (d + 1)
            if i <= d:
                step[i, i] += 1.0 - a
            if i >= 1:
                step[i, i - 1] += a
        e = step @ e
    e.setflags(write=False)
    return e


def evaluate(ctrl: np.ndarray, u: np.ndarray | float) -> np.ndarray:
    """Evaluate a segment ``ctrl`` (n+1, d) at u (K,) in [0, 1]: (K, d) (scalar u gives (d,))."""
    ctrl = np.asarray(ctrl, dtype=float)
    return basis(ctrl.shape[-2] - 1, u) @ ctrl


@cache
def _hull_subsets(npts: int) -> tuple[np.ndarray, np.ndarray]:
    edges = np.array(list(combinations(range(npts), 2)), dtype=int).reshape(-1, 2)
    tris = np.array(list(combinations(range(npts), 3)), dtype=int).reshape(-1, 3)
    return edges, tris


def hull_closest_points(points: np.ndarray) -> np.ndarray:
    """Closest point to the origin of the convex hull of each point set, exactly.

    The closest point of a 3-D polytope lies in the relative interior of a vertex, edge or triangle
    of its points, where it is the affine closest point; so the answer is the shortest valid
    candidate over all vertices, clipped edges and triangles with non-negative barycentrics. If the
    origin lies inside a hull, that hull's answer is the zero vector. In 3-D with numba installed
    one compiled kernel does this (:func:`_hull_kernel`, bit-identical to the numpy path).

    Args:
        points: (B, K, d) point sets (m), d <= 3 (K <= 10 keeps this cheap).

    Returns:
        (B, d) closest points (m).
    """
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 3 or pts.shape[1] < 1 or not 1 <= pts.shape[2] <= 3:
        raise ValueError(f"points: expected shape (B, K, d<=3), got {pts.shape}")
    edges, tris = _hull_subsets(pts.shape[1])
    if HAVE_NUMBA and pts.shape[2] == 3:
        out = np.empty((pts.shape[0], 3))
        _hull_kernel(np.ascontiguousarray(pts), edges, tris, out)
        return out
    return _hull_closest_numpy(pts, edges, tris)


def any_hull_within(points: np.ndarray, bound: np.ndarray) -> bool:
    """True if some hull's closest point to the origin is within its bound (m).

    ``np.any(np.linalg.norm(hull_closest_points(points), axis=1) <= bound)`` for (B, K, 3)
    point sets and (B,) bounds, in one compiled pass when numba is installed (the norm summed as
    numpy sums three squares, (x₀² + x₁²) + x₂², so the answer is the same).
    """
    pts = np.asarray(points, dtype=float)
    if not (HAVE_NUMBA and pts.ndim == 3 and pts.shape[2] == 3 and pts.shape[1] >= 1):
        return bool(np.any(np.linalg.norm(hull_closest_points(pts), axis=1) <= bound))
    edges, tris = _hull_subsets(pts.shape[1])
    closest = np.empty((pts.shape[0], 3))
    _hull_kernel(np.ascontiguousarray(pts), edges, tris, closest)
    return bool(_any_within(closest, np.asarray(bound, dtype=float)))


def all_finite(x: np.ndarray) -> bool:
    """True if every element of the 1-D array ``x`` is finite (compiled: no temporary arrays)."""
    for v in x:
        if not math.isfinite(v):
            return False
    return True


def _any_within(closest: np.ndarray, bound: np.ndarray) -> bool:
    for b in range(closest.shape[0]):
        c0, c1, c2 = closest[b, 0], closest[b, 1], closest[b, 2]
        if math.sqrt((c0 * c0 + c1 * c1) + c2 * c2) <= bound[b]:
            return True
    return False


def _hull_closest_numpy(pts: np.ndarray, edges: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """:func:`hull_closest_points` in numpy: (B, K, d) point sets (m) -> (B, d) m."""
    b, _, d = pts.shape
    cands = [pts]
    if len(edges):
        p0, p1 = pts[:, edges[:, 0]], pts[:, edges[:, 1]]
        e = p1 - p0
        ee = np.einsum("bqd,bqd->bq", e, e)
        t = np.clip(-np.einsum("bqd,bqd->bq", p0, e) / np.where(ee > 0, ee, 1.0), 0.0, 1.0)
        cands.append(p0 + t[..., None] * e)
    if len(tris) and d == 3:
        a = pts[:, tris[:, 0]]
        e1 = pts[:, tris[:, 1]] - a
        e2 = pts[:, tris[:, 2]] - a
        g11 = np.einsum("bqd,bqd->bq", e1, e1)
        g12 = np.einsum("bqd,bqd->bq", e1, e2)
        g22 = np.einsum("bqd,bqd->bq", e2, e2)
        r1 = -np.einsum("bqd,bqd->bq", a, e1)
        r2 = -np.einsum("bqd,bqd->bq", a, e2)
        det = g11 * g22 - g12 * g12
        ok = det > 1e-12 * np.maximum(g11 * g22, 1e-300)
        sdet = np.where(ok, det, 1.0)
        s = (g22 * r1 - g12 * r2) / sdet
        w = (g11 * r2 - g12 * r1) / sdet
        ok &= (s >= 0) & (w >= 0) & (s + w <= 1)
        tri_pts = a + s[..., None] * e1 + w[..., None] * e2
        tri_pts[~ok] = np.inf
        cands.append(tri_pts)
    allc = np.concatenate(cands, axis=1)
    norms = np.einsum("bqd,bqd->bq", allc, allc)
    best = allc[np.arange(b), np.argmin(norms, axis=1)]
    # Origin inside the hull: the best boundary candidate does not separate the hull from 0.
    bb = np.einsum("bd,bd->b", best, best)
    support = np.einsum("bkd,bd->bk", pts, best).min(axis=1)
    inside = support < bb - 1e-9 * np.maximum(bb, 1e-12) - 1e-15
    best[inside] = 0.0
    return best


def einsum_dot3(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float) -> float:
    """a·b as np.einsum sums a unit-stride 3-vector dot in numpy's baseline build (two lanes).

    Lane 0 gets a₀b₀ then a₂b₂, lane 1 a₁b₁ and a padding 0, each from 0, and the output (itself
    zeroed) gets lane 0 + lane 1: (a₀b₀ + a₂b₂) + a₁b₁, down to the sign of an exact zero.
    """
    return 0.0 + (((0.0 + a0 * b0) + a2 * b2) + ((0.0 + a1 * b1) + 0.0))


def _hull_kernel(pts: np.ndarray, edges: np.ndarray, tris: np.ndarray, out: np.ndarray) -> None:
    """Fill ``out`` (B, 3) m with the hull-closest points of ``pts`` (B, K, 3) m.

    The numpy path's arithmetic per candidate, in its order (vertices, edges, triangles; the first
    shortest wins), so both give the same bits; ``edges`` (E, 2) and ``tris`` (T, 3) index K.
    """
    for b in range(pts.shape[0]):
        p = pts[b]
        best = np.inf
        c0 = c1 = c2 = 0.0
        for k in range(p.shape[0]):
            x0, x1, x2 = p[k, 0], p[k, 1], p[k, 2]
            nn = einsum_dot3(x0, x1, x2, x0, x1, x2)
            if nn < best:
                best, c0, c1, c2 = nn, x0, x1, x2
        for q in range(edges.shape[0]):
            i, j = edges[q, 0], edges[q, 1]
            a0, a1, a2 = p[i, 0], p[i, 1], p[i, 2]
            e0, e1, e2 = p[j, 0] - a0, p[j, 1] - a1, p[j, 2] - a2
            ee = einsum_dot3(e0, e1, e2, e0, e1, e2)
            t = -einsum_dot3(a0, a1, a2, e0, e1, e2) / (ee if ee > 0 else 1.0)
            if t < 0.0:
                t = 0.0
            elif t > 1.0:
                t = 1.0
            x0, x1, x2 = a0 + t * e0, a1 + t * e1, a2 + t * e2
            nn = einsum_dot3(x0, x1, x2, x0, x1, x2)
            if nn < best:
                best, c0, c1, c2 = nn, x0, x1, x2
        for q in range(tris.shape[0]):
            i, j, k = tris[q, 0], tris[q, 1], tris[q, 2]
            a0, a1, a2 = p[i, 0], p[i, 1], p[i, 2]
            u0, u1, u2 = p[j, 0] - a0, p[j, 1] - a1, p[j, 2] - a2
            v0, v1, v2 = p[k, 0] - a0, p[k, 1] - a1, p[k, 2] - a2
            g11 = einsum_dot3(u0, u1, u2, u0, u1, u2)
            g12 = einsum_dot3(u0, u1, u2, v0, v1, v2)
            g22 = einsum_dot3(v0, v1, v2, v0, v1, v2)
            r1 = -einsum_dot3(a0, a1, a2, u0, u1, u2)
            r2 = -einsum_dot3(a0, a1, a2, v0, v1, v2)
            det = g11 * g22 - g12 * g12
            gg = g11 * g22
            if not det > 1e-12 * (gg if gg > 1e-300 else 1e-300):
                continue
            s = (g22 * r1 - g12 * r2) / det
            w = (g11 * r2 - g12 * r1) / det
            if not (s >= 0 and w >= 0 and s + w <= 1):
                continue
            x0 = (a0 + s * u0) + w * v0
            x1 = (a1 + s * u1) + w * v1
            x2 = (a2 + s * u2) + w * v2
            nn = einsum_dot3(x0, x1, x2, x0, x1, x2)
            if nn < best:
                best, c0, c1, c2 = nn, x0, x1, x2
        bb = einsum_dot3(c0, c1, c2, c0, c1, c2)
        support = np.inf
        for k in range(p.shape[0]):
            support = min(support, einsum_dot3(p[k, 0], p[k, 1], p[k, 2], c0, c1, c2))
        if support < bb - 1e-9 * (bb if bb > 1e-12 else 1e-12) - 1e-15:
            c0 = c1 = c2 = 0.0
        out[b, 0], out[b, 1], out[b, 2] = c0, c1, c2


if HAVE_NUMBA:
    _derivative_kernel = numba.njit(cache=True, fastmath=False, nogil=True)(_derivative_kernel)
    _restriction_kernel = numba.njit(cache=True, fastmath=False, nogil=True)(_restriction_kernel)
    einsum_dot3 = numba.njit(cache=True, fastmath=False, nogil=True, inline="always")(einsum_dot3)
    _hull_kernel = numba.njit(cache=True, fastmath=False, nogil=True)(_hull_kernel)
    _any_within = numba.njit(cache=True, fastmath=False, nogil=True)(_any_within)
    all_finite = numba.njit(cache=True, nogil=True)(all_finite)


def hull_closest_point(points: np.ndarray) -> np.ndarray:
    """Closest point (d,) to the origin of the convex hull of ``points`` (K, d)."""
    return hull_closest_points(np.asarray(points, dtype=float)[None])[0]
