"""Capsule obstacles (`PerceptionConfig.piece_shape='capsule'`): a wall piece's faces lie
along the wall, where its cover circle stands 0.21 L in front of it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mrenv.errors import ConfigError
from planner import PlannerConfig
from planner.lanes import free_along
from planner.obstacles import as_capsules, capsule_rows, circle_rows
from planner.perception import cover_clusters, fit_circles
from planner.safe_region import safe_polytopes
from tests.planner.test_perception import C1, POSE, STEP, WALL, clusters_of, scan

ARRIVE_BY = 14.0  # s; measured 13.6 (lanes between circles: 13.7, capsules without lanes: 16.7)


def wall_rows(pieces: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    cl = clusters_of(scan(POSE, [C1], [WALL]))
    fits = fit_circles(cl, max_fit_radius=0.5)
    circles = cover_clusters(cl, fits, pieces)
    return capsule_rows(circles, cl, fits), cl.points


def test_a_wall_piece_is_its_segment_grown_by_little_and_a_post_keeps_its_circle() -> None:
    rows, points = wall_rows()
    assert rows.shape[1] == 8
    on_wall = np.isclose(rows[:, 4], WALL[0][1]) & np.isclose(rows[:, 6], WALL[0][1])
    post = ~on_wall
    # every wall piece's segment lies on the wall, grown by under half a ray spacing at 8 m
    assert on_wall.sum() >= 10
    assert np.all(rows[on_wall, 7] <= 0.5 * STEP * 8.0 + 1e-9)
    # the round post: a = b = its fitted circle's centre, t = its radius
    np.testing.assert_allclose(rows[post, 3:5], rows[post, :2])
    np.testing.assert_allclose(rows[post, 5:7], rows[post, :2])
    np.testing.assert_allclose(rows[post, 7], rows[post, 2])
    assert np.isclose(rows[post, :2], C1[0], atol=0.03).all()
    # every return lies in the capsule of some piece
    a, h = rows[:, None, 3:5], rows[:, None, 5:7] - rows[:, None, 3:5]
    s = np.clip(((points[None] - a) * h).sum(-1) / np.maximum((h * h).sum(-1), 1e-18), 0, 1)
    gap = np.hypot(*(points[None] - a - s[..., None] * h).transpose(2, 0, 1)) - rows[:, 7:8]
    assert (gap.min(axis=0) <= 1e-9).all()


def test_a_capsule_face_lies_along_the_wall_where_the_circle_bulges() -> None:
    """Known answer: a piece 0.3 m long on y = 0.5 beside a robot at the origin. Its circle
    (centre 0.15 m behind the midpoint, radius 0.3 / sqrt 2) gives the face y <= 0.438 - r_e;
    the capsule (t = 0.01) gives y <= 0.49 - r_e."""
    piece = np.array([[0.0, 0.65, 0.15 * math.sqrt(2.0)]])
    capsule = np.array([[0.0, 0.65, 0.15 * math.sqrt(2.0), -0.15, 0.5, 0.15, 0.5, 0.01]])
    ref = np.zeros((3, 2))
    r_e = 0.2
    for rows, want in ((piece, 0.65 - 0.15 * math.sqrt(2.0) - r_e), (capsule, 0.49 - r_e)):
        A, b = safe_polytopes(ref, r_e, np.zeros((0, 3, 2)), np.zeros(0), obstacle_circles=rows,
                              max_obstacles=1, reach=None, current=np.zeros(2))
        np.testing.assert_allclose(A[:, 0], [[0.0, 1.0]] * 3, atol=1e-12)
        np.testing.assert_allclose(b[:, 0], want)
    # beyond the piece's end the face turns to its end point: the robot at (1, 0)
    A, b = safe_polytopes(np.array([[1.0, 0.0]]), r_e, np.zeros((0, 1, 2)), np.zeros(0),
                          obstacle_circles=capsule, max_obstacles=1, reach=None)
    n = np.array([-0.85, 0.5]) / math.hypot(0.85, 0.5)
    np.testing.assert_allclose(A[0, 0], n)
    np.testing.assert_allclose(b[0, 0], n @ [0.15, 0.5] - 0.01 - r_e)
    # the capsule of a circle is the circle: the same faces
    circle = np.array([[0.3, 1.0, 0.25]])
    got = [safe_polytopes(ref + [[0.0, 0.0], [0.1, 0.0], [0.2, 0.1]], r_e, np.zeros((0, 3, 2)),
                          np.zeros(0), obstacle_circles=rows, max_obstacles=1, reach=None)
           for rows in (circle, as_capsules(circle))]
    np.testing.assert_allclose(got[0][0], got[1][0])
    np.testing.assert_allclose(got[0][1], got[1][1])


def test_the_lanes_measure_a_corridor_between_capsules_as_it_is() -> None:
    """A 1 m corridor between walls on y = 0 and y = 1, each 0.3 m piece a capsule of t = 0:
    from the middle the free width across, grown by 0.15 m, is 0.7 m (circles: 0.576 m)."""
    xs = np.arange(-1.5, 1.5, 0.3)
    rows = np.array([[x + 0.15, y + (0.15 if y else -0.15), 0.15 * math.sqrt(2.0),
                      x, y, x + 0.3, y, 0.0] for x in xs for y in (0.0, 1.0)])
    q, up = np.array([0.15, 0.5]), np.array([0.0, 1.0])  # beside a piece's middle
    width = free_along(q, up, rows, 0.15) + free_along(q, -up, rows, 0.15)
    assert width == pytest.approx(0.7)
    circle_width = free_along(q, up, rows[:, :3], 0.15) + free_along(q, -up, rows[:, :3], 0.15)
    assert circle_width == pytest.approx(0.7 - 2 * (0.15 * math.sqrt(2.0) - 0.15), abs=0.02)
    # along the corridor nothing is in the way; inside a capsule the way is closed; a capsule
    # wholly behind does not count; the end's round cap is met where it is
    assert free_along(q, np.array([1.0, 0.0]), rows, 0.15) == math.inf
    assert free_along(np.array([0.0, 0.1]), up, rows, 0.15) == 0.0
    one = rows[:1]  # the piece from (-1.5, 0) to (-1.2, 0)
    assert free_along(np.array([-1.35, 0.5]), up, one, 0.15) == math.inf
    hit = free_along(np.array([-1.0, -0.1]), np.array([-1.0, 0.0]), one, 0.15)
    assert hit == pytest.approx(0.2 - math.sqrt(0.15**2 - 0.1**2))


def test_capsules_in_best_circles_in_the_paper_and_bad_shapes_named() -> None:
    assert PlannerConfig().perception.piece_shape == "capsule"
    assert PlannerConfig.paper().perception.piece_shape == "circle"
    with pytest.raises(ConfigError, match="piece_shape.*'box'.*allowed.*'circle', 'capsule'"):
        PlannerConfig().replace(perception={"piece_shape": "box"})
    rows, _ = wall_rows()
    cl = clusters_of(scan(POSE, [C1], [WALL]))
    fits = fit_circles(cl, max_fit_radius=0.5)
    np.testing.assert_allclose(circle_rows(cover_clusters(cl, fits, 0.3), cl, fits), rows[:, :3])


def test_lanes_between_capsule_walls_swap_the_ends_of_a_corridor(monkeypatch) -> None:
    """End to end, `budget=inf`: the corridor swap of `test_lanes` with capsule walls; both
    robots pass in their lanes, and every plan's obstacle rows carry their capsules."""
    import mrenv
    from mrenv.scenarios.maze import Maze
    from planner import make_policies
    from tests.planner.test_lanes import straight_corridor

    monkeypatch.setattr(Maze, "draw_layout", straight_corridor)
    env = mrenv.parallel_env("maze", num_robots=2, max_cycles=1500)
    cfg = PlannerConfig().replace(waypoints={"keep_right": True},
                                  perception={"piece_shape": "capsule"},
                                  deadline={"budget": math.inf})
    policies = make_policies(env, cfg)
    result = mrenv.rollout(env, policies, seed=0)
    assert all(r.arrived for r in result.robots)
    assert max(r.time_to_goal for r in result.robots) <= ARRIVE_BY
    assert result.robot_collisions == 0 and result.static_collisions == 0
    assert all(p.last_plan.circles.shape[1] == 8 for p in policies.values())
