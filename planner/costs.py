"""Quadratic cost terms of the planner QP (paper eq. 12-18, summed in eq. 22).

Every term returns ``(H, g)`` on the decision vector ``D`` (2m,) meaning

    cost(D) = 1/2 D^T H D + g^T D        (+ a dropped constant)

which is the convention of :mod:`planner.qp`.  The paper writes ``D^T H_paper D + F^T D``;
the two agree with ``H_paper = H / 2`` and ``F = g``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from . import kernels
from .polynomial import FloatArray, TrajectoryBasis, as_times, block2

CostTerm = tuple[FloatArray, FloatArray]


def zero_cost(basis: TrajectoryBasis) -> CostTerm:
    """``(0, 0)`` of the right size."""
    n = 2 * basis.m
    return np.zeros((n, n)), np.zeros(n)


def stack_costs(*terms: CostTerm) -> CostTerm:
    """Sum ``(H, g)`` pairs (eq. 22: ``H_net = H_obs + H_fin + H_int``, ``F_net = F_fin + F_obs``).

    Returns fresh arrays (the inputs are not modified).
    """
    if not terms:
        raise ValueError("stack_costs needs at least one term")
    H = np.array(terms[0][0], dtype=float, copy=True)
    g = np.array(terms[0][1], dtype=float, copy=True)
    for Hi, gi in terms[1:]:
        H += Hi
        g += gi
    return H, g


def derivative_cost(basis: TrajectoryBasis, q_nm1: float, q_n: float, n: int) -> CostTerm:
    """Eq. 12-13: ``int_0^T Q_{n-1} ||x^(n-1)||^2 + Q_n ||x^(n)||^2 dt`` in closed form.

    ``H = 2 block2(Q_{n-1} M_{n-1} + Q_n M_n)`` with ``M_k = basis.derivative_gram(k)``; ``g = 0``.
    """
    if n < 1:
        raise ValueError("n must be >= 1")
    M = q_nm1 * basis.derivative_gram(n - 1) + q_n * basis.derivative_gram(n)
    return block2(2.0 * M), np.zeros(2 * basis.m)


def terminal_cost(
    basis: TrajectoryBasis,
    target_xy: ArrayLike,
    q_final: float,
    q_final_vel: float = 0.0,
) -> CostTerm:
    """Eq. 14-15: ``Q_final ||x_des - x(T)||^2 + Q_final_vel ||v(T)||^2``.

    The constant ``Q_final ||x_des||^2`` is dropped.  The velocity term (toward zero) is the
    paper's optional "additional penalties on velocity"; it is skipped when 0.
    """
    target = np.asarray(target_xy, dtype=float).reshape(2)
    T = basis.horizon
    r0 = basis.rows([T], 0)[0]
    Hax = q_final * np.outer(r0, r0)
    if q_final_vel:
        r1 = basis.rows([T], 1)[0]
        Hax = Hax + q_final_vel * np.outer(r1, r1)
    g = -2.0 * q_final * np.concatenate([target[0] * r0, target[1] * r0])
    return block2(2.0 * Hax), g


def quadrature_weights(sample_times: ArrayLike, horizon: float) -> FloatArray:
    """Weights ``dt_j`` for ``int_0^T f dt ~ sum_j f(t_j) dt_j``: each sample owns the part of
    ``[0, T]`` nearer to it than to its neighbours (midpoint cells; weights sum to ``T``).

    Sample times must be sorted.
    """
    ts = as_times(sample_times)
    if ts.shape[0] == 0:
        return np.zeros(0)
    edges = np.concatenate([[0.0], 0.5 * (ts[1:] + ts[:-1]), [horizon]])
    edges = np.clip(edges, 0.0, horizon)
    return np.maximum(np.diff(edges), 0.0)


def _per_circle(radii: ArrayLike, n: int) -> np.ndarray:
    """Radii as an (n,) array; a scalar applies to every circle (np.broadcast_to is slow)."""
    r = np.asarray(radii, dtype=float)
    return r if r.shape == (n,) else np.full(n, float(r))


def obstacle_cost(
    basis: TrajectoryBasis,
    prev_coeffs: ArrayLike,
    centers: ArrayLike,
    radii: ArrayLike,
    sample_times: ArrayLike,
    q_obs: float,
    k_p: float,
    threshold: float,
    speed_floor: float = 0.1,
    weights: ArrayLike | None = None,
) -> CostTerm:
    """Eq. 16-18: convex quadratic model of the collision cost around the previous solution.

    Interpretation.  Eq. 17's ``c(x) = (x - x_obs) / (exp(K_p (d - rho)) d)`` equals
    ``-1/K_p grad phi`` for the potential ``phi(x) = exp(-K_p (d(x) - rho))`` (``d`` the
    distance to the obstacle centre, ``rho`` its radius, already inflated by the robot radius).
    Eq. 16 integrates it along the path weighted by the speed, so the cost modelled here is

        J(D) = q_obs sum_j w_j s_j sum_k [d_jk - rho_k < threshold] phi_k(p(t_j; D))

    with ``s_j = max(|v_prev(t_j)|, speed_floor)`` frozen at the previous solution (the floor
    keeps a robot at rest repelled) and ``w_j`` the quadrature weights of ``sample_times``
    (:func:`quadrature_weights`, or ``weights`` if given).  Obstacles farther than
    ``threshold`` (the paper's 0.75 m gap) from a sample are ignored at that sample.

    Each ``phi`` is expanded to second order around the previous samples ``p0_j``, keeping
    only the PSD Gauss-Newton part ``K_p^2 phi n n^T`` (``n`` the unit vector from the obstacle)
    of its Hessian and dropping the negative tangential curvature ``-K_p phi / d (I - n n^T)``,
    so ``H`` is PSD.  Gradient at ``D = prev_coeffs`` is exact: ``H prev + g = grad J(prev)``.

    ``prev_coeffs`` must already be expressed from the current planning instant
    (``basis.shift``).  Returns zeros when no obstacle is near.
    """
    n_vars = 2 * basis.m
    centers = np.asarray(centers, dtype=float).reshape(-1, 2)
    radii = _per_circle(radii, centers.shape[0])
    ts = as_times(sample_times)
    if centers.shape[0] == 0 or ts.shape[0] == 0 or q_obs == 0.0:
        return np.zeros((n_vars, n_vars)), np.zeros(n_vars)

    prev = np.asarray(prev_coeffs, dtype=float).reshape(2, basis.m)
    w = quadrature_weights(ts, basis.horizon) if weights is None else np.asarray(weights, float)
    H, g = np.empty((n_vars, n_vars)), np.empty(n_vars)
    kernels.obstacle_terms(basis.rows(ts, 0), basis.rows(ts, 1), prev, centers, radii,
                           q_obs * w, float(k_p), float(threshold), float(speed_floor), H, g)
    return H, g


def obstacle_potential(
    basis: TrajectoryBasis,
    coeffs: ArrayLike,
    prev_coeffs: ArrayLike,
    centers: ArrayLike,
    radii: ArrayLike,
    sample_times: ArrayLike,
    q_obs: float,
    k_p: float,
    threshold: float,
    speed_floor: float = 0.1,
    weights: ArrayLike | None = None,
) -> float:
    """The exact ``J(D)`` that :func:`obstacle_cost` models (speed, weights and active set
    frozen at ``prev_coeffs``).  For diagnostics and tests; not used in the planning loop."""
    centers = np.asarray(centers, dtype=float).reshape(-1, 2)
    radii = _per_circle(radii, centers.shape[0])
    ts = as_times(sample_times)
    if centers.shape[0] == 0 or ts.shape[0] == 0:
        return 0.0
    p0 = basis.evaluate(prev_coeffs, ts, 0)
    active = np.linalg.norm(p0[:, None] - centers[None], axis=-1) - radii < threshold
    v0 = basis.evaluate(prev_coeffs, ts, 1)
    speed = np.maximum(np.linalg.norm(v0, axis=1), speed_floor)
    w = quadrature_weights(ts, basis.horizon) if weights is None else np.asarray(weights, float)
    p = basis.evaluate(coeffs, ts, 0)
    gap = np.linalg.norm(p[:, None] - centers[None], axis=-1) - radii
    phi = np.exp(-k_p * gap) * active
    return float(q_obs * np.sum(w * speed * phi.sum(axis=1)))
