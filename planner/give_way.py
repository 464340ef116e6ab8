"""Stage 3d (ours): give way — step aside for a peer that cannot step aside for us.

A door or a corridor one robot wide is used one at a time, and the robot inside it can go
neither sideways nor, with robots queued behind it, back. When the robot waiting outside
stands on its way out (the doorway's schedule puts one side's exit point on the other side's
front point), each one's buffered plane holds the other still: a jam. The robot outside has
room; it steps aside.

The rule reads the ego's observation only (peer states and its own obstacle circles). A peer
blocks the ego when it is
- within `reach` of the ego (between their outlines) and ahead, within 60 degrees of the ego's
  aim;
- not moving away from the ego (faster than 10 % of the ego's top speed);
- in a passage: the narrowest chord through it, between the ego's obstacles grown by the peer's
  radius, leaves less than room for the ego beside it (2 (radius + safety margin)).
The ego then aims at a point beside its position, across the line towards the peer, by both
radii + 2 safety margins + `gap` (its right, or its left where the right has no room; none
where neither has), comes to rest there without its waypoint terms, and keeps that point until
no peer blocks it. It yields for at most `patience` s at a time, then not for as long: a peer
standing in a passage for its own reasons does not hold it for ever.

In best at 1 m. On 30 seeds, every cell: the doorway with 2 / 4 / 6 / 8 robots 96.7 / 95.8 /
85.0 / 40.0 -> 100 / 100 / 93.9 / 52.5 %, no contacts, no other cell moved by more than two
robots (docs/decisions.md, "Giving way at a door").
"""

from __future__ import annotations

import math

import numpy as np

from planner import kernels
from planner.lanes import free_along, right_of
from planner.observation import EgoObservation
from planner.targets import Target

__all__ = ["GiveWay", "NoGiveWay", "make_give_way", "narrowest_chord"]

AHEAD_COS = 0.5  # within 60 degrees of the aim
AWAY_SPEED = 0.1  # of the ego's top speed: a peer leaving faster is not in the way
CHORD_DIRECTIONS = np.array([[math.cos(a), math.sin(a)] for a in np.arange(6) * math.pi / 6])


def narrowest_chord(q: np.ndarray, circles: np.ndarray, inflate: float) -> float:
    """The shortest of six chords through `q` (30 degrees apart) between the obstacles grown by
    `inflate`: inf in the open or beside one wall, the free width in a corridor or a door.

    Where `q` lies inside a grown obstacle (a peer beside a jamb, whose circles bulge), the
    chord between the obstacles grown by half as much, less that half on both ends (negative:
    a passage narrower than the peer); inf where `q` lies inside an obstacle itself (the remains
    of the peer's own outline: nothing to judge by)."""
    if len(circles) == 0:
        return math.inf
    return kernels.narrowest_chord(np.asarray(q, dtype=np.float64), circles, float(inflate),
                                   CHORD_DIRECTIONS)


class NoGiveWay:
    """The paper: no rule."""

    def __call__(self, ego: EgoObservation, target: Target, circles: np.ndarray) -> Target:
        return target

    def reset(self) -> None:
        pass


class GiveWay:
    """Steps aside for a peer in a passage ahead (module docstring)."""

    def __init__(self, reach: float, patience: float, safety_margin: float,
                 gap: float) -> None:
        self.reach, self.patience = float(reach), float(patience)
        self.safety_margin, self.gap = float(safety_margin), float(gap)
        self.reset()

    def reset(self) -> None:
        self.anchor: np.ndarray | None = None
        self.since = -math.inf
        self.rest_until = -math.inf

    def blocker(self, ego: EgoObservation, target: Target, circles: np.ndarray) -> int | None:
        """The index of the first peer that blocks the ego's way, or None."""
        p = np.asarray(ego.position, dtype=np.float64)
        aim = target.point - p
        norm = math.hypot(aim[0], aim[1])
        if norm < 1e-6 or len(circles) == 0:
            return None
        aim = aim / norm
        peers, r = ego.peers, ego.radius
        room = 2.0 * (r + self.safety_margin)
        for j in np.flatnonzero(peers.present):
            rel = peers.positions[j].astype(np.float64) - p
            d = math.hypot(rel[0], rel[1])
            rj = float(peers.radii[j])
            if d - r - rj > self.reach or d < 1e-6 or float(rel @ aim) < AHEAD_COS * d:
                continue
            if float(peers.velocities[j] @ rel) / d > AWAY_SPEED * ego.max_speed:
                continue  # leaving along the ego's way
            if narrowest_chord(peers.positions[j].astype(np.float64), circles, rj) < room:
                return int(j)
        return None

    def aside(self, ego: EgoObservation, peer: int, circles: np.ndarray) -> np.ndarray | None:
        """The point beside the ego, across its line to `peer`, or None without room."""
        p = np.asarray(ego.position, dtype=np.float64)
        rel = ego.peers.positions[peer].astype(np.float64) - p
        u = rel / math.hypot(rel[0], rel[1])
        step = ego.radius + float(ego.peers.radii[peer]) + 2.0 * self.safety_margin + self.gap
        for side in (right_of(u), -right_of(u)):
            if free_along(p, side, circles, ego.radius) >= step + self.safety_margin:
                return p + step * side
        return None

    def __call__(self, ego: EgoObservation, target: Target, circles: np.ndarray) -> Target:
        now = ego.time
        if now < self.rest_until:
            return target
        peer = self.blocker(ego, target, circles)
        if peer is None:
            self.anchor = None
            return target
        if self.anchor is None:
            self.anchor = self.aside(ego, peer, circles)
            self.since = now
            if self.anchor is None:
                return target
        elif now - self.since > self.patience:
            self.anchor = None
            self.rest_until = now + self.patience
            return target
        return Target(self.anchor, True, ())


def make_give_way(reach: float, patience: float, safety_margin: float,
                  gap: float) -> GiveWay | NoGiveWay:
    return GiveWay(reach, patience, safety_margin, gap) if reach > 0 else NoGiveWay()
