"""Stage 3c (ours): keep right — the aim and the waypoints inside the horizon moved into a lane
to the right of the way, so robots meeting head-on in a corridor pass side by side.

The scenarios put every robot's waypoints on the corridor's centre line. Two robots meeting
head-on there stand nose to nose: each one's buffered plane blocks the other's way, and the
waypoint terms pull both back to the line whichever way one steps aside. Measured: two robots
of radius 0.15 m swapping ends of a straight 1 m corridor (room for three abreast) stood still
for the whole 60 s episode; in lanes 0.25 m from the middle both arrived at 15.5 s.

Each point moves the lane's offset (the robot's radius + the regions' safety margin + `gap`, so
two robots in opposite lanes pass 2 `gap` clear) along the right-hand normal of the path there:
a waypoint where the path turns to the point where the two legs' offset lines meet (at most
twice the offset from it); the aim along the normal of the path's segment it lies on (or, when
guidance moved it off the path, of the way towards it). Where an obstacle (a circle, or its
capsule) grown by the robot's radius is nearer than that on the right, the point moves only that
far: the lane never presses a robot into a wall. A lane is kept only in a corridor: where the
free width across (between the grown obstacles on both sides) holds two lanes but no more than
two lanes and a robot. In a door one robot wide the point stays in the middle (lanes there cost the
doorway 6-12 points); in the open, and in the intersection's 4 m arms, whose waypoints already
keep right, robots pass without it (lanes in the arms pressed the robots to the walls: 8 robots
on time 75 -> 62 %, seeds 0-3). A point the plan stops at (the goal, a waypoint to turn back
at) stays where it is.

In `best` (`waypoints.keep_right`), with capsule walls (`perception.piece_shape`), which leave
a 1 m corridor its width: every cell on 30 seeds 85.3 -> 88.4 %, the sparse maze 27.3 ->
70.0 %, 0 contacts; with the bulging circles of 0.6 m pieces lanes took the maze only to
41.0 % (docs/decisions.md).
"""

from __future__ import annotations

import math

import numpy as np

from planner import kernels
from planner.observation import EgoObservation
from planner.targets import Target

__all__ = ["KeepRight", "NoLanes", "free_along", "lane_point", "lane_vertex", "make_lanes"]


def free_along(q: np.ndarray, n: np.ndarray, circles: np.ndarray, inflate: float) -> float:
    """Distance from `q` along the unit vector `n` to the first obstacle grown by `inflate`:
    a circle (x, y, r), or the capsule of a row (x, y, r, ax, ay, bx, by, t); inf when the ray
    meets none, 0 when `q` lies inside one."""
    if len(circles) == 0:
        return math.inf
    return kernels.free_along(np.asarray(q, dtype=np.float64), np.asarray(n, dtype=np.float64),
                              circles, float(inflate))


def right_of(u: np.ndarray) -> np.ndarray:
    return np.array([u[1], -u[0]])


class NoLanes:
    """The scenario's waypoints as they are (the paper)."""

    def __call__(self, ego: EgoObservation, target: Target, circles: np.ndarray) -> Target:
        return target


def lane_point(q: np.ndarray, n: np.ndarray, offset: float, circles: np.ndarray, radius: float,
               stretch: float = 1.0) -> np.ndarray:
    """q moved `offset * stretch` along the unit vector n, less where a circle grown by `radius`
    is nearer; only where the free width across (between the grown circles on both sides) holds
    two lanes and no more than two lanes and a robot. `stretch` >= 1: n crosses the way at a
    slant (a turn's bisector), which lengthens every width by that much."""
    right = free_along(q, n, circles, radius)
    width = right + free_along(q, -n, circles, radius)
    if not 2.0 * offset <= width / stretch <= 2.0 * (offset + radius):
        return q
    return q + min(offset * stretch, right) * n


def lane_vertex(q: np.ndarray, u_in: np.ndarray, u_out: np.ndarray, offset: float,
                circles: np.ndarray, radius: float) -> np.ndarray:
    """The lane's point for the path vertex q between the unit legs u_in and u_out."""
    n_in = right_of(u_in)
    b = n_in + right_of(u_out)
    nb = math.hypot(b[0], b[1])
    if nb < 1e-6:  # the path turns straight back: no side to keep
        return q
    b = b / nb
    # the offset lines of the two legs meet offset / cos(half the turn) along the bisector
    cos_half = max(float(b @ n_in), 0.5)
    return lane_point(q, b, offset, circles, radius, 1.0 / cos_half)


class KeepRight:
    """The target's points moved to the right of the way by the robot's radius +
    `safety_margin` + `gap` (module docstring): two robots in opposite lanes pass 2 `gap` clear
    of each other's inflated sizes."""

    def __init__(self, gap: float, safety_margin: float) -> None:
        self.gap, self.safety_margin = float(gap), float(safety_margin)

    def __call__(self, ego: EgoObservation, target: Target, circles: np.ndarray) -> Target:
        offset = ego.radius + self.safety_margin + self.gap
        wps = ego.waypoints
        path = np.vstack((np.asarray(ego.position, dtype=np.float64)[None, :],
                          wps.points[wps.valid].astype(np.float64)))
        legs = np.diff(path, axis=0)
        length = np.hypot(legs[:, 0], legs[:, 1])
        unit = legs / np.maximum(length, 1e-9)[:, None]
        # the timed waypoints are the first observed ones, in order
        inside = []
        for k, (xy, t) in enumerate(target.inside):
            u_out = unit[k + 1] if k + 1 < len(unit) else unit[k]
            inside.append((lane_vertex(xy, unit[k], u_out, offset, circles, ego.radius), t))
        point = target.point
        if not target.stop and len(unit):
            # the direction of the path's segment the aim lies on, else towards the aim
            rel = point - path[:-1]
            s = np.clip((rel * unit).sum(axis=1), 0.0, length)
            off = np.hypot(*(rel - s[:, None] * unit).T)
            k = int(np.argmin(off))
            d = unit[k] if off[k] < 0.1 else point - path[0]
            nd = math.hypot(d[0], d[1])
            if nd > 1e-9:
                point = lane_point(point, right_of(d / nd), offset, circles, ego.radius)
        return Target(point, target.stop, tuple(inside))


def make_lanes(keep_right: bool, gap: float, safety_margin: float) -> KeepRight | NoLanes:
    return KeepRight(gap, safety_margin) if keep_right else NoLanes()
