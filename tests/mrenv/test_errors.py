"""Misuse raises the right mrenv error, naming the bad value; a rejected step changes nothing."""

from __future__ import annotations

import re

import numpy as np
import pytest

import mrenv
from mrenv import ActionError, ConfigError, ScenarioError

NOISY = {"lidar": {"num_rays": 16, "noise_std": 0.05},
         "link": {"dropout": 0.3, "latency_s": 0.04, "noise_std": 0.05}}


@pytest.fixture
def env():
    e = mrenv.parallel_env("circle_swap", num_robots=3, max_cycles=50, jitter=0.1, **NOISY)
    e.reset(seed=0)
    return e


def good(env):
    return dict.fromkeys(env.agents, np.array([0.5, -0.5]))


@pytest.mark.parametrize("bad, pattern", [
    (np.array([np.nan, 0.0]), "nan"),
    (np.array([0.0, np.inf]), "inf"),
    (np.array([-np.inf, 1.0]), "inf"),
    (np.zeros(3), re.escape("(3,)")),
    (np.zeros((2, 2)), re.escape("(2, 2)")),
    (np.float32(1.0), re.escape("()")),
    ("fast", "fast"),
])
def test_bad_action_values(env, bad, pattern):
    actions = {**good(env), "robot_1": bad}
    with pytest.raises(ActionError, match=pattern) as err:
        env.step(actions)
    assert "robot_1" in str(err.value)


def test_unknown_agent_and_not_a_dict(env):
    with pytest.raises(ActionError, match="robot_99") as err:
        env.step({**good(env), "robot_99": np.zeros(2)})
    assert "robot_0" in str(err.value)  # lists the real agents
    with pytest.raises(ActionError, match="list"):
        env.step([np.zeros(2)] * 3)


def test_action_for_a_finished_agent():
    env = mrenv.parallel_env("circle_swap", num_robots=3, max_cycles=100,
                             collision_terminates=True)
    env.reset(seed=0)
    while "robot_0" in env.agents:
        d = (env.pos[1] - env.pos[0]) / np.linalg.norm(env.pos[1] - env.pos[0])
        env.step({"robot_0": d, "robot_1": -d, "robot_2": np.zeros(2)})
    assert env.agents == ["robot_2"]
    with pytest.raises(ActionError, match="robot_0.*collided"):
        env.step({"robot_0": np.zeros(2), "robot_2": np.zeros(2)})
    env.step({"robot_2": np.zeros(2)})  # still fine for the live one


def test_rejected_step_changes_nothing(env):
    """After a rejected action the env continues exactly like one that never saw it."""
    twin = mrenv.parallel_env("circle_swap", num_robots=3, max_cycles=50, jitter=0.1, **NOISY)
    twin.reset(seed=0)
    rng_state = env.np_random.bit_generator.state
    pos, time, cycle = env.pos.copy(), env.time, env.cycle
    for bad in ({**good(env), "robot_2": np.array([np.nan, 0])},
                {**good(env), "robot_7": np.zeros(2)},
                {"robot_0": np.zeros(2), "robot_1": np.zeros(5)}):
        with pytest.raises(ActionError):
            env.step(bad)
    assert env.np_random.bit_generator.state == rng_state
    np.testing.assert_array_equal(env.pos, pos)
    assert (env.time, env.cycle) == (time, cycle)
    assert env.agents == env.possible_agents
    for _ in range(10):
        o1, r1, *_ = env.step(good(env))
        o2, r2, *_ = twin.step(good(twin))
        assert r1 == r2
        for a in o1:
            assert o1[a].tobytes() == o2[a].tobytes()


def test_out_of_range_actions_are_clipped():
    def rollout(scale):
        e = mrenv.parallel_env("intersection", num_robots=2, max_cycles=30,
                               team=("asctec_firefly", "turtlebot3_burger"))
        e.reset(seed=1)
        out = []
        for _ in range(15):
            obs, rewards, *_ = e.step({"robot_0": np.array([1.0, -1.0]) * scale,
                                       "robot_1": np.array([1.0, 1.0]) * scale})
            out.append((obs, rewards))
        return out

    clipped, unit, half = rollout(5.0), rollout(1.0), rollout(0.5)
    for (o5, r5), (o1, r1) in zip(clipped, unit, strict=True):
        for a in o5:
            assert o5[a].tobytes() == o1[a].tobytes()
        assert r5 == r1  # effort uses the clipped action too
    assert not np.array_equal(clipped[-1][0]["robot_0"], half[-1][0]["robot_0"])


def test_missing_agent_gets_zero_action():
    a = mrenv.parallel_env("circle_swap", num_robots=2, max_cycles=10)
    b = mrenv.parallel_env("circle_swap", num_robots=2, max_cycles=10)
    a.reset(seed=0)
    b.reset(seed=0)
    for _ in range(5):
        oa, *_ = a.step({"robot_0": np.array([1.0, 0.0])})
        ob, *_ = b.step({"robot_0": np.array([1.0, 0.0]), "robot_1": np.zeros(2)})
    assert oa["robot_1"].tobytes() == ob["robot_1"].tobytes()


@pytest.mark.parametrize("kwargs, pattern", [
    ({"bogus": 1}, "bogus"),
    ({"dt": 0.0}, r"dt = 0\.0"),
    ({"dt": -0.04}, r"dt = -0\.04"),
    ({"dt": float("nan")}, "dt = nan"),
    ({"dt": 0.04, "substeps": 2}, r"substeps = 2.*100 Hz"),
    ({"dt": 0.1, "substeps": 5}, r"substeps = 5.*100 Hz"),
    ({"robot": "roomba"}, "roomba"),
    ({"num_robots": 3, "team": ("asctec_firefly", "asctec_neo")}, "team"),
    ({"team": ("asctec_firefly", "roomba", "asctec_neo", "asctec_neo")}, "roomba"),
    ({"lidar": {"num_rays": 0}}, "num_rays = 0"),
    ({"lidar": {"range": -1.0}}, r"range = -1\.0"),
    ({"lidar": {"beams": 8}}, "beams"),
    ({"link": {"dropout": 1.0}}, r"dropout = 1\.0"),
    ({"link": {"max_peers": 0}}, "max_peers = 0"),
    ({"reward": {"progress": float("inf")}}, "progress = inf"),
    ({"num_robots": 0}, "num_robots = 0"),
    ({"max_cycles": 0}, "max_cycles = 0"),
    ({"robot": {"preset": "asctec_neo", "radius": -0.1}}, r"radius = -0\.1"),
    ({"robot": {"model": "tracked"}}, "tracked"),
])
def test_bad_config_raises_config_error(kwargs, pattern):
    with pytest.raises(ConfigError, match=pattern):
        mrenv.parallel_env("circle_swap", **kwargs)


def test_unknown_key_message_lists_allowed_keys():
    with pytest.raises(ConfigError) as err:
        mrenv.parallel_env("intersection", num_robot=4)
    msg = str(err.value)
    assert "num_robot" in msg
    for key in ("num_robots", "max_cycles", "lidar", "arm_width", "routes"):
        assert key in msg
    with pytest.raises(ConfigError) as err:
        mrenv.parallel_env("intersection", lidar={"beams": 8})
    assert "num_rays" in str(err.value) and "noise_std" in str(err.value)


@pytest.mark.parametrize("scenario, kwargs, pattern", [
    ("intersection", {"arm_width": 0.0}, "arm_width = 0.0"),
    ("intersection", {"routes": "zigzag"}, "zigzag"),
    ("doorway", {"door_factor": 2.5}, "door_factor = 2.5"),
    ("circle_swap", {"radius": -1.0}, r"radius = -1\.0"),
    ("obstacle_field", {"obstacle_radius": (0.5, 0.1)}, r"\(0\.5, 0\.1\)"),
    ("nowhere", {}, "nowhere"),
])
def test_bad_scenario_options(scenario, kwargs, pattern):
    with pytest.raises(ConfigError, match=pattern):
        mrenv.parallel_env(scenario, **kwargs)


@pytest.mark.parametrize("scenario, n", [("intersection", 200), ("doorway", 200),
                                         ("circle_swap", 40)])
def test_too_many_robots(scenario, n):
    kwargs = {"radius": 2.0} if scenario == "circle_swap" else {}
    with pytest.raises(ScenarioError, match=f"{n} robots") as err:
        env = mrenv.parallel_env(scenario, num_robots=n, lidar={"num_rays": 4}, **kwargs)
        env.reset(seed=0)
    assert re.search(r"at most \d+", str(err.value))
    capacity = int(re.search(r"at most (\d+)", str(err.value)).group(1))
    assert 0 < capacity < n
    if scenario != "circle_swap":  # the stated capacity really fits
        env = mrenv.parallel_env(scenario, num_robots=capacity, lidar={"num_rays": 4}, **kwargs)
        env.reset(seed=0)
        assert len(env.agents) == capacity


def test_obstacle_field_too_crowded():
    with pytest.raises(ScenarioError, match="robot"):
        env = mrenv.parallel_env("obstacle_field", num_robots=60, size=6.0, max_tries=200,
                                 lidar={"num_rays": 4})
        env.reset(seed=0)


def test_bad_render_mode():
    with pytest.raises(ConfigError, match="'rgb'"):
        mrenv.parallel_env("circle_swap", render_mode="rgb")
    with pytest.raises(ConfigError, match="'ansi'"):
        mrenv.env("circle_swap", render_mode="ansi")


def test_errors_are_value_errors_and_mrenv_errors():
    for cls in (ActionError, ConfigError, ScenarioError):
        assert issubclass(cls, mrenv.MrenvError) and issubclass(cls, ValueError)
