"""Classical peers: goal seeking (the floor) and ORCA through pyrvo."""

from __future__ import annotations

import numpy as np
import pytest

import mrenv
from baselines import make_policy_factory
from baselines.goal_seeking import GoalSeekingPolicy
from baselines.orca import circumscribed_polygon, lidar_circles


@pytest.mark.parametrize("robot", ["asctec_firefly", "turtlebot3_burger"])
def test_goal_seeking_reaches_goal_alone(robot):
    env = mrenv.parallel_env("intersection", num_robots=1, robot=robot, max_cycles=2500)
    for seed in (0, 1):
        # full speed: a turtlebot at half its 0.22 m/s would need ~2,900 steps here
        res = mrenv.rollout(env, {"robot_0": GoalSeekingPolicy(env.layout, cruise=1.0)},
                            seed=seed)
        assert res.robots[0].success, (robot, seed, res.robots[0])


def test_orca_two_robot_swap():
    env = mrenv.parallel_env("circle_swap", num_robots=2, max_cycles=600)
    res = mrenv.rollout(env, make_policy_factory("orca", env), seed=0)
    assert res.steps < 600
    assert all(r.arrived for r in res.robots)
    assert res.robot_collisions == 0 and res.static_collisions == 0
    assert res.min_separation > 0.0


def test_orca_is_deterministic_and_acts_in_range():
    env = mrenv.parallel_env("intersection", num_robots=4)
    obs, _ = env.reset(seed=2)
    pols = [make_policy_factory("orca", env)["robot_0"] for _ in range(2)]
    for p in pols:
        p.reset(5)
    a, b = (p.act(obs["robot_0"]) for p in pols)
    np.testing.assert_array_equal(a, b)
    assert a.shape == (2,) and np.all(np.abs(a) <= 1.0)


def test_lidar_circles_cover_a_wall_and_skip_peers():
    env = mrenv.parallel_env("circle_swap", num_robots=2)
    obs, _ = env.reset(seed=0)
    f = env.layout.unpack(obs["robot_0"])
    angles = np.asarray(env.layout.ray_angles)
    heading = float(np.arctan2(f["heading"][1], f["heading"][0]))
    peer = f["peers"][0]
    excl = np.array([[peer[1], peer[2], 0.5]])
    circles = lidar_circles(f["position"], heading, f["lidar"], angles, env.layout.lidar_range,
                            exclude=excl)
    assert len(circles)
    # no circle reaches the robot, none sits on the peer
    d = np.hypot(*(circles[:, :2] - f["position"]).T)
    assert np.all(d > circles[:, 2])
    assert np.all(np.hypot(*(circles[:, :2] - excl[0, :2]).T) > 0.3)
    poly = np.array(circumscribed_polygon(np.array([0.0, 0.0, 1.0]), 8))
    assert np.all(np.hypot(*poly.T) >= 1.0)
    area = 0.5 * np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1])
    assert area > 0  # counter-clockwise


def test_lidar_circles_are_the_planners_circles():
    """ORCA's obstacles come from the planner's perception stages, not a parallel copy."""
    from mrenv.sensors import PEER_COLS
    from planner.perception import scan_points, scan_to_circles

    env = mrenv.parallel_env("intersection", num_robots=4)
    obs, _ = env.reset(seed=1)
    angles = np.asarray(env.layout.ray_angles)
    for agent in env.possible_agents:
        f = env.layout.unpack(obs[agent])
        heading = float(np.arctan2(f["heading"][1], f["heading"][0]))
        rows = f["peers"][f["peers"][:, PEER_COLS["present"]] > 0.5]
        xy = rows[:, [PEER_COLS["px"], PEER_COLS["py"]]]
        excl = np.column_stack((xy, np.full(len(rows), 0.4)))
        circles = lidar_circles(f["position"], heading, f["lidar"], angles,
                                env.layout.lidar_range, exclude=excl, gap=0.5, max_length=0.6)
        c, r = scan_to_circles(f["lidar"], angles, env.layout.lidar_range, f["position"], heading,
                               split_jump=0.5, max_cluster_length=0.6, peer_positions=excl[:, :2],
                               peer_radii=excl[:, 2], peer_margin=0.0, max_circles=len(angles))
        assert len(circles) == len(r) > 0
        ours = circles[np.lexsort(circles.T)]
        planner = np.column_stack((c, np.maximum(r, 0.05)))
        np.testing.assert_array_equal(ours, planner[np.lexsort(planner.T)])
        # every return off the peers is covered
        hit = f["lidar"] < 0.999 * env.layout.lidar_range
        pts = scan_points(f["lidar"], angles, f["position"], heading)[hit]
        if len(rows):
            on_peer = (np.hypot(pts[:, None, 0] - excl[None, :, 0],
                                pts[:, None, 1] - excl[None, :, 1]) <= 0.4).any(axis=1)
            pts = pts[~on_peer]
        d = np.hypot(pts[:, None, 0] - circles[None, :, 0], pts[:, None, 1] - circles[None, :, 1])
        assert np.all((d <= circles[None, :, 2] + 1e-9).any(axis=1))


def test_registry_names_and_errors():
    env = mrenv.parallel_env("intersection", num_robots=2)
    for name in ("goal_seeking", "orca", "random"):
        pols = make_policy_factory(name, env)
        assert set(pols) == set(env.possible_agents)
        obs, _ = env.reset(seed=0)
        for a, p in pols.items():
            p.reset(0)
            assert p.act(obs[a]).shape == (2,)
    with pytest.raises(ValueError, match="unknown policy"):
        make_policy_factory("nope", env)


def test_qp_import_failure_is_a_clear_error(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "planner.policy", None)
    env = mrenv.parallel_env("intersection", num_robots=2)
    with pytest.raises(ImportError, match="needs the `planner` package"):
        make_policy_factory("qp", env)
