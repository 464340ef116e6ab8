"""MultiRobotVecEnv: one SB3 slot per robot, per-robot episodes, seeding, truncation."""

from __future__ import annotations

import numpy as np
import pytest

import mrenv
from baselines.features import EgoFeatures
from baselines.goal_seeking import GoalSeekingPolicy
from baselines.sb3.vec_env import MultiRobotVecEnv


def make_venv(copies=1, features="ego", **cfg):
    cfg.setdefault("num_robots", 3)
    return MultiRobotVecEnv(lambda: mrenv.parallel_env("intersection", **cfg), copies=copies,
                            features=features)


def test_num_envs_and_spaces():
    venv = make_venv(copies=2, num_robots=3)
    assert venv.num_envs == 6
    obs = venv.reset()
    assert obs.shape == (6, venv.observation_space.shape[0])
    assert venv.observation_space.contains(obs[0])
    assert venv.action_space.shape == (2,)
    assert venv.get_attr("scenario_name") == ["intersection"] * 6
    assert venv.env_is_wrapped(object) == [False] * 6
    raw = make_venv(features=None)
    assert raw.reset().shape[1] == raw.envs[0].layout.size


def test_seed_gives_identical_first_obs_and_copies_differ():
    a, b = make_venv(copies=2), make_venv(copies=2)
    assert a.seed(7) == [7, 7, 7, 8, 8, 8]
    b.seed(7)
    oa, ob = a.reset(), b.reset()
    np.testing.assert_array_equal(oa, ob)
    assert not np.array_equal(oa[:3], oa[3:])  # copy 1 got seed 8
    rng = np.random.default_rng(0)
    for _ in range(20):
        act = rng.uniform(-1, 1, (6, 2))
        sa, sb = a.step(act), b.step(act)
        np.testing.assert_array_equal(sa[0], sb[0])
        np.testing.assert_array_equal(sa[1], sb[1])
    c = make_venv(copies=2)
    c.seed(8)
    np.testing.assert_array_equal(c.reset()[:3], oa[3:])


def test_truncation_sets_timelimit_and_terminal_observation():
    venv = make_venv(num_robots=2, max_cycles=5)
    venv.seed(0)
    venv.reset()
    for k in range(5):
        obs, rew, done, info = venv.step(np.zeros((2, 2)))
        if k < 4:
            assert not done.any()
    assert done.all()
    for i in info:
        assert i["TimeLimit.truncated"] is True
        assert i["terminal_observation"].shape == venv.observation_space.shape
        assert i["episode"]["l"] == 5
        assert i["is_success"] is False
    # the copy reset: the next obs is the start of a new episode
    assert venv.envs[0].cycle == 0


def test_robot_leaving_waits_until_episode_reset(tmp_path):
    """Robot 0 drives to its goal while robot 1 stays put: slot 0 is done (terminated, not
    truncated) once, then waits (zero obs, zero reward, not done) until the copy resets."""
    monitor = tmp_path / "monitor.csv"
    venv = MultiRobotVecEnv(
        lambda: mrenv.parallel_env("intersection", num_robots=2, max_cycles=400),
        features=None, monitor_file=monitor)
    seeker = GoalSeekingPolicy(venv.envs[0].layout)
    venv.seed(3)
    obs = venv.reset()
    finished = None
    for k in range(400):
        act = np.zeros((2, 2), dtype=np.float32)
        if finished is None:
            act[0] = seeker.act(obs[0])
        obs, rew, done, info = venv.step(act)
        if finished is None and done[0]:
            finished = k
            assert not done[1]
            assert info[0]["TimeLimit.truncated"] is False
            assert info[0]["outcome"] == "arrived" and info[0]["is_success"] is True
            assert "episode" in info[0] and info[0]["episode"]["r"] > 0
            assert np.all(obs[0] == 0.0)
        elif finished is not None and k < 399:
            assert not done[0] and info[0] == {"waiting": True}
            assert rew[0] == 0.0 and np.all(obs[0] == 0.0)
    assert finished is not None and finished < 399
    # last step: robot 1 truncated, slot 0's dummy segment ends without an "episode" entry
    assert done.all()
    assert info[1]["TimeLimit.truncated"] is True
    assert info[0]["waiting"] is True and "episode" not in info[0]
    assert info[0]["TimeLimit.truncated"] is False
    assert np.any(obs[0] != 0.0)  # new episode
    venv.close()
    lines = monitor.read_text().splitlines()
    assert lines[0].startswith("#") and len(lines) == 2 + 2  # header, columns, 2 robot rows


def test_features_apply_to_actions():
    """With EgoFeatures, slot actions are heading-frame and rotated into the world frame."""
    venv = make_venv(num_robots=1, max_cycles=50)
    venv.seed(1)
    venv.reset()
    env = venv.envs[0]
    h = env.heading[0]
    venv.step(np.array([[1.0, 0.0]]))
    v = env.vel[0]
    assert np.hypot(*v) > 0
    assert abs(np.arctan2(v[1], v[0]) - h) < 1e-6 or np.isclose(
        np.cos(np.arctan2(v[1], v[0]) - h), 1.0)


@pytest.mark.parametrize("copies", [1, 2])
def test_random_run_keeps_shapes(copies):
    venv = make_venv(copies=copies, num_robots=4, max_cycles=60, collision_terminates=True)
    venv.seed(0)
    obs = venv.reset()
    rng = np.random.default_rng(0)
    for _ in range(130):
        obs, rew, done, info = venv.step(rng.uniform(-1, 1, (venv.num_envs, 2)))
        assert obs.shape == (venv.num_envs, EgoFeatures(venv.envs[0].layout).size)
        assert np.isfinite(obs).all() and np.isfinite(rew).all()
        for j in np.flatnonzero(done):
            assert "terminal_observation" in info[j]
