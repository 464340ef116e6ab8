"""Stage 2: the lidar scan as obstacle circles (section IV, eq. 1), placed from the scan's pose,
and the peers no longer heard, followed in it, as peers (`planner.lost_peers`).

A scan older than this cycle (the lidar slower than the planner, which the paper names as a cause
of collisions) was taken from where the robot was `lidar_age` ago: the ranges are placed from
that pose, extrapolated back with the robot's current velocity and yaw rate.

Obstacles are rows (x, y, r) of circles, or, with `piece_shape='capsule'`, rows (x, y, r, ax, ay,
bx, by, t): the circle and the capsule (the segment a b grown by t) of the same returns. Every
stage reads the circle from the first three columns; the regions' faces support the capsule.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from planner.config import PerceptionConfig
from planner.kernels import CAPSULE_COLUMNS, piece_capsules, unseen
from planner.lost_peers import make_lost_peers
from planner.observation import EgoObservation
from planner.perception import CircleFits, Circles, ScanClusters, scan_circles_and_fits
from planner.wall_ends import PEER_LAG, PEER_MARGIN, WallEndMemory

_NO_POINTS = np.zeros((0, 2))


def scan_pose(ego: EgoObservation) -> tuple[np.ndarray, float]:
    """Where the robot was when its scan was taken: extrapolated back over `lidar_age` with
    the current velocity and yaw rate (the current pose for a fresh scan)."""
    age = ego.lidar_age
    if age > 0.0:
        return ego.position - ego.velocity * age, ego.heading - ego.omega * age
    return ego.position, ego.heading


def peer_discs(ego: EgoObservation) -> tuple[np.ndarray, np.ndarray]:
    """The heard peers' discs whose returns are theirs, not obstacles: centres (2P, 2) where
    each was heard and brought to the scan's time (a moving peer's outline lies ahead of its
    last message), radii (2P,) grown by its speed times `PEER_LAG`; the returns within
    `PEER_MARGIN` of one are dropped (`perception.drop_peers`, the wall ends)."""
    peers = ego.peers
    have = peers.present
    v = peers.velocities[have]
    lead = (peers.ages[have] - ego.lidar_age)[:, None] * v
    grown = peers.radii[have] + PEER_LAG * np.hypot(v[:, 0], v[:, 1])
    return (np.vstack((peers.positions[have], peers.positions[have] + lead)),
            np.concatenate((grown, grown)))


def circle_rows(circles: Circles, clusters: ScanClusters, fits: CircleFits) -> np.ndarray:
    """(M, 3) rows x, y, r."""
    return np.column_stack((circles.center, circles.radius))


def capsule_rows(circles: Circles, clusters: ScanClusters, fits: CircleFits) -> np.ndarray:
    """(M, 8) rows x, y, r, ax, ay, bx, by, t: each piece's circle and capsule (a fitted
    circle's capsule is the circle)."""
    out = np.empty((len(circles), 5))
    if len(circles):
        piece_capsules(clusters.points, clusters.ranges, circles.start, circles.stop,
                       fits.fitted[circles.cluster], circles.center, circles.radius,
                       float(clusters.ray_step), out)
    return np.column_stack((circles.center, circles.radius, out))


def as_capsules(discs: np.ndarray) -> np.ndarray:
    """(E, 3) circles as (E, 8) rows whose capsule is the circle (a = b = the centre)."""
    return np.column_stack((discs, discs[:, :2], discs[:, :2], discs[:, 2]))


def _as_circles(discs: np.ndarray) -> np.ndarray:
    return discs


def nearest(circles: np.ndarray, position: np.ndarray, k: int) -> np.ndarray:
    """Indices of the `k` circles (M, 3) with the smallest gap between `position` and their
    boundary, nearest first (ties keep their order)."""
    gap = np.hypot(circles[:, 0] - position[0], circles[:, 1] - position[1]) - circles[:, 2]
    return np.argsort(gap, kind="stable")[:k]


class CircleMemory:
    """Circles the scan no longer shows, kept for `memory` s (`PerceptionConfig`).

    A remembered circle is seen again, and dropped, when a current circle covers it or a
    current return lies in it: the scan sees that place now, split into other pieces. A wall
    whose rays drop out at random (`LidarConfig.dropout`) is cut differently every scan, and
    keeping each scan's pieces crowded the nearest `max_circles` with copies of one wall, whose
    summed obstacle cost held a robot 0.3 m from a goal beside it (measured)."""

    def __init__(self, config: PerceptionConfig) -> None:
        self.cfg = config
        self.columns = CAPSULE_COLUMNS if config.piece_shape == "capsule" else 3
        self.reset()

    def reset(self) -> None:
        # the last cycle's obstacle rows and when each was last seen
        self._kept = np.zeros((0, self.columns))
        self._kept_time = np.zeros(0)

    def __call__(self, ego: EgoObservation, circles: np.ndarray,
                 returns: np.ndarray = _NO_POINTS) -> np.ndarray:
        """The scan's circles and the last cycle's circles seen within `memory` s that no
        current circle covers, no current return (`returns` (P, 2), world frame) lies in and
        no heard peer stands on, the nearest `max_circles` (only keeping near ones saved 30 us
        a cycle but let robots touch door jambs)."""
        cfg, peers = self.cfg, ego.peers
        now = ego.time - ego.lidar_age  # when this scan was taken
        old, seen = self._kept, self._kept_time
        keep = now - seen <= cfg.memory + 1e-9
        if keep.any():
            present = peers.present
            unseen(old, circles, returns, peers.positions[present], peers.radii[present], keep)
        if keep.any():
            merged = np.vstack((circles, old[keep]))
            times = np.concatenate((np.full(len(circles), now), seen[keep]))
            order = nearest(merged, ego.position, cfg.max_circles)
            merged, times = merged[order], times[order]
        else:
            merged, times = circles, np.full(len(circles), now)
        self._kept, self._kept_time = merged, times
        return merged


class NoMemory:
    """The scan's circles alone (`memory = 0`)."""

    def __call__(self, ego: EgoObservation, circles: np.ndarray,
                 returns: np.ndarray = _NO_POINTS) -> np.ndarray:
        return circles

    def reset(self) -> None:
        pass


class WallEndCircles:
    """The remembered wall ends the scan no longer shows (`planner.wall_ends`), added to the
    obstacle circles, the nearest `max_circles` kept."""

    def __init__(self, config: PerceptionConfig, ray_angles: np.ndarray,
                 lidar_range: float) -> None:
        self.max_circles = config.max_circles
        self.rows = as_capsules if config.piece_shape == "capsule" else _as_circles
        self.memory = WallEndMemory(config.wall_end_memory, ray_angles, lidar_range,
                                    config.max_wall_ends)

    def reset(self) -> None:
        self.memory.reset()

    def __call__(self, ego: EgoObservation, circles: np.ndarray, found: np.ndarray,
                 clusters: ScanClusters, fits: CircleFits, scan_heading: float,
                 discs: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        """`circles` (M, 3) and the remembered ends; `found`: this scan's own circles;
        `discs`: `peer_discs` of `ego` (its heard and lost peers)."""
        pc, pr = discs
        ends = self.memory(ego.time - ego.lidar_age, ego.position, clusters, fits, ego.lidar,
                           scan_heading, found[:, :3], pc, pr)
        if not len(ends):
            return circles
        merged = np.vstack((circles, self.rows(ends)))
        return merged[nearest(merged, ego.position, self.max_circles)]


class NoWallEnds:
    """No wall-end memory (`wall_end_memory = 0`): the circles as they are."""

    def __call__(self, ego: EgoObservation, circles: np.ndarray, *args: object) -> np.ndarray:
        return circles

    def reset(self) -> None:
        pass


class LidarObstacles:
    """Lidar -> obstacle circles (M, 3) of (x, y, r), heard peers removed, and the peers no
    longer heard added back to the ego's peers (`planner.lost_peers`)."""

    def __init__(self, config: PerceptionConfig, ray_angles: Sequence[float],
                 lidar_range: float) -> None:
        self.cfg = config
        self.ray_angles = np.asarray(ray_angles)
        self.lidar_range = float(lidar_range)
        # components, not bound methods kept on self: those would be reference cycles
        self.memory: CircleMemory | NoMemory = (CircleMemory(config) if config.memory > 0.0
                                                else NoMemory())
        self.lost_peers = make_lost_peers(config)
        self.rows = capsule_rows if config.piece_shape == "capsule" else circle_rows
        self.wall_ends: WallEndCircles | NoWallEnds = (
            WallEndCircles(config, self.ray_angles, self.lidar_range)
            if config.wall_end_memory > 0.0 else NoWallEnds())

    def reset(self) -> None:
        self.memory.reset()
        self.lost_peers.reset()
        self.wall_ends.reset()

    def __call__(self, ego: EgoObservation) -> tuple[EgoObservation, np.ndarray]:
        """`ego` with its lost peers among its peers, and the obstacle circles."""
        cfg = self.cfg
        scan_p, scan_heading = scan_pose(ego)
        heard = peer_discs(ego)
        circles, clusters, fits = scan_circles_and_fits(
            ego.lidar, self.ray_angles, self.lidar_range, scan_p, scan_heading,
            split_jump=cfg.split_jump, max_cluster_length=cfg.max_cluster_length,
            peer_positions=heard[0], peer_radii=heard[1], max_circles=cfg.max_circles,
            peer_margin=PEER_MARGIN, bridge=cfg.bridge_rays, split_corners=cfg.split_corners,
        )
        followed, circles = self.lost_peers(ego, circles, clusters, ego.time - ego.lidar_age)
        # the wall ends test the lost peers the lidar follows too (when it added some)
        discs = heard if followed is ego else peer_discs(followed)
        found = self.rows(circles, clusters, fits)
        kept = self.memory(followed, found, clusters.points)
        return followed, self.wall_ends(followed, kept, found, clusters, fits, scan_heading,
                                        discs)
