"""Stage 4: the safe regions (section V) — one convex polytope per sample time — and their rows.

A region builder predicts the peers (eq. 2), grows their sizes (section V-B) and builds the
separating hyperplanes (section V-C, Algorithm 1) into `Regions`; a row maker turns them into the
QP's inequality rows (eq. 20) on the samples or, for Bezier curves, on the control points. Both
are chosen once from the config (`make_regions`); each knows its own face and row counts.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from planner import constraints as K
from planner.bezier import PiecewiseBezier
from planner.config import RegionConfig
from planner.kernels import slide_planes
from planner.observation import EgoObservation
from planner.polynomial import TrajectoryBasis
from planner.prediction import predict_peers
from planner.safe_region import face_count, path_anchors, safe_polytopes, segment_polytopes


@dataclass(frozen=True)
class Regions:
    """`A` (S, F, 2), `b` (S, F): sample k's polytope is {x : A[k] x <= b[k]} (padding faces
    have A = 0, b = inf). `static`: with sliding planes, the same regions with every plane
    held where it is now (the fallback ladder's 'static' rung), else None."""

    A: np.ndarray
    b: np.ndarray
    static: Regions | None = None


class RegionBuilder(Protocol):
    faces: int

    def build(self, ego: EgoObservation, circles: np.ndarray,
              prev: np.ndarray | None) -> Regions: ...


def segment_samples(basis: PiecewiseBezier, ts: np.ndarray) -> np.ndarray:
    """Index of the sample time nearest the middle of each Bezier segment."""
    h = basis.segment_duration
    mids = h * (np.arange(basis.num_segments) + 0.5)
    return np.abs(ts[None, :] - mids[:, None]).argmin(axis=1)


def _no_anchors(ego: EgoObservation, circles: np.ndarray, prev: np.ndarray | None) -> None:
    return None


class PathAnchors:
    """Where each obstacle plane's normal starts: the previous plan's sample nearest the
    circle (None without a plan or circles: the reference point)."""

    def __init__(self, basis: TrajectoryBasis, ts: np.ndarray) -> None:
        self.basis, self.ts = basis, ts

    def __call__(self, ego: EgoObservation, circles: np.ndarray,
                 prev: np.ndarray | None) -> np.ndarray | None:
        if not len(circles) or prev is None:
            return None
        path = np.vstack((ego.position[None, :], self.basis.evaluate(prev, self.ts)))
        return path_anchors(path, circles[:, :2])


class _Hyperplanes:
    """What every builder shares: sizes, obstacle faces and the call to `safe_polytopes`."""

    mode = "supporting"

    def __init__(self, config: RegionConfig, basis: TrajectoryBasis, ts: np.ndarray,
                 max_peers: int, max_circles: int) -> None:
        self.cfg = config
        self.basis, self.ts = basis, ts
        self.max_obstacles = max_circles if config.obstacle_hyperplanes else 0
        self.faces = face_count(max_peers, self.max_obstacles, config.reach)
        self._no_circles = np.zeros((0, 3))
        self._anchors = (PathAnchors(basis, ts)
                         if self.max_obstacles and config.obstacle_normals == "path"
                         else _no_anchors)

    def _predict(self, ego: EgoObservation, times: np.ndarray) -> np.ndarray:
        peers = ego.peers
        return predict_peers(peers.positions, peers.velocities, peers.accelerations, peers.ages,
                             times, model=self.cfg.prediction)

    def _polytopes(self, ego: EgoObservation, ref: np.ndarray, pred: np.ndarray,
                   circles: np.ndarray, prev: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        peers = ego.peers
        return safe_polytopes(
            ego_ref=ref, ego_radius=ego.radius + self.cfg.safety_margin, peer_centers=pred,
            peer_radii=peers.radii, peer_mask=peers.present, mode=self.mode,
            obstacle_circles=circles if self.max_obstacles else self._no_circles,
            max_obstacles=self.max_obstacles, reach=self.cfg.reach, current=ego.position,
            obstacle_anchors=self._anchors(ego, circles, prev),
            feasibility_margin=self.cfg.overlap_margin,
        )


class SupportingRegions(_Hyperplanes):
    """The paper's: per sample time, the ego's reference (its previous plan, else its position)
    against each peer predicted to that time."""

    def _reference(self, ego: EgoObservation, prev: np.ndarray | None) -> np.ndarray:
        if prev is None:
            return np.tile(ego.position, (len(self.ts), 1))
        return self.basis.evaluate(prev, self.ts)

    def build(self, ego: EgoObservation, circles: np.ndarray,
              prev: np.ndarray | None) -> Regions:
        pred = self._predict(ego, self.ts)
        A, b = self._polytopes(ego, self._reference(ego, prev), pred, circles, prev)
        return Regions(A, b)


class SweptSegmentRegions(SupportingRegions):
    """Supporting regions for Bezier control points: one polytope per segment, swept over the
    segment's samples (`segment_polytopes`), used at every sample of that segment."""

    def __init__(self, config: RegionConfig, basis: PiecewiseBezier, ts: np.ndarray,
                 max_peers: int, max_circles: int) -> None:
        super().__init__(config, basis, ts, max_peers, max_circles)
        h = basis.segment_duration
        eps = 1e-9 * basis.horizon
        self.segments = [(int(k), np.flatnonzero((ts >= j * h - eps) & (ts <= (j + 1) * h + eps)))
                         for j, k in enumerate(segment_samples(basis, ts))]
        self.sample_segment = np.minimum((ts - eps) // h, basis.num_segments - 1).astype(int)

    def build(self, ego: EgoObservation, circles: np.ndarray,
              prev: np.ndarray | None) -> Regions:
        pred = self._predict(ego, self.ts)
        A, b = self._polytopes(ego, self._reference(ego, prev), pred, circles, prev)
        peers = ego.peers
        A, b = segment_polytopes(A, b, pred, peers.radii, peers.present,
                                 ego.radius + self.cfg.safety_margin, self.segments,
                                 ego.position, self.cfg.overlap_margin)
        return Regions(A[self.sample_segment], b[self.sample_segment])


class BufferedRegions(_Hyperplanes):
    """Reciprocal buffered Voronoi cells: both robots' positions now (the peer's extrapolated by
    its message age), one polytope for every sample. Two robots build the same plane with
    opposite normals, so their regions are disjoint although each predicts the other
    differently.

    Sliding planes (`slide`, ours): a static cell holds a robot 1 m behind another in a lane to
    today's midpoint for the whole horizon, although the leader drives away at the same speed.
    With sliding, the plane of a pair at sample time t_k bisects both robots' constant-velocity
    predictions instead, each advanced by its weight times t_k (`_slide_weights`): 'predicted'
    slides every pair whose predictions pass clear, 'priority' also gives right of way in a
    crossing. Both robots compute the same two predictions and
    weights, so the planes stay reciprocal. The regions then keep the static cells beside them
    (`Regions.static`) for the fallback ladder: a robot whose sliding region is empty (its
    followers' planes push it into a wall) re-plans on the static cells."""

    mode = "buffered"
    _now = np.zeros(1)
    SLIDE_RAMP = 0.1  # m: predicted closest free gap from which a plane slides fully
    SLIDE_MAX_AGE = 0.3  # s: message age from which a plane no longer slides

    def __init__(self, config: RegionConfig, basis: TrajectoryBasis, ts: np.ndarray,
                 max_peers: int, max_circles: int, slide: str = "none") -> None:
        super().__init__(config, basis, ts, max_peers, max_circles)
        self._slides, self._priority = slide != "none", slide == "priority"

    def build(self, ego: EgoObservation, circles: np.ndarray,
              prev: np.ndarray | None) -> Regions:
        pred = self._predict(ego, self._now)
        A, b = self._polytopes(ego, ego.position[None, :], pred, circles, prev)
        S = len(self.ts)
        static = Regions(np.repeat(A, S, axis=0), np.repeat(b, S, axis=0))
        if self._slides and ego.peers.count:
            slid = self._slide(ego, pred[:, 0], static)
            if slid is not None:
                return slid
        return static

    def _slide(self, ego: EgoObservation, now: np.ndarray, static: Regions) -> Regions | None:
        """`static` with the peer faces of sliding pairs replaced by the sliding planes (None
        if none slides; `kernels.slide_planes`).

        At sample time t_k a sliding plane bisects the ego's constant-velocity prediction at
        w_own t_k and the peer's at w_peer t_k. 'predicted': both weights min(c / `SLIDE_RAMP`,
        1), c the free gap the two predictions keep at their closest approach within the
        horizon (0 when they would touch): the plane moves continuously from the static one to
        the fully sliding one as a pair's encounter becomes a clear pass. 'priority' adds, for
        a pair that would not pass clear, right of way to the robot whose own prediction passes
        farther from where the other is now (the one nearer the crossing): its prediction
        slides the plane while the other's is held, so the other waits. It is used only where
        the two weighted predictions keep r_sum apart at every sample. Both weights fade to 0
        as the peer's message ages to `SLIDE_MAX_AGE`.

        Both robots compute the same weights from the same two states (every quantity is
        symmetric under swapping them), so the planes stay reciprocal. With the predictions
        r_sum apart the normals are defined and never flip, and each robot's own weighted
        prediction stays inside its half."""
        peers = ego.peers
        r_sum = peers.radii + ego.radius + self.cfg.safety_margin
        A, b = static.A.copy(), static.b.copy()
        slid = slide_planes(ego.position, ego.velocity, now, peers.velocities, r_sum, peers.ages,
                            peers.present, self.ts, self.SLIDE_RAMP, self.SLIDE_MAX_AGE,
                            self._priority, A, b)
        return Regions(A, b, static) if slid else None


class RegionRows(Protocol):
    """Regions -> inequality rows (C, l, u) of eq. 20; `num_rows` is fixed."""

    num_rows: int

    def __call__(self, regions: Regions) -> K.ConstraintBlock: ...


class SampleRegionRows:
    """`A_k p(t_k) <= b_k` at every sample time (the paper)."""

    def __init__(self, basis: TrajectoryBasis, ts: np.ndarray, faces: int) -> None:
        self.basis, self.ts = basis, ts
        self.num_rows = len(ts) * faces

    def __call__(self, regions: Regions) -> K.ConstraintBlock:
        return K.safe_regions(self.basis, self.ts, regions.A, regions.b)


class ControlPointRegionRows:
    """Every control point of segment j inside the polytope of the sample nearest the segment's
    middle: by the convex hull property the whole segment then lies in it, between samples
    too (the paper's future work)."""

    def __init__(self, basis: PiecewiseBezier, ts: np.ndarray, faces: int) -> None:
        self.basis = basis
        self.segment_sample = segment_samples(basis, ts)
        self.num_rows = basis.num_segments * (basis.degree + 1) * faces

    def __call__(self, regions: Regions) -> K.ConstraintBlock:
        k = self.segment_sample
        return K.control_point_regions(self.basis, regions.A[k], regions.b[k])


def make_regions(config: RegionConfig, basis: TrajectoryBasis, ts: np.ndarray, max_peers: int,
                 max_circles: int) -> tuple[RegionBuilder, RegionRows]:
    """The region builder and row maker for `config` and the basis (Bezier: control points)."""
    on_control_points = isinstance(basis, PiecewiseBezier)
    builder: RegionBuilder
    if config.mode == "buffered":
        # control-point rows need one polytope per segment: the sliding planes move per sample
        builder = BufferedRegions(config, basis, ts, max_peers, max_circles,
                                  slide="none" if on_control_points else config.slide)
    elif on_control_points:
        builder = SweptSegmentRegions(config, basis, ts, max_peers, max_circles)
    else:
        builder = SupportingRegions(config, basis, ts, max_peers, max_circles)
    rows: RegionRows = (ControlPointRegionRows(basis, ts, builder.faces) if on_control_points
                        else SampleRegionRows(basis, ts, builder.faces))
    return builder, rows
