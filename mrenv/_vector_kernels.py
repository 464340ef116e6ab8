"""Compiled (numba, `cache=True`) observation assembly of `mrenv.vector` over K worlds at once.

`observe` writes what `MultiRobotEnv._observe` writes for every robot of every world, field by
field, with the same float64 arithmetic (the waypoint rows of `TaskTracker.upcoming`, the peer
rows of an ideal `PeerLink.rows`: heard peers sorted by `hypot` distance, ties by index, as a
stable argsort orders them), then clips to the observation bounds and rounds to float32 as numpy
does. Cosine and sine of the headings come in from numpy. Imported lazily by `mrenv.vector`
(`import numba` costs a few tenths of a second).
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, nogil=True, boundscheck=False)
def observe(template, low, high, offs, time, pos, vel, acc, cos_h, sin_h, omega,
            points, count, index, num_wp, scan, scan_age, active, sending, feats, max_peers, emit,
            peers_in, out):  # pragma: no cover - compiled
    """out (K, N, D) float32. offs: start columns of time, position, velocity, acceleration,
    heading, omega, waypoints, lidar, lidar_age, peers. points (K*N, W, 3), count and index
    (K*N,) are the stacked `TaskTracker` arrays. An ideal link: active robot i hears every
    other `sending` robot (both (K, N) bool); feats (K, N, 9) are the senders' p, v, a,
    length, width, is_box; a non-empty `peers_in` (K, N, max_peers * 11) gives the peer
    rows instead. emit (K, N): rows to write (others are zeros)."""
    k_total, n = pos.shape[0], pos.shape[1]
    d = template.shape[1]
    r = scan.shape[2]
    wmax = points.shape[1]
    row = np.empty(d)
    dist = np.empty(n)
    idx = np.empty(n, dtype=np.int64)
    kk = min(max_peers, n)
    use_in = peers_in.shape[0] > 0
    for k in range(k_total):
        t = time[k]
        for i in range(n):
            if not emit[k, i]:
                for j in range(d):
                    out[k, i, j] = 0.0
                continue
            for j in range(d):
                row[j] = template[i, j]
            row[offs[0]] = t
            row[offs[1]] = pos[k, i, 0]
            row[offs[1] + 1] = pos[k, i, 1]
            row[offs[2]] = vel[k, i, 0]
            row[offs[2] + 1] = vel[k, i, 1]
            row[offs[3]] = acc[k, i, 0]
            row[offs[3] + 1] = acc[k, i, 1]
            row[offs[4]] = cos_h[k, i]
            row[offs[4] + 1] = sin_h[k, i]
            row[offs[5]] = omega[k, i]
            m = k * n + i
            for w in range(num_wp):
                c = offs[6] + 4 * w
                q = index[m] + w
                if q < count[m]:
                    q = min(q, wmax - 1)
                    row[c] = points[m, q, 0]
                    row[c + 1] = points[m, q, 1]
                    row[c + 2] = points[m, q, 2] - t
                    row[c + 3] = 1.0
                else:
                    row[c] = 0.0
                    row[c + 1] = 0.0
                    row[c + 2] = 0.0
                    row[c + 3] = 0.0
            for j in range(r):
                row[offs[7] + j] = scan[k, i, j]
            row[offs[8]] = scan_age[k]
            p0 = offs[9]
            if use_in:
                for j in range(max_peers * 11):
                    row[p0 + j] = peers_in[k, i, j]
            else:
                for j in range(max_peers * 11):
                    row[p0 + j] = 0.0
                heard = 0
                for s in range(n):
                    if s != i and sending[k, s] and active[k, i]:
                        e = math.hypot(pos[k, s, 0] - pos[k, i, 0], pos[k, s, 1] - pos[k, i, 1])
                        q = heard
                        while q > 0 and dist[q - 1] > e:  # stable: equal distances keep order
                            dist[q] = dist[q - 1]
                            idx[q] = idx[q - 1]
                            q -= 1
                        dist[q] = e
                        idx[q] = s
                        heard += 1
                for q in range(min(heard, kk)):
                    s = idx[q]
                    c = p0 + 11 * q
                    row[c] = 1.0
                    for f in range(9):
                        row[c + 1 + f] = feats[k, s, f]
                    row[c + 10] = 0.0  # an ideal link's message is sent at the time it is read
            for j in range(d):
                v = row[j]
                if v < low[j]:
                    v = low[j]
                if v > high[j]:
                    v = high[j]
                out[k, i, j] = v
    return out
