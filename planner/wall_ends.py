"""Wall ends: where the scan shows an object end, remembered as a small circle until a ray
shows the place free (ours, `PerceptionConfig.wall_end_memory`).

A wall seen edge-on returns no ray near its end: from inside a door the jamb falls between the
rays, and a robot moving along a wall loses its end as it comes beside it. The cover circles of
the last `memory` s let those go, and every contact the best preset still had on the benchmark
sweep (two door jambs, one maze wall) was a robot creeping into such a wall end. Longer memories
of every cover circle crowded doors and cost success (docs/decisions.md).

So a cluster's end beside a range jump (the next ray outside the cluster a no-return or
farther, its return not on the line of the cluster's surface: an occluding edge) is kept as a
point: a circle of half the ray spacing at its range, with the stub of the cluster's points
behind it (the direction and up to `STUB` m of the seen surface; none when the stub runs within
`PEER_MARGIN` of a heard peer's disc: a cluster can go on from a grazing jamb return onto a
peer's outline, and the peer leaving would clear the stub and lose the jamb). It is replaced
by a new end that overlaps it, dropped when a peer's disc overlaps it, when a ray passes
through its stub (the surface is not there: something that moved), or when no scan has shown
it for `wall_end_memory` s. A scan shows it when one of its circles covers it or one of its returns
lies in it; only the ends the current scan does not show are added to the obstacle circles.
(Dropping the ends a scan shows lost a jamb: its one grazing return there was a cluster of a
single point, which has no end of its own.) Round clusters (fitted circles) have no ends: a
round object is never seen edge-on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner import kernels
from planner.perception import CircleFits, ScanClusters, _is_full_circle

__all__ = ["PEER_LAG", "PEER_MARGIN", "STUB", "WallEndMemory", "WallEnds", "occluding_ends",
           "sweep_order"]

STUB = 0.3
"""How much of the seen surface behind an end is kept (m): a ray through it frees the end."""
PEER_MARGIN = 0.05
"""An end or a return this near a peer's disc is the peer's outline (`obstacles.peer_discs`
grows each disc by the peer's speed times `PEER_LAG` as well). It was 0.15 m: a wall end 0.15 m
beyond a still peer's disc (robots jammed at a maze corner) was dropped as the peer's, and a
robot beside it touched the end (docs/decisions.md)."""
PEER_LAG = 0.1
"""Seconds of a peer's speed by which its disc grows for the outline test: its returns lie
where it was at the scan, which its message and the scan's ages place only approximately."""
_START = 0.01  # the stub starts this far beyond the end's circle: a ray just past frees nothing
_TOL = 0.05  # a ray that ends within this of the stub may have hit it (m)


@dataclass(frozen=True)
class WallEnds:
    """Object ends ``(E,)``: the end point and its radius (half the ray spacing there), the
    unit direction into the seen surface and the length of the stub kept along it."""

    point: np.ndarray  # (E, 2)
    direction: np.ndarray  # (E, 2)
    length: np.ndarray  # (E,)
    radius: np.ndarray  # (E,)

    def __len__(self) -> int:
        return int(self.radius.shape[0])


def sweep_order(angles: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:
    """How to take a scan's rays in ascending angle: (the order, each given ray's position in
    it), or (None, None) when they already are (as a lidar sweeps)."""
    if angles.size < 2 or (angles[1:] > angles[:-1]).all():
        return None, None
    order = np.argsort(angles, kind="stable")
    pos = np.empty(order.size, dtype=np.int64)
    pos[order] = np.arange(order.size)
    return order, pos


def occluding_ends(clusters: ScanClusters, fits: CircleFits, ranges: np.ndarray,
                   angles: np.ndarray, max_range: float, heading: float,
                   stub: float = STUB) -> WallEnds:
    """The ends of the scan's clusters beside a range jump: the ray beside the end, outside
    the cluster, is a no-return or longer. Clusters of one point and fitted (round) clusters
    have none, nor has an end whose neighbouring return lies on the line of the cluster's
    surface (a wall seen at a grazing angle, its returns farther apart than `split_jump`).
    ``ranges``, ``angles``, ``heading``: the whole scan and the sensor's heading, as given to
    `cluster_scan`.

    Each end is a circle of half the ray spacing at the cluster's last return, its stub up to
    `stub` m of the seen surface behind it. The object may end up to a spacing farther on;
    circles that reached there (centred between the last return and where the ray beside it
    crosses the surface's line) crowded doors: doorway 6, seeds 0-9, 58 % against 82 %."""
    ranges = np.asarray(ranges, dtype=np.float64).reshape(-1)
    angles = np.asarray(angles, dtype=np.float64).reshape(-1)
    order, pos = sweep_order(angles)
    if order is None:
        pos = clusters.rays
    else:
        ranges, angles, pos = ranges[order], angles[order], pos[clusters.rays]
    hit, ends = np.empty(ranges.size, dtype=bool), np.empty((ranges.size, 2))
    kernels.ray_ends(ranges, angles, float(heading), clusters.origin, float(max_range), hit,
                     ends)
    K = clusters.n_clusters
    point, direction = np.empty((2 * K, 2)), np.empty((2 * K, 2))
    length, radius = np.empty(2 * K), np.empty(2 * K)
    m = kernels.occluding_ends(clusters.points, clusters.ranges, pos, clusters.first,
                               clusters.stop, fits.fitted, hit, ranges, ends,
                               float(clusters.ray_step), _is_full_circle(angles), float(stub),
                               point, direction, length, radius)
    return WallEnds(point[:m], direction[:m], length[:m], radius[:m])


class WallEndMemory:
    """The wall ends of the scans of the last `memory` s that nothing has shown gone (see the
    module docstring), at most `max_ends`, nearest the robot first, for a lidar with rays at
    `ray_angles` (relative to the heading) reaching `lidar_range`. One compiled step a scan."""

    def __init__(self, memory: float, ray_angles: np.ndarray, lidar_range: float,
                 max_ends: int = 16) -> None:
        self.memory = float(memory)
        self.max_ends = int(max_ends)
        angles = np.asarray(ray_angles, dtype=np.float64).reshape(-1)
        self.lidar_range = float(lidar_range)
        # the step takes the rays in ascending angle: the lidar's sweep, else sorted once here
        self._order, self._pos = sweep_order(angles)
        self._angles = angles if self._order is None else angles[self._order]
        self._full = _is_full_circle(self._angles)
        self.reset()

    def reset(self) -> None:
        self._state = np.zeros((0, 7))  # x, y, ux, uy, length, radius, last seen

    @property
    def ends(self) -> WallEnds:
        """The ends remembered now (this scan's first)."""
        st = self._state
        return WallEnds(st[:, 0:2], st[:, 2:4], st[:, 4], st[:, 5])

    @property
    def seen(self) -> np.ndarray:
        """When each remembered end was last shown by a scan (s)."""
        return self._state[:, 6]

    def __len__(self) -> int:
        return int(self._state.shape[0])

    def __call__(self, now: float, position: np.ndarray, clusters: ScanClusters,
                 fits: CircleFits, lidar: np.ndarray, heading: float, circles: np.ndarray,
                 peer_positions: np.ndarray, peer_radii: np.ndarray) -> np.ndarray:
        """Update with one scan (taken at `now` with the sensor's `heading`; `lidar` its
        ranges as given, `clusters` / `fits` its clusters, `circles` (M, 3) its obstacle
        circles) and the peers' discs; return the remembered ends it does not show, as
        circles (E, 3) of (x, y, r). `position`: the robot's, for the nearest-first cut."""
        lidar = np.asarray(lidar, dtype=np.float64).reshape(-1)
        if self._order is None:
            pos = clusters.rays
        else:
            lidar, pos = lidar[self._order], self._pos[clusters.rays]
        out, circles_out = np.empty((self.max_ends, 7)), np.empty((self.max_ends, 3))
        n, k = kernels.wall_end_step(
            self._state, clusters.points, clusters.ranges, pos, clusters.first,
            clusters.stop, fits.fitted, lidar, self._angles, float(heading), clusters.origin,
            self.lidar_range, float(clusters.ray_step), self._full, STUB,
            np.asarray(peer_positions, dtype=np.float64).reshape(-1, 2),
            np.asarray(peer_radii, dtype=np.float64).reshape(-1), PEER_MARGIN,
            np.asarray(circles, dtype=np.float64).reshape(-1, 3), float(now), self.memory,
            np.asarray(position, dtype=np.float64)[:2], _START, _TOL, out, circles_out)
        self._state = out[:n]
        return circles_out[:k]
