"""Stage 2: the lidar scan as obstacle circles (section IV, eq. 1), placed from the scan's pose.

A scan older than this cycle (the lidar slower than the planner, which the paper names as a cause
of collisions) was taken from where the robot was `lidar_age` ago: the ranges are placed from
that pose, extrapolated back with the robot's current velocity and yaw rate.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from planner.config import PerceptionConfig
from planner.observation import EgoObservation
from planner.perception import scan_to_circles


class LidarObstacles:
    """Lidar -> obstacle circles (M, 3) of (x, y, r), heard peers removed."""

    def __init__(self, config: PerceptionConfig, ray_angles: Sequence[float],
                 lidar_range: float) -> None:
        self.cfg = config
        self.ray_angles = np.asarray(ray_angles)
        self.lidar_range = float(lidar_range)
        self.reset()

    def reset(self) -> None:
        self._seen: list[tuple[float, np.ndarray]] = []  # (scan time, circles) remembered

    def __call__(self, ego: EgoObservation) -> np.ndarray:
        circles = self._scan(ego)
        if self.cfg.memory <= 0.0:
            return circles
        return self._remember(ego, circles)

    def _remember(self, ego: EgoObservation, circles: np.ndarray) -> np.ndarray:
        """The scan's circles and those of earlier scans within `memory` s that no current
        circle covers and no heard peer sits on, the nearest `max_circles` of them."""
        cfg, peers = self.cfg, ego.peers
        scan_time = ego.time - ego.lidar_age
        self._seen = [(t, c) for t, c in self._seen
                      if scan_time - t <= cfg.memory + 1e-9 and t != scan_time]
        old = np.vstack([c for _, c in self._seen] + [np.zeros((0, 3))])
        self._seen.append((scan_time, circles))
        if not len(old):
            return circles
        if len(circles):  # covered by a current circle: the same piece seen again
            d = np.hypot(*(old[:, None, :2] - circles[None, :, :2]).transpose(2, 0, 1))
            old = old[~np.any(d + old[:, None, 2] <= circles[None, :, 2] + 0.1, axis=1)]
        pc, pr = peers.positions[peers.present], peers.radii[peers.present]
        if len(pc) and len(old):  # a peer has moved through where it was seen
            d = np.hypot(*(old[:, None, :2] - pc[None]).transpose(2, 0, 1))
            old = old[~np.any(d < pr[None] + old[:, None, 2] + 0.3, axis=1)]
        merged = np.vstack((circles, old))
        gap = np.hypot(*(merged[:, :2] - ego.position).T) - merged[:, 2]
        return merged[np.argsort(gap, kind="stable")[: cfg.max_circles]]

    def _scan(self, ego: EgoObservation) -> np.ndarray:
        cfg, peers = self.cfg, ego.peers
        scan_p, scan_heading = ego.position, ego.heading
        age = ego.lidar_age
        if age > 0.0:
            scan_p = ego.position - ego.velocity * age
            scan_heading = ego.heading - ego.omega * age
        centers, radii = scan_to_circles(
            ego.lidar, self.ray_angles, self.lidar_range, scan_p, scan_heading,
            split_jump=cfg.split_jump, max_cluster_length=cfg.max_cluster_length,
            peer_positions=peers.positions[peers.present], peer_radii=peers.radii[peers.present],
            max_circles=cfg.max_circles,
        )
        return np.column_stack((centers, radii)) if len(radii) else np.zeros((0, 3))
