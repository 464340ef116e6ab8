"""EgoFeatures: fixed Box space, heading-frame invariance, action rotation."""

from __future__ import annotations

import numpy as np

import mrenv
from baselines.features import EgoFeatures


def test_space_shape_and_batch():
    env = mrenv.parallel_env("intersection", num_robots=4)
    feats = EgoFeatures(env.layout)
    obs, _ = env.reset(seed=0)
    batch = np.stack([obs[a] for a in env.possible_agents])
    out = feats(batch)
    assert out.shape == (4, feats.size) and out.dtype == np.float32
    assert all(feats.observation_space.contains(x) for x in out)
    np.testing.assert_allclose(feats(batch[2]), out[2])
    # absent peers (3 of 7 rows are used with 4 robots) are all zeros
    assert np.all(out[:, -8 * 4:] == 0.0)


def test_features_invariant_under_rotation_of_the_world():
    """Rotating positions, velocities, waypoints, peers and heading by 90 degrees leaves the
    features unchanged: the four intersection arms look alike to the policy."""
    env = mrenv.parallel_env("intersection", num_robots=4)
    lay = env.layout
    feats = EgoFeatures(lay)
    obs, _ = env.reset(seed=3)
    for _ in range(10):
        obs, *_ = env.step({a: np.array([0.3, -0.2]) for a in env.agents})
    o = obs["robot_1"].astype(np.float64)
    f = {k: v.copy() for k, v in lay.unpack(o).items()}
    rot = np.array([[0.0, -1.0], [1.0, 0.0]])
    for key in ("position", "velocity", "acceleration", "heading"):
        f[key] = rot @ f[key]
    f["waypoints"][:, :2] = f["waypoints"][:, :2] @ rot.T
    for c in ((1, 2), (3, 4), (5, 6)):
        f["peers"][:, c] = f["peers"][:, c] @ rot.T
    o_rot = lay.pack(f).astype(np.float32)
    np.testing.assert_allclose(feats(o_rot), feats(o), atol=1e-5)


def test_action_rotation_holonomic_and_diff_drive():
    env = mrenv.parallel_env("intersection", num_robots=1)
    feats = EgoFeatures(env.layout)
    obs, _ = env.reset(seed=0)
    o = obs["robot_0"]
    c, s = env.layout.unpack(o)["heading"]
    a = feats.to_env_action(o, np.array([1.0, 0.0]))
    np.testing.assert_allclose(a, [c, s], atol=1e-6)
    big = feats.to_env_action(o, np.array([1.0, 1.0]))
    assert np.hypot(*big) <= 1.0 + 1e-6
    dd = mrenv.parallel_env("circle_swap", num_robots=2, robot="turtlebot3_burger")
    od, _ = dd.reset(seed=0)
    np.testing.assert_allclose(EgoFeatures(dd.layout).to_env_action(od["robot_0"], [0.5, -0.3]),
                               [0.5, -0.3], atol=1e-7)


def test_velocity_action_mode_tracks_the_commanded_velocity():
    env = mrenv.parallel_env("intersection", num_robots=1)
    feats = EgoFeatures(env.layout, action_mode="velocity")
    assert feats.config()["action_mode"] == "velocity"
    obs, _ = env.reset(seed=0)
    for _ in range(40):
        obs, *_ = env.step({"robot_0": feats.to_env_action(obs["robot_0"], [0.5, 0.0])})
    c, s = env.layout.unpack(obs["robot_0"])["heading"]
    vmax = env.specs[0].max_speed
    np.testing.assert_allclose(env.vel[0], [0.5 * vmax * c, 0.5 * vmax * s], atol=1e-3)
    # the zero action brakes to a stop
    for _ in range(40):
        obs, *_ = env.step({"robot_0": feats.to_env_action(obs["robot_0"], [0.0, 0.0])})
    assert np.hypot(*env.vel[0]) < 1e-3
