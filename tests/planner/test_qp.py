"""planner.qp: known answers, cross-checks between proxsuite, daqp and scipy, failure statuses."""

from __future__ import annotations

from math import factorial

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize

from planner.qp import DaqpBackend, ProxsuiteBackend, QPStatus, make_backend

BACKENDS = [ProxsuiteBackend, DaqpBackend]
INF = np.inf


def random_qp(seed: int, n: int = 8, m: int = 20, me: int = 3):
    """A strictly convex QP whose optimum has active upper, lower and equality rows."""
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(n, n))
    H = M @ M.T + np.eye(n)
    g = 5.0 * rng.normal(size=n)
    C = rng.normal(size=(m, n))
    x0 = 0.1 * rng.normal(size=n)  # strictly feasible point
    Cx0 = C @ x0
    u = Cx0 + rng.uniform(0.1, 1.0, m)
    l = Cx0 - rng.uniform(0.1, 1.0, m)
    l[: m // 2] = -INF  # half the rows one-sided
    u[m - 3 :] = INF
    A = rng.normal(size=(me, n))
    b = A @ x0
    return H, g, C, l, u, A, b


def kkt_solve(H, g, C, l, u, A, b, z):
    """Exact optimum for the active set read off the multipliers z (rows with z != 0)."""
    up = z > 1e-7
    lo = z < -1e-7
    rows = np.vstack([A, C[up], C[lo]])
    rhs = np.concatenate([b, u[up], l[lo]])
    n, k = H.shape[0], rows.shape[0]
    K = np.block([[H, rows.T], [rows, np.zeros((k, k))]])
    sol = scipy.linalg.solve(K, np.concatenate([-g, rhs]))
    return sol[:n]


def scipy_solve(H, g, C, l, u, A, b):
    cons = [{"type": "eq", "fun": lambda x: A @ x - b, "jac": lambda x: A}]
    fu, fl = np.isfinite(u), np.isfinite(l)
    cons.append({"type": "ineq", "fun": lambda x: u[fu] - C[fu] @ x, "jac": lambda x: -C[fu]})
    cons.append({"type": "ineq", "fun": lambda x: C[fl] @ x - l[fl], "jac": lambda x: C[fl]})
    res = scipy.optimize.minimize(
        lambda x: 0.5 * x @ H @ x + g @ x,
        np.zeros(H.shape[0]),
        jac=lambda x: H @ x + g,
        constraints=cons,
        method="SLSQP",
        options={"ftol": 1e-12, "maxiter": 500},
    )
    assert res.success, res.message
    return res.x


def assert_feasible(res, C, l, u, A=None, b=None, tol=1e-6):
    Cx = C @ res.x
    assert np.all(Cx <= u + tol) and np.all(Cx >= l - tol)
    if A is not None:
        np.testing.assert_allclose(A @ res.x, b, atol=tol)
    assert res.primal_residual <= tol


# --- known answers ------------------------------------------------------------------------------


@pytest.mark.parametrize("cls", BACKENDS)
def test_projection_onto_box(cls):
    p = np.array([2.0, -3.0, 0.25, 0.9])
    lo, hi = -np.ones(4), np.array([1.0, 1.0, 1.0, 0.5])
    be = cls(4, 4)
    res = be.solve(np.eye(4), -p, np.eye(4), lo, hi)
    assert res.status is QPStatus.SOLVED
    np.testing.assert_allclose(res.x, np.clip(p, lo, hi), atol=1e-6)
    assert res.objective == pytest.approx(0.5 * res.x @ res.x - p @ res.x, abs=1e-9)
    # multipliers: upper bound active on rows 0 and 3 (> 0), lower on row 1 (< 0)
    assert res.z[0] > 0 and res.z[3] > 0 and res.z[1] < 0 and abs(res.z[2]) < 1e-6


@pytest.mark.parametrize("cls", BACKENDS)
def test_projection_onto_halfplane_with_disabled_rows(cls):
    p = np.array([3.0, 2.0])
    a, c = np.array([1.0, 1.0]), 1.0
    C = np.array([a, [0.0, 0.0], [0.0, 0.0]])  # two disabled rows, as the planner pads faces
    l = np.full(3, -INF)
    u = np.array([c, INF, INF])
    res = cls(2, 3).solve(np.eye(2), -p, C, l, u)
    expected = p - (a @ p - c) / (a @ a) * a
    assert res.status is QPStatus.SOLVED
    np.testing.assert_allclose(res.x, expected, atol=1e-6)


# --- cross-checks ---------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(5))
def test_random_qps_agree_with_each_other_and_scipy(seed):
    H, g, C, l, u, A, b = random_qp(seed)
    n, m, me = H.shape[0], C.shape[0], A.shape[0]
    rp = ProxsuiteBackend(n, m, me).solve(H, g, C, l, u, A, b)
    rd = DaqpBackend(n, m, me).solve(H, g, C, l, u, A, b)
    for r in (rp, rd):
        assert r.status is QPStatus.SOLVED
        assert_feasible(r, C, l, u, A, b)
    # not trivial: inequality rows are active at the optimum (besides the equalities)
    assert (np.abs(rd.z) > 1e-6).sum() >= 2
    np.testing.assert_allclose(rp.x, rd.x, atol=1e-5)
    np.testing.assert_allclose(rd.x, scipy_solve(H, g, C, l, u, A, b), atol=1e-5)
    np.testing.assert_allclose(rd.x, kkt_solve(H, g, C, l, u, A, b, rd.z), atol=1e-8)
    assert rp.objective == pytest.approx(rd.objective, rel=1e-7, abs=1e-7)


@pytest.mark.parametrize("cls", BACKENDS)
def test_equalities_as_rows_with_l_equal_u(cls):
    H, g, C, l, u, A, b = random_qp(7)
    n = H.shape[0]
    ref = DaqpBackend(n, C.shape[0], A.shape[0]).solve(H, g, C, l, u, A, b)
    C2 = np.vstack([C, A])
    res = cls(n, C2.shape[0]).solve(H, g, C2, np.concatenate([l, b]), np.concatenate([u, b]))
    assert res.status is QPStatus.SOLVED
    np.testing.assert_allclose(res.x, ref.x, atol=1e-5)


def test_equality_only_matches_kkt():
    rng = np.random.default_rng(3)
    n, me = 6, 2
    M = rng.normal(size=(n, n))
    H, g = M @ M.T + np.eye(n), rng.normal(size=n)
    A, b = rng.normal(size=(me, n)), rng.normal(size=me)
    K = np.block([[H, A.T], [A, np.zeros((me, me))]])
    x_star = np.linalg.solve(K, np.concatenate([-g, b]))[:n]
    for cls in BACKENDS:
        res = cls(n, 0, me).solve(H, g, A=A, b=b)
        assert res.status is QPStatus.SOLVED
        np.testing.assert_allclose(res.x, x_star, atol=1e-6)


# --- failures are statuses ----------------------------------------------------------------------


@pytest.mark.parametrize("cls", BACKENDS)
def test_infeasible_through_two_rows(cls):
    # x <= 0 and x >= 1 on two different rows: only the solver can tell.
    C = np.array([[1.0, 0.0], [1.0, 0.0]])
    res = cls(2, 2).solve(np.eye(2), np.zeros(2), C, np.array([-INF, 1.0]), np.array([0.0, INF]))
    if cls is DaqpBackend:  # an active-set method certifies it at once
        assert res.status is QPStatus.INFEASIBLE and res.x is None
    else:  # proxsuite's certificate (eps_primal_inf = 1e-7) may need more than max_iter
        assert res.status in (QPStatus.INFEASIBLE, QPStatus.MAX_ITER)
        assert res.x is None or res.primal_residual >= 0.4  # x = 0.5 misses both rows by 0.5


@pytest.mark.parametrize("cls", BACKENDS)
def test_infeasible_equality_against_row_and_contradictory_bounds(cls):
    be = cls(2, 1, 1)
    A, b = np.array([[1.0, 1.0]]), np.array([0.0])
    C, l, u = np.array([[1.0, 1.0]]), np.array([1.0]), np.array([INF])
    res = be.solve(np.eye(2), np.zeros(2), C, l, u, A, b)
    assert res.status in (QPStatus.INFEASIBLE, QPStatus.MAX_ITER)
    assert res.x is None or res.primal_residual > 0.1
    res = be.solve(np.eye(2), np.zeros(2), C, np.array([2.0]), np.array([1.0]), A, b)
    assert res.status is QPStatus.INFEASIBLE  # l > u on one row: no solver needed


@pytest.mark.parametrize("cls", BACKENDS)
@pytest.mark.parametrize("where", ["H", "g", "C", "l", "u", "A", "b"])
def test_nan_input_is_numerical_error(cls, where):
    H, g, C, l, u, A, b = random_qp(1)
    data = {"H": H, "g": g, "C": C, "l": l, "u": u, "A": A, "b": b}
    data[where] = data[where].copy()
    data[where].flat[1] = np.nan
    res = cls(H.shape[0], C.shape[0], A.shape[0]).solve(**data)
    assert res.status is QPStatus.NUMERICAL_ERROR
    assert res.x is None


@pytest.mark.parametrize("cls", BACKENDS)
def test_inf_in_matrix_is_numerical_error(cls):
    res = cls(2, 1).solve(np.eye(2), np.zeros(2), np.array([[INF, 0.0]]), [-1.0], [1.0])
    assert res.status is QPStatus.NUMERICAL_ERROR


@pytest.mark.parametrize("cls", BACKENDS)
def test_feasible_after_infeasible(cls):
    """A failed solve must not poison the warm start of the next one."""
    H, g, C, l, u, A, b = random_qp(4)
    be = cls(H.shape[0], C.shape[0], A.shape[0])
    ok = be.solve(H, g, C, l, u, A, b)
    assert ok.status is QPStatus.SOLVED
    bad_l = l.copy()
    bad_l[0] = u[0] + 1.0 if np.isfinite(u[0]) else 1e3
    bad_u = u.copy()
    bad_u[0] = INF
    C_bad = C.copy()
    C_bad[1] = C_bad[0]
    bad_u[1] = bad_l[0] - 1.0  # row 1 = row 0 with an upper bound below row 0's lower bound
    bad_l[1] = -INF
    assert be.solve(H, g, C_bad, bad_l, bad_u, A, b).status is not QPStatus.SOLVED
    again = be.solve(H, g, C, l, u, A, b)
    assert again.status is QPStatus.SOLVED
    np.testing.assert_allclose(again.x, ok.x, atol=1e-6)


def test_loose_solver_tolerance_is_caught_by_the_check():
    """proxsuite told to stop at eps_abs = 0.3 claims SOLVED; the residual check disagrees."""
    H, g, C, l, u, A, b = random_qp(2)
    be = ProxsuiteBackend(H.shape[0], C.shape[0], A.shape[0], eps_abs=0.3)
    res = be.solve(H, g, C, l, u, A, b)
    assert res.status is QPStatus.INACCURATE
    assert max(res.primal_residual, res.dual_residual) > 1e-6
    assert res.x is not None  # kept for diagnostics, but not a solution


def test_warm_inaccurate_is_retried_cold_and_infeasible_is_not():
    """A warm solve that proxsuite calls SOLVED but fails the check is re-solved on a fresh
    workspace; an infeasible one is not (retry_cold is off: it doubled the cost of every
    infeasible QP)."""
    H, g, C, l, u, A, b = random_qp(3)
    be = ProxsuiteBackend(H.shape[0], C.shape[0], A.shape[0])
    first = be.solve(H, g, C, l, u, A, b)
    assert first.status is QPStatus.SOLVED
    real, warm_flags = be.attempt, []

    def flaky(data, fake=QPStatus.INACCURATE):
        warm_flags.append(be.warm)
        res = real(data)
        if len(warm_flags) == 1:
            res.status = fake
        return res

    be.attempt = flaky
    res = be.solve(H, g, C, l, u, A, b)
    assert warm_flags == [True, False]  # warm, then on a fresh workspace
    assert res.status is QPStatus.SOLVED
    np.testing.assert_allclose(res.x, first.x, atol=1e-6)
    be.attempt = real
    be.solve(H, g, C, l, u, A, b)  # warm again
    warm_flags.clear()
    be.attempt = lambda data: flaky(data, QPStatus.INFEASIBLE)
    assert be.solve(H, g, C, l, u, A, b).status is QPStatus.INFEASIBLE
    assert warm_flags == [True]


@pytest.mark.parametrize("cls", BACKENDS)
def test_wrong_shapes_raise(cls):
    be = cls(3, 2)
    with pytest.raises(ValueError, match="C has shape"):
        be.solve(np.eye(3), np.zeros(3), np.zeros((3, 3)), np.zeros(3), np.ones(3))
    with pytest.raises(ValueError, match="n_eq=0"):
        be.solve(
            np.eye(3),
            np.zeros(3),
            np.zeros((2, 3)),
            -np.ones(2),
            np.ones(2),
            A=np.ones((1, 3)),
            b=np.zeros(1),
        )


def test_make_backend():
    assert isinstance(make_backend("proxsuite", 3, 2), ProxsuiteBackend)
    assert isinstance(make_backend("daqp", 3, 2, 1), DaqpBackend)
    with pytest.raises(ValueError, match="'proxsuite', 'daqp'"):
        make_backend("osqp", 3, 2)


# --- warm start ---------------------------------------------------------------------------------


@pytest.mark.parametrize("cls", BACKENDS)
def test_warm_start_takes_no_more_iterations(cls):
    H, g, C, l, u, A, b = random_qp(5)
    n, m, me = H.shape[0], C.shape[0], A.shape[0]
    g2 = g + 1e-3 * np.random.default_rng(0).normal(size=n)
    be = cls(n, m, me)
    assert be.solve(H, g, C, l, u, A, b).status is QPStatus.SOLVED
    warm = be.solve(H, g2, C, l, u, A, b)
    cold = cls(n, m, me).solve(H, g2, C, l, u, A, b)
    assert warm.status is QPStatus.SOLVED and cold.status is QPStatus.SOLVED
    assert warm.iterations <= cold.iterations
    np.testing.assert_allclose(warm.x, cold.x, atol=1e-6)
    be.reset()  # drops the warm start: as many iterations as a fresh backend
    again = be.solve(H, g2, C, l, u, A, b)
    assert again.iterations == cold.iterations


# --- planner-shaped receding horizon ----------------------------------------------------------


def _rows(t, d, T, deg=7):
    """d-th derivative of the monomials in s = t / T (normalised time), one axis."""
    j = np.arange(deg + 1)
    coef = np.array([factorial(k) / factorial(k - d) if k >= d else 0.0 for k in j])
    powr = np.clip(j - d, 0, None)
    return coef * (t / T) ** powr * (j >= d) / T**d


def _two_axes(r):
    out = np.zeros((2, 2 * r.size))
    out[0, : r.size], out[1, r.size :] = r, r
    return out


class PlannerShaped:
    """n = 16 (degree 7 x 2 axes), 30 samples x (3 peer planes + 4 limit rows), 12 equalities."""

    T, S = 3.0, 30

    def __init__(self):
        T = self.T
        xs, ws = np.polynomial.legendre.leggauss(12)
        jerk = np.array([_rows(t, 3, T) for t in (xs + 1) * T / 2])  # (12, 8)
        snap = np.array([_rows(t, 4, T) for t in (xs + 1) * T / 2])
        w = ws * T / 2
        Q = jerk.T @ (w[:, None] * jerk) + 0.1 * snap.T @ (w[:, None] * snap)
        self.pT = _two_axes(_rows(T, 0, T))
        self.H = scipy.linalg.block_diag(Q, Q) + 50.0 * self.pT.T @ self.pT
        self.ts = np.linspace(T / self.S, T, self.S)
        self.P = np.array([_two_axes(_rows(t, 0, T)) for t in self.ts])  # (S, 2, 16)
        self.V = np.array([_two_axes(_rows(t, 1, T)) for t in self.ts])
        self.Acc = np.array([_two_axes(_rows(t, 2, T)) for t in self.ts])
        pins = [(0, 0), (0, 1), (0, 2), (T, 1), (T, 2), (T, 3)]  # state now, rest at T
        self.eq = np.vstack([_two_axes(_rows(t, d, T)) for t, d in pins])
        self.state = np.array([0.0, 0.0, 0.5, 0.0, 0.0, 0.0])
        self.peers = np.array([[2.0, 0.6], [3.0, -1.0], [1.5, 1.5]])
        self.peer_v = np.array([[-0.3, 0.0], [0.0, 0.3], [0.1, -0.2]])
        self.plan = None

    def problem(self):
        pos, vel = self.state[:2], self.state[2:4]
        g = -50.0 * self.pT.T @ np.array([6.0, 0.3])
        b = np.concatenate([self.state, np.zeros(6)])
        ref = pos + vel * self.ts[:, None] if self.plan is None else self.plan
        c = self.peers[None] + self.peer_v[None] * self.ts[:, None, None]  # (S, 3, 2)
        d = c - ref[:, None]
        nrm = d / np.linalg.norm(d, axis=-1, keepdims=True)
        off = np.einsum("ska,ska->sk", nrm, c) - 0.6
        off = np.maximum(off, np.einsum("ska,sa->sk", nrm, ref) + 0.05)
        plane_rows = np.einsum("ska,san->skn", nrm, self.P).reshape(-1, 16)
        lim = np.concatenate([self.V, self.Acc], axis=1).reshape(-1, 16)  # (S*4, 16)
        bound = np.tile([1.5, 1.5, 3.0, 3.0], self.S)
        C = np.vstack([plane_rows, lim])
        l = np.concatenate([np.full(plane_rows.shape[0], -INF), -bound])
        u = np.concatenate([off.reshape(-1), bound])
        return self.H, g, C, l, u, self.eq, b

    def advance(self, x, dt=0.04):
        self.state = np.concatenate([_two_axes(_rows(dt, d, self.T)) @ x for d in (0, 1, 2)])
        self.plan = np.array(
            [_two_axes(_rows(min(t + dt, self.T), 0, self.T)) @ x for t in self.ts]
        )
        self.peers = self.peers + self.peer_v * dt


def test_planner_shaped_receding_horizon_backends_agree():
    """40 warm-started steps; proxsuite once failed about half (docs/decisions.md, qp.py)."""
    sim = PlannerShaped()
    H, g, C, l, u, A, b = sim.problem()
    prox = ProxsuiteBackend(16, C.shape[0], 12)
    daqp_ = DaqpBackend(16, C.shape[0], 12)
    for _ in range(40):
        H, g, C, l, u, A, b = sim.problem()
        rp, rd = prox.solve(H, g, C, l, u, A, b), daqp_.solve(H, g, C, l, u, A, b)
        assert rp.status is QPStatus.SOLVED and rd.status is QPStatus.SOLVED
        assert_feasible(rp, C, l, u, A, b, tol=1e-6)
        assert rp.objective == pytest.approx(rd.objective, rel=1e-6)
        np.testing.assert_allclose(C @ rp.x, C @ rd.x, atol=1e-4)  # positions, speeds agree
        sim.advance(rd.x)
    assert np.linalg.norm(sim.state[:2] - [0.0, 0.0]) > 0.5  # it did move
