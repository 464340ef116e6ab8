"""The peer-state link: nearest-K ordering, range, latency, dropout, as seen in observations."""

from __future__ import annotations

import numpy as np
import pytest

import mrenv
from mrenv.sensors import PEER_COLS


def peers(env, obs, agent):
    return env.layout.peers(obs[agent])


def random_actions(env, rng):
    return {a: rng.uniform(-1, 1, 2) for a in env.agents}


def test_default_link_nearest_first_with_true_states():
    env = mrenv.parallel_env("obstacle_field", num_robots=5, max_cycles=40,
                             link={"max_peers": 6}, team=("asctec_firefly", "turtlebot3_burger")
                             * 2 + ("asctec_neo",))
    obs, _ = env.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(15):
        obs, *_ = env.step(random_actions(env, rng))
    truth = env.robot_states()
    for i, agent in enumerate(env.possible_agents):
        p = peers(env, obs, agent)
        others = [j for j in range(5) if j != i]
        d = {j: np.hypot(*(env.pos[j] - env.pos[i])) for j in others}
        order = sorted(others, key=d.get)
        np.testing.assert_array_equal(p["present"], [1, 1, 1, 1, 0, 0])
        for row, j in enumerate(order):
            s = truth[f"robot_{j}"]
            np.testing.assert_array_equal(p["px"][row], np.float32(s.position[0]))
            np.testing.assert_array_equal(p["py"][row], np.float32(s.position[1]))
            np.testing.assert_allclose([p["vx"][row], p["vy"][row]], s.velocity, rtol=1e-6,
                                       atol=1e-6)
            np.testing.assert_allclose([p["ax"][row], p["ay"][row]], s.acceleration, rtol=1e-5,
                                       atol=1e-5)
            assert p["length"][row] == pytest.approx(s.length)
            assert p["width"][row] == pytest.approx(s.width)
            assert p["is_box"][row] == float(s.shape == "box")
            assert p["age"][row] == 0.0
        assert (np.diff([d[j] for j in order]) > 0).all()
        # rows beyond the team are zero
        rows = env.layout.unpack(obs[agent])["peers"]
        assert (rows[4:] == 0).all()


def test_max_peers_keeps_only_the_nearest():
    env = mrenv.parallel_env("intersection", num_robots=6, link={"max_peers": 2})
    obs, _ = env.reset(seed=1)
    for i, agent in enumerate(env.possible_agents):
        d = np.hypot(*(env.pos - env.pos[i]).T)
        d[i] = np.inf
        p = peers(env, obs, agent)
        np.testing.assert_array_equal(p["present"], [1, 1])
        heard = np.column_stack((p["px"], p["py"]))
        # the two smallest distances, nearest first (the slots are symmetric: ties happen)
        np.testing.assert_allclose(np.hypot(*(heard - env.pos[i]).T), np.sort(d)[:2], atol=1e-5)
        for q in heard:  # each row is a real, distinct peer
            assert np.abs(env.pos - q).max(axis=1).min() < 1e-6
        assert np.abs(heard[0] - heard[1]).max() > 0.1


def test_latency_delivers_states_three_steps_old():
    env = mrenv.parallel_env("obstacle_field", num_robots=3, max_cycles=40,
                             link={"latency_s": 0.12})
    obs, _ = env.reset(seed=2)
    rng = np.random.default_rng(5)
    history = [env.pos.copy()]
    vel_history = [env.vel.copy()]
    for k in range(1, 20):
        obs, *_ = env.step(random_actions(env, rng))
        history.append(env.pos.copy())
        vel_history.append(env.vel.copy())
        for i, agent in enumerate(env.possible_agents):
            p = peers(env, obs, agent)
            if k < 3:  # the first messages (sent at t = 0) are still on their way
                assert (p["present"] == 0).all(), k
                continue
            assert p["present"].tolist()[:2] == [1, 1]
            old = history[k - 3]
            others = [j for j in range(3) if j != i]
            # rows are ordered by the distance to the (old) received position
            order = sorted(others, key=lambda j: np.hypot(*(old[j] - env.pos[i])))
            np.testing.assert_allclose(np.column_stack((p["px"], p["py"]))[:2], old[order],
                                       atol=1e-6)
            np.testing.assert_allclose(np.column_stack((p["vx"], p["vy"]))[:2],
                                       vel_history[k - 3][order], atol=1e-6)
            np.testing.assert_allclose(p["age"][:2], 0.12, atol=1e-6)
            assert not np.allclose(old[order], env.pos[order])  # stale, and measurably so


def test_comm_range_excludes_far_robots():
    # four robots on a circle of radius 2: neighbours 2.83 m apart, opposite ones 4 m
    env = mrenv.parallel_env("circle_swap", num_robots=4, radius=2.0, max_cycles=20,
                             link={"comm_range": 3.0})
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        obs, *_ = env.step(dict.fromkeys(env.agents, np.zeros(2)))
    for i, agent in enumerate(env.possible_agents):
        p = peers(env, obs, agent)
        assert p["present"].sum() == 2
        heard = np.column_stack((p["px"], p["py"]))[:2]
        opposite = env.pos[(i + 2) % 4]
        assert np.hypot(*(heard - opposite).T).min() > 1.0
        np.testing.assert_allclose(np.hypot(*(heard - env.pos[i]).T), 2 * np.sqrt(2), atol=1e-5)
    wide = mrenv.parallel_env("circle_swap", num_robots=4, radius=2.0, link={"comm_range": 4.5})
    obs, _ = wide.reset(seed=0)
    assert all(peers(wide, obs, a)["present"].sum() == 3 for a in wide.possible_agents)


def test_dropout_silences_the_link():
    env = mrenv.parallel_env("intersection", num_robots=4, max_cycles=30,
                             link={"dropout": 0.999})
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(1)
    heard = 0
    for _ in range(25):
        heard += sum(int(peers(env, obs, a)["present"].sum()) for a in obs)
        obs, *_ = env.step(random_actions(env, rng))
    # 12 links x 26 observations; at 0.1 % delivery an expected 0.3 messages get through
    assert heard <= 4
    half = mrenv.parallel_env("intersection", num_robots=4, link={"dropout": 0.5})
    obs, _ = half.reset(seed=0)
    first = sum(int(peers(half, obs, a)["present"].sum()) for a in obs)
    assert 0 < first < 12


def test_removed_robots_stop_being_heard():
    env = mrenv.parallel_env("circle_swap", num_robots=3, max_cycles=100,
                             collision_terminates=True, link={"latency_s": 0.08})
    obs, _ = env.reset(seed=0)
    while {"robot_0", "robot_1"} & set(env.agents):
        d = env.pos[1] - env.pos[0]
        d /= np.linalg.norm(d)
        obs, *_ = env.step({"robot_0": d, "robot_1": -d, "robot_2": np.zeros(2)})
    obs, *_ = env.step({"robot_2": np.zeros(2)})
    assert (peers(env, obs, "robot_2")["present"] == 0).all()
    assert PEER_COLS["present"] == 0


def test_peer_leaving_range_keeps_its_last_message_and_ages():
    env = mrenv.parallel_env("circle_swap", num_robots=2, radius=1.0, max_cycles=40,
                             link={"comm_range": 2.5})
    obs, _ = env.reset(seed=0)
    last_in_range, ages = None, []
    for _ in range(20):
        apart = {"robot_0": np.array([1.0, 0.0]), "robot_1": np.array([-1.0, 0.0])}
        obs, *_ = env.step(apart)
        p = peers(env, obs, "robot_0")
        assert p["present"][0] == 1
        if np.hypot(*(env.pos[1] - env.pos[0])) <= 2.5:
            last_in_range = env.pos[1].copy()
            assert p["age"][0] == 0.0
        else:
            ages.append(float(p["age"][0]))
        np.testing.assert_allclose([p["px"][0], p["py"][0]], last_in_range, atol=1e-6)
    assert len(ages) >= 3
    np.testing.assert_allclose(np.diff(ages), 0.04, atol=1e-6)


def _shared_rows_match_senders(env, obs, targets):
    """Every peer row's shared waypoint and priority are its sender's (found by position)."""
    from mrenv.sensors import PRIORITY_TIE

    for agent in env.agents:
        o = env.layout.unpack(obs[agent])
        i = env.agent_index[agent]
        assert o["priority"][0] == np.float32(targets[i, 2] + PRIORITY_TIE * i)
        rows, shared = o["peers"], o["peer_waypoints"]
        for row, wp in zip(rows, shared):
            if row[PEER_COLS["present"]] < 0.5:
                assert (wp == 0).all()
                continue
            j = int(np.argmin(np.hypot(*(env.pos - row[1:3]).T)))
            np.testing.assert_array_equal(
                wp, np.float32([targets[j, 0], targets[j, 1], targets[j, 2] + PRIORITY_TIE * j]))


@pytest.mark.parametrize("compiled", [True, False])
def test_shared_waypoints_follow_the_peer_rows(monkeypatch, compiled):
    import importlib

    monkeypatch.setattr(importlib.import_module("mrenv.env"), "COMPILED", compiled)
    env = mrenv.parallel_env("doorway", num_robots=6, link={"share_waypoint": True,
                                                            "max_peers": 4})
    assert env.layout.names[-2:] == ("priority", "peer_waypoints")
    assert env.layout.shape_of("peer_waypoints") == (4, 3)
    obs, _ = env.reset(seed=2)
    rng = np.random.default_rng(0)
    for _ in range(40):
        _shared_rows_match_senders(env, obs, env.tasks.target())
        assert all(env.observation_space(a).contains(obs[a]) for a in obs)
        obs, *_ = env.step(random_actions(env, rng))
    # the states-only layout is untouched
    plain = mrenv.parallel_env("doorway", num_robots=6, link={"max_peers": 4})
    assert plain.layout.size == env.layout.size - 1 - 4 * 3


def test_shared_waypoints_travel_with_the_delayed_message():
    """With latency, a row's waypoint is the sender's when the message was sent (the same
    message as its state): at the step a sender reaches a waypoint, peers still see the old."""
    env = mrenv.parallel_env("doorway", num_robots=4,
                             link={"share_waypoint": True, "latency_s": 0.12})
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(1)
    history = []
    for _ in range(30):
        history.append(env.tasks.target().copy())
        obs, *_ = env.step({a: 0.3 * rng.uniform(-1, 1, 2) for a in env.agents})
    # 0.12 s = 3 steps: the rows carry the targets of three sends ago (sent before the step)
    sent = history[-3]
    for agent in env.agents:
        o = env.layout.unpack(obs[agent])
        for row, wp in zip(o["peers"], o["peer_waypoints"]):
            if row[0] > 0.5:
                j = int(round((wp[2] - sent[:, 2][np.argmin(abs(sent[:, 2] - wp[2]))]) / 1e-4))
                assert 0 <= j < 4
                np.testing.assert_allclose(wp[:2], sent[j, :2], atol=1e-6)


def test_the_vector_env_refuses_shared_waypoints():
    from mrenv.errors import ConfigError
    from mrenv.vector import MultiRobotVectorEnv

    with pytest.raises(ConfigError, match="share_waypoint"):
        MultiRobotVectorEnv("doorway", 2, num_robots=2, link={"share_waypoint": True})
    with pytest.raises(ConfigError, match="share_waypoint"):
        mrenv.parallel_env("doorway", link={"share_waypoint": 1})
