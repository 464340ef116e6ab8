"""planner.perception: synthetic scans of known circles and walls -> obstacle circles."""

from __future__ import annotations

import numpy as np
import pytest

from planner.perception import (
    cluster_scan,
    cover_clusters,
    drop_peers,
    fit_circles,
    keep_nearest,
    scan_points,
    scan_to_circles,
)

R = 360
ANGLES = -np.pi + 2 * np.pi * np.arange(R) / R  # full circle, relative to the heading
MAX_RANGE = 8.0
STEP = 2 * np.pi / R


def ray_circle(o, d, c, r):
    """Distance along unit rays d (R, 2) from o to circle (c, r); inf when missed."""
    oc = o - c
    b = d @ oc
    disc = b * b - (oc @ oc - r * r)
    t = -b - np.sqrt(np.maximum(disc, 0.0))
    return np.where((disc >= 0) & (t > 0), t, np.inf)


def ray_segment(o, d, p, q):
    """Distance along unit rays d from o to segment p-q; inf when missed."""
    e = q - p
    denom = d[:, 0] * e[1] - d[:, 1] * e[0]
    w = p - o
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[0] * e[1] - w[1] * e[0]) / denom
        s = (w[0] * d[:, 1] - w[1] * d[:, 0]) / denom
    ok = (np.abs(denom) > 1e-12) & (t > 0) & (s >= 0) & (s <= 1)
    return np.where(ok, t, np.inf)


def scan(pose, circles=(), segments=(), noise=0.0, seed=0):
    x, y, heading = pose
    o = np.array([x, y])
    th = heading + ANGLES
    d = np.column_stack((np.cos(th), np.sin(th)))
    ranges = np.full(R, np.inf)
    for c, r in circles:
        ranges = np.minimum(ranges, ray_circle(o, d, np.asarray(c, float), r))
    for p, q in segments:
        ranges = np.minimum(ranges, ray_segment(o, d, np.asarray(p, float), np.asarray(q, float)))
    if noise:
        ranges = ranges + np.random.default_rng(seed).normal(scale=noise, size=R)
    return np.minimum(ranges, MAX_RANGE)  # the lidar reports max_range for no return


POSE = (0.5, 0.2, 0.3)
C1, C2 = ((3.0, 0.5), 0.4), ((-1.5, 2.5), 0.3)
WALL = ((-4.0, -2.5), (4.0, -2.5))


def circles_of(ranges, pose=POSE, **kw):
    return scan_to_circles(ranges, ANGLES, MAX_RANGE, np.array(pose[:2]), pose[2], **kw)


def clusters_of(ranges, pose=POSE, split_jump=0.3, **kw):
    return cluster_scan(ranges, ANGLES, MAX_RANGE, np.array(pose[:2]), pose[2], split_jump, **kw)


def match(centers, radii, c, r, tol_c, tol_r):
    d = np.linalg.norm(centers - np.asarray(c), axis=1)
    i = int(np.argmin(d))
    return d[i] <= tol_c and abs(radii[i] - r) <= tol_r


def test_scan_points_eq1():
    pts = scan_points(np.array([1.0, 2.0]), np.array([0.0, np.pi / 2]), np.array([1.0, 1.0]), 0.5)
    np.testing.assert_allclose(pts[0], [1 + np.cos(0.5), 1 + np.sin(0.5)])
    np.testing.assert_allclose(pts[1], [1 - 2 * np.sin(0.5), 1 + 2 * np.cos(0.5)])


def test_circles_recovered():
    ranges = scan(POSE, [C1, C2], [WALL])
    centers, radii = circles_of(ranges, max_circles=40)
    for c, r in (C1, C2):
        assert match(centers, radii, c, r, tol_c=0.03, tol_r=0.02)


def test_circles_recovered_with_range_noise():
    ranges = scan(POSE, [C1, C2], noise=0.005, seed=3)
    centers, radii = circles_of(ranges, fit_tol=0.03)
    assert len(radii) == 2
    for c, r in (C1, C2):
        assert match(centers, radii, c, r, tol_c=0.06, tol_r=0.05)


def test_wall_becomes_short_circles_that_cover_it():
    ranges = scan(POSE, [], [WALL])
    L = 1.0
    centers, radii = circles_of(ranges, max_cluster_length=L, max_circles=40)
    pad = 0.5 * MAX_RANGE * STEP  # half the ray spacing at the longest range
    assert len(radii) >= 8  # the wall is 8 m long
    # centres lie behind the wall (away from the sensor at y = 0), so each circle protrudes in
    # front of the wall by ~0.21 L rather than L / 2
    assert np.all(centers[:, 1] < -2.5)
    protrusion = centers[:, 1] + radii - (-2.5)
    assert protrusion.max() <= 0.25 * L + pad
    assert radii.max() <= 0.75 * L + pad
    hit = ranges < MAX_RANGE
    pts = scan_points(ranges, ANGLES, np.array(POSE[:2]), POSE[2])[hit]
    d = np.linalg.norm(pts[:, None] - centers[None], axis=-1)
    assert np.all((d <= radii[None] + 1e-9).any(axis=1))
    # the paper's grouping: one circle for the whole wall, with a drastic radius
    c_paper, r_paper = circles_of(ranges, split_jump=np.inf, max_cluster_length=0.0)
    assert len(r_paper) == 1 and r_paper[0] >= 4.0


def test_every_return_is_covered():
    ranges = scan(POSE, [C1, C2], [WALL], noise=0.003, seed=1)
    centers, radii = circles_of(ranges, max_circles=100, fit_tol=0.03)
    hit = ranges < 0.999 * MAX_RANGE
    pts = scan_points(ranges, ANGLES, np.array(POSE[:2]), POSE[2])[hit]
    d = np.linalg.norm(pts[:, None] - centers[None], axis=-1)
    assert np.all((d <= radii[None] + 1e-9).any(axis=1))


def test_cluster_on_a_known_peer_is_dropped():
    ranges = scan(POSE, [C1, C2], [WALL])
    all_c, _ = circles_of(ranges, max_circles=40)
    centers, radii = circles_of(
        ranges, max_circles=40, peer_positions=np.array([C2[0]]), peer_radii=np.array([C2[1]])
    )
    assert len(radii) == len(all_c) - 1
    assert np.linalg.norm(centers - C2[0], axis=1).min() > 1.0
    assert match(centers, radii, *C1, tol_c=0.03, tol_r=0.02)


def test_no_returns_give_no_circles():
    centers, radii = circles_of(np.full(R, MAX_RANGE))
    assert centers.shape == (0, 2) and radii.shape == (0,)
    centers, radii = circles_of(np.full(R, np.inf))
    assert centers.shape == (0, 2) and radii.shape == (0,)


def test_wrap_around_cluster_is_one_cluster():
    pose = (0.0, 0.0, 0.0)
    behind = ((-3.0, 0.0), 0.5)  # straddles the first and last rays (angle +-pi)
    ranges = scan(pose, [behind])
    hit = ranges < MAX_RANGE
    assert hit[0] and hit[-1]
    centers, radii = circles_of(ranges, pose)
    assert len(radii) == 1
    assert match(centers, radii, *behind, tol_c=0.03, tol_r=0.02)
    # without the wrap the run is cut in two (so the detection matters)
    assert len(circles_of(ranges, pose, wrap=False)[1]) == 2
    labels = clusters_of(ranges, pose, wrap=True).ray_labels()
    assert labels[0] == labels[-1] == 0 and labels.max() == 0
    assert np.array_equal(labels == 0, hit)
    assert clusters_of(ranges, pose, wrap=False).n_clusters == 2


def test_range_jump_splits_an_object_in_front_of_another():
    pose = (0.0, 0.0, 0.0)
    near, far = ((2.0, 0.0), 0.3), ((5.0, 0.0), 1.2)
    ranges = scan(pose, [near, far])
    centers, radii = circles_of(ranges, pose, split_jump=0.3, max_cluster_length=1.0)
    assert len(radii) >= 3  # the near circle and the far one on both of its sides
    assert match(centers, radii, *near, tol_c=0.03, tol_r=0.02)
    # the paper: one run between no-returns, one circle
    assert len(circles_of(ranges, pose, split_jump=np.inf, max_cluster_length=0.0)[1]) == 1


def test_max_circles_keeps_the_nearest():
    ranges = scan(POSE, [C1, C2], [WALL])
    centers, radii = circles_of(ranges, max_circles=100)
    gap = np.linalg.norm(centers - POSE[:2], axis=1) - radii
    assert np.all(np.diff(gap) >= 0)  # nearest first
    c3, r3 = circles_of(ranges, max_circles=3)
    np.testing.assert_allclose(c3, centers[:3])
    np.testing.assert_allclose(r3, radii[:3])
    assert len(circles_of(ranges, max_circles=0)[1]) == 0


@pytest.mark.parametrize("shift", [0.0, 0.7])
def test_unsorted_angles_and_heading_invariance(shift):
    """Rotating the robot and listing rays in another order does not change the world result."""
    ranges = scan(POSE, [C1, C2])
    base_c, base_r = circles_of(ranges)
    order = np.random.default_rng(0).permutation(R)
    centers, radii = scan_to_circles(
        ranges[order], ANGLES[order] - shift, MAX_RANGE, np.array(POSE[:2]), POSE[2] + shift
    )
    np.testing.assert_allclose(np.sort(radii), np.sort(base_r), atol=1e-9)


# --- the stages, one by one --------------------------------------------------------------


def test_cluster_scan_splits_at_no_returns_and_range_jumps():
    pose = (0.0, 0.0, 0.0)
    near, far = ((2.0, 0.0), 0.3), ((5.0, 0.0), 1.2)
    ranges = scan(pose, [near, far, C2])
    hit = ranges < MAX_RANGE
    cl = clusters_of(ranges, pose)
    # C2 alone (between no-returns); the far circle on both sides of the near one
    assert cl.n_clusters == 4
    assert cl.counts.sum() == hit.sum() and np.array_equal(np.sort(cl.rays), np.flatnonzero(hit))
    np.testing.assert_array_equal(cl.points, scan_points(ranges, ANGLES, np.zeros(2), 0.0)[cl.rays])
    labels = cl.ray_labels()
    near_rays = np.flatnonzero(np.abs(ranges - 1.7) < 0.05)  # the near circle's front
    assert len(np.unique(labels[near_rays])) == 1
    assert np.all(labels[~hit] == -1)
    # each cluster's points are consecutive rays
    for k in range(cl.n_clusters):
        rays = cl.rays[cl.first[k]:cl.stop[k]]
        assert np.all(np.diff(rays) == 1)
    # the paper: split at no-returns only
    assert clusters_of(ranges, pose, split_jump=np.inf).n_clusters == 2


def test_cluster_scan_of_unsorted_rays_labels_the_rays_as_given():
    ranges = scan(POSE, [C1, C2], [WALL])
    base = clusters_of(ranges).ray_labels()
    order = np.random.default_rng(1).permutation(R)
    cl = cluster_scan(ranges[order], ANGLES[order], MAX_RANGE, np.array(POSE[:2]), POSE[2], 0.3)
    np.testing.assert_array_equal(cl.ray_labels(), base[order])


def test_a_scan_of_a_known_circle_fits_that_circle():
    c, r = np.array([2.0, 1.0]), 0.5
    cl = clusters_of(scan(POSE, [(c, r)]))
    assert cl.n_clusters == 1
    fits = fit_circles(cl)
    assert fits.fitted[0]
    np.testing.assert_allclose(fits.center[0], c, atol=1e-9)
    np.testing.assert_allclose(fits.radius[0], r, atol=1e-9)
    circles = cover_clusters(cl, fits, max_cluster_length=0.6)
    assert len(circles) == 1  # a round cluster is one circle, however long its arc
    np.testing.assert_allclose(circles.center[0], c, atol=1e-9)
    np.testing.assert_allclose(circles.radius[0], r, atol=1e-9)
    # too big for max_fit_radius, too few points, or a straight wall: not a round object
    assert not fit_circles(cl, max_fit_radius=0.4).fitted[0]
    assert not fit_circles(cl, min_fit_points=cl.counts[0] + 1).fitted[0]
    assert not fit_circles(clusters_of(scan(POSE, [], [WALL]))).fitted.any()


def test_a_straight_wall_is_covered_by_pieces_no_longer_than_max_cluster_length():
    ranges = scan(POSE, [], [WALL])
    cl = clusters_of(ranges)
    assert cl.n_clusters == 1
    length = np.hypot(*(cl.points[-1] - cl.points[0]))
    for L in (0.3, 0.6, 1.0):
        circles = cover_clusters(cl, fit_circles(cl, max_fit_radius=L / 2), L)
        assert len(circles) == int(np.ceil(length / L))
        # the pieces partition the cluster's points in order, each no longer than L
        np.testing.assert_array_equal(circles.start[1:], circles.stop[:-1])
        assert circles.start[0] == 0 and circles.stop[-1] == cl.counts[0]
        for i in range(len(circles)):
            p = cl.points[circles.start[i]:circles.stop[i]]
            assert np.hypot(*np.diff(p, axis=0).T).sum() <= L + 1e-9
            assert np.all(np.hypot(*(p - circles.center[i]).T) <= circles.radius[i] + 1e-12)
    # max_cluster_length = 0: the paper's one circle for the whole wall
    assert len(cover_clusters(cl, fit_circles(cl), 0.0)) == 1


def test_drop_peers_drops_exactly_the_circles_on_a_peer():
    cl = clusters_of(scan(POSE, [C1, C2], [WALL]))
    circles = cover_clusters(cl, fit_circles(cl, max_fit_radius=0.5), 1.0)
    assert drop_peers(circles, cl, None) is circles
    kept = drop_peers(circles, cl, np.array([C2[0]]), np.array([C2[1]]))
    on_c2 = np.hypot(*(circles.center - C2[0]).T) < 0.03
    assert on_c2.sum() == 1 and len(kept) == len(circles) - 1
    np.testing.assert_array_equal(kept.center, circles.center[~on_c2])
    np.testing.assert_array_equal(kept.radius, circles.radius[~on_c2])
    # a peer disc that holds only some of a circle's points drops nothing
    i = int(np.flatnonzero(on_c2)[0])
    edge = cl.points[circles.start[i]]
    part = drop_peers(circles, cl, edge[None], np.array([0.05]), peer_margin=0.0)
    assert len(part) == len(circles)


def test_keep_nearest_keeps_the_max_circles_smallest_gaps_nearest_first():
    cl = clusters_of(scan(POSE, [C1, C2], [WALL]))
    circles = cover_clusters(cl, fit_circles(cl, max_fit_radius=0.5), 1.0)
    gap = np.hypot(*(circles.center - POSE[:2]).T) - circles.radius
    for m in (1, 3, len(circles) + 5):
        near = keep_nearest(circles, np.array(POSE[:2]), m)
        expect = np.sort(gap)[:m]
        np.testing.assert_array_equal(np.hypot(*(near.center - POSE[:2]).T) - near.radius, expect)
    assert len(keep_nearest(circles, np.array(POSE[:2]), 0)) == 0


def test_scan_to_circles_is_the_composition_of_the_stages():
    ranges = scan(POSE, [C1, C2], [WALL], noise=0.003, seed=2)
    pos = np.array(POSE[:2])
    peers, peer_r = np.array([C2[0]]), np.array([C2[1]])
    cl = cluster_scan(ranges, ANGLES, MAX_RANGE, pos, POSE[2], 0.3)
    circles = cover_clusters(cl, fit_circles(cl, 0.3), 0.6)
    circles = keep_nearest(drop_peers(circles, cl, peers, peer_r, 0.15), pos, 12)
    c, r = circles_of(ranges, split_jump=0.3, max_cluster_length=0.6, peer_positions=peers,
                      peer_radii=peer_r, max_circles=12)
    np.testing.assert_array_equal(c, circles.center)
    np.testing.assert_array_equal(r, circles.radius)


def test_bridge_closes_rays_dropped_from_a_wall_but_not_an_opening():
    """A wall 1 m away with two rays dropped (the lidar's ray dropout) is one cluster with
    bridge=2 and three without; a door 0.6 m wide in it (wider than split_jump) stays open."""
    pose = (0.0, 0.0, 0.0)
    wall = ((-3.0, -1.0), (3.0, -1.0))
    ranges = scan(pose, segments=[wall])
    front = np.flatnonzero(ranges < MAX_RANGE)
    dropped = ranges.copy()
    dropped[front[40]] = MAX_RANGE
    dropped[[front[80], front[81]]] = MAX_RANGE
    assert clusters_of(ranges, pose).n_clusters == 1
    assert clusters_of(dropped, pose).n_clusters == 3
    assert clusters_of(dropped, pose, bridge=2).n_clusters == 1
    assert clusters_of(dropped, pose, bridge=1).n_clusters == 2  # the pair stays a gap
    door = scan(pose, segments=[((-3.0, -1.0), (-0.3, -1.0)), ((0.3, -1.0), (3.0, -1.0))])
    assert clusters_of(door, pose, bridge=2).n_clusters == 2
    # the bridged cluster's circles still cover every return
    centers, radii = circles_of(dropped, pose, bridge=2, max_circles=100,
                                max_cluster_length=0.6)
    pts = scan_points(dropped, ANGLES, np.zeros(2), 0.0)[dropped < MAX_RANGE]
    gap = np.linalg.norm(pts[:, None] - centers[None], axis=2) - radii[None]
    assert np.all(gap.min(axis=1) <= 1e-9)
