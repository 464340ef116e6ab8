"""Known-answer tests for planner.costs (eq. 12-18)."""

from __future__ import annotations

from itertools import pairwise

import numpy as np
import pytest
from scipy.integrate import quad

from planner.bezier import PiecewiseBezier
from planner.costs import (
    derivative_cost,
    obstacle_cost,
    obstacle_potential,
    quadrature_weights,
    stack_costs,
    terminal_cost,
)
from planner.polynomial import PolynomialBasis, TrajectoryBasis

T = 3.0
TS = np.linspace(0.1, 3.0, 30)
OBS = dict(q_obs=5.0, k_p=4.0, threshold=0.75)


def _value(term: tuple[np.ndarray, np.ndarray], D: np.ndarray) -> float:
    H, g = term
    return float(0.5 * D @ H @ D + g @ D)


def _line(basis: PolynomialBasis, p0, v) -> np.ndarray:
    """Coefficients of p0 + v t (normalised basis: c_1 = v T)."""
    D = np.zeros(2 * basis.m)
    D[[0, basis.m]] = p0
    D[[1, basis.m + 1]] = np.asarray(v) * basis.horizon
    return D


@pytest.mark.parametrize(
    "basis", [PolynomialBasis(5, T), PolynomialBasis(7, T), PiecewiseBezier(3, 5, T)]
)
@pytest.mark.parametrize("n", [2, 3])
def test_derivative_cost_equals_integral(basis: TrajectoryBasis, n: int) -> None:
    q1, q2 = 0.7, 1.3
    D = np.random.default_rng(n).normal(size=2 * basis.m)
    term = derivative_cost(basis, q1, q2, n)
    np.testing.assert_allclose(term[1], 0.0)

    def integrand(t: float) -> float:
        a = basis.evaluate(D, [t], n - 1)[0]
        b = basis.evaluate(D, [t], n)[0]
        return q1 * float(a @ a) + q2 * float(b @ b)

    knots = np.linspace(0.0, T, 4)
    val = sum(quad(integrand, a, b, epsrel=1e-12)[0] for a, b in pairwise(knots))
    assert _value(term, D) == pytest.approx(val, rel=1e-9)


@pytest.mark.parametrize("q_vel", [0.0, 0.4])
def test_terminal_cost_value(q_vel: float) -> None:
    basis = PolynomialBasis(5, T)
    target = np.array([2.0, -1.5])
    q = 3.0
    term = terminal_cost(basis, target, q, q_vel)
    rng = np.random.default_rng(3)

    def exact(D: np.ndarray) -> float:
        pT = basis.evaluate(D, [T])[0]
        vT = basis.evaluate(D, [T], 1)[0]
        return q * float(np.sum((target - pT) ** 2)) + q_vel * float(vT @ vT)

    D1, D2 = rng.normal(size=(2, 2 * basis.m))
    # D-dependent part: differences agree
    assert _value(term, D1) - _value(term, D2) == pytest.approx(exact(D1) - exact(D2), rel=1e-10)
    # the only dropped constant is Q ||x_des||^2
    assert _value(term, D1) + q * target @ target == pytest.approx(exact(D1), rel=1e-10)
    # minimiser reaches the target (with q_vel=0, any D with x(T)=target is optimal)
    H, g = term
    Dopt = np.linalg.lstsq(H, -g, rcond=None)[0]
    np.testing.assert_allclose(basis.evaluate(Dopt, [T])[0], target, atol=1e-8)


def test_quadrature_weights() -> None:
    w = quadrature_weights(TS, T)
    assert w.sum() == pytest.approx(T)
    f = np.sin(TS)
    assert f @ w == pytest.approx(1.0 - np.cos(T), abs=0.02)
    np.testing.assert_allclose(quadrature_weights([1.0], 2.0), [2.0])


def _obstacle_setup():
    basis = PolynomialBasis(5, T)
    # previous plan: straight line along x at 1 m/s, with some curvature so speed varies
    prev = _line(basis, [0.0, 0.0], [1.0, 0.1])
    prev[2] = 0.3  # x gets a quadratic term
    centers = np.array([[1.5, 0.6], [2.2, -0.5], [10.0, 10.0]])
    radii = np.array([0.3, 0.2, 0.5])
    return basis, prev, centers, radii


def test_obstacle_cost_psd_and_gradient_matches_fd() -> None:
    basis, prev, centers, radii = _obstacle_setup()
    H, g = obstacle_cost(basis, prev, centers, radii, TS, **OBS)
    assert np.abs(H).max() > 0
    np.testing.assert_allclose(H, H.T, atol=1e-12)
    assert np.linalg.eigvalsh(H).min() >= -1e-9 * np.abs(H).max()

    def J(D: np.ndarray) -> float:
        return obstacle_potential(basis, D, prev, centers, radii, TS, **OBS)

    eps = 1e-6
    fd = np.array(
        [(J(prev + eps * e) - J(prev - eps * e)) / (2 * eps) for e in np.eye(2 * basis.m)]
    )
    np.testing.assert_allclose(H @ prev + g, fd, rtol=1e-6, atol=1e-8)


def test_obstacle_cost_radial_curvature_is_exact() -> None:
    """Along a perturbation moving p(t_0) radially, phi'' = K_p^2 phi exactly (GN is exact)."""
    basis = PolynomialBasis(5, T)
    prev = _line(basis, [0.0, 0.0], [0.5, 0.0])
    ts = np.array([1.0])
    center = np.array([[1.0, 0.8]])  # p(1) = (0.5, 0) ; distance ~0.94
    radii = np.array([0.4])
    H, g = obstacle_cost(basis, prev, center, radii, ts, **OBS)
    p = basis.evaluate(prev, ts)[0]
    n = (p - center[0]) / np.linalg.norm(p - center[0])
    delta = basis.rows2(ts, 0)[0].T @ n  # moves p(t_0) along n only
    J = lambda D: obstacle_potential(basis, D, prev, center, radii, ts, **OBS)  # noqa: E731
    e = 1e-4
    fd2 = (J(prev + e * delta) - 2 * J(prev) + J(prev - e * delta)) / e**2
    assert delta @ H @ delta == pytest.approx(fd2, rel=1e-5)


def test_obstacle_cost_descent_moves_away() -> None:
    basis, prev, centers, radii = _obstacle_setup()
    H, g = obstacle_cost(basis, prev, centers[:1], radii[:1], TS, **OBS)
    grad = H @ prev + g
    step = prev - 1e-3 * grad / np.linalg.norm(grad)
    d_old = np.linalg.norm(basis.evaluate(prev, TS) - centers[0], axis=1)
    d_new = np.linalg.norm(basis.evaluate(step, TS) - centers[0], axis=1)
    j = np.argmin(d_old)
    assert d_new[j] > d_old[j]


def test_obstacle_cost_zero_when_far_and_threshold_edge() -> None:
    basis, prev, _, _ = _obstacle_setup()
    far = np.array([[10.0, 10.0], [-5.0, 3.0]])
    H, g = obstacle_cost(basis, prev, far, [0.5, 0.5], TS, **OBS)
    assert not H.any() and not g.any() and H.shape == (12, 12) and g.shape == (12,)
    H, g = obstacle_cost(basis, prev, np.zeros((0, 2)), np.zeros(0), TS, **OBS)
    assert not H.any() and not g.any()
    # a robot at rest at the origin: obstacle gap just inside / outside the threshold
    rest = np.zeros(2 * basis.m)
    for gap, near in ((0.74, True), (0.76, False)):
        c = np.array([[0.3 + gap, 0.0]])
        H, g = obstacle_cost(basis, rest, c, [0.3], TS, **OBS)
        assert bool(np.abs(g).max() > 0) is near
        if near:  # at rest the speed floor still yields a repulsive gradient along -x
            grad = H @ rest + g
            # c_x[0] translates the whole path along +x (toward the obstacle): cost rises
            assert grad[0] > 0 and abs(grad[basis.m]) < 1e-12


def test_obstacle_cost_is_additive_over_obstacles() -> None:
    basis, prev, centers, radii = _obstacle_setup()
    full = obstacle_cost(basis, prev, centers, radii, TS, **OBS)
    parts = [
        obstacle_cost(basis, prev, centers[i : i + 1], radii[i : i + 1], TS, **OBS)
        for i in range(3)
    ]
    summed = stack_costs(*parts)
    np.testing.assert_allclose(full[0], summed[0], atol=1e-12)
    np.testing.assert_allclose(full[1], summed[1], atol=1e-12)


def test_obstacle_cost_bezier_gradient() -> None:
    curve = PiecewiseBezier(3, 5, T)
    poly, prev_p, centers, radii = _obstacle_setup()
    fit_t = np.linspace(0, T, 50)
    prev = np.linalg.lstsq(curve.rows(fit_t), poly.evaluate(prev_p, fit_t), rcond=None)[0]
    prev = prev.T.reshape(-1)
    H, g = obstacle_cost(curve, prev, centers, radii, TS, **OBS)
    J = lambda D: obstacle_potential(curve, D, prev, centers, radii, TS, **OBS)  # noqa: E731
    eps = 1e-6
    fd = np.array([(J(prev + eps * e) - J(prev - eps * e)) / (2 * eps) for e in np.eye(len(prev))])
    np.testing.assert_allclose(H @ prev + g, fd, rtol=1e-6, atol=1e-8)


def test_stack_costs_sums_and_copies() -> None:
    a = (np.eye(2), np.ones(2))
    b = (2 * np.eye(2), np.array([1.0, -1.0]))
    H, g = stack_costs(a, b)
    np.testing.assert_allclose(H, 3 * np.eye(2))
    np.testing.assert_allclose(g, [2.0, 0.0])
    np.testing.assert_allclose(a[0], np.eye(2))  # input untouched
    with pytest.raises(ValueError):
        stack_costs()
