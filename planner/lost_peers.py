"""Lost peers: a peer that stops being heard is followed by lidar and still planned against as a
peer (ours).

The regions are reciprocal: two robots that hear each other each keep to their half of the gap.
When a robot's messages stop (a radio fault, `LinkConfig.silent`) its peers forget it and see it
only as lidar returns, obstacle circles whose planes let them come up to its edge, while it,
still hearing them, keeps only to its own half: both may claim the same space. The faults
benchmark had such a robot and a peer close head-on at 1.8 m/s into a contact
(docs/decisions.md, "Lost peers").

`LostPeerTracker` notices a peer that was heard last cycle and is not now, starts a track from
its last message (position and velocity brought to now, radius), and follows it in each new
scan: the compact cluster, not explained by a heard peer, nearest the track's prediction gives
the body's centre (`body_centre`, from the track's radius), and the centres of the last
`lost_peer_window` s give its velocity (least squares). A lost peer whose surface no cluster
shows at once has left the episode (its body leaves the physics) and is dropped. A robot that
fell silent out of sight is found later as a disc of the ego's size (the team's robots') that
moves: a cluster of at least `DISC_POINTS` returns within `DISC_TOL` of such a disc, whose
centres over `LIDAR_FITS` scans keep `JITTER` of a line at `LIDAR_SPEED` or more (and it is
an obstacle again once it stops). The moving centre of a corner's or a jamb's visible part
fails that test; lidar alone with looser tests gave false peers at every corner and jamb
(measured).

Each cycle the confirmed tracks fill the free peer slots, nearest first, as messages (zero
acceleration, aged since the scan), and the circles of their returns leave the obstacle
circles, as a heard peer's do. A track ends when a heard peer stands on it (its messages are
back) or after `lost_peer_coast` s without a cluster (it is hidden, or left).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from planner.config import PerceptionConfig
from planner.kernels import disc_centres
from planner.observation import EgoObservation, PeerStates
from planner.perception import Circles, ScanClusters, drop_peers

__all__ = ["LostPeerTracker", "NoLostPeers", "body_centre", "make_lost_peers"]

GATE = 0.3  # m: a cluster's centre this near a track's prediction continues it
HEARD_OVERLAP = 0.5  # a heard peer within this share of the radii's sum of a track is that
#                     robot, heard again (two robots are never nearer than the sum)
GAUSS_NEWTON_STEPS = 4
_MIN_SPAN = 0.08  # s of centres before the velocity is the lidar's, not the last message's
MAX_TRACKS = 16
_ZERO = np.zeros(1, dtype=np.int64)
LIDAR_SPEED = 0.3  # m/s: a never-heard disc moving this fast is a peer
LIDAR_STOP = 0.1  # m/s: and below this an obstacle again
LIDAR_FITS = 4  # scans in the window where its cluster was a disc
_LIDAR_SPAN = 0.16  # s of its centres before it counts as moving
SURFACE_TOL = 0.1  # m: a peer just lost is seen again only where its surface is
JITTER = 0.02  # m: rms of those centres about their line (a disc fit is exact to noise)
DISC_POINTS = 3  # returns a never-heard cluster needs to be tried as a disc (2 always fit)
DISC_TOL = 0.01  # m: rms residual of that disc


def body_centre(points: np.ndarray, origin: np.ndarray, radius: float) -> np.ndarray:
    """The centre of a disc of `radius` whose near side the lidar returned as `points` (P, 2),
    seen from `origin` (`kernels.disc_centres`). Start: the points' mean pushed away from the
    sensor by the mean depth of a disc's front over their lateral half-width h, 0.5 sqrt(r^2 -
    h^2) + r^2 asin(h / r) / (2 h) (r for one point, pi r / 4 for a half disc); then, from two
    points on, Gauss-Newton steps on |p_i - c| = r (exact for a disc: two returns on one side
    of it had put the mean 6 cm off to that side), kept while they stay behind the points."""
    centre, rms, chord = np.empty((1, 2)), np.empty(1), np.empty(1)
    disc_centres(np.asarray(points, dtype=np.float64), _ZERO, np.array([len(points)]),
                 np.asarray(origin, dtype=np.float64), float(radius), GAUSS_NEWTON_STEPS,
                 centre, rms, chord)
    return centre[0]


class _Track:
    """One lost peer: its centres (time, x, y) within the window."""

    __slots__ = ("times", "centres", "radius", "velocity", "seen", "confirmed", "from_lidar",
                 "discs", "static")

    def __init__(self, t: float, centre: np.ndarray, velocity: np.ndarray, radius: float,
                 from_lidar: bool = False) -> None:
        self.times = [t]
        self.centres = [centre]
        self.radius = radius
        self.velocity = velocity
        self.seen = t  # last time a cluster continued it (or its last message)
        self.confirmed = False  # a peer: a cluster continued it, or (lidar) it moved
        self.from_lidar = from_lidar  # started by a disc that was never heard
        self.discs = [from_lidar]  # whether each centre came from a cluster that is a disc
        self.static = False  # a lidar track judged not moving: dropped

    def position(self, t: float) -> np.ndarray:
        return self.centres[-1] + self.velocity * (t - self.times[-1])

    def add(self, t: float, centre: np.ndarray, window: float, disc: bool) -> None:
        self.times.append(t)
        self.centres.append(centre)
        self.discs.append(disc)
        self.seen = t
        while self.times[-1] - self.times[0] > window + 1e-9:
            del self.times[0], self.centres[0], self.discs[0]
        span = self.times[-1] - self.times[0]
        if len(self.times) < 3 or span < _MIN_SPAN:
            return
        ts = np.asarray(self.times)
        ts -= ts.mean()
        cs = np.asarray(self.centres)
        mean = cs.mean(axis=0)
        self.velocity = (ts @ (cs - mean)) / (ts @ ts)
        if not self.from_lidar:
            return
        speed = math.hypot(*self.velocity)
        if self.confirmed:  # a never-heard disc that stopped is an obstacle again
            self.confirmed = speed >= LIDAR_STOP
            self.static = not self.confirmed
        elif sum(self.discs) >= LIDAR_FITS and span >= _LIDAR_SPAN:
            jitter = cs - mean - ts[:, None] * self.velocity
            self.confirmed = bool(speed >= LIDAR_SPEED and math.sqrt(
                (jitter ** 2).sum(axis=1).mean()) <= JITTER)
            self.static = not self.confirmed


class NoLostPeers:
    """A peer no longer heard is only lidar returns (`PerceptionConfig.lost_peers` off)."""

    num_tracked = 0

    def reset(self) -> None:
        pass

    def __call__(self, ego: EgoObservation, circles: Circles, clusters: ScanClusters,
                 scan_time: float) -> tuple[EgoObservation, Circles]:
        return ego, circles


class LostPeerTracker:
    """Follows the peers that stopped being heard and adds them to the ego's peers."""

    def __init__(self, config: PerceptionConfig) -> None:
        self.cfg = config
        self.reset()

    def reset(self) -> None:
        self._tracks: list[_Track] = []
        self._heard: tuple[float, PeerStates] | None = None  # the last cycle's peers
        self._last_scan = -math.inf
        self._discs: tuple[float, np.ndarray] = (-math.inf, np.zeros((0, 2)))  # last scan's
        self.num_tracked = 0  # tracks added as peers in the last call

    def __call__(self, ego: EgoObservation, circles: Circles, clusters: ScanClusters,
                 scan_time: float) -> tuple[EgoObservation, Circles]:
        """`ego` with the lost peers in its free slots, and `circles` (this scan's, heard peers'
        already dropped) without theirs."""
        peers = ego.peers
        have = peers.present
        t, cfg = ego.time, self.cfg
        last, self._heard = self._heard, (t, peers)
        now = None  # the heard peers brought to now, computed once and only when needed
        if last is not None and peers.count < last[1].count:  # a peer gone (or more left the slots)
            now = _heard_now(peers)
            self._note_lost(t, *now, *last)
        new_scan = scan_time > self._last_scan + 1e-9  # the lidar may be slower
        self._last_scan = max(self._last_scan, scan_time)
        if len(circles) and (new_scan or self._tracks):
            self._follow(circles, clusters, scan_time, new_scan, ego.radius)
        if not self._tracks:
            self.num_tracked = 0
            return ego, circles
        heard, heard_r = now if now is not None else _heard_now(peers)
        # a lost peer no cluster continued at once left the episode (its body left the physics)
        self._tracks = [tr for tr in self._tracks
                        if (tr.confirmed or (tr.from_lidar and not tr.static))
                        and t - tr.seen <= cfg.lost_peer_coast + 1e-9]
        if self._tracks and len(heard):  # heard again
            again = _heard_at(np.array([tr.position(t) for tr in self._tracks]),
                              np.array([tr.radius for tr in self._tracks]), heard, heard_r)
            self._tracks = [tr for tr, h in zip(self._tracks, again) if not h]
        free = np.flatnonzero(~have)
        tracks = [tr for tr in self._tracks if tr.confirmed]
        self.num_tracked = n = min(len(free), len(tracks))
        if not n:
            return ego, circles
        tracks = sorted(tracks, key=lambda tr: math.dist(tr.position(t), ego.position))[:n]
        present, pos, vel = have.copy(), peers.positions.copy(), peers.velocities.copy()
        acc, ages, radii = peers.accelerations.copy(), peers.ages.copy(), peers.radii.copy()
        for slot, tr in zip(free, tracks):
            present[slot] = True
            pos[slot], vel[slot], acc[slot] = tr.centres[-1], tr.velocity, 0.0
            ages[slot] = t - tr.times[-1]
            radii[slot] = tr.radius
        wps = prio = None
        if peers.waypoints is not None and peers.priorities is not None:  # a lost peer: no way
            wps, prio = peers.waypoints.copy(), peers.priorities.copy()       # given to it
            wps[free[:n]], prio[free[:n]] = pos[free[:n]], np.inf
        ego = replace(ego, peers=PeerStates(present, pos, vel, acc, ages, radii, wps, prio))
        # their returns, as a heard peer's (a grazing ray's return can be a cluster of its own)
        at_scan = np.array([tr.position(scan_time) for tr in tracks])
        circles = drop_peers(circles, clusters, at_scan, np.array([tr.radius for tr in tracks]))
        return ego, circles

    def _note_lost(self, t: float, heard: np.ndarray, heard_r: np.ndarray, t0: float,
                   before: PeerStates) -> None:
        """A track for each peer heard at `t0` (`before`) with no heard peer where it is now."""
        then, radii = _heard_now(before)
        vel = before.velocities[before.present]
        now = then + vel * (t - t0)
        # still heard: a heard peer where it is (the slots hold no robot ids)
        lost = np.flatnonzero(~_heard_at(now, radii, heard, heard_r))
        for i in lost:
            p, v, r = now[i], vel[i], radii[i]
            near = [tr for tr in self._tracks if math.dist(tr.position(t), p) < GATE]
            if near:  # a disc already followed: it is this robot
                for tr in near:
                    tr.from_lidar, tr.radius, tr.velocity = False, float(r), v.copy()
                continue
            if len(self._tracks) >= MAX_TRACKS:  # a heard robot before any never-heard disc
                idle = [j for j, tr in enumerate(self._tracks) if not tr.confirmed]
                if not idle:
                    continue
                del self._tracks[idle[0]]
            self._tracks.append(_Track(t, p, v.copy(), float(r)))

    def _follow(self, circles: Circles, clusters: ScanClusters, t: float, new_scan: bool,
                radius: float) -> None:
        """Match the tracks with the compact clusters no heard peer explains, nearest first
        within `GATE` of their predictions at scan time `t` (a new scan's centre continues a
        track), and start a lidar track on each new scan's unmatched cluster that is a disc of
        the ego's `radius` (the team's robots' size; `DISC_POINTS` returns within `DISC_TOL`)."""
        ks = np.unique(circles.cluster)
        first, stop, P = clusters.first[ks], clusters.stop[ks], clusters.points
        centres, rms, chord = np.empty((len(ks), 2)), np.empty(len(ks)), np.empty(len(ks))
        disc_centres(P, first, stop, clusters.origin, radius, GAUSS_NEWTON_STEPS, centres, rms,
                     chord)
        pairs = []
        if self._tracks:
            pred = np.array([tr.position(t) for tr in self._tracks])
            radii = np.array([tr.radius for tr in self._tracks])
            d = np.hypot(pred[:, None, 0] - centres[None, :, 0],
                         pred[:, None, 1] - centres[None, :, 1])
            near = (d <= GATE + 2.0 * np.abs(radii[:, None] - radius) + 0.1) & (
                chord[None, :] <= 2.0 * radii[:, None] + GATE)
            for i, j in zip(*np.nonzero(near)):
                c = (centres[j] if abs(radii[i] - radius) <= 0.01 else
                     body_centre(P[first[j]:stop[j]], clusters.origin, radii[i]))
                dist = math.dist(c, pred[i])
                tr = self._tracks[i]
                if not (tr.confirmed or tr.from_lidar):  # just lost: its surface, or it left
                    pts = P[first[j]:stop[j]]
                    if (np.hypot(*(pts - pred[i]).T) > radii[i] + SURFACE_TOL).any():
                        continue
                if dist <= GATE:
                    pairs.append((dist, int(i), int(j), c))
        disc = ((stop - first >= DISC_POINTS) & (rms <= DISC_TOL)
                & (chord <= 2.0 * radius + GATE))
        pairs.sort(key=lambda x: x[0])
        used_t, used_k = set(), set()
        for _, i, j, c in pairs:
            if i in used_t or j in used_k:
                continue
            used_t.add(i)
            used_k.add(j)
            tr = self._tracks[i]
            if not tr.from_lidar:
                tr.confirmed = True
            if new_scan:
                tr.add(t, c, self.cfg.lost_peer_window, bool(disc[j]))
        if not new_scan:
            return
        # a lidar track for each disc that moved since the last scan (a pillar's exact centre
        # does not, so static discs cost no track)
        t_last, last = self._discs
        fresh = np.flatnonzero(disc)
        self._discs = (t, centres[fresh])
        if used_k:
            fresh = np.array([j for j in fresh if j not in used_k], dtype=np.int64)
        if not (len(fresh) and len(last)):
            return
        step = np.hypot(centres[fresh, None, 0] - last[None, :, 0],
                        centres[fresh, None, 1] - last[None, :, 1])
        k = step.argmin(axis=1)
        step = step[np.arange(len(fresh)), k]
        moved = (step >= 0.5 * LIDAR_SPEED * (t - t_last)) & (step <= GATE)
        for j, kk in zip(fresh[moved], k[moved]):
            if len(self._tracks) >= MAX_TRACKS:
                break
            tr = _Track(t_last, last[kk].copy(), np.zeros(2), radius, from_lidar=True)
            tr.add(t, centres[j].copy(), self.cfg.lost_peer_window, True)
            self._tracks.append(tr)


def _heard_at(points: np.ndarray, radii: np.ndarray, heard: np.ndarray,
              heard_r: np.ndarray) -> np.ndarray:
    """Per disc (`points` (M, 2), `radii`), whether a heard peer's disc overlaps it by
    `HEARD_OVERLAP` of their radii's sum: the same robot (two never come nearer)."""
    if not len(heard):
        return np.zeros(len(points), dtype=bool)
    d = np.hypot(points[:, None, 0] - heard[None, :, 0], points[:, None, 1] - heard[None, :, 1])
    return (d < HEARD_OVERLAP * (radii[:, None] + heard_r[None, :])).any(axis=1)


def _heard_now(peers: PeerStates) -> tuple[np.ndarray, np.ndarray]:
    """The heard peers' positions brought to now (by their message age) and radii."""
    have = peers.present
    return peers.positions[have] + peers.velocities[have] * peers.ages[have, None], \
        peers.radii[have]


def make_lost_peers(config: PerceptionConfig) -> LostPeerTracker | NoLostPeers:
    """The tracker when `config.lost_peers` is on, else `NoLostPeers`."""
    return LostPeerTracker(config) if config.lost_peers else NoLostPeers()
