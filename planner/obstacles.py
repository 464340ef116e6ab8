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

    def __call__(self, ego: EgoObservation) -> np.ndarray:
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
