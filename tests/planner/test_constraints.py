"""Known-answer tests for planner.constraints (eq. 19-22)."""

from __future__ import annotations

import numpy as np
import pytest

from planner.bezier import PiecewiseBezier
from planner.constraints import (
    control_point_regions,
    derivative_limits,
    hodograph_limits,
    initial_state,
    safe_regions,
    stack_constraints,
    waypoints,
)
from planner.polynomial import PolynomialBasis

T = 3.0
TOL = 1e-9


def _satisfied(block, D: np.ndarray) -> bool:
    C, l, u = block
    r = C @ D
    return bool(np.all(r >= l - TOL) and np.all(r <= u + TOL))


def _from_taylor(basis: PolynomialBasis, taylor_xy: np.ndarray) -> np.ndarray:
    """D for x(t) = sum_j a_j t^j given raw (paper eq. 10) coefficients a (m, 2)."""
    scale = basis.horizon ** np.arange(basis.m)
    return (taylor_xy * scale[:, None]).T.reshape(-1)


def _const_derivative(basis: PolynomialBasis, k: int, value) -> np.ndarray:
    """Trajectory whose k-th derivative is the constant ``value`` (k = 1: line, k = 2: parabola)."""
    a = np.zeros((basis.m, 2))
    a[k] = np.asarray(value) / (1 if k == 1 else 2)
    return _from_taylor(basis, a)


def test_initial_state_rows() -> None:
    basis = PolynomialBasis(5, T)
    p0, v0, a0 = np.array([1.0, -2.0]), np.array([0.3, 0.4]), np.array([-0.5, 0.2])
    a = np.random.default_rng(0).normal(size=(basis.m, 2))
    a[0], a[1], a[2] = p0, v0, a0 / 2
    D = _from_taylor(basis, a)
    block = initial_state(basis, p0, v0, a0)
    C, l, u = block
    assert C.shape == (6, 12)
    np.testing.assert_array_equal(l, u)
    np.testing.assert_allclose(l, np.concatenate([p0, v0, a0]))
    assert _satisfied(block, D)
    D_bad = D.copy()
    D_bad[basis.m + 1] += 0.01  # perturb y velocity
    assert not _satisfied(block, D_bad)


def test_initial_state_drops_unrepresentable_derivatives() -> None:
    assert initial_state(PolynomialBasis(1, T), [0, 0], [1, 1], [2, 2])[0].shape == (4, 4)
    assert initial_state(PolynomialBasis(5, T), [0, 0], [1, 1])[0].shape == (4, 12)
    assert initial_state(PolynomialBasis(5, T), [0, 0])[0].shape == (2, 12)


def test_waypoints_rows_and_solution() -> None:
    basis = PolynomialBasis(5, T)
    pts = np.array([[1.0, 1.0], [2.0, 0.5]])
    times = np.array([1.5, 3.0])
    block = stack_constraints(
        initial_state(basis, [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]), waypoints(basis, pts, times)
    )
    C, l, u = block
    assert C.shape == (10, 12)
    D = np.linalg.lstsq(C, l, rcond=None)[0]  # a D built to satisfy all equalities
    assert _satisfied(block, D)
    np.testing.assert_allclose(basis.evaluate(D, times), pts, atol=1e-9)
    np.testing.assert_allclose(basis.evaluate(D, [0.0], 1)[0], 0.0, atol=1e-9)
    assert not _satisfied(waypoints(basis, pts + [0.0, 0.05], times), D)
    with pytest.raises(ValueError):
        waypoints(basis, pts, [0.0, 1.0])
    with pytest.raises(ValueError):
        waypoints(basis, pts, [1.0, 3.5])
    assert waypoints(basis, np.zeros((0, 2)), np.zeros(0))[0].shape == (0, 12)


def test_safe_regions_polytope() -> None:
    basis = PolynomialBasis(5, T)
    ts = np.linspace(0.3, 3.0, 10)
    S, F = ts.size, 6
    # unit square |x| <= 1, |y| <= 1 at every sample + 2 padding faces
    A = np.zeros((S, F, 2))
    b = np.full((S, F), np.inf)
    A[:, :4] = [[1, 0], [-1, 0], [0, 1], [0, -1]]
    b[:, :4] = 1.0
    block = safe_regions(basis, ts, A, b)
    C, l, u = block
    assert C.shape == (S * F, 12) and np.all(np.isneginf(l))
    inside = _const_derivative(basis, 1, [0.2, 0.1])  # line from the origin to (0.6, 0.3)
    assert _satisfied(block, inside)
    outside = _const_derivative(basis, 1, [0.4, 0.0])  # reaches x = 1.2 at T
    assert not _satisfied(block, outside)
    r = C @ outside
    viol = np.nonzero(r > u + TOL)[0]
    # only face 0 (x <= 1) of the late samples (t > 2.5) is violated
    assert set(viol % F) == {0} and np.all(ts[viol // F] > 2.5)
    # padding rows are all zero
    assert not C.reshape(S, F, -1)[:, 4:].any()
    with pytest.raises(ValueError):
        safe_regions(basis, ts, A[:-1], b[:-1])


@pytest.mark.parametrize("k", [1, 2])
def test_octagon_is_inner_approximation(k: int) -> None:
    basis = PolynomialBasis(5, T)
    ts = np.linspace(0.0, T, 7)
    vmax, amax = 2.0, 1.5
    lim = vmax if k == 1 else amax
    block = derivative_limits(
        basis, ts, vmax if k == 1 else None, amax if k == 2 else None, "octagon"
    )
    assert block[0].shape == (ts.size * 4, 12)
    for theta in np.linspace(0.0, 2 * np.pi, 73):
        e = np.array([np.cos(theta), np.sin(theta)])
        ok = _const_derivative(basis, k, lim * np.cos(np.pi / 8) * e)
        bad = _const_derivative(basis, k, lim * 1.01 * e)
        assert _satisfied(block, ok)
        assert not _satisfied(block, bad)  # inner approx: fails in every direction
    # relaxation (infeasibility fallback) admits it again
    relaxed = derivative_limits(
        basis, ts, vmax if k == 1 else None, amax if k == 2 else None, "octagon", relax=1.2
    )
    assert _satisfied(relaxed, _const_derivative(basis, k, lim * 1.01 * np.array([0.6, 0.8])))


def test_box_is_per_axis_outer_approximation() -> None:
    basis = PolynomialBasis(5, T)
    ts = np.linspace(0.0, T, 7)
    block = derivative_limits(basis, ts, 1.0, 1.0, "box")
    assert block[0].shape == (ts.size * 2 * 2, 12)
    corner = _const_derivative(basis, 1, [0.99, -0.99])  # speed 1.4 > vmax, still inside box
    assert _satisfied(block, corner)
    assert not _satisfied(block, _const_derivative(basis, 1, [1.01, 0.0]))
    assert not _satisfied(block, _const_derivative(basis, 2, [0.0, -1.01]))
    with pytest.raises(ValueError):
        derivative_limits(basis, ts, 1.0, 1.0, "circle")  # type: ignore[arg-type]


def test_derivative_limits_row_layout() -> None:
    basis = PolynomialBasis(5, T)
    ts = np.array([0.5, 1.0])
    C, l, u = derivative_limits(basis, ts, 2.0, 3.0, "octagon")
    assert C.shape == (2 * 4 * 2, 12)
    np.testing.assert_allclose(u[:8], 2.0 * np.cos(np.pi / 8))
    np.testing.assert_allclose(u[8:], 3.0 * np.cos(np.pi / 8))
    np.testing.assert_allclose(l, -u)
    D = _const_derivative(basis, 1, [1.0, 0.5])
    np.testing.assert_allclose(C[:4] @ D, [1.0, 0.5, 1.5 / np.sqrt(2), 0.5 / np.sqrt(2)])


def test_control_point_regions_convex_hull() -> None:
    curve = PiecewiseBezier(3, 4, T, continuity_order=1)
    rng = np.random.default_rng(2)
    A = np.zeros((3, 5, 2))
    b = np.full((3, 5), np.inf)
    A[:, :4] = [[1, 0], [-1, 0], [0, 1], [0, -1]]
    b[:, :4] = [1.0, 1.0, 2.0, 0.5]  # box [-1,1] x [-0.5, 2]
    cps = rng.uniform([-1, -0.5], [1, 2], size=(3, 5, 2))
    D = np.moveaxis(cps, -1, 0).reshape(-1)
    block = control_point_regions(curve, A, b)
    assert block[0].shape == (3 * 5 * 5, curve.n_vars)
    assert _satisfied(block, D)
    # so the whole continuous curve is inside
    xy = curve.evaluate(D, np.linspace(0, T, 301))
    assert np.all(xy >= [-1 - TOL, -0.5 - TOL]) and np.all(xy <= [1 + TOL, 2 + TOL])
    cps[1, 2] = [1.2, 0.0]
    assert not _satisfied(block, np.moveaxis(cps, -1, 0).reshape(-1))


def test_hodograph_limits_bound_continuous_speed() -> None:
    curve = PiecewiseBezier(3, 5, T, continuity_order=2)
    C, l, _ = curve.continuity()
    rng = np.random.default_rng(5)
    D = rng.normal(size=curve.n_vars)
    D = D - np.linalg.pinv(C) @ (C @ D - l)
    vmax = 2.0
    block = hodograph_limits(curve, 1, vmax, "octagon")
    r = block[0] @ D
    D = D * (0.999 * block[2][0] / np.abs(r).max())  # scale until it just satisfies
    assert _satisfied(block, D)
    speed = np.linalg.norm(curve.evaluate(D, np.linspace(0, T - 1e-9, 601), 1), axis=1)
    assert speed.max() <= vmax + 1e-9
    assert not _satisfied(block, D * 1.01 / 0.999)


def test_stack_constraints() -> None:
    basis = PolynomialBasis(3, T)
    a = initial_state(basis, [0, 0], [0, 0])
    b = derivative_limits(basis, [1.0], 1.0, None, "box")
    C, l, u = stack_constraints(a, b)
    assert C.shape == (6, 8) and l.shape == u.shape == (6,)
    np.testing.assert_allclose(C[:4], a[0])
    with pytest.raises(ValueError):
        stack_constraints()
