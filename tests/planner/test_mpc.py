"""Unicycle MPC tracker: model, sensitivities, known answers, limits, backends, planner wiring."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mrenv.errors import ConfigError
from planner import PlannerConfig, QPPlanner
from planner.mpc import MPCWeights, UnicycleMPC
from planner.qp import QPStatus
from tests.planner.test_policy import infeasible, make_obs, standalone_layout

BURGER_BODY = (0.14, 0.18, 1.0, 0.114)
BURGER_LIMITS = (1.0, 0.22, 1.0, 2.84)  # diff drive, 0.22 m/s, 1 m/s^2, 2.84 rad/s
TINY = MPCWeights(r_v=1e-7, r_w=1e-7, r_dv=1e-7, r_dw=1e-7, r_trust=1e-5)


def test_rollout_straight_line_closed_form() -> None:
    m = UnicycleMPC(horizon=2.0, step=0.1)
    u = np.tile([0.2, 0.0], (m.K, 1))
    pos, th = m.rollout(np.array([1.0, -2.0]), 0.5, u)
    k = np.arange(1, m.K + 1)[:, None]
    assert np.allclose(pos, [1.0, -2.0] + 0.1 * 0.2 * k * [math.cos(0.5), math.sin(0.5)])
    assert np.allclose(th, 0.5)


def test_rollout_turning_headings_accumulate() -> None:
    m = UnicycleMPC(horizon=1.0, step=0.1)
    u = np.tile([0.1, 1.0], (m.K, 1))
    _, th = m.rollout(np.zeros(2), 0.0, u)
    assert np.allclose(th, 0.1 * np.arange(m.K))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sensitivities_match_finite_differences(seed: int) -> None:
    rng = np.random.default_rng(seed)
    m = UnicycleMPC(horizon=2.0, step=0.1)
    u = np.column_stack((rng.uniform(-0.2, 0.2, m.K), rng.uniform(-2, 2, m.K)))
    p0, th0 = rng.normal(size=2), float(rng.uniform(-3, 3))
    pos, th = m.rollout(p0, th0, u)
    M_v, M_w = m.sensitivities(th, u[:, 0])
    eps = 1e-6
    for j in range(m.K):
        for col, M in ((0, M_v), (1, M_w)):
            du = u.copy()
            du[j, col] += eps
            fd = (m.rollout(p0, th0, du)[0] - pos) / eps
            assert np.allclose(fd, M[:, :, j], atol=1e-5), (j, col)


def test_recovers_the_inputs_of_a_feasible_reference() -> None:
    """Known answer: the reference is the model driven by (0.2, 0.5); repeated solves from the
    same state (each linearised at the last) converge to it."""
    m = UnicycleMPC(weights=TINY)
    p0, th0 = np.array([0.3, -0.2]), 0.4
    u_true = np.tile([0.2, 0.5], (m.K, 1))
    ref, _ = m.rollout(p0, th0, u_true)
    for _ in range(8):
        u0, res = m.solve(p0, th0, 0.2, 0.5, ref, 0.22, 2.84, 1.0)
        assert res.status is QPStatus.SOLVED
    assert np.allclose(u0, [0.2, 0.5], atol=1e-4)
    assert np.abs(m.rollout(p0, th0, m.u_nominal)[0] - ref).max() < 1e-4


def test_limits_hold_for_a_far_reference() -> None:
    m = UnicycleMPC()
    ref = np.column_stack((np.linspace(1, 20, m.K), np.linspace(1, 20, m.K)))
    u0, res = m.solve(np.zeros(2), 0.0, 0.05, 0.0, ref, 0.22, 2.84, 1.0)
    assert res.status is QPStatus.SOLVED
    sol = m.u_nominal
    assert np.all(np.abs(sol[:, 0]) <= 0.22 + 1e-6)
    assert np.all(np.abs(sol[:, 1]) <= 2.84 + 1e-6)
    dv = np.diff(np.concatenate(([0.05], sol[:, 0])))
    assert np.all(np.abs(dv) <= 1.0 * 0.1 + 1e-6)
    assert u0[0] > 0.05 and u0[1] > 0.0  # speeds up and turns left, toward the reference


def test_backends_agree() -> None:
    ref = np.column_stack((0.15 * np.arange(1, 21) * 0.1, 0.02 * np.arange(1, 21)))
    out = []
    for backend in ("proxsuite", "daqp"):
        m = UnicycleMPC(backend=backend)
        for _ in range(3):
            u0, res = m.solve(np.zeros(2), 0.1, 0.1, 0.0, ref, 0.22, 2.84, 1.0)
            assert res.status is QPStatus.SOLVED
        out.append(m.u_nominal)
    assert np.allclose(out[0], out[1], atol=1e-5)


def test_nominal_is_the_previous_solution_shifted() -> None:
    m = UnicycleMPC(horizon=1.0, step=0.1)
    m.u_nominal = np.column_stack((np.arange(m.K, dtype=float), np.zeros(m.K)))
    nom = m.nominal(0.05, 0.0, 0.0)
    assert np.allclose(nom[:-1, 0], np.arange(m.K - 1) + 0.5)
    assert nom[-1, 0] == m.K - 1  # held at its end


def test_bad_sizes_are_rejected() -> None:
    with pytest.raises(ValueError, match="step"):
        UnicycleMPC(horizon=0.05, step=0.1)
    with pytest.raises(ConfigError, match="mpc_step"):
        PlannerConfig(tracking={"mpc_step": 3.0, "mpc_horizon": 2.0})
    with pytest.raises(ConfigError, match="mpc_horizon"):
        PlannerConfig(tracking={"mpc_horizon": 4.0})
    with pytest.raises(ConfigError, match="diff_drive"):
        PlannerConfig(tracking={"diff_drive": "pure_pursuit"})


def burger_obs(layout, **kw) -> np.ndarray:
    obs = make_obs(layout, goal=(1.5, 0.5), goal_time=8.0, **kw)
    o = layout.unpack(obs)
    o["body"][:] = BURGER_BODY
    o["limits"][:] = BURGER_LIMITS
    return layout.pack(o)


@pytest.mark.parametrize("tracker", ["mpc", "offset"])
def test_planner_uses_the_chosen_tracker(tracker: str) -> None:
    layout = standalone_layout()
    cfg = PlannerConfig.best().replace(tracking={"diff_drive": tracker})
    pol = QPPlanner("robot_0", layout, cfg)
    action = pol.act(burger_obs(layout))
    assert pol.last_plan.stats.tracker == tracker
    assert action.shape == (2,) and np.all(np.abs(action) <= 1.0)
    assert action[0] > 0.0 and action[1] > 0.0  # goal ahead and to the left


def test_failed_mpc_falls_back_to_offset_law(monkeypatch: pytest.MonkeyPatch) -> None:
    layout = standalone_layout()
    pol = QPPlanner("robot_0", layout, PlannerConfig.best())
    monkeypatch.setattr(pol.trackers[1].mpc.backend, "solve", lambda *a, **k: infeasible())
    action = pol.act(burger_obs(layout))
    assert pol.last_plan.stats.tracker == "offset"
    assert np.isfinite(action).all()


def test_holonomic_robots_ignore_the_mpc() -> None:
    layout = standalone_layout()
    pol = QPPlanner("robot_0", layout, PlannerConfig.best())
    pol.act(make_obs(layout))
    assert pol.last_plan.stats.tracker == "pd"
