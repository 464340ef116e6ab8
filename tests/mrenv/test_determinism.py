"""Multi-step determinism (PettingZoo's seed test compares one step only) and pickling."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

import mrenv

SCENARIOS = mrenv.scenario_names()
# noise and imperfect links on, so every RNG consumer is in the loop
NOISY = {
    "lidar": {"num_rays": 24, "noise_std": 0.03, "rate_hz": 12.5},
    "link": {"latency_s": 0.08, "dropout": 0.3, "noise_std": 0.05, "comm_range": 6.0},
}
# circle_swap places robots without randomness unless jitter is on
OPTIONS = {"circle_swap": {"jitter": 0.2}}


def make(scenario, **extra):
    return mrenv.parallel_env(scenario, num_robots=3, max_cycles=60,
                              **{**NOISY, **OPTIONS.get(scenario, {}), **extra})


def action_sequence(agents, steps, seed=0):
    rng = np.random.default_rng(seed)
    return [{a: rng.uniform(-1.2, 1.2, 2) for a in agents} for _ in range(steps)]


def run(env, seed, actions):
    """Reset with `seed` and step the given actions; every output of every step, in order."""
    obs, infos = env.reset(seed=seed)
    trace = [(obs, infos)]
    for act in actions:
        if not env.agents:
            break
        trace.append(env.step({a: v for a, v in act.items() if a in env.agents}))
    return trace


def assert_identical(t1, t2):
    assert len(t1) == len(t2)
    for k, (s1, s2) in enumerate(zip(t1, t2, strict=True)):
        obs1, obs2 = s1[0], s2[0]
        assert obs1.keys() == obs2.keys(), k
        for a in obs1:
            assert obs1[a].dtype == obs2[a].dtype
            assert obs1[a].tobytes() == obs2[a].tobytes(), (k, a)  # bit-identical
        for d1, d2 in zip(s1[1:], s2[1:], strict=True):  # rewards, terminations, truncations, infos
            assert d1 == d2, k


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_same_seed_same_actions_bit_identical(scenario):
    actions = action_sequence([f"robot_{i}" for i in range(3)], 50)
    t1 = run(make(scenario), 11, actions)
    t2 = run(make(scenario), 11, actions)
    assert len(t1) == 51
    assert_identical(t1, t2)
    with pytest.raises(AssertionError):  # the comparison does see a different episode
        assert_identical(t1, run(make(scenario), 12, actions))
    # the noise really was drawn: lidar values differ from a noiseless run of the same episode
    quiet = run(make(scenario, lidar={"num_rays": 24, "rate_hz": 12.5}), 11, actions[:1])
    lid = make(scenario).layout.slices["lidar"]
    assert not np.array_equal(t1[0][0]["robot_0"][lid], quiet[0][0]["robot_0"][lid])


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_reset_after_an_episode_matches_a_fresh_env(scenario):
    """No state (link queue, scan timing, contacts, RNG) leaks from one episode into the next."""
    actions = action_sequence([f"robot_{i}" for i in range(3)], 30, seed=4)
    used = make(scenario)
    run(used, 2, action_sequence(used.possible_agents, 40, seed=9))
    assert_identical(run(used, 5, actions), run(make(scenario), 5, actions))


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_different_seeds_give_different_starts(scenario):
    env = make(scenario)
    env.reset(seed=0)
    p0 = env.pos.copy()
    w0 = [env.waypoints(a) for a in env.possible_agents]
    env.reset(seed=1)
    moved = not np.allclose(p0, env.pos)
    rerouted = any(not np.array_equal(w, env.waypoints(a))
                   for w, a in zip(w0, env.possible_agents, strict=True))
    assert moved or rerouted
    if scenario != "circle_swap":  # jitter only nudges circle_swap starts
        assert np.abs(p0 - env.pos).max() > 0.1
    env.reset(seed=0)
    np.testing.assert_array_equal(env.pos, p0)


def test_unseeded_reset_continues_the_generator():
    env = make("obstacle_field")
    env.reset(seed=3)
    a = env.pos.copy()
    env.reset()
    b = env.pos.copy()
    env.reset(seed=3)
    np.testing.assert_array_equal(env.pos, a)
    assert not np.allclose(a, b)


@pytest.mark.parametrize("scenario", ["obstacle_field", "intersection"])
def test_pickle_mid_episode_continues_bit_identically(scenario):
    env = make(scenario)
    env.reset(seed=21)
    actions = action_sequence(env.possible_agents, 40, seed=2)
    for act in actions[:12]:
        env.step(act)
    copy = pickle.loads(pickle.dumps(env))
    assert copy is not env and copy.world is not env.world
    np.testing.assert_array_equal(copy.pos, env.pos)
    t1, t2 = [], []
    for act in actions[12:]:
        if not env.agents:
            break
        live = {a: v for a, v in act.items() if a in env.agents}
        t1.append(env.step(live))
        t2.append(copy.step(live))
    assert len(t1) == 28
    assert_identical(t1, t2)
    assert env.robot_states()["robot_1"].position.tobytes() == \
        copy.robot_states()["robot_1"].position.tobytes()


def test_pickle_while_robots_touch_continues_bit_identically():
    """Contact state (pymunk arbiters) survives pickling: pushing robots stay in lock-step."""
    env = mrenv.parallel_env("circle_swap", num_robots=2, max_cycles=80)
    env.reset(seed=0)
    push = {"robot_0": np.array([-1.0, 0.05]), "robot_1": np.array([1.0, 0.0])}
    for _ in range(40):
        env.step(push)
    assert env.robot_contacts.tolist() == [1, 1]  # they met and are still pressing
    copy = pickle.loads(pickle.dumps(env))
    t1 = [env.step(push) for _ in range(25)]
    t2 = [copy.step(push) for _ in range(25)]
    assert_identical(t1, t2)
    np.testing.assert_array_equal(env.robot_contacts, copy.robot_contacts)


def test_pickle_after_rendering_drops_the_renderer_only():
    env = mrenv.parallel_env("doorway", num_robots=2, max_cycles=20, render_mode="rgb_array")
    env.reset(seed=0)
    env.step({a: np.array([1.0, 0.0]) for a in env.agents})
    frame = env.render()
    copy = pickle.loads(pickle.dumps(env))  # would raise if the pygame renderer went along
    np.testing.assert_array_equal(copy.render(), frame)
    np.testing.assert_array_equal(env.render(), frame)  # the original keeps drawing
    copy.close()
    env.close()
