"""Pieces split at corners (`PerceptionConfig.split_corners`): a piece of wall that turns a
corner is two straight pieces, so its capsules lie along both walls instead of across the
corner's chord, grown to reach the corner."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mrenv
from mrenv.errors import ConfigError
from planner import PlannerConfig, make_policies
from planner.obstacles import capsule_rows
from planner.perception import cover_clusters, fit_circles
from tests.planner.test_perception import C1, POSE, STEP, WALL, clusters_of, scan

INSIDE = (-0.3, -0.3, 0.0)
CORNER = [((1.0, -1.0), (1.0, 1.0)), ((1.0, 1.0), (-1.0, 1.0))]  # seen from INSIDE
SPACING = 0.5 * STEP * 2.0  # half a ray spacing at the farthest return, about 1.84 m


def rows_of(ranges, pose, pieces: float, split: float):
    cl = clusters_of(ranges, pose)
    fits = fit_circles(cl, max_fit_radius=0.5)
    return capsule_rows(cover_clusters(cl, fits, pieces, split), cl, fits), cl


def test_a_corner_is_split_into_two_straight_pieces() -> None:
    """Known answer: the corner (1, 1) of two walls seen from inside is one cluster. As one
    piece its capsule spans the chord (1, -1)-(-1, 1), grown by the corner's distance from it
    (sqrt 2); split, it is two pieces, the first ending at the return nearest the corner, each
    grown by no more than half a ray spacing at its range."""
    ranges = scan(INSIDE, segments=CORNER)
    whole, _ = rows_of(ranges, INSIDE, 0.0, 0.0)
    assert len(whole) == 1 and whole[0, 7] > math.sqrt(2.0) - 0.02
    split, cl = rows_of(ranges, INSIDE, 0.0, 0.03)
    assert len(split) == 2
    assert np.all(split[:, 7] <= SPACING)
    corner_return = cl.points[np.argmin(np.hypot(*(cl.points - [1.0, 1.0]).T))]
    ends = np.vstack((split[:, 3:5], split[:, 5:7]))
    assert np.min(np.hypot(*(ends - corner_return).T)) < 1e-12
    for a, b in ((split[0, 3:5], split[0, 5:7]), (split[1, 3:5], split[1, 5:7])):
        on_x = np.isclose(a[0], 1.0) and np.isclose(b[0], 1.0, atol=STEP * 1.5)
        on_y = np.isclose(a[1], 1.0, atol=STEP * 1.5) and np.isclose(b[1], 1.0)
        assert on_x or on_y  # each lies on one wall


def test_only_the_piece_across_the_corner_is_split() -> None:
    """4 m of wall in pieces of at most 0.6 m: seven pieces of 0.57 m, the fourth across the
    corner; split, that one becomes two, and no capsule grows beyond half a ray spacing."""
    ranges = scan(INSIDE, segments=CORNER)
    pieces, _ = rows_of(ranges, INSIDE, 0.6, 0.0)
    split, _ = rows_of(ranges, INSIDE, 0.6, 0.03)
    assert len(pieces) == 7 and len(split) == 8
    assert pieces[:, 7].max() > 0.1
    assert split[:, 7].max() <= SPACING
    np.testing.assert_allclose(split[:3], pieces[:3])  # the pieces before the corner stay
    np.testing.assert_allclose(split[-3:], pieces[-3:])  # and those after it


def test_a_straight_wall_a_post_and_a_corner_seen_from_outside_are_not_split() -> None:
    """A corner in front of its chord (the box [1, 3] x [1, 3] seen from the origin) is
    covered where its capsule reaches: it stays one piece, as does a straight wall."""
    for pose, circles, walls in ((POSE, [C1], [WALL]),
                                 ((0.0, 0.0, 0.0), [], [((1.0, 3.0), (1.0, 1.0)),
                                                        ((1.0, 1.0), (3.0, 1.0))])):
        ranges = scan(pose, circles, walls)
        np.testing.assert_allclose(rows_of(ranges, pose, 0.0, 0.03)[0],
                                   rows_of(ranges, pose, 0.0, 0.0)[0])


def test_corners_not_split_by_default_and_bad_values_named() -> None:
    assert PlannerConfig().perception.split_corners == 0.0  # measured, not kept in best
    assert PlannerConfig.paper().perception.split_corners == 0.0
    with pytest.raises(ConfigError, match="split_corners.*-0.1"):
        PlannerConfig().replace(perception={"split_corners": -0.1})


def test_a_lone_robot_turns_a_corner_of_the_dense_maze() -> None:
    """End to end, `budget=inf`, the dense maze's 0.5 m corridors (seed 1, one robot of radius
    0.15 m): without the split, the capsule across a corner's chord bulged 0.11 m into the
    corridor, and the robot stood at the turn for the whole 60 s; split, it arrives (measured
    23.1 s). Neither touches anything."""
    robot = {"model": "holonomic", "shape": "circle", "radius": 0.15, "max_speed": 1.0,
             "max_accel": 2.0}
    for split, arrives in ((0.0, False), (0.03, True)):
        env = mrenv.parallel_env("maze", density="dense", num_robots=1, robot=robot)
        cfg = PlannerConfig().replace(perception={"split_corners": split},
                                      deadline={"budget": math.inf})
        (r,) = mrenv.rollout(env, make_policies(env, cfg), seed=1).robots
        assert r.arrived is arrives and r.robot_collisions == r.static_collisions == 0
        if arrives:
            assert r.time_to_goal <= 25.0
