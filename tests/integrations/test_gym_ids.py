"""The single-agent wrapper under its Gymnasium ids: one per scenario, made by name."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mrenv
from baselines.single_agent import SingleAgentEnv

SMALL = {"num_robots": 2, "max_cycles": 30}


def test_every_scenario_has_an_id():
    assert set(mrenv.SINGLE_AGENT_IDS) == set(mrenv.scenario_names())
    for name, env_id in mrenv.SINGLE_AGENT_IDS.items():
        assert env_id == f"mrenv/SingleAgent-{name}-v0"
        spec = gymnasium.spec(env_id)
        assert spec.entry_point == "baselines.single_agent:SingleAgentEnv"
        assert spec.kwargs == {"scenario": name}


def test_class_metadata_lists_the_render_modes():
    assert SingleAgentEnv.metadata["render_modes"] == ["human", "rgb_array"]
    assert SingleAgentEnv.metadata["render_fps"] > 0


@pytest.mark.parametrize("scenario", mrenv.scenario_names())
def test_make_reset_step_and_check_env(scenario):
    env = gymnasium.make(f"mrenv/SingleAgent-{scenario}-v0", **SMALL)
    try:
        base = env.unwrapped
        assert isinstance(base, SingleAgentEnv) and base.env.scenario_name == scenario
        obs, info = env.reset(seed=0)
        assert env.observation_space.contains(obs) and "outcome" in info
        obs, reward, term, trunc, info = env.step(np.zeros(2, dtype=np.float32))
        assert env.observation_space.contains(obs) and np.isfinite(reward)
        assert isinstance(term, bool) and isinstance(trunc, bool)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            check_env(base, skip_render_check=True)
    finally:
        env.close()


def test_render_mode_through_make_and_module_prefix():
    # "mrenv:" makes gymnasium import mrenv (and so register the ids) itself
    env = gymnasium.make("mrenv:mrenv/SingleAgent-intersection-v0", render_mode="rgb_array",
                         **SMALL)
    try:
        env.reset(seed=1)
        frame = env.render()
        assert isinstance(frame, np.ndarray) and frame.ndim == 3 and frame.shape[2] == 3
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            check_env(env.unwrapped)  # with the render check
    finally:
        env.close()


def test_bad_render_mode_is_named():
    # gymnasium warns (it reads the class metadata); the env refuses it
    with pytest.warns(UserWarning, match="render_modes"), \
            pytest.raises(mrenv.ConfigError, match="'ascii'"):
        gymnasium.make("mrenv/SingleAgent-intersection-v0", render_mode="ascii", **SMALL)
