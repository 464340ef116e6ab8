"""Scenario geometry and task sampling invariants."""

from __future__ import annotations

import numpy as np
import pytest

import mrenv
from mrenv.scenarios.intersection import ARMS

SCENARIOS = mrenv.scenario_names()


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_starts_are_clear_and_tasks_well_formed(scenario):
    for seed in range(4):
        env = mrenv.parallel_env(scenario, num_robots=6, lidar={"num_rays": 8},
                                 team=("asctec_firefly", "turtlebot3_waffle") * 3)
        env.reset(seed=seed)
        spec = env.scenario_spec
        r = env.team_state().radius
        d = np.hypot(*(spec.starts[:, None] - spec.starts[None]).transpose(2, 0, 1))
        np.fill_diagonal(d, np.inf)
        assert (d >= r[:, None] + r[None, :]).all()
        xmin, xmax, ymin, ymax = spec.bounds
        goals = np.array([w[-1, :2] for w in spec.waypoints])
        for pts in (spec.starts, goals):
            assert (pts[:, 0] > xmin).all() and (pts[:, 0] < xmax).all()
            assert (pts[:, 1] > ymin).all() and (pts[:, 1] < ymax).all()
        assert len(np.unique(goals.round(6), axis=0)) == 6
        for i, w in enumerate(spec.waypoints):
            assert w.shape[1] == 3 and (np.diff(w[:, 2]) > 0).all() and w[0, 2] > 0
            assert np.hypot(*(w[-1, :2] - spec.starts[i])) > 1.0
        # nobody starts touching anything: a zero-action step registers no contact
        env.step(dict.fromkeys(env.agents, np.zeros(2)))
        assert env.robot_contacts.sum() == 0 and env.static_contacts.sum() == 0


@pytest.mark.parametrize("routes, turns", [("straight", {2}), ("turns", {1, 3}),
                                           ("any", {1, 2, 3})])
def test_intersection_routes_and_full_capacity(routes, turns):
    probe = mrenv.parallel_env("intersection", num_robots=1)
    capacity = 4 * len(probe.scenario.lane_slots(probe.specs[0].bounding_radius))
    for seed in range(8):  # greedy goal drawing used to strand the last robots (about 1 in 3)
        env = mrenv.parallel_env("intersection", num_robots=capacity, routes=routes,
                                 lidar={"num_rays": 4})
        env.reset(seed=seed)
        spec = env.scenario_spec
        arm = lambda p: int(np.argmax(ARMS @ p))  # noqa: E731
        for i, w in enumerate(spec.waypoints):
            a, b = arm(spec.starts[i]), arm(w[-1, :2])
            assert (b - a) % 4 in turns
        goals = np.array([w[-1, :2] for w in spec.waypoints])
        assert len(np.unique(goals.round(6), axis=0)) == capacity


def test_doorway_teams_swap_rooms():
    env = mrenv.parallel_env("doorway", num_robots=6, lidar={"num_rays": 4})
    env.reset(seed=0)
    spec = env.scenario_spec
    for i, w in enumerate(spec.waypoints):
        side = -1 if i % 2 == 0 else 1
        assert np.sign(spec.starts[i, 0]) == side and np.sign(w[-1, 0]) == -side
        assert len(w) == 3 and abs(w[0, 1]) < 1e-12 and abs(w[1, 1]) < 1e-12  # via the door
    # door passages one at a time: the through-door times are at least `headway` apart
    t_door = np.sort([w[1, 2] for w in spec.waypoints])
    assert (np.diff(t_door) >= 2.0 - 1e-9).all()


def test_obstacle_field_keeps_clearance():
    env = mrenv.parallel_env("obstacle_field", num_robots=4, num_obstacles=12)
    env.reset(seed=3)
    spec = env.scenario_spec
    radius = env.team_state().radius
    assert len(spec.circles) + len(spec.polygons) == 12
    for pts in (spec.starts, np.array([w[-1, :2] for w in spec.waypoints])):
        for c in spec.circles:
            assert (np.hypot(*(pts - c[:2]).T) > c[2] + radius).all()
        for poly in spec.polygons:
            centre = poly.mean(axis=0)
            bound = np.hypot(*(poly - centre).T).max()
            assert (np.hypot(*(pts - centre).T) > bound + radius).all()
