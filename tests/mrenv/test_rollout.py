"""rollout() and its metrics on episodes with known outcomes."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mrenv
from mrenv.rollout import Policy, RandomPolicy
from tests.mrenv.policies import GoalSeeker, drive, seekers

SUMMARY_KEYS = {"success_rate", "robot_collisions", "static_collisions", "timeout_rate",
                "mean_lateness", "p95_lateness", "path_ratio", "rms_jerk", "min_separation",
                "decision_time_ms", "steps"}


def test_goal_seekers_succeed_with_sane_metrics():
    env = mrenv.parallel_env("circle_swap", num_robots=2, max_cycles=200)
    result = mrenv.rollout(env, seekers(env, detour=0.8), seed=3)
    assert result.success_rate == 1.0 and result.scenario == "circle_swap"
    assert result.num_robots == 2 and result.seed == 3
    assert 50 < result.steps < 200 and result.duration == pytest.approx(result.steps * 0.04)
    for r in result.robots:
        assert r.success and r.arrived and r.outcome == "arrived" and not r.timeout
        assert r.robot_collisions == 0 and r.static_collisions == 0
        assert r.straight_line == pytest.approx(4.0)
        # the detour is longer than the straight line, but not absurdly so
        assert r.straight_line <= r.path_length < 1.5 * r.straight_line
        assert math.isfinite(r.time_to_goal) and 0 < r.time_to_goal <= result.duration
        assert len(r.lateness) == 1 and math.isfinite(r.lateness[0])
        assert r.lateness[0] == pytest.approx(r.time_to_goal - 4.0)
        # they passed each other with room to spare (detour 0.8 m each side)
        assert 0.1 < r.min_separation < 2.0
        assert r.rms_jerk > 0
    s = result.summary()
    assert set(s) == SUMMARY_KEYS
    assert s["success_rate"] == 1.0 and s["timeout_rate"] == 0.0
    assert s["robot_collisions"] == 0.0 and s["steps"] == result.steps
    assert 1.0 <= s["path_ratio"] < 1.5
    assert s["mean_lateness"] == pytest.approx(np.mean([r.lateness[0] for r in result.robots]))
    assert s["decision_time_ms"] > 0
    d = result.to_dict()
    assert d["summary"] == s and "frames" not in d and len(d["robots"]) == 2


def test_metrics_agree_with_a_hand_driven_episode():
    env = mrenv.parallel_env("circle_swap", num_robots=2, max_cycles=200)
    result = mrenv.rollout(env, seekers(env, detour=0.8), seed=3)
    twin = mrenv.parallel_env("circle_swap", num_robots=2, max_cycles=200)
    trace = drive(twin, seekers(twin, detour=0.8), seed=3)
    assert len(trace) == result.steps
    for i, a in enumerate(twin.possible_agents):
        k = next(k for k, s in enumerate(trace) if s[2].get(a))
        assert result.robots[i].time_to_goal == pytest.approx(0.04 * (k + 1))


def test_random_policy_times_out():
    env = mrenv.parallel_env("intersection", num_robots=3, max_cycles=20)
    result = mrenv.rollout(env, RandomPolicy(), seed=0)
    assert result.steps == 20
    assert all(r.timeout and not r.success and r.outcome == "timeout" for r in result.robots)
    assert all(math.isnan(r.time_to_goal) for r in result.robots)
    s = result.summary()
    assert set(s) == SUMMARY_KEYS
    assert s["timeout_rate"] == 1.0 and s["success_rate"] == 0.0
    assert math.isnan(s["mean_lateness"]) and math.isnan(s["path_ratio"])
    # max_steps stops before max_cycles: robots still running count as timeouts
    short = mrenv.rollout(env, RandomPolicy(), seed=0, max_steps=5)
    assert short.steps == 5 and all(r.timeout and r.outcome == "running" for r in short.robots)


def test_random_policy_is_seeded():
    env = mrenv.parallel_env("obstacle_field", num_robots=2, max_cycles=15)
    a = mrenv.rollout(env, lambda agent: RandomPolicy(), seed=4)
    b = mrenv.rollout(env, lambda agent: RandomPolicy(), seed=4)
    c = mrenv.rollout(env, lambda agent: RandomPolicy(), seed=5)
    assert [r.path_length for r in a.robots] == [r.path_length for r in b.robots]
    assert [r.path_length for r in a.robots] != [r.path_length for r in c.robots]


def test_collisions_are_counted_once_per_contact():
    class Ram:
        def __init__(self, direction):
            self.direction = np.asarray(direction, dtype=np.float32)

        def reset(self, seed=None):
            pass

        def act(self, observation):
            return self.direction

    env = mrenv.parallel_env("circle_swap", num_robots=2, max_cycles=50)
    result = mrenv.rollout(env, {"robot_0": Ram([-1, 0]), "robot_1": Ram([1, 0])}, seed=0)
    assert result.robot_collisions == 1  # one contact between two robots
    assert all(r.robot_collisions == 1 and not r.success for r in result.robots)
    assert result.min_separation < 0.01


def test_policy_protocol_and_missing_policies():
    env = mrenv.parallel_env("circle_swap", num_robots=2, max_cycles=5)
    assert isinstance(RandomPolicy(), Policy)
    assert isinstance(GoalSeeker(env.layout), Policy)
    with pytest.raises(ValueError, match="robot_1"):
        mrenv.rollout(env, {"robot_0": RandomPolicy()}, seed=0)


def test_overlay_of_a_policy_is_handed_to_the_env():
    from mrenv.render import Overlay

    class Drawn(GoalSeeker):
        def overlay(self):
            return Overlay(trajectory=np.array([[0.0, 0.0], [1.0, 1.0]]))

    env = mrenv.parallel_env("circle_swap", num_robots=2, max_cycles=3, render_mode="rgb_array")
    mrenv.rollout(env, {a: Drawn(env.layout) for a in env.possible_agents}, seed=0)
    assert set(env.overlays) == {"robot_0", "robot_1"}
    assert isinstance(env.overlays["robot_0"], Overlay)
    # without a renderer the overlays are not computed at all (they cost time every step)
    env = mrenv.parallel_env("circle_swap", num_robots=2, max_cycles=3)
    mrenv.rollout(env, {a: Drawn(env.layout) for a in env.possible_agents}, seed=0)
    assert env.overlays == {}
