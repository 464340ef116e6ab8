"""Guidance around obstacles (`planner.guidance`): the aim leaves the straight way to a target
behind a wall for a point in sight along a shortest grid path."""

from __future__ import annotations

import math

import numpy as np

from planner import PlannerConfig, QPPlanner
from planner.config import GuidanceConfig
from planner.guidance import (
    _STEPS,
    BLOCKED,
    GridGuidance,
    _dijkstra,
    _segment_free,
    _segment_free_of_discs,
    _stamp,
)
from planner.observation import decode
from planner.targets import Target
from tests.planner.test_policy import RANGE, make_obs, standalone_layout


def wall_scan(layout, x: float, y_lo: float, y_hi: float) -> np.ndarray:
    """Ranges of a robot at the origin, heading +x, facing the wall x = `x`, y in [y_lo, y_hi]."""
    ranges = np.full(layout.num_rays, RANGE)
    for k, theta in enumerate(layout.ray_angles):
        if math.cos(theta) > 1e-9:
            r = x / math.cos(theta)
            if r < RANGE and y_lo <= r * math.sin(theta) <= y_hi:
                ranges[k] = r
    return ranges


def test_dijkstra_costs_straight_and_diagonal_steps() -> None:
    cost = np.ones((9, 9))
    dist, pred = _dijkstra(cost, 4, 4, _STEPS, np.full(81, np.inf))
    grid = dist.reshape(9, 9)
    assert grid[4, 4] == 0.0 and grid[4, 8] == 4.0
    np.testing.assert_allclose(grid[8, 8], 4 * math.sqrt(2))
    assert pred[4 * 9 + 5] == 4 * 9 + 4


def test_dijkstra_stops_once_no_cell_can_score_lower() -> None:
    """With candidate cells (finite `extra`), the cells whose cost exceeds the best score are
    left unsettled, and the best candidate and its path are those of the full search."""
    rng = np.random.default_rng(1)
    unsettled = 0
    for _ in range(50):
        cost = rng.choice([1.0, 3.0, BLOCKED], size=(30, 30), p=[0.7, 0.25, 0.05])
        extra = np.full(900, np.inf)
        extra[rng.choice(900, 20, replace=False)] = rng.uniform(0.0, 20.0, 20)
        full, full_pred = _dijkstra(cost, 15, 15, _STEPS, np.full(900, np.inf))
        dist, pred = _dijkstra(cost, 15, 15, _STEPS, extra)
        best = int(np.argmin(full + extra))
        assert int(np.argmin(dist + extra)) == best
        assert dist[best] == full[best]
        v = best
        while v != 15 * 30 + 15:
            assert pred[v] == full_pred[v]
            v = pred[v]
        settled = full <= full[best] + extra[best]
        np.testing.assert_array_equal(dist[settled], full[settled])
        unsettled += int((dist != full).sum())
    assert unsettled > 0  # the early stop saved work


def test_stamp_blocks_within_the_radius_and_segments_see_it() -> None:
    n, cell = 40, 0.1
    origin = np.array([-2.0, -2.0])
    cost = np.ones((n, n))
    _stamp(cost, origin, cell, np.array([[0.0, 0.0, 0.3]]), 0.2, 0.5, 4.0)
    assert cost[20, 20] == BLOCKED  # the disc's centre
    assert cost[20, 24] == BLOCKED  # 0.45 m from the centre: 0.15 m from its edge
    assert 1.0 < cost[20, 26] < BLOCKED  # 0.65 m: inside the soft margin
    assert cost[20, 35] == 1.0
    assert not _segment_free(cost, origin, cell, np.array([-1.5, 0.0]), np.array([1.5, 0.0]))
    assert _segment_free(cost, origin, cell, np.array([-1.5, 1.5]), np.array([1.5, 1.5]))


def test_the_search_leaves_a_room_by_its_door_not_by_the_far_border() -> None:
    """A room whose only door the clearance closes in the grid, the goal beyond the grid on the
    door's side: the path goes through the door. With every border cell a candidate the search
    ended at the room's far border, nearer the goal as the crow flies than a path through
    blocked cells (both rooms of the doorway jammed that way)."""
    layout = standalone_layout()
    cfg = GuidanceConfig()
    goal = np.array([6.0, 0.0])  # beyond the 9 m grid
    ego = decode(make_obs(layout, goal=tuple(goal)), layout)
    half_door = ego.radius + 0.5 * cfg.clearance  # the robot fits, not with its clearance
    step = 0.02  # returns along the walls, as the discs the guidance stamps
    ys = np.concatenate((np.arange(-6.0, -half_door, step), np.arange(half_door, 6.0, step)))
    xs = np.arange(-6.0, 1.0, step)
    walls = np.vstack((np.column_stack((np.full(len(ys), 1.0), ys)),  # the door's wall
                       np.column_stack((xs, np.full(len(xs), 2.0))),  # the room's sides
                       np.column_stack((xs, np.full(len(xs), -2.0)))))
    discs = np.column_stack((walls, np.zeros(len(walls))))
    guide = GridGuidance(cfg, layout.ray_angles, layout.lidar_range)
    n = guide.size
    origin = ego.position - 0.5 * n * cfg.cell
    cost = np.ones((n, n))
    r_block = ego.radius + cfg.clearance
    _stamp(cost, origin, cfg.cell, discs, r_block, r_block + cfg.margin, cfg.margin_cost)
    path = guide.search(ego, Target(goal, False, ()), cost, origin)
    assert path[-1][0] > 1.0  # out of the room
    crossing = path[np.argmin(np.abs(path[:, 0] - 1.0))]
    assert abs(crossing[1]) < half_door  # through the door
    # every border cell a candidate: the room's far end
    anywhere = GridGuidance(GuidanceConfig(goal_cone=math.pi), layout.ray_angles,
                            layout.lidar_range)
    assert anywhere.search(ego, Target(goal, False, ()), cost, origin)[-1][0] < -4.0


def test_an_open_way_keeps_the_target() -> None:
    layout = standalone_layout()
    ego = decode(make_obs(layout, goal=(3.0, 0.0)), layout)
    guide = GridGuidance(GuidanceConfig(), layout.ray_angles, layout.lidar_range)
    target = Target(np.array([2.0, 0.0]), False, ())
    assert guide(ego, target, np.zeros((0, 3))) is target


def test_a_wall_turns_the_aim_towards_its_open_end() -> None:
    layout = standalone_layout()
    # a wall 1 m ahead from y = -3 to y = 0.6: the way round is over its upper end
    ego = decode(make_obs(layout, goal=(3.0, 0.0), lidar=wall_scan(layout, 1.0, -3.0, 0.6)),
                 layout)
    guide = GridGuidance(GuidanceConfig(), layout.ray_angles, layout.lidar_range)
    aim = guide(ego, Target(np.array([2.4, 0.0]), False, ()), np.zeros((0, 3))).point
    assert aim[1] > 0.6 + ego.radius  # above the wall's end
    assert np.linalg.norm(aim) <= 2.4 + 1e-9  # no farther along the path than the target
    # the aim is in sight: the segment to it passes the wall's end with the robot's radius
    t = np.linspace(0.0, 1.0, 200)[:, None]
    on_wall_line = (t * aim)[np.abs((t * aim)[:, 0] - 1.0) < 0.05]
    assert np.all(on_wall_line[:, 1] > 0.6 + ego.radius)


def test_the_planner_takes_guidance_from_its_config() -> None:
    layout = standalone_layout()
    assert type(QPPlanner("r", layout).guidance).__name__ == "GridGuidance"
    assert type(QPPlanner("r", layout, PlannerConfig.paper()).guidance).__name__ == "NoGuidance"


def test_the_segment_check_on_discs_answers_as_the_stamped_grid() -> None:
    """`_segment_free_of_discs` (the clear-way test without building the grid) agrees with
    `_segment_free` on the grid `_stamp` builds, on random discs, returns and segments."""
    rng = np.random.default_rng(0)
    n, cell, r_block = 60, 0.1, 0.48
    origin = np.array([-3.0, -3.0])
    for trial in range(300):
        k = int(rng.integers(0, 12))
        discs = np.column_stack((rng.uniform(-3.5, 3.5, (k, 2)),
                                 rng.choice([0.0, 0.2, 0.4], k)))
        cost = np.ones((n, n))
        _stamp(cost, origin, cell, discs, r_block, r_block + 0.3, 4.0)
        a, b = rng.uniform(-3.2, 3.2, 2), rng.uniform(-3.2, 3.2, 2)
        skip = float(rng.choice([0.0, r_block + cell]))
        assert _segment_free_of_discs(n, origin, cell, discs, r_block, a, b, skip) == \
            _segment_free(cost, origin, cell, a, b, skip), trial
