"""Bernstein algebra against independent computations (power basis, quadrature, NNLS)."""

from math import comb, factorial

import numpy as np
import pytest
from numpy.polynomial import Polynomial
from scipy.optimize import nnls

from mjswarm.curves import bernstein

DEGREES = list(range(1, 10))
GL_X, GL_W = np.polynomial.legendre.leggauss(20)
QUAD_U = 0.5 * (GL_X + 1.0)
QUAD_W = 0.5 * GL_W


def power_poly(ctrl_1d: np.ndarray) -> Polynomial:
    """Bernstein -> power basis by expanding C(n,k) u^k (1-u)^(n-k) symbolically."""
    n = ctrl_1d.size - 1
    total = Polynomial([0.0])
    for k, c in enumerate(ctrl_1d):
        total = total + c * comb(n, k) * Polynomial([0, 1]) ** k * Polynomial([1, -1]) ** (n - k)
    return total


@pytest.mark.parametrize("n", DEGREES)
def test_basis_matches_power_expansion_and_sums_to_one(n):
    u = np.linspace(0.0, 1.0, 13)
    b = bernstein.basis(n, u)
    assert b.shape == (13, n + 1)
    np.testing.assert_allclose(b.sum(axis=1), 1.0, atol=1e-13)
    for k in range(n + 1):
        e = np.zeros(n + 1)
        e[k] = 1.0
        np.testing.assert_allclose(b[:, k], power_poly(e)(u), atol=1e-12)


@pytest.mark.parametrize("n", DEGREES)
def test_bases_of_lower_degrees_give_the_bits_of_basis(n):
    rng = np.random.default_rng(n)
    u = np.concatenate(([0.0, 1.0, 0.5], rng.random(257)))
    for count in (1, n + 1):
        got = bernstein.bases(n, u, count)
        assert len(got) == count
        for r, b in enumerate(got):
            assert np.array_equal(b, bernstein.basis(n - r, u))
    with pytest.raises(ValueError, match="count"):
        bernstein.bases(n, u, n + 2)


@pytest.mark.parametrize("n", DEGREES)
def test_derivative_control_points_match_power_basis_derivatives(n):
    rng = np.random.default_rng(n)
    ctrl = rng.normal(size=(n + 1, 2))
    h = 0.37
    u = np.linspace(0, 1, 11)
    for r in range(n + 1):
        d = bernstein.derivative_ctrl(ctrl, r, h)
        got = bernstein.evaluate(d, u)
        for ax in range(2):
            want = power_poly(ctrl[:, ax]).deriv(r)(u) / h**r if r else power_poly(ctrl[:, ax])(u)
            np.testing.assert_allclose(got[:, ax], want, rtol=1e-9, atol=1e-9 * h**-r)


@pytest.mark.parametrize("n", DEGREES)
def test_gram_matrix_matches_quadrature(n):
    b = bernstein.basis(n, QUAD_U)
    np.testing.assert_allclose(bernstein.gram_matrix(n), (b * QUAD_W[:, None]).T @ b, atol=1e-14)


@pytest.mark.parametrize("n", DEGREES)
def test_energy_matrix_matches_quadrature_of_squared_derivative(n):
    rng = np.random.default_rng(10 + n)
    ctrl = rng.normal(size=(n + 1, 3))
    h = 0.6
    for r in range(n + 1):
        hmat = bernstein.energy_matrix(n, r, h)
        got = float(np.einsum("id,ij,jd->", ctrl, hmat, ctrl))
        want = 0.0
        for ax in range(3):
            d = power_poly(ctrl[:, ax]).deriv(r) if r else power_poly(ctrl[:, ax])
            want += h * np.sum(QUAD_W * (d(QUAD_U) / h**r) ** 2)
        assert got == pytest.approx(want, rel=1e-9, abs=1e-12)


def test_derivative_matrix_has_the_falling_factorial_and_h_factor():
    n, r, h = 7, 4, 0.5
    m = bernstein.derivative_matrix(n, r, h)
    assert m[0, 0] == pytest.approx(factorial(n) / factorial(n - r) / h**r)
    with pytest.raises(ValueError, match="h"):
        bernstein.derivative_matrix(n, r, 0.0)


@pytest.mark.parametrize("n", DEGREES)
def test_restriction_is_exact_and_convex(n):
    rng = np.random.default_rng(20 + n)
    ctrl = rng.normal(size=(n + 1, 3))
    u0, u1 = np.sort(rng.uniform(0, 1, size=(2, 6)), axis=0)
    mats = bernstein.restriction_matrices(n, u0, u1)
    s = np.linspace(0, 1, 9)
    for r_mat, a, b in zip(mats, u0, u1, strict=True):
        assert np.all(r_mat >= -1e-15)
        np.testing.assert_allclose(r_mat.sum(axis=1), 1.0, atol=1e-13)
        np.testing.assert_allclose(
            bernstein.evaluate(r_mat @ ctrl, s),
            bernstein.evaluate(ctrl, a + (b - a) * s),
            atol=1e-12,
        )
    np.testing.assert_allclose(bernstein.restriction_matrix(n, 0.0, 1.0), np.eye(n + 1), atol=1e-15)


def test_derivative_stack_holds_derivative_ctrl_bit_for_bit():
    """Also for a layout einsum sums in another order: the copy of a broadcast hover segment."""
    rng = np.random.default_rng(13)
    for trial in range(200):
        m, order = int(rng.integers(1, 9)), int(rng.integers(0, 8))
        ctrl, h = rng.normal(size=(m, 8, 3)), rng.uniform(0.05, 2.0, m)
        if trial % 4 == 0:
            ctrl = np.array(np.broadcast_to(rng.normal(size=3), (m, 8, 3))) + ctrl * 1e-3
            ctrl = np.array(np.broadcast_to(ctrl[:, :1], (m, 8, 3)))  # not C-contiguous
        stack = bernstein.derivative_stack(ctrl, order, h)
        assert stack.shape == (order + 1, m, 8, 3)
        for r in range(order + 1):
            assert stack[r, :, : 8 - r].tobytes() == bernstein.derivative_ctrl(ctrl, r, h).tobytes()
            assert not np.any(stack[r, :, 8 - r :])


@pytest.mark.parametrize("batch", [1, 2, 3, 40])
def test_compiled_restrictions_give_the_numpy_bits(batch, monkeypatch):
    """The degree-7 kernel against numpy's products and sums (pairwise for one, else in order)."""
    rng = np.random.default_rng(batch)
    cases = []
    for trial in range(40):
        u0 = rng.random(batch)
        u1 = u0 if trial % 5 == 0 else np.minimum(1.0, u0 + rng.random(batch))
        if trial % 3 == 0:
            u0 = np.minimum(u0, rng.choice([0.0, 0.5], batch))
        cases.append((u0, u1, bernstein.restriction_matrices(bernstein.KERNEL_DEGREE, u0, u1)))
    monkeypatch.setattr(bernstein, "HAVE_NUMBA", False)
    for u0, u1, got in cases:
        assert got.tobytes() == bernstein.restriction_matrices(7, u0, u1).tobytes()


@pytest.mark.parametrize("n", DEGREES)
def test_degree_elevation_keeps_the_polynomial(n):
    rng = np.random.default_rng(30 + n)
    ctrl = rng.normal(size=(n + 1, 3))
    u = np.linspace(0, 1, 9)
    for k in (1, 3):
        e = bernstein.elevation_matrix(n, k)
        assert e.shape == (n + k + 1, n + 1)
        assert np.all(e >= 0)
        np.testing.assert_allclose(
            bernstein.evaluate(e @ ctrl, u), bernstein.evaluate(ctrl, u), atol=1e-12
        )


def nnls_closest(points: np.ndarray) -> np.ndarray:
    """Independent: min ‖Pᵀλ‖ over the simplex by NNLS with a heavy sum-to-one row."""
    big = 1e5
    a = np.vstack((points.T, big * np.ones(points.shape[0])))
    lam, _ = nnls(a, np.concatenate((np.zeros(points.shape[1]), [big])))
    return points.T @ (lam / lam.sum())


@pytest.mark.parametrize("k", [1, 2, 3, 8, 10])
def test_hull_closest_point_matches_nnls(k):
    rng = np.random.default_rng(k)
    pts = rng.normal(size=(200, k, 3)) * rng.uniform(0.1, 2, size=(200, 1, 3))
    pts += rng.normal(size=(200, 1, 3)) * 2.0
    got = bernstein.hull_closest_points(pts)
    for p, c in zip(pts, got, strict=True):
        want = nnls_closest(p)
        if np.linalg.norm(want) < 1e-6:
            assert np.linalg.norm(c) < 1e-6
            continue
        # Both are hull points; the exact one is never farther, and agrees to NNLS accuracy.
        assert np.linalg.norm(c) <= np.linalg.norm(want) + 1e-12
        assert np.linalg.norm(c) == pytest.approx(np.linalg.norm(want), abs=1e-5)
        # Optimality: the hull lies in the half-space c·x >= ‖c‖².
        assert np.min(p @ c) >= c @ c - 1e-9


@pytest.mark.skipif(not bernstein.HAVE_NUMBA, reason="numba not installed")
@pytest.mark.parametrize("k", [1, 2, 3, 8])
def test_compiled_hull_kernel_gives_the_numpy_bits(k):
    rng = np.random.default_rng(10 + k)
    pts = rng.normal(size=(300, k, 3)) * rng.uniform(0.01, 3, size=(300, 1, 1))
    pts += rng.normal(size=(300, 1, 3))
    pts[:40] = pts[:40, :1]  # one repeated point (a hover), degenerate edges and triangles
    pts[40:80, : k // 2] = pts[40:80, :1]
    pts[80:90] = 0.0
    edges, tris = bernstein._hull_subsets(k)
    want = bernstein._hull_closest_numpy(pts, edges, tris)
    assert bernstein.hull_closest_points(pts).tobytes() == want.tobytes()


def test_hull_containing_origin_gives_zero():
    cube = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    np.testing.assert_allclose(bernstein.hull_closest_point(cube + 0.3), 0.0)
    np.testing.assert_allclose(
        bernstein.hull_closest_point(cube + [3, 0, 0]), [2, 0, 0], atol=1e-12
    )


def test_bad_shapes_raise_naming_the_argument():
    with pytest.raises(ValueError, match="points"):
        bernstein.hull_closest_points(np.zeros((3, 4)))
    with pytest.raises(ValueError, match="u0, u1"):
        bernstein.restriction_matrices(7, np.zeros(2), np.zeros(3))


def test_any_hull_within_answers_as_the_numpy_norm_of_the_closest_points(monkeypatch):
    rng = np.random.default_rng(31)
    cases = []
    for _ in range(300):
        pts = rng.normal(size=(int(rng.integers(1, 6)), 8, 3)) * 3.0 + rng.normal(size=3) * 2.0
        dist = np.linalg.norm(bernstein.hull_closest_points(pts), axis=1)
        k = int(rng.integers(dist.size))
        bound = dist + rng.choice([-1.0, 1.0]) * rng.random(dist.size)
        bound[k] = np.nextafter(dist[k], rng.choice([-np.inf, np.inf]))  # one ulp either side
        cases.append((pts, bound, bool(np.any(dist <= bound))))
    assert {want for *_, want in cases} == {True, False}
    for numba_on in (True, False):
        monkeypatch.setattr(bernstein, "HAVE_NUMBA", numba_on and bernstein.HAVE_NUMBA)
        assert all(bernstein.any_hull_within(p, b) == want for p, b, want in cases)
