"""planner.wall_ends: object ends seen by the scan, remembered until a ray shows them gone."""

from __future__ import annotations

import numpy as np

from mrenv.sensors import PEER_COLS
from planner import PlannerConfig, QPPlanner
from planner.observation import decode
from planner.obstacles import LidarObstacles, peer_discs
from planner.perception import cluster_scan, fit_circles, scan_circles_and_fits
from planner.wall_ends import PEER_LAG, WallEndMemory, occluding_ends
from tests.planner.test_perception import ANGLES, MAX_RANGE, STEP, ray_circle, ray_segment, scan
from tests.planner.test_policy import RANGE, make_obs, standalone_layout

WALL = ((1.0, -1.0), (1.0, 1.0))  # a wall ahead of a sensor at the origin, heading 0


def ends_of(ranges: np.ndarray, pose=(0.0, 0.0, 0.0)):
    clusters = cluster_scan(ranges, ANGLES, MAX_RANGE, np.array(pose[:2]), pose[2])
    return occluding_ends(clusters, fit_circles(clusters, 0.3), ranges, ANGLES, MAX_RANGE,
                         pose[2]), \
        clusters


def test_a_free_standing_wall_has_its_two_ends() -> None:
    """Known answer: a wall from (1, -1) to (1, 1) seen from the origin ends at its two end
    points: each end is the wall's last return, within one ray spacing of the true end, of
    half the spacing in radius, its stub pointing along the wall into it. The scan given in
    another ray order has the same ends."""
    ranges = scan((0.0, 0.0, 0.0), segments=[WALL])
    ends, clusters = ends_of(ranges)
    assert len(ends) == 2
    for y in (-1.0, 1.0):
        i = int(np.argmin(np.abs(ends.point[:, 1] - y)))
        last = clusters.points[np.argmin(np.abs(clusters.points[:, 1] - y))]
        np.testing.assert_allclose(ends.point[i], last)
        spacing = STEP * np.hypot(*last)
        np.testing.assert_allclose(ends.point[i, 0], 1.0)
        assert abs(ends.point[i, 1] - y) <= 1.5 * spacing
        np.testing.assert_allclose(ends.radius[i], 0.5 * spacing)
        np.testing.assert_allclose(ends.direction[i], [0.0, -np.sign(y)], atol=1e-9)
        assert 0.0 < ends.length[i] <= 0.3 + 1e-12
    shuffle = np.random.default_rng(0).permutation(len(ANGLES))
    clusters = cluster_scan(ranges[shuffle], ANGLES[shuffle], MAX_RANGE, np.zeros(2), 0.0)
    again = occluding_ends(clusters, fit_circles(clusters, 0.3), ranges[shuffle],
                           ANGLES[shuffle], MAX_RANGE, 0.0)
    order = np.lexsort(ends.point.T)
    np.testing.assert_allclose(again.point[np.lexsort(again.point.T)], ends.point[order])


def test_a_wall_at_a_grazing_angle_ends_only_at_its_ends() -> None:
    """A long wall y = 0.5, x in [-5, 5], seen from the origin: its far returns lie more than
    `split_jump` apart, so it comes as many clusters (the farthest of one return each), but
    where each stops its neighbouring return lies on its line: no end between."""
    ranges = scan((0.0, 0.0, 0.0), segments=[((-5.0, 0.5), (5.0, 0.5))])
    ends, clusters = ends_of(ranges)
    assert clusters.n_clusters > 2 and clusters.counts.max() > 100
    assert len(ends) == 0


def test_an_end_behind_a_nearer_object_is_no_end() -> None:
    """Where a nearer object hides the wall, the wall's cluster stops without the wall ending
    there: only the free end is an end (the pillar in front is round: no ends of its own)."""
    pillar = ((0.6, 0.75), 0.15)  # hides the wall's upper end
    ends, _ = ends_of(scan((0.0, 0.0, 0.0), circles=[pillar], segments=[WALL]))
    assert len(ends) == 1 and ends.point[0, 1] < -0.9


def memory_step(memory: WallEndMemory, now: float, ranges: np.ndarray, pose=(0.0, 0.0, 0.0),
                peers=None, peer_radii=None) -> np.ndarray:
    """One scan into `memory`, no cover circles (only returns show the ends)."""
    peers = np.zeros((0, 2)) if peers is None else peers
    peer_radii = np.zeros(0) if peer_radii is None else peer_radii
    clusters = cluster_scan(ranges, ANGLES, MAX_RANGE, np.array(pose[:2]), pose[2])
    return memory(now, np.array(pose[:2]), clusters, fit_circles(clusters, 0.3), ranges,
                  pose[2], np.zeros((0, 3)), peers, peer_radii)


def new_memory(memory: float) -> WallEndMemory:
    return WallEndMemory(memory, ANGLES, MAX_RANGE)


def hidden_ahead() -> np.ndarray:
    """A scan whose rays ahead all stop at 0.5 m, short of the wall at x = 1."""
    ranges = np.full(len(ANGLES), MAX_RANGE)
    ranges[np.abs(ANGLES) < np.pi / 2] = 0.5
    return ranges


def test_an_end_the_scan_no_longer_shows_is_kept_until_its_memory_runs_out() -> None:
    memory = new_memory(2.0)
    assert len(memory_step(memory, 0.0, scan((0.0, 0.0, 0.0), segments=[WALL]))) == 0  # shown
    kept = memory_step(memory, 1.0, hidden_ahead())  # no ray reaches the wall
    assert len(kept) == 2
    np.testing.assert_allclose(np.sort(np.abs(kept[:, 1])), [1.0, 1.0], atol=STEP * 1.5)
    np.testing.assert_allclose(kept[:, 0], 1.0)
    assert len(memory_step(memory, 2.5, hidden_ahead())) == 0  # unseen for 2.5 s


def test_a_ray_through_the_stub_frees_the_end() -> None:
    """The wall gone (every ray a no-return) and the sensor moved where its rays cross both
    stubs: nothing is kept. A scan whose rays cross no stub keeps them."""
    memory = new_memory(10.0)
    memory_step(memory, 0.0, scan((0.0, 0.0, 0.0), segments=[WALL]))
    empty = np.full(len(ANGLES), MAX_RANGE)  # the rays that met the wall now pass x = 1
    assert len(memory_step(memory, 0.1, empty)) == 0
    memory = new_memory(10.0)
    memory_step(memory, 0.0, scan((0.0, 0.0, 0.0), segments=[WALL]))
    # seen edge-on from (1, -2) looking up the wall: the wall returns the ray along it only
    edge_on = scan((1.0, -2.0, 0.0), segments=[WALL])
    kept = memory_step(memory, 0.1, edge_on, pose=(1.0, -2.0, 0.0))
    assert np.any(np.hypot(kept[:, 0] - 1.0, kept[:, 1] - 1.0) < 0.05)  # the far end stays


def test_a_peer_on_an_end_drops_it() -> None:
    memory = new_memory(10.0)
    memory_step(memory, 0.0, scan((0.0, 0.0, 0.0), segments=[WALL]))
    kept = memory_step(memory, 0.1, hidden_ahead(), peers=np.array([[1.0, 1.1]]),
                       peer_radii=np.array([0.2]))
    assert len(kept) == 1 and kept[0, 1] < 0


def test_an_end_whose_stub_runs_onto_a_peer_keeps_no_stub() -> None:
    """A peer heard 0.04 m behind the wall's lower stub (the stub 0.3 m up from (1, -1)), 0.14 m
    from the end itself: that end keeps no stub, so when the wall is gone from the scan and the
    peer with it, the ray through its stub frees only the upper end; the lower is kept."""
    memory = new_memory(10.0)
    memory_step(memory, 0.0, scan((0.0, 0.0, 0.0), segments=[WALL]),
                peers=np.array([[1.14, -0.8]]), peer_radii=np.array([0.1]))
    lower = int(np.argmin(memory.ends.point[:, 1]))
    assert len(memory) == 2 and memory.ends.length[lower] == 0.0
    assert memory.ends.length[1 - lower] > 0.2
    kept = memory_step(memory, 0.1, np.full(len(ANGLES), MAX_RANGE))
    assert len(kept) == 1 and abs(kept[0, 1] + 1.0) < 1.5 * STEP * np.sqrt(2.0)


def test_the_planner_keeps_a_jamb_it_no_longer_sees() -> None:
    """A jamb end (the wall (0.5, -3)-(0.5, -0.5)) seen from the origin, then from (0.5, 0),
    on the wall's line, where no ray returns from the wall: with `wall_end_memory` its circle
    is among the obstacles, without it the jamb is gone once `memory` runs out."""
    layout = standalone_layout()
    angles = np.asarray(layout.ray_angles)
    wall = ((0.5, -3.0), (0.5, -0.5))

    def lidar(pos):
        d = np.column_stack((np.cos(angles), np.sin(angles)))
        r = ray_segment(np.asarray(pos, float), d, np.asarray(wall[0]), np.asarray(wall[1]))
        return np.minimum(r, RANGE)

    for cfg, expect in ((PlannerConfig().replace(perception={"wall_end_memory": 5.0}), True),
                        (PlannerConfig().replace(perception={"wall_end_memory": 0.0}), False)):
        obstacles = QPPlanner("robot_0", layout, cfg).obstacles
        obstacles(decode(make_obs(layout, time=0.0, pos=(0.0, 0.0), lidar=lidar((0.0, 0.0))),
                         layout))
        on_line = lidar((0.5, 0.0))
        assert np.all(on_line == RANGE)  # edge-on: nothing returns
        circles = obstacles(decode(make_obs(layout, time=1.0, pos=(0.5, 0.0), lidar=on_line),
                                   layout))[1]
        near = np.hypot(circles[:, 0] - 0.5, circles[:, 1] + 0.5) < 0.15  # the last return
        near &= circles[:, 2] < 0.05  # a point, not a cover circle
        assert bool(np.any(near)) is expect


def test_an_end_shown_again_is_remembered_from_then() -> None:
    """A scan that shows an end refreshes it: 2 s of memory count from the last scan that
    showed it, not from when it was first seen."""
    memory = new_memory(2.0)
    wall = scan((0.0, 0.0, 0.0), segments=[WALL])
    memory_step(memory, 0.0, wall)
    assert len(memory_step(memory, 1.0, hidden_ahead())) == 2
    assert len(memory_step(memory, 1.5, wall)) == 0  # shown
    np.testing.assert_allclose(memory.seen, 1.5)
    assert len(memory_step(memory, 3.0, hidden_ahead())) == 2  # 1.5 s since shown
    assert len(memory_step(memory, 3.6, hidden_ahead())) == 0


def test_the_outline_of_a_peer_is_no_wall_end() -> None:
    """The ends of a cluster on a heard peer's disc are not remembered."""
    memory = new_memory(10.0)
    memory_step(memory, 0.0, scan((0.0, 0.0, 0.0), segments=[WALL]),
                peers=np.array([[1.1, 0.9]]), peer_radii=np.array([0.2]))
    assert len(memory) == 1 and memory.ends.point[0, 1] < 0


def test_at_most_max_ends_the_nearest_kept() -> None:
    """Five short walls at 1 to 5 m in five directions, two ends each; a memory of 4 keeps the
    four ends of the two nearest walls."""
    walls = []
    for k, d in enumerate((3.0, 1.0, 5.0, 2.0, 4.0)):
        c, u = d * np.array([np.cos(1.2 * k), np.sin(1.2 * k)]), np.array(
            [-np.sin(1.2 * k), np.cos(1.2 * k)])
        walls.append((c - 0.2 * d * u, c + 0.2 * d * u))
    memory = WallEndMemory(10.0, ANGLES, MAX_RANGE, max_ends=4)
    memory_step(memory, 0.0, scan((0.0, 0.0, 0.0), segments=walls))
    assert len(memory) == 4
    np.testing.assert_allclose(np.sort(np.hypot(*memory.ends.point.T)),
                               np.sqrt(1.0 + 0.2**2) * np.array([1.0, 1.0, 2.0, 2.0]),
                               atol=0.1)


def test_a_lidar_in_another_ray_order_gives_the_same_ends() -> None:
    """The memory sorts a lidar whose rays are not in ascending angle once, at construction."""
    shuffle = np.random.default_rng(1).permutation(len(ANGLES))
    got = []
    for order in (np.arange(len(ANGLES)), shuffle):
        angles = ANGLES[order]
        memory = WallEndMemory(10.0, angles, MAX_RANGE)
        for t, ranges in ((0.0, scan((0.0, 0.0, 0.0), segments=[WALL])), (1.0, hidden_ahead())):
            ranges = ranges[order]
            clusters = cluster_scan(ranges, angles, MAX_RANGE, np.zeros(2), 0.0)
            out = memory(t, np.zeros(2), clusters, fit_circles(clusters, 0.3), ranges, 0.0,
                         np.zeros((0, 3)), np.zeros((0, 2)), np.zeros(0))
        got.append(out[np.lexsort(out.T)])
    assert len(got[0]) == 2
    np.testing.assert_allclose(got[1], got[0])


def test_a_post_beside_a_still_peer_is_an_obstacle_and_the_peer_is_not() -> None:
    """Known answer: a post (r 0.06 m) stands 0.03 m beyond a still peer's disc, as a wall end
    beside a robot of a jam. Every return of the post lies within 0.15 m of the peer's disc, the
    outline test's old margin, which dropped the post with the peer (a robot touched such an
    end in the sparse maze). Now a still peer's outline is its disc + `PEER_MARGIN`: the post
    is kept (its returns covered by a circle), and no circle stands on the peer alone."""
    layout = standalone_layout()
    peer, peer_r = np.array([1.0, 0.0]), 0.33
    post, post_r = np.array([1.0, peer_r + 0.03 + 0.06]), 0.06
    angles = np.asarray(layout.ray_angles)
    d = np.column_stack((np.cos(angles), np.sin(angles)))
    o = np.zeros(2)
    ranges = np.minimum(ray_circle(o, d, peer, peer_r), ray_circle(o, d, post, post_r))
    ranges = np.minimum(ranges, RANGE)
    ego = decode(make_obs(layout, lidar=ranges, peers=[(*peer, 0.0, 0.0)]), layout)
    pc, pr = peer_discs(ego)
    np.testing.assert_allclose(pc, [peer, peer])  # still: heard = at the scan's time
    np.testing.assert_allclose(pr, [peer_r, peer_r])
    on_post = np.isclose(np.hypot(*(o + ranges[:, None] * d - post).T), post_r)
    assert on_post.sum() >= 1
    hits = ranges[on_post][:, None] * d[on_post]
    assert np.all(np.hypot(*(hits - peer).T) - peer_r < 0.15)  # the old margin's catch
    circles, _, _ = scan_circles_and_fits(ranges, angles, RANGE, o, 0.0, peer_positions=pc,
                                          peer_radii=pr, peer_margin=0.15)
    assert not len(circles)  # the old test: post and peer both gone
    _, found = LidarObstacles(PlannerConfig().perception, angles, RANGE)(ego)
    # (circle, return): every return of the post in a circle, no circle on the peer alone
    inside = (np.hypot(*(found[:, None, :2] - hits[None, :, :]).T).T
              <= found[:, 2][:, None] + 1e-9)
    assert inside.any(axis=0).all() and inside.any(axis=1).all()
    # a peer moving at 1 m/s, heard 0.1 s ago: its disc also where it is at the scan's time,
    # grown by its speed times the lag
    moving = make_obs(layout, lidar=ranges, peers=[(*peer, 1.0, 0.0)])
    rows = layout.unpack(moving)
    rows["peers"][0, PEER_COLS["age"]] = 0.1
    pc, pr = peer_discs(decode(layout.pack(rows), layout))
    np.testing.assert_allclose(pc, [peer, peer + [0.1, 0.0]])
    np.testing.assert_allclose(pr, peer_r + PEER_LAG * 1.0)
