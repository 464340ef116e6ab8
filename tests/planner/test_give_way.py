"""Give way (`planner.give_way`): a robot steps aside for a peer ahead of it that stands in a
passage too narrow to let it by, waits there while the peer is in the passage, and not for
longer than its patience; a peer in the open, behind, far or leaving is not given way to."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mrenv
from mrenv.errors import ConfigError
from planner import PlannerConfig, make_policies
from planner.give_way import GiveWay, NoGiveWay, make_give_way, narrowest_chord
from planner.observation import decode
from planner.targets import Target
from tests.planner.test_lanes import wall_circles
from tests.planner.test_policy import make_obs, standalone_layout

LAYOUT = standalone_layout()
# the doorway's wall at x = 0 with a door 1.06 m wide (a Firefly's, r = 0.33 m)
DOOR = wall_circles((0.0, -3.0, 0.0, -0.53), (0.0, 0.53, 0.0, 3.0))
WEST = Target(np.array([-2.0, 0.0]), False, ())


def ego(pos=(1.0, 0.0), peers=((0.0, 0.0, 0.0, 0.0),), time: float = 0.0):
    """A Firefly at `pos` whose peers (Fireflies) are rows (x, y, vx, vy)."""
    return decode(make_obs(LAYOUT, pos=pos, peers=peers, time=time), LAYOUT)


def rule() -> GiveWay:
    return GiveWay(reach=1.5, patience=4.0, safety_margin=0.05, gap=0.05)


def test_narrowest_chord_is_the_free_width_of_a_passage() -> None:
    """Wall circles of radius 0.05 m; grown by 0.33 m. A corridor 1.8 m wide: 1.8 - 2 (0.05 +
    0.33) = 1.04 m; the door: 1.06 - 0.76 = 0.30 m; beside one wall and in the open: inf."""
    corridor = wall_circles((-3.0, -0.9, 3.0, -0.9), (-3.0, 0.9, 3.0, 0.9))
    assert narrowest_chord(np.zeros(2), corridor, 0.33) == pytest.approx(1.04, abs=1e-9)
    assert narrowest_chord(np.zeros(2), DOOR, 0.33) == pytest.approx(0.30, abs=1e-9)
    assert narrowest_chord(np.zeros(2), corridor[:61], 0.33) == math.inf
    # beside the upper jamb, inside its grown circle: the chord grown by half as much, less
    # that half on both ends, is the door's again
    assert narrowest_chord(np.array([0.0, 0.2]), DOOR, 0.33) == pytest.approx(0.30, abs=1e-9)
    # inside a circle itself (the remains of a peer's outline): nothing to judge by
    assert narrowest_chord(np.array([0.0, 0.55]), DOOR, 0.33) == math.inf
    assert narrowest_chord(np.zeros(2), np.zeros((0, 3)), 0.33) == math.inf


def test_a_robot_steps_aside_for_a_peer_in_the_door() -> None:
    """The ego, 1 m east of the door, heads west; a still peer stands in the door. It aims at
    the point 0.33 + 0.33 + 2 x 0.05 + 0.05 = 0.81 m to its right (north), comes to rest there
    and drops its waypoint terms."""
    target = rule()(ego(), WEST, DOOR)
    np.testing.assert_allclose(target.point, [1.0, 0.81], atol=1e-12)
    assert target.stop and target.inside == ()


def test_the_left_where_the_right_has_no_room() -> None:
    wall = np.vstack((DOOR, wall_circles((-0.5, 0.9, 3.0, 0.9))))  # 0.9 m north of the ego
    np.testing.assert_allclose(rule()(ego(), WEST, wall).point, [1.0, -0.81], atol=1e-12)
    boxed = np.vstack((wall, wall_circles((0.3, -0.9, 3.0, -0.9))))  # no room either side
    assert rule()(ego(), WEST, boxed) is WEST


@pytest.mark.parametrize(("peer", "why"), [
    ((0.0, 0.0, 1.5, 0.0), "in the door, coming towards the ego"),
    ((-0.2, 0.0, -1.0, 0.0), "leaving west faster than 0.2 m/s"),
    ((2.0, 0.0, 0.0, 0.0), "behind the ego"),
    ((-2.5, 0.0, 0.0, 0.0), "more than 1.5 m away between the outlines"),
    ((-0.6, 1.2, 0.0, 0.0), "in the open beside the wall"),
])
def test_who_is_given_way_to(peer, why: str) -> None:
    blocks = peer[2] > 0.0  # only the first case comes towards the ego
    assert (rule().blocker(ego(peers=(peer,)), WEST, DOOR) is not None) == blocks, why


def test_a_peer_in_the_open_is_not_given_way_to() -> None:
    assert rule()(ego(), WEST, wall_circles((0.0, -3.0, 0.0, -0.53))) is WEST  # one jamb


def test_the_ego_keeps_its_point_until_the_door_is_free_and_waits_no_longer_than_patience(
) -> None:
    r = rule()
    first = r(ego(time=0.0), WEST, DOOR).point
    # it moved aside; the peer still in the door: the same point
    np.testing.assert_allclose(r(ego(pos=(1.0, 0.5), time=1.0), WEST, DOOR).point, first)
    # the peer out of the door, east of it: the way is the ego's again
    assert r(ego(pos=(1.0, 0.5), peers=((0.6, -0.3, 0.0, 0.0),), time=1.5), WEST, DOOR) is WEST
    # a peer that stays in the door: given way to for 4 s, then not for 4 s, then again
    r = rule()
    assert r(ego(time=0.0), WEST, DOOR) is not WEST
    assert r(ego(time=4.0), WEST, DOOR) is not WEST
    assert r(ego(time=4.04), WEST, DOOR) is WEST
    assert r(ego(time=8.0), WEST, DOOR) is WEST
    assert r(ego(time=8.1), WEST, DOOR) is not WEST


def test_in_best_not_in_the_paper_and_bad_values_refused() -> None:
    assert isinstance(make_give_way(0.0, 4.0, 0.05, 0.05), NoGiveWay)
    assert PlannerConfig.paper().deadlock.give_way == 0.0
    assert PlannerConfig().deadlock.give_way == 1.0
    for bad in ({"give_way": -1.0}, {"give_way_patience": 0.0}):
        with pytest.raises(ConfigError, match=next(iter(bad))):
            PlannerConfig().replace(deadlock=bad)


@pytest.mark.parametrize(("give_way", "arrived"), [(0.0, [False, False]), (1.0, [True, True])])
def test_two_robots_pass_a_door_when_the_one_outside_gives_way(give_way: float,
                                                                arrived: list[bool]) -> None:
    """Known answer, `budget=inf`: the doorway with 2 Fireflies, seed 1. Without the rule both
    stand in the door for the rest of the 40 s episode (robot 1, on time at its front point,
    stands on robot 0's way out); with it robot 1 steps aside and both arrive. Neither touches
    anything."""
    env = mrenv.parallel_env("doorway", num_robots=2)
    cfg = PlannerConfig().replace(deadlock={"give_way": give_way},
                                  deadline={"budget": math.inf})
    result = mrenv.rollout(env, make_policies(env, cfg), seed=1)
    assert [r.arrived for r in result.robots] == arrived
    assert result.robot_collisions == 0 and result.static_collisions == 0
