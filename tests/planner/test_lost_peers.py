"""Lost peers (`planner.lost_peers`): a peer that stops being heard is followed by lidar and
planned against as a peer."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mrenv
from planner import PlannerConfig, QPPlanner, make_policies
from planner.lost_peers import NoLostPeers, body_centre
from planner.observation import decode
from tests.planner.test_policy import make_obs, ray_circle_ranges, standalone_layout

R = 0.33  # a Firefly's radius, as `make_obs` sends its peers


def rays() -> np.ndarray:
    return np.asarray(standalone_layout().ray_angles)


@pytest.mark.parametrize("centre", [(1.2, 0.0), (2.0, 0.7), (-3.0, -1.5)])
def test_body_centre_recovers_a_disc_from_its_front(centre) -> None:
    """The returns of a disc's near side, pushed back by the mean depth of its front: within
    3 cm of the true centre from 1.2 to 3.4 m (the points' mean alone is 0.1-0.3 m short)."""
    angles = rays()
    centre = np.asarray(centre, dtype=float)
    r = ray_circle_ranges(angles, np.zeros(2), centre, R)
    hit = r < 6.0
    pts = np.column_stack((r[hit] * np.cos(angles[hit]), r[hit] * np.sin(angles[hit])))
    assert len(pts) >= 1
    got = body_centre(pts, np.zeros(2), R)
    assert np.hypot(*(got - centre)) < 0.03
    assert np.hypot(*(pts.mean(axis=0) - centre)) > 0.1
    # one return: the point pushed back by the radius
    one = body_centre(pts[:1], np.zeros(2), R)
    np.testing.assert_allclose(np.hypot(*one) - np.hypot(*pts[0]), R, atol=1e-12)


def obs_at(layout, t: float, body: np.ndarray, heard: bool, velocity=(-1.0, 0.0),
           visible: bool = True) -> np.ndarray:
    lidar = (ray_circle_ranges(np.asarray(layout.ray_angles), np.zeros(2), body, R) if visible
             else None)
    peers = [(body[0], body[1], *velocity)] if heard else []
    return make_obs(layout, time=t, peers=peers, lidar=lidar)


def test_a_peer_that_falls_silent_stays_a_peer_with_its_lidar_velocity() -> None:
    """Heard at t = 0, silent from then on while it drives at (-1, 0.5) m/s: every cycle it is
    a peer again (same radius, position within 5 cm, the velocity of its centres within
    0.1 m/s once the window has them), and its returns are no obstacle circle."""
    layout = standalone_layout()
    obstacles = QPPlanner("robot_0", layout, PlannerConfig()).obstacles
    v = np.array([-1.0, 0.5])
    start = np.array([3.0, -0.5])
    for k in range(15):
        t = 0.04 * k
        body = start + v * t
        ego, circles = obstacles(decode(obs_at(layout, t, body, heard=k == 0,
                                               velocity=v), layout))
        peers = ego.peers
        assert peers.count == 1, k
        slot = int(np.flatnonzero(peers.present)[0])
        assert peers.radii[slot] == pytest.approx(R)
        here = peers.positions[slot] + peers.velocities[slot] * peers.ages[slot]
        assert np.hypot(*(here - body)) < 0.05, k
        assert len(circles) == 0, k
        if k >= 10:
            np.testing.assert_allclose(peers.velocities[slot], v, atol=0.1)
    assert obstacles.lost_peers.num_tracked == 1


def test_a_peer_that_left_the_episode_is_not_kept() -> None:
    """Heard, then neither heard nor seen (its body left the physics): no peer at once."""
    layout = standalone_layout()
    obstacles = QPPlanner("robot_0", layout, PlannerConfig()).obstacles
    body = np.array([2.0, 0.0])
    obstacles(decode(obs_at(layout, 0.0, body, heard=True), layout))
    ego, _ = obstacles(decode(obs_at(layout, 0.04, body, heard=False, visible=False), layout))
    assert ego.peers.count == 0


def test_a_lost_peer_heard_again_is_one_peer() -> None:
    """Its messages back, the track ends: one peer, not two."""
    layout = standalone_layout()
    obstacles = QPPlanner("robot_0", layout, PlannerConfig()).obstacles
    v = np.array([-1.0, 0.0])
    for k, heard in enumerate([True, False, False, False, True, True]):
        t = 0.04 * k
        body = np.array([3.0, 0.0]) + v * t
        ego, _ = obstacles(decode(obs_at(layout, t, body, heard=heard, velocity=v), layout))
        assert ego.peers.count == 1, k
    assert obstacles.lost_peers.num_tracked == 0


def test_a_disc_never_heard_is_a_peer_once_it_moves() -> None:
    """A Firefly-sized disc never heard: an obstacle while it stands still (a pillar), a peer
    with its velocity once its centres have moved at 1 m/s over the window (a robot that fell
    silent out of sight)."""
    layout = standalone_layout()
    obstacles = QPPlanner("robot_0", layout, PlannerConfig()).obstacles
    body = np.array([1.5, 0.3])
    for k in range(25):
        ego, circles = obstacles(decode(obs_at(layout, 0.04 * k, body, heard=False), layout))
        assert ego.peers.count == 0 and len(circles) >= 1
    v = np.array([-1.0, 0.0])
    counts = []
    for k in range(25, 40):
        t = 0.04 * k
        moved = body + v * (t - 0.04 * 24)
        ego, _ = obstacles(decode(obs_at(layout, t, moved, heard=False), layout))
        counts.append(ego.peers.count)
    assert counts[:3] == [0, 0, 0] and counts[-1] == 1
    slot = int(np.flatnonzero(ego.peers.present)[0])
    np.testing.assert_allclose(ego.peers.velocities[slot], v, atol=0.1)


def test_a_box_corner_seen_from_a_moving_robot_is_no_peer() -> None:
    """The visible part of a square pillar's corner moves as the ego drives past it, but its
    returns are no disc: it stays obstacle circles."""
    layout = standalone_layout()
    obstacles = QPPlanner("robot_0", layout, PlannerConfig()).obstacles
    angles = np.asarray(layout.ray_angles)
    half = 0.3
    for k in range(40):
        t = 0.04 * k
        ego_pos = np.array([-1.5 + 1.0 * t, -1.2])
        d = np.column_stack((np.cos(angles), np.sin(angles)))
        ranges = np.full(len(angles), 6.0)
        for i, (dx, dy) in enumerate(d):  # ray against the axis-aligned square at the origin
            lo, hi = -math.inf, math.inf
            for o, dd in ((ego_pos[0], dx), (ego_pos[1], dy)):
                if abs(dd) < 1e-12:
                    if abs(o) > half:
                        lo, hi = math.inf, -math.inf
                    continue
                a, b = sorted(((-half - o) / dd, (half - o) / dd))
                lo, hi = max(lo, a), min(hi, b)
            if lo <= hi and lo > 0:
                ranges[i] = lo
        obs = make_obs(layout, time=t, pos=tuple(ego_pos), vel=(1.0, 0.0), lidar=ranges)
        ego, circles = obstacles(decode(obs, layout))
        assert ego.peers.count == 0 and len(circles) >= 1, k


def test_off_in_the_paper_preset_and_by_option() -> None:
    layout = standalone_layout()
    for cfg in (PlannerConfig.paper(), PlannerConfig().replace(perception={"lost_peers": False})):
        obstacles = QPPlanner("robot_0", layout, cfg).obstacles
        assert isinstance(obstacles.lost_peers, NoLostPeers)
        body = np.array([2.0, 0.0])
        obstacles(decode(obs_at(layout, 0.0, body, heard=True), layout))
        ego, circles = obstacles(decode(obs_at(layout, 0.04, body, heard=False), layout))
        assert ego.peers.count == 0 and len(circles) >= 1


def test_no_free_slot_no_lost_peer() -> None:
    """With every peer slot taken by heard peers, a lost one stays obstacle circles."""
    layout = standalone_layout(max_peers=1)
    obstacles = QPPlanner("robot_0", layout, PlannerConfig()).obstacles
    body = np.array([2.0, 0.0])
    obstacles(decode(obs_at(layout, 0.0, body, heard=True), layout))
    lidar = ray_circle_ranges(np.asarray(layout.ray_angles), np.zeros(2), body, R)
    other = make_obs(layout, time=0.04, peers=[(-3.0, 0.0, 0.0, 0.0)], lidar=lidar)
    ego, circles = obstacles(decode(other, layout))
    assert ego.peers.count == 1 and len(circles) >= 1


@pytest.mark.slow
def test_a_silent_robot_meets_its_peers_without_a_contact() -> None:
    """The faults benchmark's silent robot (robot_0 from t = 5 s, 8 Fireflies, seed 12): it met
    robot_2 head-on at 1.8 m/s into a contact at t = 14 s while robot_2 saw it as obstacle
    circles. Followed as a lost peer, the first 16 s pass without a contact."""
    env = mrenv.parallel_env("intersection", num_robots=8, robot="asctec_firefly",
                             link={"silent": (0,), "silent_after": 5.0})
    policies = make_policies(env, PlannerConfig().replace(deadline={"budget": math.inf}))
    obs, _ = env.reset(seed=12)
    tracked = 0
    for _ in range(400):
        if not env.agents:
            break
        obs, _, _, _, infos = env.step({a: policies[a].act(obs[a]) for a in env.agents})
        assert not any(i["contacts"]["robot"] or i["contacts"]["static"]
                       for i in infos.values())
        tracked += sum(policies[a].obstacles.lost_peers.num_tracked for a in env.agents)
    assert tracked > 0  # robot_0 was planned against as a lost peer
