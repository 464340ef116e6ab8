"""planner.prediction: eq. 2 forward models, the age shift, the optional limits, peer sizes."""

from __future__ import annotations

import numpy as np
import pytest

from planner.prediction import PREDICTION_MODELS, peer_radius, predict_peers

P = np.array([[1.0, 2.0], [-1.0, 0.5]])
V = np.array([[0.5, -0.2], [0.0, 1.0]])
A = np.array([[0.2, 0.4], [-0.3, 0.0]])
T = np.array([0.0, 0.1, 1.0, 2.5])


def test_closed_form_values():
    out = predict_peers(P, V, A, 0.0, T)
    assert out.shape == (2, 4, 2)
    # peer 0 at t = 1: (1 + 0.5 + 0.1, 2 - 0.2 + 0.2)
    np.testing.assert_allclose(out[0, 2], [1.6, 2.0])
    # peer 1 at t = 2.5: (-1 - 0.3 * 6.25 / 2, 0.5 + 2.5)
    np.testing.assert_allclose(out[1, 3], [-1.9375, 3.0])
    np.testing.assert_allclose(out[:, 0], P)  # t = 0, no age: where it is
    paper = predict_peers(P, V, A, 0.0, T, model="paper")
    np.testing.assert_allclose(paper[0, 2], [1.7, 2.2])  # p + v + a
    cv = predict_peers(P, V, A, 0.0, T, model="constant_velocity")
    np.testing.assert_allclose(cv[1, 3], [-1.0, 3.0])


def test_paper_and_kinematics_differ_by_half_a_tau_squared():
    age = np.array([0.05, 0.3])
    tau = age[:, None] + T[None, :]
    ca = predict_peers(P, V, A, age, T, model="constant_acceleration")
    paper = predict_peers(P, V, A, age, T, model="paper")
    np.testing.assert_allclose(paper - ca, 0.5 * A[:, None, :] * tau[..., None] ** 2, atol=1e-12)


@pytest.mark.parametrize("model", sorted(PREDICTION_MODELS))
def test_age_shifts_time(model):
    age = np.array([0.2, 0.45])
    aged = predict_peers(P, V, A, age, T, model=model)
    for k in range(2):
        fresh = predict_peers(P[k : k + 1], V[k : k + 1], A[k : k + 1], 0.0, T + age[k], model)
        np.testing.assert_allclose(aged[k], fresh[0], atol=1e-12)
    # a scalar age applies to all peers
    np.testing.assert_allclose(
        predict_peers(P, V, A, 0.3, T, model), predict_peers(P, V, A, [0.3, 0.3], T, model)
    )


def test_no_peers_and_unknown_model():
    assert predict_peers(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 2)), 0.0, T).shape == (
        0,
        4,
        2,
    )
    with pytest.raises(ValueError, match="'constant_acceleration', 'paper', 'constant_velocity'"):
        predict_peers(P, V, A, 0.0, T, model="spline")


def test_vmax_clamps_speed_then_coasts():
    t = np.linspace(0.0, 3.0, 31)
    out = predict_peers([[0.0, 0.0]], [[1.0, 0.0]], [[1.0, 0.0]], 0.0, t, vmax=2.0)[0]
    # v(t) = 1 + t reaches 2 at t = 1: x = t + t^2/2 before, 1.5 + 2 (t - 1) after
    expected = np.where(t <= 1.0, t + 0.5 * t**2, 1.5 + 2.0 * (t - 1.0))
    np.testing.assert_allclose(out[:, 0], expected, atol=1e-12)
    np.testing.assert_allclose(out[:, 1], 0.0)
    speed = np.linalg.norm(np.diff(out, axis=0), axis=1) / np.diff(t)
    assert speed.max() <= 2.0 + 1e-9
    # the unclamped model exceeds vmax (so the test above can fail)
    free = predict_peers([[0.0, 0.0]], [[1.0, 0.0]], [[1.0, 0.0]], 0.0, t)[0]
    assert (np.diff(free[:, 0]) / np.diff(t)).max() > 3.0


def test_vmax_with_the_paper_model_uses_twice_the_acceleration():
    t = np.array([0.25, 0.5, 1.0])
    out = predict_peers([[0.0, 0.0]], [[0.0, 0.0]], [[1.0, 0.0]], 0.0, t, "paper", vmax=1.0)[0]
    # paper: x = t^2 (speed 2t) until speed 1 at t = 0.5, then x = 0.25 + (t - 0.5)
    np.testing.assert_allclose(out[:, 0], [0.0625, 0.25, 0.75])


def test_faster_than_vmax_and_accelerating_keeps_its_velocity():
    t = np.array([0.0, 1.0, 2.0])
    out = predict_peers([[0.0, 0.0]], [[3.0, 0.0]], [[1.0, 1.0]], 0.0, t, vmax=2.0)[0]
    np.testing.assert_allclose(out, [[0.0, 0.0], [3.0, 0.0], [6.0, 0.0]])


def test_no_reverse_stops_a_braking_peer():
    t = np.linspace(0.0, 4.0, 41)
    p, v, a = [[0.0, 1.0]], [[2.0, 0.0]], [[-1.0, 0.0]]
    free = predict_peers(p, v, a, 0.0, t)[0]
    assert free[-1, 0] == pytest.approx(0.0)  # plain kinematics: back where it started
    out = predict_peers(p, v, a, 0.0, t, no_reverse=True)[0]
    # stops at t = 2 after 2 m and stays there
    np.testing.assert_allclose(out[:, 0], np.where(t <= 2.0, 2.0 * t - 0.5 * t**2, 2.0))
    assert np.all(np.diff(out[:, 0]) >= -1e-12)
    np.testing.assert_allclose(out[:, 1], 1.0)
    # with an age the stop happens at the same forward time
    aged = predict_peers(p, v, a, 0.5, t, no_reverse=True)[0]
    np.testing.assert_allclose(aged[-1, 0], 2.0)


def test_no_reverse_leaves_turning_and_accelerating_peers_alone():
    t = np.linspace(0.0, 3.0, 7)
    v = np.array([[1.0, 0.0], [1.0, 0.0]])
    a = np.array([[0.0, 1.0], [0.5, 0.0]])  # turning (v . a = 0), speeding up (v . a > 0)
    np.testing.assert_allclose(
        predict_peers(np.zeros((2, 2)), v, a, 0.0, t, no_reverse=True),
        predict_peers(np.zeros((2, 2)), v, a, 0.0, t),
    )


def test_peer_radius():
    """A circle sends its diameter as length and width; a box its sides."""
    r = peer_radius([0.6, 0.6, 0.5], [0.6, 0.8, 0.5], [False, True, False])
    np.testing.assert_allclose(r, [0.3, 0.5, 0.25])
    assert peer_radius(0.8, 0.8, False) == pytest.approx(0.4)


@pytest.mark.parametrize("team", [["asctec_firefly", "asctec_neo"],
                                  ["turtlebot3_burger", "asctec_firefly"]])
def test_peer_radius_of_the_env_messages(team):
    """The radius read from a received peer row is the sender's bounding radius."""
    import mrenv
    from mrenv.config import robot_spec

    env = mrenv.parallel_env("intersection", num_robots=2, team=team)
    obs, _ = env.reset(seed=0)
    peer = env.layout.unpack(obs["robot_0"])["peers"][0]
    assert peer[0] == 1.0
    assert float(peer_radius(peer[7], peer[8], peer[9] > 0.5)) == pytest.approx(
        robot_spec(team[1]).bounding_radius, rel=1e-6)


def test_box_radius_covers_the_box_at_any_rotation():
    L, W = 0.9, 0.4
    r = float(peer_radius(L, W, True))
    corners = np.array([[L, W], [L, -W], [-L, W], [-L, -W]]) / 2
    for th in np.linspace(0, np.pi, 13):
        R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        assert np.linalg.norm(corners @ R.T, axis=1).max() <= r + 1e-12
    assert r == pytest.approx(np.hypot(L, W) / 2)  # and no larger than needed
