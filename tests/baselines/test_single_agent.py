"""SingleAgentEnv passes Gymnasium's and SB3's env checkers."""

from __future__ import annotations

import warnings

import numpy as np
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from baselines.goal_seeking import GoalSeekingPolicy
from baselines.single_agent import SingleAgentEnv


def test_checkers_with_ego_features():
    env = SingleAgentEnv("intersection", num_robots=3, max_cycles=40)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env, skip_render_check=True)
    sb3_check_env(env, warn=False)


def test_checkers_with_raw_observation_and_policy_dict():
    probe = SingleAgentEnv("circle_swap", num_robots=2, max_cycles=40, features=None)
    others = {"robot_1": GoalSeekingPolicy(probe.env.layout)}
    env = SingleAgentEnv("circle_swap", num_robots=2, max_cycles=40, features=None,
                         others=others)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env, skip_render_check=True)
    sb3_check_env(env, warn=False)


def test_episode_ends_with_the_learning_robot():
    env = SingleAgentEnv("intersection", num_robots=2, max_cycles=30)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    steps = 0
    term = trunc = False
    while not (term or trunc):
        obs, r, term, trunc, info = env.step(np.zeros(2, dtype=np.float32))
        assert np.isfinite(r)
        steps += 1
    assert trunc and steps == 30 and info["outcome"] == "timeout"
