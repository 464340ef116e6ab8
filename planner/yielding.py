"""Stage 4, ours: give way to peers of higher priority (`RegionConfig.yield_to_priority`).

With `LinkConfig(share_waypoint=True)` every message also carries the sender's current
waypoint and its priority: the waypoint's stamp, ties broken by the robot's index (an earlier
stamp goes first; both robots of a pair compute the same order from the same two numbers).
A robot of lower priority keeps out of the way of each higher one: the segment from that
peer's position towards its waypoint (at most `YieldPlanes.length` m), grown by both radii and
a margin, is a capsule the ego leaves and does not enter. Its plane touches the capsule at
the point nearest the ego, so it only shrinks the ego's own (reciprocal) region: safety is
that of the region it is added to.

A robot inside the capsule cannot leave it at once, so at sample time t_k the plane stands at
most v_n t_k + a (-t_k^2 / 2 + max(t_k - 0.5, 0)^2) beyond the ego (v_n its velocity along
the plane's normal, a half its acceleration limit: 0.5 s of acceleration towards the way,
which the plan may start with, then away from it), and at most at the capsule's edge.

Where walls or other peers leave no room to step aside, the ladder re-plans (`Regions.static`,
`YieldingRegions`): aside on the static cells, then backing away along the peer's way ahead
of it (a door: back into the room), then without these planes.
"""

from __future__ import annotations

import numpy as np

from planner.observation import EgoObservation


class YieldPlanes:
    """(S, K) extra faces per sample time: one per peer slot of higher priority, else padding.

    `length`: how far from the peer, towards its waypoint, the capsule reaches (m; past the
    waypoint too: a waypoint just ahead says little about where the peer drives next);
    `margin`: extra clearance over both radii (m); `accel_fraction`: the share of the
    acceleration limit the ego may spend to step aside."""

    length = 2.0
    margin = 0.1
    accel_fraction = 0.5
    brake_time = 0.5
    on_line = 0.01  # m: closer than this to the peer's way, step to its right

    def __init__(self, ts: np.ndarray, max_peers: int) -> None:
        self.ts = ts
        self.max_peers = max_peers
        # `brake_time` of acceleration towards the way, then away from it: reachable whatever
        # the current acceleration the plan must start from
        t, t0 = ts, self.brake_time
        self._ramp = -0.5 * t ** 2 + np.maximum(t - t0, 0.0) ** 2
        self._pad_A = np.zeros((len(ts), max_peers, 2))
        self._pad_b = np.full((len(ts), max_peers), np.inf)

    def padding(self) -> tuple[np.ndarray, np.ndarray]:
        return self._pad_A, self._pad_b

    def __call__(self, ego: EgoObservation, retreat: bool = False
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Faces `A` (S, K, 2), `b` (S, K) of {x : A x <= b}; rows of other peers are padding.
        `retreat`: leave the capsule ahead of the peer, along its way, instead of aside."""
        peers = ego.peers
        A, b = self._pad_A.copy(), self._pad_b.copy()
        if peers.waypoints is None or ego.priority is None:
            return A, b
        ahead = peers.present & (peers.priorities < ego.priority)
        if not ahead.any():
            return A, b
        x, end = ego.position, self.length
        a_max = self.accel_fraction * ego.max_accel
        for j in np.flatnonzero(ahead):
            p = peers.positions[j] + peers.velocities[j] * peers.ages[j]
            way = peers.waypoints[j] - p
            dist = float(np.hypot(*way))
            if dist < 1e-6:
                continue
            u = way / dist
            s = float(np.dot(x - p, u))
            if s <= 0.0:  # behind the peer: its own plane is enough
                continue
            q = p + min(s, end) * u  # the point of the peer's way nearest the ego
            off = x - q
            d = float(np.hypot(*off))
            R = ego.radius + peers.radii[j] + self.margin
            if d >= R:
                continue
            if retreat:
                n, gap = u, end + R - s
            else:
                n = off / d if d > self.on_line else np.array([u[1], -u[0]])
                gap = R - d
            v_n = float(np.dot(ego.velocity, n))
            reach = np.minimum(gap, v_n * self.ts + self._ramp * a_max)
            # n . y >= n . x + reach_k   <=>   -n . y <= -(n . x) - reach_k
            A[:, j] = -n
            b[:, j] = -float(np.dot(n, x)) - reach
        return A, b
