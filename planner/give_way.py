"""Stage 3, ours: give way at a shared waypoint (`WaypointConfig.give_way`).

With `LinkConfig(share_waypoint=True)` every message also carries the sender's current
waypoint and its priority (the waypoint's stamp, ties broken by the robot's index: the earlier
goes first, and both robots of a pair compute the same order from the same two numbers).

A door, a corridor's bend or a junction is a point that robots coming from opposite sides
both steer for. When a peer of higher priority heads for (nearly) the ego's own current
waypoint from another direction (their headings to it more than `GiveWay.crossing` apart), the
ego waits for it: its aim becomes the point `hold` m short of that waypoint on its own side, it
comes to rest there, and the waypoint terms are dropped (they would pull it on). The wait ends
when the peer reaches the point (its current waypoint moves on). Robots heading the same way
(a lane's column) do not wait for each other: they follow.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from planner.observation import EgoObservation
from planner.targets import Target


class GiveWayRule(Protocol):
    def __call__(self, ego: EgoObservation, target: Target) -> Target: ...


def no_give_way(ego: EgoObservation, target: Target) -> Target:
    """The paper: every robot steers for its own target."""
    return target


class GiveWay:
    """Wait `hold` m short of a waypoint that a peer of higher priority heads for from another
    direction (`conflict`: the two waypoints closer than both radii plus that, m)."""

    conflict = 0.3
    crossing = math.radians(60.0)

    def __init__(self, hold: float) -> None:
        self.hold = hold
        self._cos = math.cos(self.crossing)
        self.waiting_for: int | None = None  # the peer slot of the last decision's wait

    def __call__(self, ego: EgoObservation, target: Target) -> Target:
        self.waiting_for = None
        peers, wps = ego.peers, ego.waypoints
        if peers.waypoints is None or ego.priority is None or not wps.valid[0]:
            return target
        ahead = np.flatnonzero(peers.present & (peers.priorities < ego.priority))
        if not len(ahead):
            return target
        mine = wps.points[0]
        p = ego.position
        to_mine = mine - p
        d_mine = math.hypot(to_mine[0], to_mine[1])
        best, best_d = None, math.inf
        for j in ahead:
            w = peers.waypoints[j]
            if math.hypot(w[0] - mine[0], w[1] - mine[1]) > ego.radius + peers.radii[j] + \
                    self.conflict:
                continue
            q = peers.positions[j] + peers.velocities[j] * peers.ages[j]
            to_w = w - q
            d_w = math.hypot(to_w[0], to_w[1])
            if d_w > 1e-6 and d_mine > 1e-6 and \
                    float(np.dot(to_w, to_mine)) > self._cos * d_w * d_mine:
                continue  # the same way: follow it
            d = math.hypot(w[0] - p[0], w[1] - p[1])
            if d < best_d:
                best, best_d = int(j), d
        if best is None:
            return target
        self.waiting_for = best
        w = peers.waypoints[best]
        away = (p - w) / best_d if best_d > 1e-6 else -to_mine / max(d_mine, 1e-6)
        return Target(w + self.hold * away, True, ())


def make_give_way(enabled: bool, hold: float) -> GiveWayRule:
    """`GiveWay(hold)` when enabled, else the paper's `no_give_way`."""
    return GiveWay(hold) if enabled else no_give_way
