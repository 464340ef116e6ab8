"""planner.safe_region: separating hyperplanes per sample (section V-C, eq. 20)."""

from __future__ import annotations

import numpy as np
import pytest

from planner.safe_region import (
    MODES,
    contains,
    path_anchors,
    safe_polytopes,
    segment_polytopes,
)

R_E = 0.3


def scene(seed: int = 0, S: int = 6, K: int = 4):
    """Ego reference moving along x, peers around it, all well separated from the ego."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.1, 0.6, S)
    ref = np.column_stack((0.5 * t, 0.1 * t))
    start = rng.uniform(-3, 3, size=(K, 2))
    start[np.linalg.norm(start, axis=1) < 1.5] += 2.0
    vel = rng.uniform(-0.5, 0.5, size=(K, 2))
    centers = start[:, None, :] + vel[:, None, :] * t[None, :, None]  # (K, S, 2)
    radii = rng.uniform(0.1, 0.5, K)
    return ref, centers, radii


def disc_boundary(c, r, n=64):
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return c + r * np.column_stack((np.cos(a), np.sin(a)))


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("seed", range(3))
def test_inflated_peer_discs_lie_beyond_their_planes(mode, seed):
    ref, centers, radii = scene(seed)
    A, b, info = safe_polytopes(ref, R_E, centers, radii, mode=mode, return_info=True)
    S, K = ref.shape[0], centers.shape[0]
    assert A.shape == (S, K + 4, 2) and b.shape == (S, K + 4)
    assert not info.any_relaxed
    rng = np.random.default_rng(seed)
    for k in range(S):
        for i in range(K):
            n, off = A[k, i], b[k, i]
            assert np.linalg.norm(n) == pytest.approx(1.0)
            # every point of the peer disc inflated by the ego radius is on the far side
            pts = disc_boundary(centers[i, k], radii[i] + R_E)
            assert np.all(pts @ n >= off - 1e-9)
            # so an ego disc centred anywhere in the half-plane misses the peer disc
            x = centers[i, k] + rng.normal(scale=3.0, size=(1000, 2))
            inside = x[x @ n <= off]
            assert len(inside) > 20
            assert np.all(np.linalg.norm(inside - centers[i, k], axis=1) >= radii[i] + R_E)
        # the reference point lies in its polytope (its disc clear of every peer disc)
        assert contains(A[k], b[k], ref[k])


def test_supporting_plane_is_tangent_to_the_inflated_disc():
    ref = np.zeros((1, 2))
    centers = np.array([[[3.0, 4.0]]])  # distance 5
    A, b = safe_polytopes(ref, 0.5, centers, np.array([1.0]), reach=None)
    np.testing.assert_allclose(A[0, 0], [0.6, 0.8])
    assert b[0, 0] == pytest.approx(5.0 - 1.0 - 0.5)
    A, b = safe_polytopes(ref, 0.5, centers, np.array([1.0]), mode="buffered", reach=None)
    assert b[0, 0] == pytest.approx((5.0 - 1.5) / 2)  # half of the free gap


def test_buffered_planes_of_two_robots_are_parallel_with_gap_r_i_plus_r_j():
    rng = np.random.default_rng(5)
    S = 5
    p_i = rng.uniform(-1, 1, (S, 2))
    p_j = p_i + rng.uniform(1.5, 3.0, (S, 2)) * rng.choice([-1, 1], (S, 2))
    r_i, r_j = 0.35, 0.2
    Ai, bi = safe_polytopes(p_i, r_i, p_j[None], np.array([r_j]), mode="buffered", reach=None)
    Aj, bj = safe_polytopes(p_j, r_j, p_i[None], np.array([r_i]), mode="buffered", reach=None)
    np.testing.assert_allclose(Ai[:, 0], -Aj[:, 0], atol=1e-12)  # parallel, facing each other
    # {n.x <= b_i} and {n.x >= -b_j}: the slab between them has width r_i + r_j
    np.testing.assert_allclose(-bj[:, 0] - bi[:, 0], r_i + r_j, atol=1e-12)
    # hence any two centres the regions allow keep the discs apart
    for k in range(S):
        n = Ai[k, 0]
        xi = p_i[k] + rng.normal(size=(200, 2))
        xj = p_j[k] + rng.normal(size=(200, 2))
        xi = xi[xi @ n <= bi[k, 0]]
        xj = xj[xj @ Aj[k, 0] <= bj[k, 0]]
        d = np.linalg.norm(xi[:, None] - xj[None], axis=-1)
        assert d.min() >= r_i + r_j - 1e-12
    # with supporting planes both robots claim the same space (the regions overlap)
    As, bs = safe_polytopes(p_i, r_i, p_j[None], np.array([r_j]), reach=None)
    Bs, cs = safe_polytopes(p_j, r_j, p_i[None], np.array([r_i]), reach=None)
    assert np.all(-cs[:, 0] - bs[:, 0] < r_i + r_j)


def test_buffered_region_is_inside_the_supporting_one():
    ref, centers, radii = scene(2)
    _, b_sup = safe_polytopes(ref, R_E, centers, radii, mode="supporting")
    _, b_buf = safe_polytopes(ref, R_E, centers, radii, mode="buffered")
    assert np.all(b_buf <= b_sup + 1e-12)
    assert np.any(b_buf < b_sup - 1e-3)


@pytest.mark.parametrize("mode", MODES)
def test_overlap_moves_the_plane_and_is_flagged(mode):
    ref = np.array([[0.0, 0.0], [0.1, 0.0]])
    centers = np.array([[[0.5, 0.0], [3.0, 0.0]]])  # overlapping at sample 0 only
    A, b, info = safe_polytopes(
        ref, 0.3, centers, np.array([0.4]), mode=mode, feasibility_margin=0.01, return_info=True
    )
    assert info.relaxed[0, 0] and not info.relaxed[1, 0] and info.any_relaxed
    np.testing.assert_allclose(A[0, 0], [1.0, 0.0])
    assert b[0, 0] == pytest.approx(0.01)  # the reference point stays inside by the margin
    assert contains(A[0], b[0], ref[0]) and not contains(A[0], b[0], ref[0] + [0.02, 0.0])
    # the current position too, when given
    A, b, info = safe_polytopes(
        ref, 0.3, centers, np.array([0.4]), mode=mode, current=[0.2, 0.0], return_info=True
    )
    assert A[0, 0] @ [0.2, 0.0] <= b[0, 0] and info.relaxed[0, 0]


def test_absent_peers_and_per_sample_mask_disable_faces():
    ref, centers, radii = scene(1, S=4, K=3)
    mask = np.array([True, False, True])
    A, b = safe_polytopes(ref, R_E, centers, radii, mask)
    assert np.all(A[:, 1] == 0.0) and np.all(np.isinf(b[:, 1]))
    assert np.all(np.isfinite(b[:, [0, 2]]))
    per_sample = np.ones((3, 4), dtype=bool)
    per_sample[2, 1:] = False
    A, b = safe_polytopes(ref, R_E, centers, radii, per_sample)
    assert np.isfinite(b[0, 2]) and np.all(np.isinf(b[1:, 2])) and np.all(A[1:, 2] == 0.0)
    A, b = safe_polytopes(ref, R_E, centers, radii, peer_mask=None, reach=None)  # all present
    assert A.shape == (4, 3, 2) and np.all(np.isfinite(b))


def test_box_faces_and_no_peers():
    ref = np.array([[1.0, 2.0], [1.5, 2.0]])
    A, b = safe_polytopes(ref, R_E, np.zeros((0, 2, 2)), np.zeros(0), reach=2.0, current=[1, 2])
    assert A.shape == (2, 4, 2)
    for k in range(2):
        assert contains(A[k], b[k], [2.9, 3.9]) and not contains(A[k], b[k], [3.1, 2.0])
        assert not contains(A[k], b[k], [1.0, -0.1])
    A, b = safe_polytopes(ref, R_E, np.zeros((0, 2, 2)), np.zeros(0), reach=None)
    assert A.shape == (2, 0, 2)


def test_obstacle_circles_get_supporting_planes():
    ref = np.zeros((3, 2))
    circles = np.array([[2.0, 0.0, 0.5]])
    A, b = safe_polytopes(
        ref, R_E, np.zeros((0, 3, 2)), np.zeros(0), obstacle_circles=circles, max_obstacles=2
    )
    assert A.shape == (3, 6, 2)
    np.testing.assert_allclose(b[:, 0], 2.0 - 0.5 - R_E)
    assert np.all(np.isinf(b[:, 1])) and np.all(A[:, 1] == 0.0)  # the unused obstacle face
    with pytest.raises(ValueError, match="max_obstacles"):
        safe_polytopes(ref, R_E, np.zeros((0, 3, 2)), np.zeros(0), obstacle_circles=circles)


def test_peer_on_the_reference_point_takes_the_normal_from_the_current_position():
    ref = np.array([[1.0, 0.0]])
    centers = np.array([[[1.0, 0.0]]])
    A, b, info = safe_polytopes(
        ref, 0.2, centers, np.array([0.2]), current=[0.0, 0.0], return_info=True, reach=None
    )
    assert info.degenerate[0, 0] and info.relaxed[0, 0]
    np.testing.assert_allclose(A[0, 0], [1.0, 0.0])
    assert np.all(np.isfinite(A)) and np.isfinite(b[0, 0])
    assert contains(A[0], b[0], ref[0]) and contains(A[0], b[0], [0.0, 0.0])


def test_unknown_mode():
    with pytest.raises(ValueError, match="supporting"):
        safe_polytopes(np.zeros((1, 2)), 0.1, np.zeros((0, 1, 2)), np.zeros(0), mode="voronoi")


@pytest.mark.parametrize("seed", range(3))
def test_segment_polytopes_clear_the_peer_at_every_sample_of_the_segment(seed):
    ref, centers, radii = scene(seed, S=6)
    A, b = safe_polytopes(ref, R_E, centers, radii, mode="supporting", reach=None)
    segments = [(1, np.array([0, 1, 2])), (4, np.array([2, 3, 4, 5]))]
    cur = ref[0] - [0.05, 0.0]
    As, bs = segment_polytopes(A, b, centers, radii, np.ones(len(radii), bool), R_E, segments,
                               cur)
    assert As.shape == (2,) + A.shape[1:] and bs.shape == (2, A.shape[1])
    for j, (k, idx) in enumerate(segments):
        np.testing.assert_array_equal(As[j], A[k])  # the middle sample's normals
        assert np.all(bs[j] <= b[k] + 1e-12)  # never larger than the middle sample's region
        for s in idx:
            for i in range(len(radii)):
                pts = disc_boundary(centers[i, s], radii[i] + R_E)
                assert np.all(pts @ As[j, i] >= bs[j, i] - 1e-9), (j, s, i)
        assert contains(As[j], bs[j], cur)


def test_segment_polytopes_keep_the_current_position_inside():
    # a peer coming straight at the ego: the swept plane would pass behind it
    t = np.linspace(0.1, 0.6, 6)
    ref = np.zeros((6, 2))
    centers = np.column_stack((2.0 - 3.0 * t, np.zeros(6)))[None]  # reaches x = 0.2
    A, b = safe_polytopes(ref, R_E, centers, [0.3], mode="supporting", reach=None)
    As, bs = segment_polytopes(A, b, centers, [0.3], np.ones(1, bool), R_E,
                               [(2, np.arange(6))], np.zeros(2), feasibility_margin=1e-3)
    assert bs[0, 0] == pytest.approx(1e-3)  # moved back to just beyond the current position
    assert contains(As[0], bs[0], np.zeros(2))


def test_path_anchors_are_the_nearest_points_of_the_path():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [2.0, 1.0]])
    centers = np.array([[1.1, 0.6], [3.0, 1.2], [-1.0, -1.0]])
    np.testing.assert_allclose(path_anchors(path, centers), [[1.0, 0.0], [2.0, 1.0], [0.0, 0.0]])
    np.testing.assert_allclose(path_anchors(path[:1], centers), np.zeros((3, 2)))


def test_anchored_obstacle_planes_run_along_a_wall():
    """A wall to the right (x = 0.5) seen as a row of circles, the path running along it: from
    the path each plane is the wall itself (normal +x); from the robot's position the planes
    ahead tilt across the way and cut the lane."""
    p = np.zeros(2)
    ys = np.arange(0.0, 3.1, 0.5)
    circles = np.column_stack((np.full(len(ys), 0.8), ys, np.full(len(ys), 0.3)))
    path = np.column_stack((np.zeros(7), ys))  # samples abreast of the circles
    args = dict(ego_radius=0.15, peer_centers=np.zeros((0, 1, 2)), peer_radii=np.zeros(0),
                obstacle_circles=circles, max_obstacles=len(circles), reach=None, current=p)
    A, b = safe_polytopes(p[None], **args, obstacle_anchors=path_anchors(path, circles[:, :2]))
    np.testing.assert_allclose(A[0], np.tile([1.0, 0.0], (len(ys), 1)), atol=1e-12)
    np.testing.assert_allclose(b[0], 0.8 - 0.3 - 0.15)
    assert np.all(A[0] @ [0.0, 3.0] <= b[0])  # straight up the lane stays inside
    A0, b0 = safe_polytopes(p[None], **args)
    assert np.any(A0[0] @ [0.0, 3.0] > b0[0])  # the robot-centred planes block it


def test_an_anchor_whose_plane_would_cut_the_robot_is_not_used():
    """The path runs through an inflated circle: the plane from its anchor (normal +x, offset
    below the robot's x) would cut the robot off, so the robot-centred plane stays."""
    p = np.zeros(2)
    circles = np.array([[0.3, 1.0, 0.3]])
    path = np.column_stack((np.zeros(21), np.linspace(0.0, 2.0, 21)))
    anchors = path_anchors(path, circles[:, :2])
    np.testing.assert_allclose(anchors, [[0.0, 1.0]])
    args = dict(ego_radius=0.15, peer_centers=np.zeros((0, 1, 2)), peer_radii=np.zeros(0),
                obstacle_circles=circles, max_obstacles=1, reach=None, current=p)
    A, b = safe_polytopes(p[None], **args, obstacle_anchors=anchors)
    A0, b0 = safe_polytopes(p[None], **args)
    np.testing.assert_array_equal(A, A0)
    np.testing.assert_array_equal(b, b0)
    np.testing.assert_allclose(A0[0, 0], np.array([0.3, 1.0]) / np.hypot(0.3, 1.0))
