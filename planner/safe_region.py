"""Safe convex regions from separating hyperplanes (paper section V-C, Algorithm 1, eq. 20).

At every sample time ``t_k`` each predicted peer ``i`` (a disc of radius ``r_i`` centred at
``c_i(t_k)``) gets one half-plane ``n^T x <= b`` on the ego's centre, with ``n`` the unit vector
from the ego's reference point ``p_k`` (its previous plan at ``t_k``, or its current position
held) toward the peer. The polytope ``{x : A_k x <= b_k}`` is where the ego's centre must be at
``t_k`` (eq. 20). The ego radius ``r_e`` is subtracted from ``b`` (the Minkowski difference of
the paper's "subtract the robot's dimensions from h").

Modes (``mode=``):

- ``'supporting'`` (the paper): the plane is tangent to the peer disc inflated by ``r_e``,
  ``n^T x <= n^T c_i - r_i - r_e``. Each robot may claim all the space up to the other, so two
  robots planning at the same time may both claim the same gap.
- ``'buffered'`` (reciprocal, like buffered Voronoi cells): the free gap ``d - r_i - r_e``
  between the discs along ``n`` is split in half, ``n^T x <= n^T (p_k + c_i) / 2 - (r_i +
  r_e) / 2``. The peer, doing the same with the same two points, gets the parallel plane with
  the opposite normal; the two planes leave a gap of ``r_i + r_e`` between them, so the two
  regions, inflated by their radii, never overlap.

Lidar obstacle circles ``(x, y, r)`` may get supporting planes too (an option beyond the paper,
which used them only in the cost). Their normals point from the reference point to the circle,
or, given ``obstacle_anchors``, from each circle's anchor (the nearest point of the ego's path):
a wall seen as a row of circles then gives planes along the wall instead of planes tilted across
the robot's way (measured: a lone robot in a lane beside a wall swerved off its waypoints and was
late by seconds). An anchored plane is used only where it keeps the reference points and the
current position inside; elsewhere the reference point's plane is. Four optional faces box the
plan within ``reach`` of the current position so the QP stays bounded.

Overlap (after a contact, or a prediction error): if the reference point ``p_k`` (and, when
given, the ``current`` position) already violates a plane, the plane is moved back to pass
``feasibility_margin`` beyond it, so the QP is not made infeasible by construction and the
ego may only move away from that peer. Such faces are flagged in :class:`SafeRegionInfo`.

Unused faces (absent peers, missing circles) are rows of zeros with ``b = +inf`` so the QP
keeps fixed sizes. Faces are ordered: peers ``0..K-1``, obstacles ``K..K+max_obstacles-1``,
box (+x, -x, +y, -y).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.kernels import CAPSULE_COLUMNS, anchor_planes, half_planes, segment_points

__all__ = ["MODES", "SafeRegionInfo", "contains", "face_count", "path_anchors",
           "safe_polytopes", "segment_polytopes"]

MODES = ("supporting", "buffered")
_BOX = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
_NO_POINT = np.zeros(2)


@dataclass
class SafeRegionInfo:
    """Diagnostics of one :func:`safe_polytopes` call, per sample and face ``(S, F)``."""

    relaxed: np.ndarray  # the plane was moved to keep the reference / current point inside
    degenerate: np.ndarray  # peer centre on the reference point: normal from `current` or +x

    @property
    def any_relaxed(self) -> bool:
        return bool(self.relaxed.any())


def face_count(num_peers: int, max_obstacles: int, reach: float | None) -> int:
    """Faces per polytope of `safe_polytopes`: peers, obstacle slots, the box (if `reach`)."""
    return num_peers + max_obstacles + (0 if reach is None else len(_BOX))


def path_anchors(path: np.ndarray, centers: np.ndarray) -> np.ndarray:
    """The point of `path (P, 2)` (a finely sampled trajectory) nearest each of
    `centers (M, 2)`."""
    d = np.hypot(centers[:, None, 0] - path[None, :, 0], centers[:, None, 1] - path[None, :, 1])
    return path[d.argmin(axis=1)]


def safe_polytopes(
    ego_ref: np.ndarray,
    ego_radius: float,
    peer_centers: np.ndarray,
    peer_radii: np.ndarray,
    peer_mask: np.ndarray | None = None,
    mode: str = "supporting",
    obstacle_circles: np.ndarray | None = None,
    max_obstacles: int = 0,
    reach: float | None = 8.0,
    current: np.ndarray | None = None,
    feasibility_margin: float = 1e-3,
    return_info: bool = False,
    obstacle_anchors: np.ndarray | None = None,
):
    """Polytopes ``A (S, F, 2)``, ``b (S, F)``, ``F = K + max_obstacles + (4 if reach)``.

    ``ego_ref (S, 2)``: the ego's reference position at each sample (previous plan, or its
    current position held); ``peer_centers (K, S, 2)`` predicted (eq. 2), ``peer_radii (K,)``
    inflated (section V-B), ``peer_mask`` ``(K,)`` or ``(K, S)`` present (default all).
    ``obstacle_circles (M, 3)`` rows ``x, y, r`` with ``M <= max_obstacles``, or ``(M, 8)``
    capsules ``x, y, r, ax, ay, bx, by, t`` (`planner.obstacles`): then each face is the
    supporting plane of the segment ``a b`` grown by ``t`` at its point nearest the reference
    point (or the anchor), flat along a wall where the circle bulges. ``reach``: half
    size of the box around ``current`` (or ``ego_ref[0]``); None for no box. ``current (2,)``
    is kept inside every plane as well. ``obstacle_anchors (M, 2)``: points the obstacle
    normals start from (see the module docstring). With ``return_info`` also a
    :class:`SafeRegionInfo`.
    """
    if mode not in MODES:
        raise ValueError(f"safe region mode {mode!r}; allowed: {list(MODES)}")
    ref = np.asarray(ego_ref, dtype=np.float64).reshape(-1, 2)
    S = ref.shape[0]
    pc = np.asarray(peer_centers, dtype=np.float64)
    K = pc.shape[0] if pc.size else 0
    pc = pc.reshape(K, S, 2)
    radii = np.asarray(peer_radii, dtype=np.float64).reshape(K)
    if peer_mask is None:
        mask = np.ones((K, S), dtype=bool)
    else:
        mask = np.asarray(peer_mask, dtype=bool).reshape(K, -1)
        if mask.shape[1] != S:  # np.broadcast_to costs ~20 us; a per-peer mask repeats
            mask = np.repeat(mask, S, axis=1)
    circles = np.zeros((0, 3)) if obstacle_circles is None else np.asarray(obstacle_circles)
    circles = circles.reshape(-1, circles.shape[-1]).astype(np.float64, copy=False)
    M = circles.shape[0]
    capsules = circles.shape[1] == CAPSULE_COLUMNS
    if M > max_obstacles:
        raise ValueError(f"{M} obstacle circles exceed max_obstacles={max_obstacles}")
    cur = None if current is None else np.asarray(current, dtype=np.float64).reshape(2)
    n_box = 0 if reach is None else len(_BOX)
    F = face_count(K, max_obstacles, reach)
    A = np.zeros((S, F, 2))
    b = np.full((S, F), np.inf)
    relaxed = np.zeros((S, F), dtype=bool)
    degenerate = np.zeros((S, F), dtype=bool)
    margin = float(feasibility_margin)
    anchor = np.ascontiguousarray(ref[0]) if cur is None else cur

    cur_arr = _NO_POINT if cur is None else cur
    buffered = mode == "buffered"
    if K:
        ok = mask.T & np.isfinite(pc).all(axis=-1).T  # (S, K)
        half_planes(ref, np.ascontiguousarray(pc.transpose(1, 0, 2)), radii, ok,
                    float(ego_radius), buffered, cur_arr, cur is not None, margin, anchor,
                    A, b, relaxed, degenerate, 0)
    if M:
        if capsules:  # each sample's plane at the segment's point nearest its reference
            centers = np.empty((S, M, 2))
            segment_points(ref, circles, False, centers)
            grown = np.ascontiguousarray(circles[:, 7])
        else:
            centers = np.ascontiguousarray(np.broadcast_to(circles[None, :, :2], (S, M, 2)))
            grown = np.ascontiguousarray(circles[:, 2])
        half_planes(ref, centers, grown, np.ones((S, M), bool), float(ego_radius), False,
                    cur_arr, cur is not None, margin, anchor, A, b, relaxed, degenerate, K)
        if obstacle_anchors is not None:
            anchors = np.asarray(obstacle_anchors, dtype=np.float64).reshape(M, 2)
            if capsules:  # each obstacle's plane at its segment's point nearest its anchor
                near = np.empty((M, 1, 2))
                segment_points(anchors, circles, True, near)
                discs = np.column_stack((near[:, 0], grown))
            else:
                discs = circles
            anchor_planes(discs, anchors, float(ego_radius), ref, cur_arr, cur is not None,
                          margin, A, b, relaxed, K)
    if n_box:
        A[:, F - 4 :] = _BOX
        b[:, F - 4 :] = _BOX @ anchor + float(reach)
    if return_info:
        return A, b, SafeRegionInfo(relaxed=relaxed, degenerate=degenerate)
    return A, b


def segment_polytopes(
    A: np.ndarray,
    b: np.ndarray,
    peer_centers: np.ndarray,
    peer_radii: np.ndarray,
    peer_mask: np.ndarray,
    ego_radius: float,
    segments: list[tuple[int, np.ndarray]],
    current: np.ndarray,
    feasibility_margin: float = 1e-3,
) -> tuple[np.ndarray, np.ndarray]:
    """One polytope per time segment from per-sample supporting ones (for Bezier control points).

    ``A (S, F, 2)``, ``b (S, F)`` from :func:`safe_polytopes` (peer faces first);
    ``peer_centers (K, S, 2)``, ``peer_radii (K,)``, ``peer_mask (K,)`` as given to it;
    ``segments`` a list of ``(middle sample, sample indices)``. Each peer face of segment j takes
    the normal n of its middle sample and the offset ``min_s n^T c(t_s) - r - r_e`` over the
    segment's samples: the plane then separates the ego from the inflated peer at every one of
    them (a swept supporting plane), so a segment whose control points satisfy it keeps clear of
    the peer over the whole segment (exactly so where the prediction is piecewise linear between
    samples). Obstacle and box faces (static) keep the middle sample's plane. A plane that would
    cut off ``current`` is moved back to pass ``feasibility_margin`` beyond it, as in
    :func:`safe_polytopes`. Returns ``A (J, F, 2)``, ``b (J, F)``.
    """
    K = peer_centers.shape[0] if peer_centers.size else 0
    mids = np.array([k for k, _ in segments])
    As, bs = A[mids].copy(), b[mids].copy()
    if K == 0:
        return As, bs
    r_sum = np.asarray(peer_radii, dtype=np.float64).reshape(K) + ego_radius
    ok = np.asarray(peer_mask, dtype=bool).reshape(K)
    for j, (k, idx) in enumerate(segments):
        n = A[k, :K]  # (K, 2)
        c = peer_centers[:, idx]  # (K, I, 2)
        off = np.einsum("ka,kia->ki", n, c).min(axis=1) - r_sum
        off = np.maximum(off, n @ current + feasibility_margin)
        live = ok & np.isfinite(b[k, :K]) & np.isfinite(c).all(axis=(1, 2))
        bs[j, :K] = np.where(live, off, bs[j, :K])
    return As, bs


def contains(A: np.ndarray, b: np.ndarray, x: np.ndarray, tol: float = 1e-9) -> bool:
    """Whether point ``x (2,)`` satisfies ``A x <= b`` (one polytope, ``A (F, 2)``, ``b (F,)``)."""
    return bool(np.all(A @ np.asarray(x, dtype=np.float64) <= b + tol))
