"""Sensors: a 2D lidar (compiled ray cast, numpy reference) and the peer-state link.

The lidar holds only its settings; `Lidar.scan` intersects every ray of every robot with every
segment and circle of the scene in one call of the compiled kernel `mrenv.raycast` (numba).
`cast_rays` is the numpy reference (one broadcast per primitive kind), bit-identical to the
kernel on this machine. Both agree with pymunk's `segment_query_first`
(tests/mrenv/test_lidar.py) and are many times faster than calling it per ray.
"""

from __future__ import annotations

import math
from types import ModuleType

import numpy as np

from mrenv.config import LidarConfig, LinkConfig

_EPS = 1e-12


def ray_angles(cfg: LidarConfig) -> np.ndarray:
    """Ray angles relative to the heading (rad). A full circle starts at 0 and steps evenly;
    a partial field of view is centred on the heading with rays at the cell centres."""
    n = cfg.num_rays
    if cfg.fov >= 2.0 * math.pi - 1e-9:
        return np.arange(n) * (2.0 * math.pi / n)
    step = cfg.fov / n
    return -0.5 * cfg.fov + (np.arange(n) + 0.5) * step


def cast_rays(
    origins: np.ndarray,
    angles: np.ndarray,
    max_range: float,
    segments: np.ndarray,
    circles: np.ndarray,
    segment_owner: np.ndarray | None = None,
    circle_owner: np.ndarray | None = None,
    dirs: np.ndarray | None = None,
) -> np.ndarray:
    """Distance along each ray to the first hit, `max_range` when nothing is hit.

    origins (N, 2) and absolute ray angles (N, R) give N robots' R rays; segments (S, 4) are
    x1, y1, x2, y2; circles (C, 3) are x, y, r. `*_owner` (S,) / (C,) name the robot a primitive
    belongs to (-1 for static ones): a robot's rays skip its own shape. A ray that starts inside
    a circle returns 0, as pymunk does.

    Arrays are laid out (robot, primitive, ray) so that the reduction over primitives runs over
    contiguous rows; masked entries become NaN, which every comparison below rejects.
    `dirs` (N, 2, R) may pass in the unit directions of `angles` when the caller has them.
    """
    n, r = angles.shape
    best = np.full((n, r), float(max_range))
    own = np.arange(n)[:, None]
    if dirs is None:
        dirs = np.stack((np.cos(angles), np.sin(angles)), axis=1)  # (N, 2, R)
    with np.errstate(divide="ignore", invalid="ignore"):
        if len(segments):
            ex = segments[:, 2] - segments[:, 0]
            ey = segments[:, 3] - segments[:, 1]
            wx = segments[None, :, 0] - origins[:, 0:1]  # (N, S): segment start - origin
            wy = segments[None, :, 1] - origins[:, 1:2]
            # o + t d = a + s e  ->  t = (w x e) / (d x e),  s = (w x d) / (d x e)
            num_t = wx * ey - wy * ex
            if segment_owner is not None:
                num_t = np.where(segment_owner[None, :] == own, np.nan, num_t)
            inv = 1.0 / (np.column_stack((ey, -ex)) @ dirs)  # (N, S, R)
            t = num_t[:, :, None] * inv
            s = (np.stack((-wy, wx), axis=2) @ dirs) * inv
            t = np.where((t >= 0.0) & (s >= 0.0) & (s <= 1.0), t, np.inf)
            np.minimum(best, t.min(axis=1), out=best)
        if len(circles):
            fx = origins[:, 0:1] - circles[None, :, 0]  # (N, C)
            fy = origins[:, 1:2] - circles[None, :, 1]
            c = fx * fx + fy * fy - circles[None, :, 2] ** 2
            if circle_owner is not None:
                c = np.where(circle_owner[None, :] == own, np.nan, c)
            b = np.stack((fx, fy), axis=2) @ dirs  # (N, C, R)
            t = -b - np.sqrt(b * b - c[:, :, None])
            t = np.where(t >= 0.0, t, np.inf)
            np.minimum(best, t.min(axis=1), out=best)
            inside = c <= 0.0
            if inside.any():  # a ray starting inside a circle hits it at once
                best[inside.any(axis=1)] = 0.0
    return best


class Lidar:
    """Per-robot 2D lidar: settings, ray directions, scan timing and noise.

    `compiled=False` casts with the numpy reference `cast_rays` instead of the numba kernel
    (same ranges; for measurements and machines where numba is unwanted).
    """

    def __init__(self, cfg: LidarConfig, dt: float, compiled: bool = True) -> None:
        self.cfg = cfg
        self.angles = ray_angles(cfg)
        self.period = 0.0 if cfg.rate_hz is None else 1.0 / cfg.rate_hz
        self.dt = dt
        self.compiled = compiled
        self._cast = _raycast().scan_one_world if compiled else None
        self._dirs: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def due(self, time: float, last_scan_time: float) -> bool:
        """Whether a new scan is taken at `time` (every step when rate_hz is None)."""
        if self.period == 0.0 or last_scan_time == -math.inf:
            return True
        return time - last_scan_time >= self.period - 1e-9

    def scan(
        self,
        positions: np.ndarray,
        headings: np.ndarray,
        segments: np.ndarray,
        circles: np.ndarray,
        segment_owner: np.ndarray,
        circle_owner: np.ndarray,
        rng: np.random.Generator,
        self_id: np.ndarray | None = None,
    ) -> np.ndarray:
        """Ranges (N, num_rays), with range noise, clipped to [0, range], and ray dropout (a
        dropped ray returns `range`, as if it hit nothing).

        Robot m's rays skip the primitives whose owner is `self_id[m]` (default m: owners
        numbered within `positions`)."""
        cached = self._dirs
        if cached is not None and cached[0].shape == headings.shape and \
                (cached[0] == headings).all():
            theta, dirs = cached[1], cached[2]  # holonomic robots never turn: rays stay put
        else:
            theta = headings[:, None] + self.angles[None, :]
            dirs = np.stack((np.cos(theta), np.sin(theta)), axis=1)
            self._dirs = (headings.copy(), theta, dirs)
        if self._cast is not None:
            ranges = self._cast(positions, dirs, self_id, float(self.cfg.range),
                                               segments, segment_owner, circles, circle_owner)
        else:
            if self_id is not None:  # owners -> indices within `positions`
                remap = {int(j): m for m, j in enumerate(self_id)}
                segment_owner = np.array([remap.get(int(j), -1) for j in segment_owner],
                                         dtype=np.int64)
                circle_owner = np.array([remap.get(int(j), -1) for j in circle_owner],
                                        dtype=np.int64)
            ranges = cast_rays(positions, theta, self.cfg.range, segments, circles,
                               segment_owner, circle_owner, dirs=dirs)
        if self.cfg.noise_std > 0.0:
            hit = ranges < self.cfg.range
            noise = rng.normal(0.0, self.cfg.noise_std, size=ranges.shape)
            ranges = np.where(hit, np.clip(ranges + noise, 0.0, self.cfg.range), ranges)
        if self.cfg.dropout > 0.0:  # no draw at 0: default episodes stay bit-identical
            ranges = np.where(rng.random(ranges.shape) < self.cfg.dropout, self.cfg.range,
                              ranges)
        return ranges


def _raycast() -> ModuleType:
    """`mrenv.raycast`, imported by the first compiled lidar (it imports numba)."""
    from mrenv import raycast

    return raycast


# Columns of one peer message / observation row.
PEER_FIELDS = ("present", "px", "py", "vx", "vy", "ax", "ay", "length", "width", "is_box", "age")
PEER_COLS = {name: i for i, name in enumerate(PEER_FIELDS)}
# Columns of a `peer_waypoints` row (`LinkConfig.share_waypoint`), aligned with the peer rows.
PEER_WAYPOINT_FIELDS = ("wx", "wy", "priority")
PRIORITY_TIE = 1e-4  # s per robot index added to the stamp: distinct priorities for every pair


def priorities(targets: np.ndarray) -> np.ndarray:
    """(N, 3) rows x, y, priority of each robot's current waypoint (`TaskTracker.target()`
    rows x, y, stamp): the priority is the stamp plus `PRIORITY_TIE` times the robot's index."""
    out = np.array(targets[:, :3], dtype=np.float64)
    out[:, 2] += PRIORITY_TIE * np.arange(len(out))
    return out


def footprint_radius(length: np.ndarray | float, width: np.ndarray | float,
                     is_box: np.ndarray | bool) -> np.ndarray:
    """Rotation-invariant radius of a footprint as peer messages carry it (vectorised).

    A circle sends its diameter as both length and width (`RobotSpec.extent`), so its radius
    is ``length / 2``; a box ``(length, width)`` becomes its circumscribed circle,
    ``hypot(length, width) / 2``, inside which it may rotate freely.
    """
    length = np.asarray(length, dtype=np.float64)
    width = np.asarray(width, dtype=np.float64)
    return np.where(np.asarray(is_box, dtype=bool), 0.5 * np.hypot(length, width), 0.5 * length)


class PeerLink:
    """Broadcast of time-stamped robot states with range, rate, latency, dropout and noise.

    Every robot keeps the newest delivered message from each peer. A message carries the sender's
    (p, v, a) at its send time, its footprint (length, width, is_box) and the send time; the
    observation reports its age. Robots that left the episode stop sending and are forgotten,
    and so are the `silent` ones from `silent_after` on.
    """

    def __init__(self, cfg: LinkConfig, n: int, extents: np.ndarray, is_box: np.ndarray) -> None:
        self.cfg = cfg
        self.n = n
        self.share = cfg.share_waypoint  # messages also carry (wx, wy, priority)
        self._width = 7 + (len(PEER_WAYPOINT_FIELDS) if self.share else 0)
        self.period = 0.0 if cfg.rate_hz is None else 1.0 / cfg.rate_hz
        self.extents = extents
        self.is_box = is_box
        self.silent = np.zeros(n, dtype=bool)
        self.silent[list(cfg.silent)] = True
        # Default link (every step, unlimited range, no delay, loss or noise): messages are the
        # current states, so the message matrices and the pending queue are skipped.
        self.ideal = (self.period == 0.0 and cfg.latency_s == 0.0 and cfg.dropout == 0.0
                      and cfg.noise_std == 0.0 and not math.isfinite(cfg.comm_range))
        self.reset()

    def reset(self) -> None:
        n = self.n
        self.last_send = -math.inf
        self.pending: list[tuple[float, np.ndarray, np.ndarray]] = []  # (time, msg, delivered)
        # receiver, sender: px py vx vy ax ay t_sent (and wx wy priority when shared)
        self.msg = np.zeros((n, n, self._width))
        self.have = np.zeros((n, n), dtype=bool)
        self._intent: np.ndarray | None = None  # the last update's (wx, wy, priority) rows

    def update(
        self,
        time: float,
        pos: np.ndarray,
        vel: np.ndarray,
        acc: np.ndarray,
        active: np.ndarray,
        rng: np.random.Generator,
        intent: np.ndarray | None = None,
    ) -> None:
        """Send (when due) and deliver (when their latency has passed) messages at `time`.
        `intent` (N, 3): each robot's `priorities` row, sent with its state when shared."""
        cfg = self.cfg
        n = self.n
        sending = active  # senders: the active robots less the silent ones once they fall silent
        if cfg.silent and time >= cfg.silent_after - 1e-9:
            sending = active & ~self.silent
        self._intent = intent
        if self.ideal:
            self._now = (time, pos, vel, acc, active, sending)
            return
        if self.period == 0.0 or time - self.last_send >= self.period - 1e-9:
            self.last_send = time
            state = np.concatenate((pos, vel, acc, np.full((n, 1), time))
                                   + ((intent,) if self.share else ()), axis=1)
            if cfg.noise_std > 0.0:
                state[:, 0:2] += rng.normal(0.0, cfg.noise_std, size=(n, 2))
                state[:, 2:4] += rng.normal(0.0, 0.1 * cfg.noise_std, size=(n, 2))
            ok = np.broadcast_to(sending[None, :] & active[:, None], (n, n)).copy()
            np.fill_diagonal(ok, False)
            if math.isfinite(cfg.comm_range):
                d = np.hypot(pos[:, None, 0] - pos[None, :, 0], pos[:, None, 1] - pos[None, :, 1])
                ok &= d <= cfg.comm_range
            if cfg.dropout > 0.0:
                ok &= rng.random((n, n)) >= cfg.dropout
            self.pending.append((time, state, ok))
        keep = []
        for sent, state, ok in self.pending:
            if sent + cfg.latency_s <= time + 1e-9:
                self.msg[ok] = np.broadcast_to(state[None], (n, n, self._width))[ok]
                self.have |= ok
            else:
                keep.append((sent, state, ok))
        self.pending = keep
        self.have &= sending[None, :]

    def rows(self, time: float, pos: np.ndarray, compiled: bool = True) -> np.ndarray:
        """(N, max_peers, len(PEER_FIELDS)) rows: each receiver's nearest heard peers first.

        The ideal link's rows come from a compiled loop (`mrenv.kernels.peer_rows_ideal`;
        `compiled=False`: the numpy code, the same rows)."""
        return self._rows(time, pos, compiled)[0]

    def rows_and_waypoints(self, time: float, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`rows` and, aligned with them, the (N, max_peers, 3) `peer_waypoints` rows (the
        senders' shared waypoints and priorities; zero where a row is empty)."""
        if not self.share:
            raise RuntimeError("rows_and_waypoints needs LinkConfig(share_waypoint=True)")
        peers, waypoints = self._rows(time, pos, False, True)
        assert waypoints is not None  # the numpy path always fills them
        return peers, waypoints

    def _rows(self, time: float, pos: np.ndarray, compiled: bool,
              with_waypoints: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
        n, k = self.n, self.cfg.max_peers
        out = np.zeros((n, k, len(PEER_FIELDS)))
        wps = np.zeros((n, k, len(PEER_WAYPOINT_FIELDS))) if with_waypoints else None
        kk = min(k, n)
        recv = np.arange(n)[:, None]
        if self.ideal and compiled:  # the same rows from one compiled loop
            t_sent, p, v, a, active, sending = self._now
            from mrenv.kernels import peer_rows_ideal

            peer_rows_ideal(pos, p, v, a, active, sending, self.extents, self.is_box, time - t_sent,
                            out)
            return out, None
        if self.ideal:  # every active robot hears every other one's current state
            t_sent, p, v, a, active, sending = self._now
            have = sending[None, :] & active[:, None]
            np.fill_diagonal(have, False)
            sender = p[None]  # (1, N, 2): the same for every receiver
        else:
            have, sender = self.have, self.msg[..., 0:2]
        if not have.any():
            return out, wps
        d = np.hypot(sender[..., 0] - pos[:, None, 0], sender[..., 1] - pos[:, None, 1])
        order = np.argsort(np.where(have, d, np.inf), axis=1, kind="stable")[:, :kk]
        sel = have[recv, order]
        rows = out[:, :kk]
        if self.ideal:
            rows[..., 1:3] = p[order]
            rows[..., 3:5] = v[order]
            rows[..., 5:7] = a[order]
            rows[..., 10] = time - t_sent
        else:
            msg = self.msg[recv, order]
            rows[..., 1:7] = msg[..., 0:6]
            rows[..., 10] = time - msg[..., 6]
        rows[..., 0] = sel
        rows[..., 7:9] = self.extents[order]
        rows[..., 9] = self.is_box[order]
        rows[~sel] = 0.0
        if wps is not None:
            w = wps[:, :kk]
            w[:] = self._intent[order] if self.ideal else self.msg[recv, order, 7:]
            w[~sel] = 0.0
        return out, wps
