"""Compiled (numba, `cache=True`) pieces of one env step: observation rows (with the ideal
link's peer rows), reward terms, holonomic accelerations, waypoint distances, the actions'
check and clip.

Each kernel repeats the arithmetic of the numpy code it replaces operation for operation (IEEE
operations and libm's `hypot` round the same in both), so observations stay bit-identical
(tests/mrenv/test_recorded_episodes.py). Kernels write into an `out` argument and return
nothing (or a flag): boxing a returned array costs every call an unpickle of its type.
Imported lazily by `mrenv.sensors` and `mrenv.env`: `import numba` alone costs a few tenths of
a second.
"""

from __future__ import annotations

import math

import numba
import numpy as np

_JIT = {"cache": True, "nogil": True, "boundscheck": False, "error_model": "numpy"}


@numba.njit(**_JIT)
def _peers_of(i, recv, pos, vel, acc, active, sending, extents, is_box, age, k_max, dst, off,
              d, taken):  # pragma: no cover - compiled
    """Receiver i's peer rows of the ideal link into dst[off : off + k_max * 11] (zeros past
    the heard peers); returns how many it heard."""
    n = pos.shape[0]
    for q in range(k_max * 11):
        dst[off + q] = 0.0
    heard = 0
    for j in range(n):
        taken[j] = True
        if j != i and sending[j] and active[i]:
            # the numpy code: hypot(sender - receiver) per axis
            d[j] = math.hypot(pos[j, 0] - recv[i, 0], pos[j, 1] - recv[i, 1])
            taken[j] = False
            heard += 1
    for slot in range(min(k_max, heard)):
        best = -1
        for j in range(n):  # the nearest not yet taken, the lower index on a tie
            if not taken[j] and (best < 0 or d[j] < d[best]):
                best = j
        taken[best] = True
        o = off + 11 * slot
        dst[o] = 1.0
        dst[o + 1] = pos[best, 0]
        dst[o + 2] = pos[best, 1]
        dst[o + 3] = vel[best, 0]
        dst[o + 4] = vel[best, 1]
        dst[o + 5] = acc[best, 0]
        dst[o + 6] = acc[best, 1]
        dst[o + 7] = extents[best, 0]
        dst[o + 8] = extents[best, 1]
        dst[o + 9] = is_box[best]
        dst[o + 10] = age
    return heard


@numba.njit(**_JIT)
def peer_rows_ideal(recv, pos, vel, acc, active, sending, extents, is_box, age,
                    out):  # pragma: no cover - compiled
    """Peer rows (N, K, 11) of the ideal link (`PeerLink.rows`): receiver i (at recv[i]) hears
    every other active sender j at its current state (pos, vel, acc); its nearest `K` first,
    ties by index (as numpy's stable argsort orders them). `out` is overwritten; rows past the
    heard peers are zero. Returns whether anyone heard anyone."""
    n = pos.shape[0]
    k_max = out.shape[1]
    flat = out.reshape(n, k_max * 11)
    d = np.empty(n)
    taken = np.empty(n, dtype=np.bool_)
    any_heard = False
    for i in range(n):
        if _peers_of(i, recv, pos, vel, acc, active, sending, extents, is_box, age, k_max,
                     flat[i], 0, d, taken):
            any_heard = True
    return any_heard


@numba.njit(**_JIT)
def observation_rows(template, time, pos, vel, acc, cos_h, sin_h, omega, waypoints, scan,
                     lidar_age, peers, ideal, active, sending, extents, is_box, peer_age, low,
                     high, out):  # pragma: no cover - compiled
    """The (N, D) float32 observations of `MultiRobotEnv._observe`: the constant template (body,
    limits) with every per-step field written in layout order, clipped to [low, high] in float64
    and then rounded to float32 (as `np.maximum`, `np.minimum` and `astype` do).

    `waypoints` (N, K_w * 4) are `TaskTracker.upcoming(0.0, K_w)`'s rows (the stamp in the time
    left column). The peer rows are `peers` (N, K * 11), or with `ideal` those of
    `peer_rows_ideal` (from pos, vel, acc, active, sending, extents, is_box, peer_age; `peers`
    then only gives K)."""
    n, size = template.shape
    nw = waypoints.shape[1]
    nr = scan.shape[1]
    npr = peers.shape[1]
    buf = np.empty(size)
    d = np.empty(n)
    taken = np.empty(n, dtype=np.bool_)
    for i in range(n):
        for c in range(size):
            buf[c] = template[i, c]
        buf[0] = time
        buf[1] = pos[i, 0]
        buf[2] = pos[i, 1]
        buf[3] = vel[i, 0]
        buf[4] = vel[i, 1]
        buf[5] = acc[i, 0]
        buf[6] = acc[i, 1]
        buf[7] = cos_h[i]
        buf[8] = sin_h[i]
        buf[9] = omega[i]
        c = 18  # body (4) and limits (4) come from the template
        for q in range(0, nw, 4):  # x, y, stamp, valid rows: the time left is stamp - time
            buf[c + q] = waypoints[i, q]
            buf[c + q + 1] = waypoints[i, q + 1]
            buf[c + q + 2] = waypoints[i, q + 2] - time if waypoints[i, q + 3] > 0.0 else 0.0
            buf[c + q + 3] = waypoints[i, q + 3]
        c += nw
        for q in range(nr):
            buf[c + q] = scan[i, q]
        c += nr
        buf[c] = lidar_age
        c += 1
        if ideal:
            _peers_of(i, pos, pos, vel, acc, active, sending, extents, is_box, peer_age,
                      npr // 11, buf, c, d, taken)
        else:
            for q in range(npr):
                buf[c + q] = peers[i, q]
        for c in range(size):
            v = buf[c]
            lo = low[c]
            hi = high[c]
            if v < lo:  # np.maximum / np.minimum: NaN would propagate, and never occurs here
                v = lo
            if v > hi:
                v = hi
            out[i, c] = np.float32(v)


@numba.njit(**_JIT)
def reward_table(prev_dist, dist, reached, reached_goal, contacts, late, actions, dt,
                 weights, out):  # pragma: no cover - compiled
    """Rows of `out` (6, N): the terms of `mrenv.rewards.TERMS` in order (as `reward_terms`
    computes them) and their weighted sum (as `total_reward` adds them: 0 + w0 t0 + ...)."""
    n = dist.shape[0]
    for i in range(n):
        t0 = prev_dist[i] - dist[i]
        t1 = np.float64(reached[i]) + np.float64(reached_goal[i])
        t2 = -np.float64(contacts[i])
        t3 = -dt * np.float64(late[i])
        t4 = -(actions[i, 0] * actions[i, 0] + actions[i, 1] * actions[i, 1])
        out[0, i] = t0
        out[1, i] = t1
        out[2, i] = t2
        out[3, i] = t3
        out[4, i] = t4
        total = 0.0 + weights[0] * t0
        total = total + weights[1] * t1
        total = total + weights[2] * t2
        total = total + weights[3] * t3
        out[5, i] = total + weights[4] * t4


@numba.njit(**_JIT)
def holonomic_accel(actions, vel, max_accel, max_speed, dt, out):  # pragma: no cover - compiled
    """`TeamDynamics.commands` and `plan_step`'s acceleration for an all-holonomic team: the
    action scaled by max_accel with its norm clipped to it, shortened so that the speed at the
    end of the step is at most max_speed (the same operations in the same order)."""
    for i in range(actions.shape[0]):
        ax = actions[i, 0] * max_accel[i]
        ay = actions[i, 1] * max_accel[i]
        norm = math.hypot(ax, ay)
        scale = min(1.0, max_accel[i] / max(norm, 1e-12))
        ax = ax * scale
        ay = ay * scale
        vx = vel[i, 0] + ax * dt
        vy = vel[i, 1] + ay * dt
        speed = math.hypot(vx, vy)
        if speed > max_speed[i]:
            f = max_speed[i] / speed
            ax = (vx * f - vel[i, 0]) / dt
            ay = (vy * f - vel[i, 1]) / dt
        out[i, 0] = ax
        out[i, 1] = ay


@numba.njit(**_JIT)
def clip_unit(v):  # pragma: no cover - compiled
    """v clipped to [-1, 1] as np.maximum, then np.minimum clip a finite value."""
    if v < -1.0:
        v = -1.0
    if v > 1.0:
        v = 1.0
    return v


@numba.njit(**_JIT)
def clip_actions(actions, rows, out):  # pragma: no cover - compiled
    """out[rows[j]] = actions[j] clipped to [-1, 1] (`clip_unit`); returns False at the first
    value that is not finite (out is then partly written)."""
    for j in range(actions.shape[0]):
        for c in range(actions.shape[1]):
            v = actions[j, c]
            if not math.isfinite(v):
                return False
            out[rows[j], c] = clip_unit(v)
    return True


@numba.njit(**_JIT)
def waypoint_distance(pos, target, running, max_tol, dist):  # pragma: no cover - compiled
    """dist[i] = |pos[i] - target[i, :2]| (as `TaskTracker.distance`: hypot of the per-axis
    differences); returns whether any `running` robot is within `max_tol` of its waypoint."""
    near = False
    for i in range(pos.shape[0]):
        d = math.hypot(pos[i, 0] - target[i, 0], pos[i, 1] - target[i, 1])
        dist[i] = d
        if d <= max_tol and running[i]:
            near = True
    return near
