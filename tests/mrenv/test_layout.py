"""ObservationLayout: pack/unpack, and every named field against the env's own state."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mrenv
from mrenv.observation import BODY_FIELDS, LIMIT_FIELDS, WAYPOINT_FIELDS
from mrenv.sensors import PEER_FIELDS


@pytest.fixture
def stepped():
    env = mrenv.parallel_env("intersection", num_robots=3, max_cycles=40,
                             team=("asctec_firefly", "turtlebot3_burger", "asctec_neo"),
                             num_waypoints_obs=2, lidar={"num_rays": 20}, link={"max_peers": 4})
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(10):
        obs, *_ = env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
    return env, obs


def test_field_sizes_add_up(stepped):
    env, obs = stepped
    lay = env.layout
    assert lay.names == ("time", "position", "velocity", "acceleration", "heading", "omega",
                         "body", "limits", "waypoints", "lidar", "lidar_age", "peers")
    assert lay.shape_of("waypoints") == (2, len(WAYPOINT_FIELDS))
    assert lay.shape_of("lidar") == (20,)
    assert lay.shape_of("peers") == (4, len(PEER_FIELDS))
    assert lay.size == 1 + 2 + 2 + 2 + 2 + 1 + 4 + 4 + 2 * 4 + 20 + 1 + 4 * 11
    assert env.observation_space("robot_0").shape == (lay.size,)
    with pytest.raises(KeyError, match="bogus"):
        lay.shape_of("bogus")
    with pytest.raises(ValueError, match=str(lay.size)):
        lay.unpack(np.zeros(lay.size + 1))


def test_unpack_pack_round_trip(stepped):
    env, obs = stepped
    lay = env.layout
    for o in obs.values():
        fields = lay.unpack(o)
        assert lay.pack(fields).tobytes() == o.tobytes()
    batch = np.stack(list(obs.values()))
    fields = lay.unpack(batch)
    assert fields["peers"].shape == (3, 4, 11) and fields["waypoints"].shape == (3, 2, 4)
    np.testing.assert_array_equal(lay.pack(fields), batch)
    # unpack gives views: writing a field writes the observation
    o = obs["robot_0"].copy()
    lay.unpack(o)["position"][:] = (7.0, -7.0)
    assert o[lay.slices["position"]].tolist() == [7.0, -7.0]
    with pytest.raises(ValueError, match="missing fields"):
        lay.pack({"time": np.zeros(1)})


def test_fields_match_env_state(stepped):
    env, obs = stepped
    lay = env.layout
    states = env.robot_states()
    for i, agent in enumerate(env.possible_agents):
        f = lay.unpack(obs[agent])
        s = states[agent]
        spec = env.specs[i]
        np.testing.assert_array_equal(f["time"], np.float32(env.time))
        np.testing.assert_array_equal(f["position"], s.position.astype(np.float32))
        np.testing.assert_array_equal(f["velocity"], s.velocity.astype(np.float32))
        np.testing.assert_array_equal(f["acceleration"], s.acceleration.astype(np.float32))
        np.testing.assert_allclose(f["heading"], [math.cos(s.heading), math.sin(s.heading)],
                                   atol=1e-7)
        assert f["omega"][0] == np.float32(s.omega)
        body = dict(zip(BODY_FIELDS, f["body"], strict=True))
        assert body["is_box"] == float(spec.shape == "box")
        assert body["radius"] == pytest.approx(spec.bounding_radius, rel=1e-6)
        assert (body["length"], body["width"]) == pytest.approx(spec.extent, rel=1e-6)
        limits = dict(zip(LIMIT_FIELDS, f["limits"], strict=True))
        assert limits["is_diff_drive"] == float(spec.model == "diff_drive")
        assert limits["max_speed"] == pytest.approx(spec.max_speed)
        assert limits["max_accel"] == pytest.approx(spec.max_accel)
        assert limits["max_omega"] == pytest.approx(spec.max_omega)
        np.testing.assert_array_equal(f["lidar"], env.scan[i].astype(np.float32))
        assert f["lidar_age"][0] == 0.0
        # waypoints: the next ones from env.waypoints(), time left = stamp - time
        wps = env.waypoints(agent)
        nxt = int(env.team_state().waypoint_index[i])
        w = lay.waypoints(obs[agent])
        for k in range(2):
            if nxt + k < len(wps):
                x, y, t = wps[nxt + k]
                assert w["valid"][k] == 1.0
                assert (w["x"][k], w["y"][k]) == (np.float32(x), np.float32(y))
                assert w["time_left"][k] == pytest.approx(t - env.time, abs=1e-5)
            else:
                assert w["valid"][k] == 0.0 and w["x"][k] == 0.0
    # the named helpers agree with unpack
    p = lay.peers(obs["robot_0"])
    np.testing.assert_array_equal(p["px"], lay.unpack(obs["robot_0"])["peers"][:, 1])


def test_time_left_goes_negative_when_late():
    env = mrenv.parallel_env("circle_swap", num_robots=1, max_cycles=200)
    obs, _ = env.reset(seed=0)
    t_goal = env.waypoints("robot_0")[0, 2]  # 4 m at half of 2 m/s
    assert t_goal == pytest.approx(4.0)
    w = env.layout.waypoints(obs["robot_0"])
    assert w["time_left"][0] == pytest.approx(4.0)
    assert w["valid"].tolist() == [1.0, 0.0, 0.0]
    for _ in range(110):  # stand still past the deadline
        obs, rewards, *_ = env.step({"robot_0": np.zeros(2)})
    w = env.layout.waypoints(obs["robot_0"])
    assert w["time_left"][0] == pytest.approx(4.0 - 110 * 0.04, abs=1e-5)
    assert w["time_left"][0] < 0
