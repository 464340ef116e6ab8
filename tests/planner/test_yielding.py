"""Giving way by priority (`planner.yielding`, `RegionConfig.yield_to_priority`) on the shared
waypoints of `LinkConfig(share_waypoint=True)`."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

import mrenv
from planner import PlannerConfig, QPPlanner, make_policies
from planner.observation import decode
from planner.regions import YieldingRegions, make_regions
from planner.yielding import YieldPlanes
from tests.planner.test_policy import make_obs, standalone_layout

R = 0.33  # a Firefly's radius (`make_obs`' robot and its peers)
TS = 0.1 * np.arange(1, 31)


def ego_with(peers, ego_priority: float, pos=(0.0, 0.0), vel=(0.0, 0.0)):
    """An ego at `pos`; `peers` rows are (x, y, vx, vy, wx, wy, priority)."""
    layout = standalone_layout()
    ego = decode(make_obs(layout, pos=pos, vel=vel, peers=[p[:4] for p in peers]), layout)
    k = layout.max_peers
    wps, prio = np.zeros((k, 2)), np.full(k, np.inf)
    for i, p in enumerate(peers):
        wps[i], prio[i] = p[4:6], p[6]
    return replace(ego, peers=replace(ego.peers, waypoints=wps, priorities=prio),
                   priority=ego_priority)


def faces(ego, retreat=False):
    A, b = YieldPlanes(TS, 7)(ego, retreat=retreat)
    return A, b, np.flatnonzero(np.isfinite(b[0]))


def test_a_robot_on_the_way_of_a_higher_priority_peer_steps_aside():
    """Peer at (-1, 0.1) driving to (3, 0.1): the ego at the origin, 0.1 m right of its way,
    must end 2 R + margin from the way, on its own side (normal -y)."""
    ego = ego_with([(-1.0, 0.1, 0.5, 0.0, 3.0, 0.1, 1.0)], ego_priority=2.0)
    A, b, rows = faces(ego)
    assert rows.tolist() == [0]
    np.testing.assert_allclose(A[:, 0], np.tile([0.0, 1.0], (len(TS), 1)), atol=1e-6)
    gap = 2 * R + YieldPlanes.margin - 0.1
    # -n . y <= b  with n = (0, -1):  y <= b;  at the end: y <= 0.1 - (2 R + margin)
    np.testing.assert_allclose(b[-1, 0], -gap, atol=1e-6)
    # the ramp allows for 0.5 s of acceleration towards the way (the plan starts from the
    # current acceleration), then it steps aside at half the acceleration limit
    ramp = YieldPlanes(TS, 7)._ramp * YieldPlanes.accel_fraction * ego.max_accel
    np.testing.assert_allclose(-b[:, 0], np.minimum(gap, ramp), atol=1e-6)
    assert ramp[4] < 0 < ramp[-1]


def test_no_plane_for_lower_priority_peers_peers_ahead_of_the_way_or_far_from_it():
    ego = ego_with([(-1.0, 0.0, 0.5, 0.0, 3.0, 0.0, 3.0),   # lower priority
                    (1.0, 0.0, 0.5, 0.0, 3.0, 0.0, 1.0),    # the ego is behind it
                    (-1.0, 2.0, 0.5, 0.0, 3.0, 2.0, 1.0)],  # its way is 2 m off
                   ego_priority=2.0)
    assert len(faces(ego)[2]) == 0
    # without shared waypoints: no planes at all
    layout = standalone_layout()
    plain = decode(make_obs(layout, peers=[(-1.0, 0.0, 0.5, 0.0)]), layout)
    assert plain.priority is None and plain.peers.waypoints is None
    assert len(faces(plain)[2]) == 0


def test_retreat_leaves_the_capsule_ahead_of_the_peer_along_its_way():
    """Head-on (a door): the ego right on the peer's way backs away along it, to the capsule's
    far end (`length` from the peer, plus 2 R and the margin)."""
    ego = ego_with([(-1.0, 0.0, 0.0, 0.0, -0.5, 0.0, 1.0)], ego_priority=2.0)  # waypoint short
    ego = replace(ego, peers=replace(ego.peers, waypoints=np.where(
        np.arange(7)[:, None] == 0, [[1.0, 0.0]], ego.peers.waypoints)))
    A, b, rows = faces(ego, retreat=True)
    np.testing.assert_allclose(A[:, 0], np.tile([-1.0, 0.0], (len(TS), 1)), atol=1e-6)
    end = -1.0 + YieldPlanes.length + 2 * R + YieldPlanes.margin  # x >= end at the last sample
    ramp = YieldPlanes(TS, 7)._ramp * YieldPlanes.accel_fraction * ego.max_accel
    np.testing.assert_allclose(-b[:, 0], np.minimum(end, ramp), atol=1e-9)
    # aside: on the way exactly, it steps to the peer's right (peer drives +x: -y)
    A, _, _ = faces(ego)
    np.testing.assert_allclose(A[-1, 0], [0.0, 1.0], atol=1e-6)


def test_yielding_regions_add_one_face_per_peer_and_a_ladder_without_them():
    cfg = PlannerConfig.best().replace(regions={"yield_to_priority": True})
    planner = QPPlanner("robot_0", standalone_layout(), cfg)
    builder = planner.regions
    assert isinstance(builder, YieldingRegions)
    assert builder.faces == builder.inner.faces + 7
    ego = ego_with([(-1.0, 0.1, 0.5, 0.0, 3.0, 0.1, 1.0), (2.0, 1.0, 0.0, 0.0, 2.0, 3.0, 5.0)],
                   ego_priority=2.0)
    r = builder.build(ego, np.zeros((0, 3)), None)
    chain = [r]
    while chain[-1].static is not None:
        chain.append(chain[-1].static)
    # sliding + aside, static cells + aside, static cells + retreat, static cells alone
    assert len(chain) == 4
    yield_cols = slice(builder.inner.faces, None)
    assert [int(np.isfinite(c.b[0, yield_cols]).sum()) for c in chain] == [1, 1, 1, 0]
    np.testing.assert_array_equal(chain[1].A[:, :builder.inner.faces],
                                  chain[3].A[:, :builder.inner.faces])
    # nobody to yield to: the inner builder's regions, padded
    alone = builder.build(ego_with([], ego_priority=2.0), np.zeros((0, 3)), None)
    assert alone.static is None and not np.isfinite(alone.b[:, yield_cols]).any()
    # and the option off: the plain builder
    assert not isinstance(make_regions(PlannerConfig.best().regions, planner.basis,
                                       planner.ts, 7, 12)[0], YieldingRegions)


def test_the_plan_leaves_the_way_of_a_higher_priority_peer():
    """Closed form in one solve: the ego standing on the way of a peer of higher priority plans
    out of its capsule by the end of the horizon, inside every region."""
    cfg = PlannerConfig.best().replace(regions={"yield_to_priority": True},
                                       deadline={"budget": math.inf})
    layout = standalone_layout()
    planner = QPPlanner("robot_0", layout, cfg)
    ego = ego_with([(-1.5, 0.0, 0.5, 0.0, 3.0, 0.0, 1.0)], ego_priority=2.0)
    regions = planner.regions.build(ego, np.zeros((0, 3)), None)
    qp = planner.builder.build(ego, planner.target(ego), np.zeros((0, 3)), regions, None, None)
    from planner.deadline import Deadline

    sol = planner.ladder.solve(qp, ego, regions, None, None, Deadline(0.0, math.inf, 0.0))
    assert sol.fallback == "none"
    end = planner.basis.evaluate(sol.coeffs, planner.ts[-1:])[0]
    assert abs(end[1]) >= 2 * R + YieldPlanes.margin - 1e-6


def test_shared_waypoints_reach_the_planner_from_the_env():
    env = mrenv.parallel_env("doorway", num_robots=4, link={"share_waypoint": True})
    obs, _ = env.reset(seed=0)
    ego = decode(obs["robot_0"], env.layout)
    assert ego.priority is not None
    mine = env.tasks.target()[0]
    assert ego.priority == pytest.approx(mine[2], abs=1e-5)
    present = ego.peers.present
    assert present.sum() == 3
    assert np.isfinite(ego.peers.priorities[present]).all()
    assert np.isinf(ego.peers.priorities[~present]).all()
    # all four priorities distinct: one order for every pair
    assert len({ego.priority, *ego.peers.priorities[present].tolist()}) == 4


@pytest.mark.slow
def test_doorway_with_yielding_is_safe_and_lets_robots_through():
    """Doorway, 4 robots, seed 0, closed loop: no contact and every robot arrives."""
    env = mrenv.parallel_env("doorway", num_robots=4, link={"share_waypoint": True})
    cfg = PlannerConfig.best().replace(regions={"yield_to_priority": True},
                                       deadline={"budget": math.inf})
    pols = make_policies(env, cfg)
    obs, _ = env.reset(seed=0)
    outcomes = {}
    while env.agents:
        obs, _, term, trunc, info = env.step({a: pols[a].act(obs[a]) for a in env.agents})
        outcomes.update({a: i["outcome"] for a, i in info.items() if term[a] or trunc[a]})
    assert outcomes == {a: "arrived" for a in env.possible_agents}
