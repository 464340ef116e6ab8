"""PettingZoo's own conformance tests on every scenario, plus the checks they leave out."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
)

import mrenv
from tests.mrenv import pz_module

SCENARIOS = mrenv.scenario_names()
SMALL = {"num_robots": 3, "max_cycles": 30, "lidar": {"num_rays": 16}}


def test_every_scenario_is_listed():
    assert set(SCENARIOS) >= {"intersection", "circle_swap", "obstacle_field", "doorway"}


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_parallel_api(scenario):
    env = mrenv.parallel_env(scenario, **SMALL)
    parallel_api_test(env, num_cycles=40)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_parallel_seed(scenario):
    # noise everywhere, so the test also covers the seeded sensor and link randomness
    fn = functools.partial(mrenv.parallel_env, scenario, **SMALL,
                           link={"dropout": 0.2, "noise_std": 0.05})
    parallel_seed_test(fn, num_cycles=20)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_aec_api(scenario):
    env = mrenv.env(scenario, **SMALL)
    api_test(env, num_cycles=40)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_render(scenario):
    render_test(functools.partial(mrenv.env, scenario, **{**SMALL, "max_cycles": 20}))


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_max_cycles(scenario):
    max_cycles_test(pz_module.for_scenario(scenario))


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_observations_in_space_over_rollout(scenario):
    env = mrenv.parallel_env(scenario, num_robots=4, max_cycles=50,
                             lidar={"num_rays": 32, "noise_std": 0.05, "range": 3.0})
    obs, _ = env.reset(seed=7)
    rng = np.random.default_rng(1)
    checked = 0
    while True:
        for agent, o in obs.items():
            space = env.observation_space(agent)
            assert o.dtype == np.float32
            assert o.shape == space.shape
            assert space.contains(o), (agent, env.cycle)
            assert np.isfinite(o).all()
            checked += 1
        if not env.agents:
            break
        # full-scale actions half the time so that contacts and speed limits are exercised
        actions = {a: rng.choice([-1.0, 1.0], 2) * rng.uniform(0.5, 3.0) for a in env.agents}
        obs, *_ = env.step(actions)
    assert checked >= 4 * 50


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_spaces_are_the_same_object_on_every_call(scenario):
    env = mrenv.parallel_env(scenario, **SMALL)
    a0 = env.possible_agents[0]
    obs_space, act_space = env.observation_space(a0), env.action_space(a0)
    env.reset(seed=0)
    env.step({a: env.action_space(a).sample() for a in env.agents})
    for agent in env.possible_agents:
        assert env.observation_space(agent) is obs_space
        assert env.action_space(agent) is act_space
    assert act_space.shape == (2,) and act_space.dtype == np.float32
    assert np.all(act_space.low == -1.0) and np.all(act_space.high == 1.0)
    assert obs_space.shape == (env.layout.size,)
    aec = mrenv.env(scenario, **SMALL)
    assert aec.observation_space(a0) is aec.observation_space(a0)
    assert aec.action_space(a0) is aec.action_space(a0)


def test_registered_with_pettingzoo():
    import pettingzoo

    par = pettingzoo.make("parallel", "mrenv/circle_swap-v0", num_robots=2, max_cycles=5)
    assert isinstance(par, mrenv.MultiRobotEnv) and par.scenario_name == "circle_swap"
    obs, _ = par.reset(seed=0)
    assert set(obs) == {"robot_0", "robot_1"}
    aec = pettingzoo.make("aec", "mrenv/doorway-v0", num_robots=2, max_cycles=5)
    assert isinstance(aec, pettingzoo.AECEnv) and aec.unwrapped.scenario_name == "doorway"
