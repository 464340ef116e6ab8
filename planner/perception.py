"""Lidar scan -> obstacle circles (paper section IV, eq. 1).

`scan_circles` (and `scan_to_circles`, its centres and radii) is the composition of five
stages, each a public function with a small frozen result; their loops are compiled
(`planner.kernels`):

1. `cluster_scan`. Points by eq. 1: ``x = x_ego + l cos(theta), y = y_ego + l sin(theta)``
   with ``theta`` the world angle of the ray (heading + ray angle). A range ``>= 0.999
   max_range`` (or NaN/inf, or negative) is a no-return. Clusters are runs of consecutive
   returns between no-returns (the paper). Beyond the paper, a run is also split where
   consecutive points are more than ``split_jump`` apart (an object in front of another), and
   with a 360 degree field of view the run crossing the last/first ray is one cluster
   (wrap-around).
2. `fit_circles`. An algebraic least-squares circle fit per cluster (Kasa/Bullock, centred
   coordinates). It is kept when it looks like a round object seen from outside: at least
   ``min_fit_points`` points, rms residual ``<= fit_tol``, radius ``<= max_fit_radius`` and
   ``<=`` the distance between the cluster's end points (no giant circle for a slightly bent
   wall), and its centre behind the points as seen from the sensor. A fit recovers the centre
   and radius of a round obstacle from the visible arc alone, where the centroid or the
   smallest enclosing circle of the arc sit in front of the true centre (by
   ``rho cos(half visible angle)``) and under-estimate the radius.
3. `cover_clusters`. A fitted cluster is its fitted circle. Any other cluster (walls, corners,
   irregular things) is cut into ``ceil(length / max_cluster_length)`` pieces of equal arc
   length, so a wall becomes a row of small circles instead of one drastic radius (the paper's
   stated weakness). A piece's circle is centred at the midpoint of its end points pushed
   behind the piece by half its chord, radius = its farthest point (plus half the ray spacing
   at that range, so the gaps between rays and pieces are covered).
   ``max_cluster_length = 0`` keeps one circle per cluster (the paper).
   Every circle covers all the points it was made from.
4. `drop_peers`. A circle all of whose points lie within ``peer_margin`` of a known peer's disc
   is dropped: peers are handled by hyperplanes (section V-C). The planner passes the discs
   of `obstacles.peer_discs` and `wall_ends.PEER_MARGIN` (0.05 m): a wider margin took a wall
   end beside a still peer for the peer's outline.
5. `keep_nearest`. The ``max_circles`` circles nearest to the sensor (by gap to their
   boundary), nearest first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner import kernels

__all__ = [
    "CircleFits",
    "Circles",
    "ScanClusters",
    "cluster_scan",
    "cover_clusters",
    "drop_peers",
    "fit_circles",
    "is_return",
    "keep_nearest",
    "scan_circles",
    "scan_circles_and_fits",
    "scan_points",
    "scan_to_circles",
]


def scan_points(
    ranges: np.ndarray, angles: np.ndarray, position: np.ndarray, heading: float
) -> np.ndarray:
    """Eq. 1: world-frame end points ``(R, 2)`` of every ray (no-returns included)."""
    ranges = np.asarray(ranges, dtype=np.float64)
    th = heading + np.asarray(angles, dtype=np.float64)
    out = np.empty((ranges.shape[0], 2))
    np.multiply(ranges, np.cos(th), out=out[:, 0])
    np.multiply(ranges, np.sin(th), out=out[:, 1])
    out += np.asarray(position, dtype=np.float64)[:2]
    return out


def is_return(ranges: np.ndarray, max_range: float) -> np.ndarray:
    """Which rays hit something: a range ``>= 0.999 max_range`` (or NaN/inf, or negative) is
    a no-return."""
    with np.errstate(invalid="ignore"):
        return np.isfinite(ranges) & (ranges >= 0.0) & (ranges < 0.999 * float(max_range))


def _mean_step(angles: np.ndarray) -> float:
    n = angles.shape[0]
    return float(angles[-1] - angles[0]) / (n - 1) if n > 1 else 0.0


def _is_full_circle(angles: np.ndarray) -> bool:
    """Whether the rays cover 360 degrees (the last ray is a neighbour of the first)."""
    if angles.shape[0] < 3:
        return False
    return float(angles[-1] - angles[0]) + 1.5 * _mean_step(angles) >= 2.0 * math.pi


def _scan_arrays(ranges: np.ndarray, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ranges = np.asarray(ranges, dtype=np.float64).reshape(-1)
    angles = np.asarray(angles, dtype=np.float64).reshape(-1)
    if ranges.shape != angles.shape:
        raise ValueError(f"ranges {ranges.shape} and angles {angles.shape} differ")
    return ranges, angles


@dataclass(frozen=True)
class ScanClusters:
    """Stage 1: the returns of one scan, point by point in cluster order (``N`` points, ``K``
    clusters; each cluster's points are contiguous, in sweep order).

    ``rays`` indexes the scan as it was given (before any sorting by angle); ``cont[i]`` says
    whether point ``i + 1`` continues point ``i``'s cluster; ``first`` / ``stop`` delimit each
    cluster's points; ``ray_step`` is the mean angle between neighbouring rays.
    """

    points: np.ndarray  # (N, 2) world-frame end points
    ranges: np.ndarray  # (N,)
    rays: np.ndarray  # (N,) int
    cont: np.ndarray  # (N - 1,) bool
    starts: np.ndarray  # (N,) bool, True at each cluster's first point
    label: np.ndarray  # (N,) int, cluster of each point
    first: np.ndarray  # (K,) int
    stop: np.ndarray  # (K,) int, one past each cluster's last point
    origin: np.ndarray  # (2,) sensor position
    ray_step: float
    n_rays: int

    @property
    def n_clusters(self) -> int:
        """Number of clusters ``K``."""
        return int(self.first.shape[0])

    @property
    def counts(self) -> np.ndarray:
        """Points per cluster ``(K,)``."""
        return self.stop - self.first

    def ray_labels(self) -> np.ndarray:
        """Cluster of each ray of the scan as given ``(n_rays,)``, -1 for no-returns."""
        labels = np.full(self.n_rays, -1, dtype=np.int64)
        labels[self.rays] = self.label
        return labels


def cluster_scan(
    ranges: np.ndarray,
    angles: np.ndarray,
    max_range: float,
    position: np.ndarray,
    heading: float,
    split_jump: float = 0.3,
    wrap: bool | None = None,
    bridge: int = 0,
) -> ScanClusters:
    """Stage 1: the scan's returns grouped into clusters.

    Rays are taken in ascending angle (sorted when given otherwise). A cluster is a run of
    neighbouring returns, split where consecutive points are more than ``split_jump`` apart
    (``inf``: the paper's runs between no-returns). ``bridge``: a run goes on across at most
    that many no-returns when the returns on both sides are within ``split_jump`` (a ray
    dropped from a wall: no opening is that narrow). ``wrap``: whether the first and last rays
    are neighbours; None detects a 360 degree scan. Clusters are numbered in sweep order,
    except that a run wrapping through the last and the first ray is cluster 0.
    """
    ranges, angles = _scan_arrays(ranges, angles)
    position = np.asarray(position, dtype=np.float64)[:2]
    rays = np.arange(ranges.size)
    if ranges.size > 1 and not (angles[1:] > angles[:-1]).all():
        rays = np.argsort(angles, kind="stable")
        ranges, angles = ranges[rays], angles[rays]
    hit = is_return(ranges, max_range)
    points = scan_points(ranges, angles, position, heading)
    full = _is_full_circle(angles) if wrap is None else bool(wrap)
    R = ranges.size
    idx, cont, starts, label, first, stop = (np.empty(R, dtype=np.int64), np.empty(R, dtype=bool),
                                             np.empty(R, dtype=bool),
                                             *(np.empty(R, dtype=np.int64) for _ in range(3)))
    n, k = kernels.cluster_runs(hit, points, full, float(split_jump), int(bridge), idx, cont,
                                starts, label, first, stop)
    idx = idx[:n]
    return ScanClusters(
        points=points[idx], ranges=ranges[idx], rays=rays[idx], cont=cont[:max(n - 1, 0)],
        starts=starts[:n], label=label[:n], first=first[:k], stop=stop[:k], origin=position,
        ray_step=_mean_step(angles), n_rays=int(ranges.size),
    )


@dataclass(frozen=True)
class CircleFits:
    """Stage 2: the least-squares circle of each cluster ``(K,)`` and whether it is kept."""

    center: np.ndarray  # (K, 2)
    radius: np.ndarray  # (K,)
    fitted: np.ndarray  # (K,) bool: the cluster looks like a round object, use this circle


def fit_circles(
    clusters: ScanClusters,
    max_fit_radius: float = np.inf,
    fit_tol: float = 0.02,
    min_fit_points: int = 5,
) -> CircleFits:
    """Stage 2: Bullock's centred Kasa circle fit of every cluster.

    A fit is kept (``fitted``) for a round object seen from outside: ``>= min_fit_points``
    points (at least 3), rms residual ``<= fit_tol``, radius ``<= max_fit_radius`` and ``<=``
    the distance between the cluster's end points, centre farther from the sensor than the
    points' mean.
    """
    K = clusters.n_clusters
    if K == 0:
        return CircleFits(np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=bool))
    center, radius, fitted = np.empty((K, 2)), np.empty(K), np.empty(K, dtype=bool)
    kernels.fit_circles(clusters.points, clusters.first, clusters.stop, clusters.origin,
                        float(max_fit_radius), float(fit_tol), int(min_fit_points), center,
                        radius, fitted)
    return CircleFits(center=center, radius=radius, fitted=fitted)


@dataclass(frozen=True)
class Circles:
    """Obstacle circles ``(M,)`` and the points each was made from: points
    ``start[i]:stop[i]`` of the `ScanClusters` they came from, which lie in cluster
    ``cluster[i]``."""

    center: np.ndarray  # (M, 2)
    radius: np.ndarray  # (M,)
    start: np.ndarray  # (M,) int
    stop: np.ndarray  # (M,) int
    cluster: np.ndarray  # (M,) int

    def __len__(self) -> int:
        return int(self.radius.shape[0])

    def take(self, index: np.ndarray) -> Circles:
        """The circles selected by ``index`` (a boolean mask or indices, in that order)."""
        return Circles(self.center[index], self.radius[index], self.start[index],
                       self.stop[index], self.cluster[index])


def cover_clusters(
    clusters: ScanClusters, fits: CircleFits, max_cluster_length: float = 1.0,
    split_corners: float = 0.0,
) -> Circles:
    """Stage 3: circles covering every cluster, in cluster order.

    A fitted cluster is its fitted circle (grown to cover its points). Any other cluster is cut
    into pieces of equal arc length no longer than ``max_cluster_length`` (0: one piece per
    cluster); with ``split_corners`` > 0 a piece is split again at its return farthest from
    its chord (between its end returns) while that one is farther than ``split_corners`` m
    and behind the chord seen from the sensor (a corner seen from inside: two straight pieces,
    not one across it; a convex arc is left whole). Each piece is covered by one circle:
    centre at the midpoint of the piece's end points pushed behind it by half its chord,
    radius to its farthest point plus half the ray spacing at that point's range.
    """
    N = clusters.points.shape[0]
    if N == 0:
        z = np.zeros(0, dtype=np.int64)
        return Circles(np.zeros((0, 2)), np.zeros(0), z, z, z)
    center, radius = np.empty((N, 2)), np.empty(N)
    start, stop, cluster = (np.empty(N, dtype=np.int64) for _ in range(3))
    m = kernels.cover_clusters(
        clusters.points, clusters.ranges, clusters.cont, clusters.starts, clusters.label,
        clusters.first, clusters.stop, clusters.origin, float(clusters.ray_step),
        float(max_cluster_length), float(split_corners), fits.center, fits.radius, fits.fitted,
        center, radius, start, stop, cluster)
    return Circles(center=center[:m], radius=radius[:m], start=start[:m], stop=stop[:m],
                   cluster=cluster[:m])


def drop_peers(
    circles: Circles,
    clusters: ScanClusters,
    peer_positions: np.ndarray | None,
    peer_radii: np.ndarray | None = None,
    peer_margin: float = 0.15,
) -> Circles:
    """Stage 4: the circles without those all of whose points lie within ``peer_margin`` of a
    known peer's disc (``peer_positions`` (P, 2), ``peer_radii`` (P,), default 0)."""
    if peer_positions is None or not len(peer_positions):
        return circles
    pc = np.asarray(peer_positions, dtype=np.float64).reshape(-1, 2)
    pr = np.zeros(pc.shape[0])
    if peer_radii is not None:
        pr[:] = np.asarray(peer_radii, dtype=np.float64).reshape(-1)
    keep = np.empty(len(circles), dtype=bool)
    kernels.off_peers(clusters.points, circles.start, circles.stop, pc, pr, float(peer_margin),
                      keep)
    return circles.take(keep)


def keep_nearest(circles: Circles, position: np.ndarray, max_circles: int) -> Circles:
    """Stage 5: the ``max_circles`` circles with the smallest gap between ``position`` and
    their boundary, nearest first (ties keep their order)."""
    position = np.asarray(position, dtype=np.float64)[:2]
    gap = np.hypot(*(circles.center - position).T) - circles.radius
    return circles.take(np.argsort(gap, kind="stable")[: max(int(max_circles), 0)])


def scan_circles_and_fits(
    ranges: np.ndarray,
    angles: np.ndarray,
    max_range: float,
    position: np.ndarray,
    heading: float,
    split_jump: float = 0.3,
    max_cluster_length: float = 1.0,
    peer_positions: np.ndarray | None = None,
    peer_radii: np.ndarray | None = None,
    max_circles: int = 12,
    peer_margin: float = 0.15,
    *,
    max_fit_radius: float | None = None,
    fit_tol: float = 0.02,
    min_fit_points: int = 5,
    wrap: bool | None = None,
    bridge: int = 0,
    split_corners: float = 0.0,
) -> tuple[Circles, ScanClusters, CircleFits]:
    """Obstacle circles from one scan, nearest first, the scan's clusters (whose ``points``
    are every return, for a caller that needs them too) and their circle fits.

    ``ranges``, ``angles`` ``(R,)``: ray lengths and angles relative to ``heading`` (ascending,
    as the lidar sweeps); ``position`` (2,) and ``heading`` the sensor pose. ``split_jump = inf``
    and ``max_cluster_length = 0`` give the paper's grouping (one circle per run of returns).
    ``max_fit_radius`` defaults to ``max_cluster_length / 2`` (no cap when that is 0).
    ``wrap``: whether the first and last rays are neighbours; None detects a 360 degree scan.
    ``bridge``: no-returns a cluster may go on across (see `cluster_scan`).
    ``split_corners``: see `cover_clusters`.
    ``peer_positions`` (K, 2) / ``peer_radii`` (K,): known peers whose returns are dropped.
    """
    ranges, angles = _scan_arrays(ranges, angles)
    if max_fit_radius is None:
        max_fit_radius = 0.5 * max_cluster_length if max_cluster_length > 0 else np.inf
    clusters = cluster_scan(ranges, angles, max_range, position, heading, split_jump, wrap,
                            bridge)
    fits = fit_circles(clusters, max_fit_radius, fit_tol, min_fit_points)
    circles = cover_clusters(clusters, fits, max_cluster_length, split_corners)
    circles = drop_peers(circles, clusters, peer_positions, peer_radii, peer_margin)
    return keep_nearest(circles, clusters.origin, max_circles), clusters, fits


def scan_circles(ranges: np.ndarray, angles: np.ndarray, max_range: float,
                 position: np.ndarray, heading: float, *args: Any,
                 **kwargs: Any) -> tuple[Circles, ScanClusters]:
    """`scan_circles_and_fits` without the fits (the same arguments): the obstacle circles,
    nearest first, and the scan's clusters."""
    circles, clusters, _ = scan_circles_and_fits(ranges, angles, max_range, position, heading,
                                                 *args, **kwargs)
    return circles, clusters


def scan_to_circles(ranges: np.ndarray, angles: np.ndarray, max_range: float,
                    position: np.ndarray, heading: float, *args: Any,
                    **kwargs: Any) -> tuple[np.ndarray, np.ndarray]:
    """`scan_circles`' circles as ``(centres (M, 2), radii (M,))``, nearest first (the
    same arguments)."""
    circles, _ = scan_circles(ranges, angles, max_range, position, heading, *args, **kwargs)
    return circles.center, circles.radius
