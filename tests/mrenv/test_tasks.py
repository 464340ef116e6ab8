"""Waypoint tasks, termination, truncation, contacts and reward bookkeeping."""

from __future__ import annotations

import numpy as np
import pytest

import mrenv
from mrenv.rewards import TERMS
from tests.mrenv.policies import drive, seekers


def test_single_robot_reaches_goal_and_leaves():
    env = mrenv.parallel_env("circle_swap", num_robots=1, max_cycles=200)
    trace = drive(env, seekers(env))
    obs, rewards, terms, truncs, infos = trace[-1]
    assert terms == {"robot_0": True} and truncs == {"robot_0": False}
    assert infos["robot_0"]["outcome"] == "arrived" and env.outcome == ["arrived"]
    assert infos["robot_0"]["waypoint_index"] == 1
    assert infos["robot_0"]["reward_terms"]["arrival"] == 2.0  # waypoint + goal bonus
    assert env.agents == [] and not env.active[0]
    # every earlier step: still running
    assert all(not t["robot_0"] and s[4]["robot_0"]["outcome"] == "running"
               for s in trace[:-1] for t in [s[2]])
    assert np.hypot(*(env.pos[0] - [-2.0, 0.0])) <= env.config.goal_tolerance
    # lateness = arrival time - stamp (4 s for 4 m at half of 2 m/s); 1.5 m/s cruise is early
    team = env.team_state()
    late = team.route_lateness(0)
    assert late.shape == (1,)
    assert late[0] == pytest.approx(env.time - 4.0)
    assert -2.0 < late[0] < 0.0
    assert team.arrival[0, 0] == env.time
    assert team.arrived.tolist() == [True] and team.outcomes == ("arrived",)
    with pytest.raises(mrenv.ActionError, match="reset"):
        env.step({})


def test_two_robots_swap_and_both_arrive():
    env = mrenv.parallel_env("circle_swap", num_robots=2, max_cycles=250)
    trace = drive(env, seekers(env, detour=0.8))
    assert env.outcome == ["arrived", "arrived"]
    assert env.robot_contacts.tolist() == [0, 0] and env.static_contacts.tolist() == [0, 0]
    assert len(trace) < 250
    team = env.team_state()
    assert np.isfinite(team.route_lateness(0)).all() and np.isfinite(team.route_lateness(1)).all()
    # each robot's termination step reported it, and it got no entries afterwards
    for agent in env.possible_agents:
        k = next(k for k, s in enumerate(trace) if s[2].get(agent))
        assert all(agent not in s[0] for s in trace[k + 1:])


def test_multi_waypoint_route_in_order():
    env = mrenv.parallel_env("intersection", num_robots=1, max_cycles=600, start_jitter=0.0)
    trace = drive(env, seekers(env, cruise=0.6))
    assert env.outcome == ["arrived"]
    wps = env.waypoints("robot_0")
    assert len(wps) == 3
    idx = [s[4]["robot_0"]["waypoint_index"] for s in trace]
    assert idx[-1] == 3 and (np.diff(idx) >= 0).all() and set(idx) >= {0, 1, 2, 3}
    team = env.team_state()
    arrival = team.arrival[0, :3]
    assert (np.diff(arrival) > 0).all()
    np.testing.assert_allclose(team.route_lateness("robot_0"), arrival - wps[:, 2])
    # the arrival reward counts each waypoint, the last double
    arrivals = [s[4]["robot_0"]["reward_terms"]["arrival"] for s in trace]
    assert sorted(a for a in arrivals if a)[-3:] == [1.0, 1.0, 2.0]
    assert env.static_contacts[0] == 0


def test_truncation_at_max_cycles():
    env = mrenv.parallel_env("circle_swap", num_robots=3, max_cycles=20)
    env.reset(seed=0)
    for k in range(1, 21):
        assert env.agents == env.possible_agents
        _, _, terms, truncs, infos = env.step(dict.fromkeys(env.agents, np.zeros(2)))
        assert set(truncs) == set(env.possible_agents)
        assert not any(terms.values())
        assert all(truncs.values()) == (k == 20)
    assert env.agents == [] and env.cycle == 20
    assert all(i["outcome"] == "timeout" for i in infos.values())
    assert env.time == pytest.approx(0.8)
    with pytest.raises(mrenv.ActionError):
        env.step({})


def head_on(**extra):
    env = mrenv.parallel_env("circle_swap", num_robots=2, max_cycles=60, **extra)
    env.reset(seed=0)
    push = {"robot_0": np.array([-1.0, 0.0]), "robot_1": np.array([1.0, 0.0])}
    trace = []
    while env.agents:
        trace.append(env.step({a: push[a] for a in env.agents}))
    return env, trace


def test_head_on_robots_register_contacts():
    env, trace = head_on()
    per_step = np.array([[s[4][a]["contacts"]["robot"] for a in env.possible_agents]
                         for s in trace])
    first = int(np.flatnonzero(per_step.sum(axis=1))[0])
    assert 15 < first < 40  # about 1.2 s to close 3.3 m
    assert per_step.sum(axis=0).tolist() == env.robot_contacts.tolist()
    assert env.robot_contacts.tolist() == [1, 1]  # one contact that began, then kept pressing
    assert env.static_contacts.tolist() == [0, 0]
    assert [(round(t, 6), a, b) for t, a, b in env.contact_log] == \
        [(round(0.04 * (first + 1), 6), 0, 1)]
    terms = trace[first][4]["robot_0"]["reward_terms"]
    assert terms["collision"] == -1.0
    assert trace[first][1]["robot_0"] < trace[first - 1][1]["robot_0"] - 5.0  # weight 10
    # the robots stopped each other: centres about two radii apart, pressing, not overlapping
    gap = np.hypot(*(env.pos[0] - env.pos[1])) - 2 * env.specs[0].radius
    assert -0.05 < gap < 0.01
    assert all(s[4]["robot_0"]["outcome"] == "running" for s in trace[:-1])


def test_wall_contact_is_static():
    env = mrenv.parallel_env("circle_swap", num_robots=1, max_cycles=40)
    env.reset(seed=0)
    for _ in range(40):  # robot_0 at (2, 0); wall at x = 3.33
        _, _, _, _, infos = env.step({"robot_0": np.array([1.0, 0.0])})
    assert env.static_contacts[0] == 1 and env.robot_contacts[0] == 0
    assert env.pos[0, 0] <= 2.0 + 1.0 + 0.01  # stopped by the wall


def test_collision_terminates():
    env, trace = head_on(collision_terminates=True)
    _, _, terms, truncs, infos = trace[-1]
    assert terms == {"robot_0": True, "robot_1": True}
    assert not any(truncs.values())
    assert env.outcome == ["collided", "collided"]
    assert infos["robot_0"]["outcome"] == "collided"
    assert env.agents == []
    assert len(trace) < 60


def test_reward_is_weighted_sum_of_terms():
    weights = {"progress": 2.0, "arrival": 3.0, "collision": 4.0, "lateness": 5.0, "effort": 0.5}
    env = mrenv.parallel_env("circle_swap", num_robots=2, max_cycles=150, reward=weights)
    trace = drive(env, seekers(env, detour=0.8))
    prev = None
    for _, rewards, _, _, infos in trace:
        for a, r in rewards.items():
            t = infos[a]["reward_terms"]
            assert set(t) == set(TERMS)
            assert r == pytest.approx(sum(weights[k] * t[k] for k in TERMS), rel=1e-12, abs=1e-12)
        prev = infos
    assert prev is not None
    # progress sums to the distance covered toward the goal (start 4 m away, ends within 0.25)
    total = sum(s[4]["robot_0"]["reward_terms"]["progress"] for s in trace if "robot_0" in s[4])
    assert 3.7 < total <= 4.0
    # standing still past the deadline costs lateness dt per step
    late = mrenv.parallel_env("circle_swap", num_robots=1, max_cycles=120)
    late.reset(seed=0)
    for _ in range(110):
        _, _, _, _, infos = late.step({"robot_0": np.zeros(2)})
    assert infos["robot_0"]["reward_terms"]["lateness"] == pytest.approx(-0.04)
    assert infos["robot_0"]["reward_terms"]["effort"] == 0.0
