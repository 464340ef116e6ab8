"""Keep right (`planner.lanes`): the aim and the timed waypoints move into a lane right of the
way, at turns to where the legs' offset lines meet, never into a wall, not in a passage too
narrow for two; and two robots swapping ends of a corridor pass instead of standing nose to
nose."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mrenv
from mrenv.errors import ConfigError
from planner import PlannerConfig, make_policies
from planner.lanes import KeepRight, NoLanes, free_along, make_lanes
from planner.targets import Target, TimedPath
from tests.planner.test_policy import ego_with_waypoints, standalone_layout

EAST = np.array([1.0, 0.0])
NONE = np.zeros((0, 3))


def test_free_along_meets_the_grown_circle() -> None:
    circle = np.array([[2.0, 0.0, 0.3]])
    assert free_along(np.zeros(2), EAST, circle, 0.2) == pytest.approx(1.5)
    assert free_along(np.zeros(2), -EAST, circle, 0.2) == math.inf  # behind
    assert free_along(np.zeros(2), np.array([0.0, 1.0]), circle, 0.2) == math.inf  # misses
    assert free_along(np.array([1.8, 0.0]), EAST, circle, 0.2) == 0.0  # inside
    assert free_along(np.zeros(2), EAST, NONE, 0.2) == math.inf


def wall_circles(*segments) -> np.ndarray:
    """Circles of radius 0.05 every 0.1 m along the segments (x0, y0, x1, y1)."""
    rows = []
    for x0, y0, x1, y1 in segments:
        for f in np.linspace(0.0, 1.0, int(round(math.hypot(x1 - x0, y1 - y0) / 0.1)) + 1):
            rows.append((x0 + f * (x1 - x0), y0 + f * (y1 - y0), 0.05))
    return np.array(rows)


# A Firefly (r = 0.33 m, safety margin 0.05 m, gap 0.05 m) keeps its lane 0.43 m right of the
# middle where the free width across is 0.86-1.52 m. A corridor 1.8 m wide along y = 0: grown by
# the radius its wall circles leave 0.52 m free each side of the middle.
CORRIDOR = wall_circles((-1.0, -0.9, 8.0, -0.9), (-1.0, 0.9, 8.0, 0.9))


def test_straight_way_moves_right_by_the_offset() -> None:
    """East along y = 0 in the corridor: the right is -y, every point moves to y = -0.43."""
    ego = ego_with_waypoints(standalone_layout(), [(1.0, 0.0, 1.0), (2.0, 0.0, 2.0),
                                                   (6.0, 0.0, 6.0)])
    target = TimedPath(horizon=3.0, catch_up=0.8)(ego)
    lane = KeepRight(0.05, 0.05)(ego, target, CORRIDOR)
    np.testing.assert_allclose([xy for xy, _ in lane.inside], [[1.0, -0.43], [2.0, -0.43]],
                               atol=1e-12)
    assert [t for _, t in lane.inside] == [t for _, t in target.inside]
    np.testing.assert_allclose(lane.point, [target.point[0], -0.43], atol=1e-6)
    assert not lane.stop


def test_a_turn_moves_to_where_the_offset_lines_meet() -> None:
    """In a corridor 1.8 m wide, east, then south at (1, 0) (a right turn): the lane's corner is
    (0.57, -0.43), on both legs' lines; after a left turn (north) it is (1.43, -0.43), outside
    the corner."""
    layout = standalone_layout()
    for turn, corner in (((1.0, -3.0), (0.57, -0.43)), ((1.0, 3.0), (1.43, -0.43))):
        s = float(np.sign(turn[1]))  # the walls of the turn south, mirrored for the turn north
        walls = wall_circles((-1.0, -0.9 * s, 1.9, -0.9 * s), (1.9, -0.9 * s, 1.9, 3.0 * s),
                             (-1.0, 0.9 * s, 0.1, 0.9 * s), (0.1, 0.9 * s, 0.1, 3.0 * s))
        ego = ego_with_waypoints(layout, [(1.0, 0.0, 1.0), (*turn, 9.0)])
        target = Target(np.array([1.0, turn[1] / 3.0]), False, ((np.array([1.0, 0.0]), 1.0),))
        lane = KeepRight(0.05, 0.05)(ego, target, walls)
        np.testing.assert_allclose(lane.inside[0][0], corner, atol=1e-6)
        right = np.array([-1.0, 0.0]) if turn[1] < 0 else np.array([1.0, 0.0])
        np.testing.assert_allclose(lane.point, target.point + 0.43 * right, atol=1e-6)


def test_walls_bound_the_lane_and_a_narrow_passage_keeps_the_middle() -> None:
    ego = ego_with_waypoints(standalone_layout(), [(2.0, 0.0, 9.0)])  # a Firefly, r = 0.33
    target = Target(np.array([2.0, 0.0]), False, ())
    rule = KeepRight(0.05, 0.05)
    # grown by the radius, the right wall's circle is 0.1 m away, the left one's 1.0 m: the lane
    # stops at the right one
    bounded = np.array([[2.0, -0.53, 0.1], [2.0, 1.43, 0.1]])
    np.testing.assert_allclose(rule(ego, target, bounded).point, [2.0, -0.1], atol=1e-6)
    # a door 1.06 m wide (the doorway's): 0.1 m free each side, less than two lanes
    door = np.array([[2.0, -0.53, 0.1], [2.0, 0.53, 0.1]])
    np.testing.assert_allclose(rule(ego, target, door).point, [2.0, 0.0])
    # open on the left: no corridor, no lane
    np.testing.assert_allclose(rule(ego, target, np.array([[2.0, -1.0, 0.1]])).point, [2.0, 0.0])
    # a hall 4 m wide: room to pass without lanes
    hall = np.array([[2.0, -2.0, 0.1], [2.0, 2.0, 0.1]])
    np.testing.assert_allclose(rule(ego, target, hall).point, [2.0, 0.0])
    stop = Target(np.array([2.0, 0.0]), True, ())  # the goal stays
    np.testing.assert_allclose(rule(ego, stop, NONE).point, [2.0, 0.0])


def test_without_lanes_the_scenario_points_stay() -> None:
    assert isinstance(make_lanes(False, 0.05, 0.05), NoLanes)
    assert PlannerConfig.paper().waypoints.keep_right is False
    assert PlannerConfig().waypoints.keep_right is True


@pytest.mark.parametrize("bad", [{"keep_right": 1}, {"keep_right": "yes"}, {"lane_gap": -0.1},
                                 {"lane_gap": math.inf}])
def test_bad_lane_options_are_refused(bad) -> None:
    with pytest.raises(ConfigError, match=next(iter(bad))):
        PlannerConfig().replace(waypoints=bad)


def straight_corridor(self, rng):  # noqa: ARG001 - Maze.draw_layout's signature
    """A 6 x 6 maze whose solution is row 2 straight across (a 1 m corridor, 6 m long): the
    other rows hang off column 0, so the corridor has no side opening but at its west end."""
    from mrenv.scenarios.maze import MazeLayout, passage, solve_maze

    size, cell = self.options.grid
    passages = {passage((i, j), (i + 1, j)) for j in range(size) for i in range(size - 1)}
    passages |= {passage((0, j), (0, j + 1)) for j in range(size - 1)}
    passages = frozenset(passages)
    west, east = (0, 2), (size - 1, 2)
    return MazeLayout(size, cell, passages, (west, east), solve_maze(size, passages, west, east))


@pytest.mark.parametrize(("keep_right", "initial_acceleration", "arrive_by"),
                         [(False, "plan", None), (False, "free", 19.0), (True, "free", 15.0)])
def test_two_robots_swap_ends_of_a_corridor(monkeypatch, keep_right: bool,
                                            initial_acceleration: str,
                                            arrive_by: float | None) -> None:
    """Known answers, `budget=inf`: robots of radius 0.15 m in a 1 m corridor (lanes 0.25 m
    right of the middle). Without lanes, plans that pin the previous plan's acceleration stand
    nose to nose until the 60 s timeout; unpinned ones squeeze past (both in at 17.6 s), and
    with lanes they pass sooner (13.6 s). Neither touches anything."""
    from mrenv.scenarios.maze import Maze

    monkeypatch.setattr(Maze, "draw_layout", straight_corridor)
    env = mrenv.parallel_env("maze", num_robots=2, max_cycles=1500)
    cfg = PlannerConfig().replace(waypoints={"keep_right": keep_right},
                                  perception={"piece_shape": "circle"},
                                  trajectory={"initial_acceleration": initial_acceleration},
                                  deadline={"budget": math.inf})
    result = mrenv.rollout(env, make_policies(env, cfg), seed=0)
    assert [r.arrived for r in result.robots] == [arrive_by is not None] * 2
    if arrive_by is not None:
        assert max(r.time_to_goal for r in result.robots) <= arrive_by
    assert result.robot_collisions == 0 and result.static_collisions == 0
