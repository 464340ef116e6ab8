"""Known-answer tests for planner.polynomial and planner.bezier."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.spatial import ConvexHull

from planner.bezier import PiecewiseBezier, bernstein_to_power
from planner.polynomial import PolynomialBasis, TrajectoryBasis, block2


def _gl_gram(basis: TrajectoryBasis, k: int, knots: np.ndarray, nodes: int = 24) -> np.ndarray:
    """Dense Gauss-Legendre quadrature of R_k^T R_k on each knot interval (exact here)."""
    xg, wg = np.polynomial.legendre.leggauss(nodes)
    M = np.zeros((basis.m, basis.m))
    for a, b in zip(knots[:-1], knots[1:], strict=True):
        ts = 0.5 * (b - a) * (xg + 1.0) + a
        R = np.array(basis.rows(ts, k))
        M += R.T @ (0.5 * (b - a) * wg[:, None] * R)
    return M


# ---------------------------------------------------------------- PolynomialBasis
@pytest.mark.parametrize(("degree", "k"), [(d, k) for d in (3, 5, 7) for k in range(5) if k <= d])
def test_derivative_gram_matches_quad(degree: int, k: int) -> None:
    T = 3.0
    basis = PolynomialBasis(degree, T)
    rng = np.random.default_rng(degree * 10 + k)
    c = rng.normal(size=basis.m)
    M = basis.derivative_gram(k)

    def integrand(t: float) -> float:
        return float(basis.rows([t], k)[0] @ c) ** 2

    val, _ = quad(integrand, 0.0, T, epsabs=1e-13, epsrel=1e-12, limit=200)
    assert c @ M @ c == pytest.approx(val, rel=1e-9, abs=1e-12)
    np.testing.assert_allclose(M, _gl_gram(basis, k, np.array([0.0, T])), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(M, M.T)


def test_derivative_gram_zero_below_order() -> None:
    basis = PolynomialBasis(5, 2.0)
    M = basis.derivative_gram(3)
    # constants, lines and parabolas have zero jerk
    assert np.all(M[:3] == 0.0) and np.all(M[:, :3] == 0.0)
    assert np.all(np.linalg.eigvalsh(M[3:, 3:]) > 0)


def test_rows_match_raw_power_series() -> None:
    """c_j (t/T)^j equals the paper's alpha_j t^j with alpha_j = c_j / T^j (eq. 10)."""
    T = 3.0
    basis = PolynomialBasis(5, T)
    rng = np.random.default_rng(0)
    c = rng.normal(size=basis.m)
    alpha = c / T ** np.arange(basis.m)
    ts = np.linspace(-0.5, 3.5, 17)
    for k in range(4):
        ref = np.polynomial.polynomial.polyval(ts, np.polynomial.polynomial.polyder(alpha, k))
        np.testing.assert_allclose(basis.rows(ts, k) @ c, ref, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("k", [1, 2, 3])
def test_rows_match_finite_differences(k: int) -> None:
    basis = PolynomialBasis(7, 3.0)
    rng = np.random.default_rng(k)
    D = rng.normal(size=2 * basis.m)
    ts = np.linspace(0.1, 2.9, 9)
    h = 1e-5
    fd = (basis.evaluate(D, ts + h, k - 1) - basis.evaluate(D, ts - h, k - 1)) / (2 * h)
    np.testing.assert_allclose(basis.evaluate(D, ts, k), fd, rtol=1e-6, atol=1e-6)


def test_evaluate_and_rows2_layout() -> None:
    basis = PolynomialBasis(5, 3.0)
    rng = np.random.default_rng(1)
    D = rng.normal(size=2 * basis.m)
    ts = np.array([0.0, 0.7, 3.0])
    R = basis.rows(ts, 1)
    xy = basis.evaluate(D, ts, 1)
    np.testing.assert_allclose(xy[:, 0], R @ D[: basis.m])
    np.testing.assert_allclose(xy[:, 1], R @ D[basis.m :])
    R2 = basis.rows2(ts, 1)
    assert R2.shape == (3, 2, 2 * basis.m)
    np.testing.assert_allclose(R2 @ D, xy)
    np.testing.assert_allclose(R2.reshape(-1, 2 * basis.m) @ D, xy.reshape(-1))
    np.testing.assert_allclose(block2(basis.derivative_gram(2))[: basis.m, basis.m :], 0.0)


def test_cached_rows_are_read_only() -> None:
    basis = PolynomialBasis(5, 3.0)
    R = basis.rows([0.0, 1.0], 0)
    assert basis.rows(np.array([0.0, 1.0]), 0) is R
    with pytest.raises(ValueError):
        R[0, 0] = 5.0


@pytest.mark.parametrize("dt", [0.04, 0.5, -0.3, 3.0])
def test_shift_is_exact(dt: float) -> None:
    basis = PolynomialBasis(5, 3.0)
    rng = np.random.default_rng(2)
    D = rng.normal(size=2 * basis.m)
    Ds = basis.shift(D, dt)
    ts = np.linspace(0.0, 3.0, 13)
    for k in range(3):
        np.testing.assert_allclose(
            basis.evaluate(Ds, ts, k), basis.evaluate(D, ts + dt, k), rtol=1e-10, atol=1e-10
        )
    np.testing.assert_allclose(basis.shift(D, 0.0), D)


def test_invalid_basis() -> None:
    with pytest.raises(ValueError):
        PolynomialBasis(5, 0.0)
    with pytest.raises(ValueError):
        PolynomialBasis(-1, 1.0)


# ---------------------------------------------------------------- PiecewiseBezier
def _feasible(curve: PiecewiseBezier, seed: int) -> np.ndarray:
    """Random D projected onto the continuity constraints' null space."""
    C, l, _ = curve.continuity()
    D = np.random.default_rng(seed).normal(size=curve.n_vars)
    return D - np.linalg.pinv(C) @ (C @ D - l)


def test_bernstein_to_power_partition_of_unity() -> None:
    Mb = bernstein_to_power(5)
    # all control points equal -> constant curve
    np.testing.assert_allclose(Mb @ np.ones(6), [1, 0, 0, 0, 0, 0], atol=1e-12)
    # control points i/d -> the identity curve u (linear precision)
    np.testing.assert_allclose(Mb @ (np.arange(6) / 5), [0, 1, 0, 0, 0, 0], atol=1e-12)


def test_bezier_endpoint_interpolation() -> None:
    curve = PiecewiseBezier(3, 4, 3.0, continuity_order=1)
    D = _feasible(curve, 0)
    cps = curve.control_points(D)
    np.testing.assert_allclose(curve.evaluate(D, [0.0])[0], cps[0, 0], atol=1e-12)
    np.testing.assert_allclose(curve.evaluate(D, [3.0])[0], cps[-1, -1], atol=1e-12)
    np.testing.assert_allclose(curve.evaluate(D, [1.0 - 1e-12])[0], cps[0, -1], atol=1e-9)
    np.testing.assert_allclose(curve.evaluate(D, [1.0])[0], cps[1, 0], atol=1e-12)


@pytest.mark.parametrize("order", [0, 1, 2, 3])
def test_bezier_continuity_rows(order: int) -> None:
    curve = PiecewiseBezier(4, 5, 3.0, continuity_order=order)
    C, l, u = curve.continuity()
    assert C.shape == (2 * 3 * (order + 1), curve.n_vars)
    np.testing.assert_array_equal(l, u)
    D = _feasible(curve, order)
    np.testing.assert_allclose(C @ D, l, atol=1e-10)
    h = curve.segment_duration
    eps = 1e-7
    for j in range(1, curve.num_segments):
        tj = j * h
        for k in range(order + 1):
            left = curve.evaluate(D, [tj - eps], k)[0]
            right = curve.evaluate(D, [tj], k)[0]
            assert np.allclose(left, right, atol=1e-4 * max(1.0, np.abs(right).max()))
        # the next derivative is not forced continuous: a generic feasible D jumps
        left = curve.evaluate(D, [tj - eps], order + 1)[0]
        right = curve.evaluate(D, [tj], order + 1)[0]
        assert np.abs(left - right).max() > 1e-3


def test_bezier_convex_hull_property() -> None:
    curve = PiecewiseBezier(3, 5, 3.0, continuity_order=2)
    D = _feasible(curve, 7)
    cps = curve.control_points(D)
    assert np.allclose(curve.control_point_map(), np.eye(curve.m))
    h = curve.segment_duration
    for s in range(curve.num_segments):
        hull = ConvexHull(cps[s])
        ts = np.linspace(s * h, (s + 1) * h, 101)
        ts[-1] -= 1e-12  # stay on segment s
        pts = curve.evaluate(D, ts)
        slack = pts @ hull.equations[:, :2].T + hull.equations[:, 2]
        assert slack.max() <= 1e-9


@pytest.mark.parametrize("k", [0, 1, 2, 3])
def test_bezier_derivative_gram_matches_quad(k: int) -> None:
    curve = PiecewiseBezier(3, 5, 3.0, continuity_order=1)
    M = curve.derivative_gram(k)
    knots = np.linspace(0.0, 3.0, 4)
    np.testing.assert_allclose(M, _gl_gram(curve, k, knots), rtol=1e-9, atol=1e-9)
    c = np.random.default_rng(k).normal(size=curve.m)

    def integrand(t: float) -> float:
        return float(curve.rows([t], k)[0] @ c) ** 2

    val = sum(
        quad(integrand, a, b, epsabs=1e-12, epsrel=1e-12)[0]
        for a, b in zip(knots[:-1], knots[1:], strict=True)
    )
    assert c @ M @ c == pytest.approx(val, rel=1e-9)


@pytest.mark.parametrize("k", [1, 2])
def test_bezier_rows_match_finite_differences(k: int) -> None:
    curve = PiecewiseBezier(3, 5, 3.0)
    D = _feasible(curve, 11)
    ts = np.array([0.2, 0.55, 1.3, 1.9, 2.6])  # away from junctions
    h = 1e-5
    fd = (curve.evaluate(D, ts + h, k - 1) - curve.evaluate(D, ts - h, k - 1)) / (2 * h)
    np.testing.assert_allclose(curve.evaluate(D, ts, k), fd, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("k", [1, 2])
def test_bezier_hodograph_map(k: int) -> None:
    """Derivative = Bezier of degree d-k with the hodograph control points."""
    curve = PiecewiseBezier(2, 5, 2.0)
    D = _feasible(curve, 3)
    E = curve.hodograph_map(k)
    hod = (E @ D.reshape(2, curve.m).T).reshape(2, curve.degree - k + 1, 2)
    dk = curve.degree - k
    Mb = bernstein_to_power(dk)
    for s in range(2):
        u = np.array([0.1, 0.5, 0.9])
        ref = curve.evaluate(D, s * 1.0 + u, k)
        pw = Mb @ hod[s]  # power coefficients in u
        val = np.stack([np.polynomial.polynomial.polyval(u, pw[:, a]) for a in range(2)], 1)
        np.testing.assert_allclose(val, ref, rtol=1e-10, atol=1e-10)


def test_bezier_shift_exact_for_representable_curves() -> None:
    curve = PiecewiseBezier(3, 5, 3.0, continuity_order=2)
    h = curve.segment_duration
    # dt a multiple of the segment duration: knots line up, refit is exact
    D = _feasible(curve, 5)
    Ds = curve.shift(D, h)
    ts = np.linspace(0.0, 3.0, 31)
    np.testing.assert_allclose(curve.evaluate(Ds, ts), curve.evaluate(D, ts + h), atol=1e-9)
    # a single global quintic is representable for any dt
    poly = PolynomialBasis(5, 3.0)
    Dp = np.random.default_rng(4).normal(size=poly.n_vars)
    fit_t = np.linspace(0.0, 3.0, 60)
    P = np.linalg.lstsq(curve.rows(fit_t), poly.evaluate(Dp, fit_t), rcond=None)[0]
    Db = P.T.reshape(-1)
    np.testing.assert_allclose(curve.evaluate(Db, ts), poly.evaluate(Dp, ts), atol=1e-9)
    Ds = curve.shift(Db, 0.37)
    for k in range(3):
        np.testing.assert_allclose(
            curve.evaluate(Ds, ts, k), poly.evaluate(Dp, ts + 0.37, k), rtol=1e-7, atol=1e-7
        )


def test_bezier_shift_generic_keeps_continuity_and_is_close() -> None:
    curve = PiecewiseBezier(3, 5, 3.0, continuity_order=2)
    D = _feasible(curve, 6)
    Ds = curve.shift(D, 0.04)
    C, l, _ = curve.continuity()
    np.testing.assert_allclose(C @ Ds, l, atol=1e-9)
    ts = np.linspace(0.0, 2.9, 30)
    err = np.abs(curve.evaluate(Ds, ts) - curve.evaluate(D, ts + 0.04)).max()
    scale = np.abs(curve.evaluate(D, ts)).max()
    assert err < 0.02 * scale


def test_bezier_invalid() -> None:
    with pytest.raises(ValueError):
        PiecewiseBezier(2, 3, 3.0, continuity_order=4)
    with pytest.raises(ValueError):
        PiecewiseBezier(0, 3, 3.0)
