"""Lidar scan -> obstacle circles (paper section IV, eq. 1).

Steps, vectorised over the rays (no Python loop over points or clusters):

1. Points by eq. 1: ``x = x_ego + l cos(theta), y = y_ego + l sin(theta)`` with ``theta`` the
   world angle of the ray (heading + ray angle). A range ``>= 0.999 max_range`` (or NaN/inf) is
   a no-return.
2. Clusters: runs of consecutive returns between no-returns (the paper). Beyond the paper, a run
   is also split where consecutive points are more than ``split_jump`` apart (an object in front
   of another), and with a 360 degree field of view the run crossing the last/first ray is one
   cluster (wrap-around).
3. Circle of a cluster. First an algebraic least-squares circle fit (Kasa/Bullock, centred
   coordinates). It is kept when it looks like a round object seen from outside: at least
   ``min_fit_points`` points, rms residual ``<= fit_tol``, radius ``<= max_fit_radius`` and
   ``<=`` the distance between the cluster's end points (no giant circle for a slightly bent
   wall), and its centre behind the points as seen from the sensor. A fit recovers the centre
   and radius of a round obstacle from the visible arc alone, where the centroid or the
   smallest enclosing circle of the arc sit in front of the true centre (by
   ``rho cos(half visible angle)``) and under-estimate the radius.
   Otherwise (walls, corners, irregular things) the cluster is cut into ``ceil(length /
   max_cluster_length)`` pieces of equal arc length, so a wall becomes a row of small circles
   instead of one drastic radius (the paper's stated weakness). A piece's circle is centred at
   the midpoint of its end points, radius = its farthest point (plus half the ray spacing at
   that range, so the gaps between rays and pieces are covered). A straight piece thus gets
   radius ``<= max_cluster_length / 2 + pad``; a right-angle corner its Thales circle.
   ``max_cluster_length = 0`` keeps one circle per cluster (the paper).
   Every circle covers all the points it was made from.
4. A circle all of whose points lie within ``peer_margin`` of a known peer's disc is dropped:
   peers are handled by hyperplanes (section V-C).
5. The ``max_circles`` circles nearest to the sensor (by gap to their boundary) are returned.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["cluster_labels", "scan_points", "scan_to_circles"]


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


def _mean_step(angles: np.ndarray) -> float:
    n = angles.shape[0]
    return float(angles[-1] - angles[0]) / (n - 1) if n > 1 else 0.0


def _is_full_circle(angles: np.ndarray) -> bool:
    """Whether the rays cover 360 degrees (the last ray is a neighbour of the first)."""
    if angles.shape[0] < 3:
        return False
    return float(angles[-1] - angles[0]) + 1.5 * _mean_step(angles) >= 2.0 * math.pi


def cluster_labels(
    hit: np.ndarray, points: np.ndarray, full_circle: bool, split_jump: float
) -> np.ndarray:
    """Cluster label ``(R,)`` of each ray, -1 for no-returns (steps 2 of the module docstring).

    Labels count clusters in ray order; with ``full_circle`` the run through the last and the
    first ray carries the label of the first ray.
    """
    hit = np.asarray(hit, dtype=bool)
    idx, cont, order = _runs(hit, points, full_circle, split_jump)
    labels = np.full(hit.shape[0], -1, dtype=np.int64)
    if idx.size == 0:
        return labels
    lab = np.cumsum(np.concatenate(([True], ~cont))) - 1
    labels[idx] = lab
    if order:  # rotated: renumber so that labels follow the ray order of each run's first ray
        first_ray = np.full(lab[-1] + 1, hit.shape[0], dtype=np.int64)
        np.minimum.at(first_ray, lab, idx)
        rank = np.argsort(np.argsort(first_ray))
        labels[idx] = rank[lab]
    return labels


def _runs(hit, points, full_circle, split_jump):
    """Hit indices in cluster order, continuation flags between them, and whether rotated."""
    idx = np.flatnonzero(hit)
    n = idx.size
    if n == 0:
        return idx, np.zeros(0, dtype=bool), False
    P = points[idx]
    jump = np.hypot(*(P[1:] - P[:-1]).T)
    cont = (idx[1:] - idx[:-1] == 1) & (jump <= split_jump)
    R = hit.shape[0]
    rotated = False
    if (
        full_circle
        and n > 1
        and hit[0]
        and hit[R - 1]
        and not cont.all()
        and math.hypot(*(points[R - 1] - points[0])) <= split_jump
    ):
        j = int(np.flatnonzero(~cont)[-1])  # last break: the last run starts at j + 1
        s = j + 1
        idx = np.concatenate((idx[s:], idx[:s]))
        cont = np.concatenate((cont[s:], [True], cont[:j]))
        rotated = True
    return idx, cont, rotated


def scan_to_circles(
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
) -> tuple[np.ndarray, np.ndarray]:
    """Obstacle circles ``(centres (M, 2), radii (M,))`` from one scan, nearest first.

    ``ranges``, ``angles`` ``(R,)``: ray lengths and angles relative to ``heading`` (ascending,
    as the lidar sweeps); ``position`` (2,) and ``heading`` the sensor pose. ``split_jump = inf``
    and ``max_cluster_length = 0`` give the paper's grouping (one circle per run of returns).
    ``max_fit_radius`` defaults to ``max_cluster_length / 2`` (no cap when that is 0).
    ``wrap``: whether the first and last rays are neighbours; None detects a 360 degree scan.
    ``peer_positions`` (K, 2) / ``peer_radii`` (K,): known peers whose returns are dropped.
    """
    empty = (np.zeros((0, 2)), np.zeros(0))
    ranges = np.asarray(ranges, dtype=np.float64).reshape(-1)
    angles = np.asarray(angles, dtype=np.float64).reshape(-1)
    if ranges.shape != angles.shape:
        raise ValueError(f"ranges {ranges.shape} and angles {angles.shape} differ")
    if max_circles <= 0 or ranges.size == 0:
        return empty
    if ranges.size > 1 and not (angles[1:] > angles[:-1]).all():
        order = np.argsort(angles, kind="stable")
        ranges, angles = ranges[order], angles[order]
    with np.errstate(invalid="ignore"):
        hit = np.isfinite(ranges) & (ranges >= 0.0) & (ranges < 0.999 * float(max_range))
    if not hit.any():
        return empty
    position = np.asarray(position, dtype=np.float64)[:2]
    points = scan_points(ranges, angles, position, heading)
    full = _is_full_circle(angles) if wrap is None else bool(wrap)
    idx, cont, _ = _runs(hit, points, full, float(split_jump))
    P = points[idx]
    N = idx.size
    starts = np.concatenate(([True], ~cont))
    lab = np.cumsum(starts) - 1
    first = np.flatnonzero(starts)
    ends = np.empty_like(first)
    ends[:-1] = first[1:]
    ends[-1] = N
    counts = ends - first

    # Half the spacing between neighbouring ray end points, per point (pads the cover circles).
    pad_pt = (0.5 * _mean_step(angles)) * ranges[idx]

    # --- 3a. circle fit per cluster (Bullock's centred Kasa fit) -----------------------------
    mean = np.add.reduceat(P, first, axis=0) / counts[:, None]
    U = P - mean[lab]
    u, v = U[:, 0], U[:, 1]
    uu, vv, uv = u * u, v * v, u * v
    terms = np.empty((N, 5))
    terms[:, 0], terms[:, 1], terms[:, 2] = uu, vv, uv
    np.multiply(uu + vv, u, out=terms[:, 3])
    np.multiply(uu + vv, v, out=terms[:, 4])
    sums = np.add.reduceat(terms, first)
    Suu, Svv, Suv, Ru, Rv = sums.T
    det = Suu * Svv - Suv * Suv
    scale = (Suu + Svv) ** 2
    ok_det = det > 1e-9 * scale
    safe_det = np.where(ok_det, det, 1.0)
    uc = 0.5 * (Ru * Svv - Rv * Suv) / safe_det
    vc = 0.5 * (Rv * Suu - Ru * Suv) / safe_det
    fit_r = np.sqrt(uc * uc + vc * vc + (Suu + Svv) / counts)
    fit_c = mean.copy()
    fit_c[:, 0] += uc
    fit_c[:, 1] += vc
    dist_fit = np.hypot(*(P - fit_c[lab]).T)
    rms = np.sqrt(np.add.reduceat((dist_fit - fit_r[lab]) ** 2, first) / counts)
    if max_fit_radius is None:
        max_fit_radius = 0.5 * max_cluster_length if max_cluster_length > 0 else np.inf
    behind = np.hypot(*(fit_c - position).T) > np.hypot(*(mean - position).T)
    last = ends - 1
    span = np.hypot(*(P[last] - P[first]).T)
    fitted = (
        ok_det
        & (counts >= max(int(min_fit_points), 3))
        & (fit_r <= max_fit_radius)
        & (fit_r <= span)
        & (rms <= fit_tol)
        & behind
    )

    # --- 3b. pieces of equal arc length for the clusters that are not round ------------------
    seg = np.hypot(*(P[1:] - P[:-1]).T) * cont  # 0 across cluster boundaries
    arc = np.concatenate(([0.0], np.cumsum(seg)))
    arc -= arc[first][lab]  # arc length from the cluster's first point
    if max_cluster_length > 0:
        total = np.maximum.reduceat(arc, first)
        n_pieces = np.maximum(np.ceil(total / max_cluster_length - 1e-9), 1.0)
        n_pieces = np.where(fitted, 1.0, n_pieces)
        piece_len = np.where(total > 0, total / n_pieces, 1.0)
        piece = np.minimum(np.floor(arc / piece_len[lab]), n_pieces[lab] - 1).astype(np.int64)
    else:
        piece = np.zeros(N, dtype=np.int64)
    new = starts.copy()
    new[1:] |= piece[1:] != piece[:-1]
    sub = np.cumsum(new) - 1  # circle index of each point
    sfirst = np.flatnonzero(new)
    slast = np.empty_like(sfirst)
    slast[:-1] = sfirst[1:] - 1
    slast[-1] = N - 1
    s_cluster = lab[sfirst]
    s_fitted = fitted[s_cluster]

    center = 0.5 * (P[sfirst] + P[slast])
    # The sensor sees only the front of an object: move a piece's centre behind it by half its
    # chord. For a straight wall piece of chord L the cover circle then protrudes
    # ~0.21 L in front of the wall instead of L / 2 (so waypoints 0.5 m off a wall stay
    # reachable when obstacles also bound the safe region).
    # The push is along the chord's normal on the far side (a wall seen at a grazing angle is
    # pushed into the wall, not along the ray).
    ch = P[slast] - P[sfirst]
    chord = np.hypot(ch[:, 0], ch[:, 1])
    normal = np.column_stack((-ch[:, 1], ch[:, 0])) / np.maximum(chord, 1e-9)[:, None]
    side = np.sign(np.einsum("ka,ka->k", normal, center - position))
    center = center + (0.5 * chord * np.where(side == 0, 1.0, side))[:, None] * normal
    center[s_fitted] = fit_c[s_cluster[s_fitted]]
    cover = np.maximum.reduceat(np.hypot(*(P - center[sub]).T), sfirst)
    pad = np.maximum.reduceat(pad_pt, sfirst)
    radius = np.where(s_fitted, np.maximum(fit_r[s_cluster], cover), cover + pad)

    # --- 4. drop circles lying on a known peer -----------------------------------------------
    if peer_positions is not None and len(peer_positions):
        pc = np.asarray(peer_positions, dtype=np.float64).reshape(-1, 2)
        pr = np.zeros(pc.shape[0])
        if peer_radii is not None:
            pr[:] = np.asarray(peer_radii, dtype=np.float64).reshape(-1)
        d = np.hypot(P[:, None, 0] - pc[None, :, 0], P[:, None, 1] - pc[None, :, 1])
        near = (d <= pr[None, :] + peer_margin).any(axis=1)
        on_peer = np.minimum.reduceat(near.astype(np.int8), sfirst).astype(bool)
        keep = ~on_peer
        center, radius = center[keep], radius[keep]

    # --- 5. nearest first --------------------------------------------------------------------
    gap = np.hypot(*(center - position).T) - radius
    order = np.argsort(gap, kind="stable")[: int(max_circles)]
    return center[order], radius[order]
