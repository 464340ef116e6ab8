"""Compiled (numba, `cache=True`) loops of the planner's per-cycle geometry.

Each kernel is the only implementation of its step; the public functions that call it
(`safe_region.safe_polytopes`, `regions.BufferedRegions`, the `perception` stages) keep the
documentation of the maths. Vectorised numpy spent most of these steps' time in the overhead
of small array operations (tens of calls of a few microseconds each, per cycle): as loops they
cost a few microseconds in all. Kernels write into `out` arguments.

Each kernel has one explicit signature (any array layout), so it is compiled, or loaded from
`planner/__pycache__`, when this module is imported, not at its first call: loading them there
took ~20 ms, which made every process's first decision late.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import types as nt

_JIT = {"cache": True, "nogil": True, "boundscheck": False, "error_model": "numpy"}
f8, i8, b1 = nt.float64, nt.int64, nt.boolean


def _array(dtype: nt.Type, ndim: int, readonly: bool) -> nt.Array:
    return nt.Array(dtype, ndim, "A", readonly=readonly)


# inputs (readonly: any array, writeable or not) and outputs, in any layout
R1, R2, R3 = (_array(f8, d, True) for d in (1, 2, 3))
RB1, RB2, RI1 = _array(b1, 1, True), _array(b1, 2, True), _array(i8, 1, True)
W1, W2, W3 = (_array(f8, d, False) for d in (1, 2, 3))
WB1, WB2, WI1 = _array(b1, 1, False), _array(b1, 2, False), _array(i8, 1, False)
TINY = 1e-9  # a distance below which a normal is undefined
CAPSULE_COLUMNS = 8  # obstacle rows x, y, r, ax, ay, bx, by, t (`obstacles.capsule_rows`)


@numba.njit(nt.void(R2, R3, R1, RB2, f8, b1, R1, b1, f8, R1, W3, W2, WB2, WB2, i8), **_JIT)
def half_planes(ref, centers, radii, ok, ego_radius, buffered, cur, has_cur, margin, anchor,
                A, b, relaxed, degenerate, j0):  # pragma: no cover - compiled
    """One plane per sample s and disc j (`centers` (S, J, 2), `radii` (J,), `ok` (S, J))
    into faces j0 + j of `A` (S, F, 2), `b`, `relaxed`, `degenerate` (S, F): the normal from
    `ref[s]` to the disc (from `anchor` if the disc sits on `ref[s]`, else +x), the supporting
    or (`buffered`) halved offset, moved back to keep `ref[s]` (and `cur`) `margin` inside.
    A disc not `ok` gets the zero face with b = inf."""
    S, J = ok.shape
    for s in range(S):
        for j in range(J):
            f = j0 + j
            if not ok[s, j]:
                A[s, f, 0] = 0.0
                A[s, f, 1] = 0.0
                b[s, f] = np.inf
                relaxed[s, f] = False
                degenerate[s, f] = False
                continue
            cx, cy = centers[s, j, 0], centers[s, j, 1]
            dx, dy = cx - ref[s, 0], cy - ref[s, 1]
            d = math.hypot(dx, dy)
            deg = d <= TINY
            dm = max(d, TINY)
            nx, ny = dx / dm, dy / dm
            if deg:
                ax, ay = cx - anchor[0], cy - anchor[1]
                da = math.hypot(ax, ay)
                if da > TINY:
                    nx, ny = ax / da, ay / da
                else:
                    nx, ny = 1.0, 0.0
            r_sum = radii[j] + ego_radius
            n_c = nx * cx + ny * cy
            n_p = nx * ref[s, 0] + ny * ref[s, 1]
            off = 0.5 * (n_p + n_c) - 0.5 * r_sum if buffered else n_c - r_sum
            need = n_p + margin
            if has_cur:
                need = max(need, nx * cur[0] + ny * cur[1] + margin)
            rel = off < need
            A[s, f, 0] = nx
            A[s, f, 1] = ny
            b[s, f] = need if rel else off
            relaxed[s, f] = rel
            degenerate[s, f] = deg


@numba.njit(nt.void(R2, R2, f8, R2, R1, b1, f8, W3, W2, WB2, i8), **_JIT)
def anchor_planes(circles, anchors, ego_radius, ref, cur, has_cur, margin, A, b, relaxed,
                  j0):  # pragma: no cover - compiled
    """Obstacle faces j0 + m re-planed with the normal from `anchors[m]` to circle m, at every
    sample, where that plane keeps every `ref` point (and `cur`) `margin` inside."""
    S = ref.shape[0]
    for m in range(circles.shape[0]):
        dx, dy = circles[m, 0] - anchors[m, 0], circles[m, 1] - anchors[m, 1]
        d = math.hypot(dx, dy)
        if d <= TINY:
            continue
        nx, ny = dx / d, dy / d
        off = nx * circles[m, 0] + ny * circles[m, 1] - circles[m, 2] - ego_radius
        worst = -np.inf
        for s in range(S):
            worst = max(worst, nx * ref[s, 0] + ny * ref[s, 1])
        if has_cur:
            worst = max(worst, nx * cur[0] + ny * cur[1])
        if worst + margin > off:
            continue
        for s in range(S):
            A[s, j0 + m, 0] = nx
            A[s, j0 + m, 1] = ny
            b[s, j0 + m] = off
            relaxed[s, j0 + m] = False


@numba.njit(nt.UniTuple(f8, 2)(f8, f8, f8, f8, f8, f8, f8), **_JIT)
def _disc_span(qx, qy, nx, ny, cx, cy, rho):  # pragma: no cover - compiled
    """Where the ray q + s n enters and leaves the disc (c, rho); (inf, -inf) if it misses."""
    dx, dy = cx - qx, cy - qy
    along = dx * nx + dy * ny
    gap2 = rho * rho - (dx * dx + dy * dy - along * along)
    if gap2 <= 0.0:
        return np.inf, -np.inf
    half = math.sqrt(gap2)
    return along - half, along + half


@numba.njit(**_JIT)
def _free(qx, qy, nx, ny, rows, inflate):  # pragma: no cover - compiled
    """`free_along` from the ray's coordinates."""
    best = np.inf
    capsules = rows.shape[1] == CAPSULE_COLUMNS
    for m in range(rows.shape[0]):
        if not capsules:
            enter, leave = _disc_span(qx, qy, nx, ny, rows[m, 0], rows[m, 1],
                                      rows[m, 2] + inflate)
        else:
            rho = rows[m, 7] + inflate
            ax, ay, bx, by = rows[m, 3], rows[m, 4], rows[m, 5], rows[m, 6]
            e1, l1 = _disc_span(qx, qy, nx, ny, ax, ay, rho)
            e2, l2 = _disc_span(qx, qy, nx, ny, bx, by, rho)
            enter, leave = min(e1, e2), max(l1, l2)
            hx, hy = bx - ax, by - ay
            length = math.hypot(hx, hy)
            if length > TINY:  # the rectangle: the segment grown by rho across
                ux, uy = hx / length, hy / length
                lo_s, hi_s = -np.inf, np.inf
                for wx, wy, lo, hi in ((ux, uy, 0.0, length), (-uy, ux, -rho, rho)):
                    x0 = (qx - ax) * wx + (qy - ay) * wy
                    dx = nx * wx + ny * wy
                    if abs(dx) < 1e-12:
                        if x0 < lo or x0 > hi:
                            lo_s, hi_s = np.inf, -np.inf
                        continue
                    t0, t1 = (lo - x0) / dx, (hi - x0) / dx
                    lo_s, hi_s = max(lo_s, min(t0, t1)), min(hi_s, max(t0, t1))
                if lo_s <= hi_s:
                    enter, leave = min(enter, lo_s), max(leave, hi_s)
        if leave > 0.0 and enter < best:  # an obstacle wholly behind q does not bound the way
            best = enter
    return max(best, 0.0)


@numba.njit(f8(R1, R1, R2, f8), **_JIT)
def free_along(q, n, rows, inflate):  # pragma: no cover - compiled
    """`lanes.free_along`: the distance along the ray q + s n (unit n) to the first obstacle
    grown by `inflate` whose far side lies ahead; rows are circles (x, y, r) or, with 8
    columns, capsules (x, y, r, ax, ay, bx, by, t)."""
    return _free(q[0], q[1], n[0], n[1], rows, inflate)


@numba.njit(f8(R1, R2, f8, R2), **_JIT)
def narrowest_chord(q, rows, inflate, directions):  # pragma: no cover - compiled
    """`give_way.narrowest_chord` over the unit `directions` (K, 2)."""
    for level in range(3):
        grow = inflate * (1.0, 0.5, 0.0)[level]
        best, inside = np.inf, False
        for k in range(directions.shape[0]):
            nx, ny = directions[k, 0], directions[k, 1]
            ahead = _free(q[0], q[1], nx, ny, rows, grow)
            behind = _free(q[0], q[1], -nx, -ny, rows, grow)
            if ahead == 0.0 or behind == 0.0:
                inside = True
                break
            best = min(best, ahead + behind)
        if not inside:
            return best - 2.0 * (inflate - grow)
    return np.inf


@numba.njit(nt.UniTuple(f8, 2)(f8, f8, f8, f8, f8, f8), **_JIT)
def _on_segment(px, py, ax, ay, hx, hy):  # pragma: no cover - compiled
    """The point of the segment a + s h, s in [0, 1], nearest p (a itself when h is 0)."""
    h2 = hx * hx + hy * hy
    s = 0.0
    if h2 > TINY * TINY:
        s = min(max(((px - ax) * hx + (py - ay) * hy) / h2, 0.0), 1.0)
    return ax + s * hx, ay + s * hy


@numba.njit(nt.void(R2, R2, b1, W3), **_JIT)
def segment_points(points, caps, paired, out):  # pragma: no cover - compiled
    """out[k, m]: the point of capsule m's segment (`caps` rows x, y, r, ax, ay, bx, by, t)
    nearest points[k] (`points` (S, 2), `out` (S, M, 2)); `paired`: only out[m, 0], nearest
    points[m] (`points` (M, 2), `out` (M, 1, 2))."""
    for m in range(caps.shape[0]):
        ax, ay = caps[m, 3], caps[m, 4]
        hx, hy = caps[m, 5] - ax, caps[m, 6] - ay
        if paired:
            out[m, 0, 0], out[m, 0, 1] = _on_segment(points[m, 0], points[m, 1], ax, ay, hx, hy)
            continue
        for k in range(points.shape[0]):
            out[k, m, 0], out[k, m, 1] = _on_segment(points[k, 0], points[k, 1], ax, ay, hx, hy)


@numba.njit(nt.void(R2, R1, RI1, RI1, RB1, R2, R1, f8, W2), **_JIT)
def piece_capsules(P, ranges, start, stop, round_, center, radius, ray_step, out
                   ):  # pragma: no cover - compiled
    """out[m] = (ax, ay, bx, by, t): piece m (points P[start[m]:stop[m]]) as the segment
    between its end points grown by t, the farthest point's distance from it plus half the ray
    spacing at its range; a round piece (a fitted circle) keeps its circle (a = b = centre)."""
    for m in range(start.shape[0]):
        if round_[m]:
            out[m, 0], out[m, 1] = center[m, 0], center[m, 1]
            out[m, 2], out[m, 3] = center[m, 0], center[m, 1]
            out[m, 4] = radius[m]
            continue
        i0, i1 = start[m], stop[m] - 1
        ax, ay = P[i0, 0], P[i0, 1]
        hx, hy = P[i1, 0] - ax, P[i1, 1] - ay
        t = 0.0
        for j in range(i0, i1 + 1):
            x, y = _on_segment(P[j, 0], P[j, 1], ax, ay, hx, hy)
            t = max(t, math.hypot(P[j, 0] - x, P[j, 1] - y) + 0.5 * ray_step * ranges[j])
        out[m, 0], out[m, 1], out[m, 2], out[m, 3], out[m, 4] = ax, ay, ax + hx, ay + hy, t


@numba.njit(f8(f8, f8, f8, f8, f8, f8), **_JIT)
def closest_gap(gx, gy, dx, dy, r_sum, T):  # pragma: no cover - compiled
    """Free gap (distance - r_sum) at the closest approach within [0, T] of two points
    (gx, gy) apart whose difference moves at (dx, dy)."""
    dv2 = dx * dx + dy * dy
    t_c = min(max(-(gx * dx + gy * dy) / max(dv2, 1e-12), 0.0), T)
    return math.hypot(gx + t_c * dx, gy + t_c * dy) - r_sum


@numba.njit(f8(f8, f8), **_JIT)
def _ramp(x, ramp):  # pragma: no cover - compiled
    return min(max(x / ramp, 0.0), 1.0)


@numba.njit(i8(R1, R1, R2, R2, R1, R1, RB1, R1, f8, f8, b1, W3, W2), **_JIT)
def slide_planes(p, v, now, pv, r_sum, ages, present, ts, ramp, max_age, priority, A, b
                 ):  # pragma: no cover - compiled
    """Replace peer face k of `A` (S, F, 2), `b` (S, F) by its sliding plane wherever a weight
    is positive (`regions.BufferedRegions._slide`); returns how many faces slide."""
    T = ts[-1]
    slid = 0
    for k in range(now.shape[0]):
        if not present[k]:
            continue
        gx, gy = now[k, 0] - p[0], now[k, 1] - p[1]
        w = _ramp(closest_gap(gx, gy, pv[k, 0] - v[0], pv[k, 1] - v[1], r_sum[k], T), ramp)
        w_own, w_peer = w, w
        if priority:
            c_own = closest_gap(gx, gy, -v[0], -v[1], r_sum[k], T)
            c_peer = closest_gap(gx, gy, pv[k, 0], pv[k, 1], r_sum[k], T)
            lead = min(max((c_own - c_peer) / ramp, -1.0), 1.0)
            wo = max(w, _ramp(c_own, ramp) * max(lead, 0.0))
            wp = max(w, _ramp(c_peer, ramp) * max(-lead, 0.0))
            clear = True
            for s in range(ts.shape[0]):
                rx = gx + ts[s] * (wp * pv[k, 0] - wo * v[0])
                ry = gy + ts[s] * (wp * pv[k, 1] - wo * v[1])
                if math.hypot(rx, ry) < r_sum[k]:
                    clear = False
                    break
            if clear:
                w_own, w_peer = wo, wp
        fade = min(max(1.0 - ages[k] / max_age, 0.0), 1.0)
        w_own, w_peer = w_own * fade, w_peer * fade
        if w_own <= 0.0 and w_peer <= 0.0:
            continue
        slid += 1
        for s in range(ts.shape[0]):
            ox, oy = p[0] + w_own * ts[s] * v[0], p[1] + w_own * ts[s] * v[1]
            qx = now[k, 0] + w_peer * ts[s] * pv[k, 0]
            qy = now[k, 1] + w_peer * ts[s] * pv[k, 1]
            dx, dy = qx - ox, qy - oy
            d = math.hypot(dx, dy)
            nx, ny = dx / d, dy / d
            A[s, k, 0] = nx
            A[s, k, 1] = ny
            b[s, k] = nx * (0.5 * (qx + ox)) + ny * (0.5 * (qy + oy)) - 0.5 * r_sum[k]
    return slid


@numba.njit(nt.UniTuple(f8, 2)(R2, i8, i8), **_JIT)
def _mean(P, i0, i1):  # pragma: no cover - compiled
    """The mean of the points P[i0:i1], summed in order."""
    mx, my = 0.0, 0.0
    for i in range(i0, i1):
        mx += P[i, 0]
        my += P[i, 1]
    n = i1 - i0
    return mx / n, my / n


@numba.njit(nt.void(R2, RI1, RI1, R1, f8, f8, i8, W2, W1, WB1), **_JIT)
def fit_circles(P, first, stop, origin, max_fit_radius, fit_tol, min_points, center, radius,
                fitted):  # pragma: no cover - compiled
    """Bullock's centred Kasa fit of each cluster's points P[first[k]:stop[k]] into
    `center` (K, 2), `radius`, `fitted` (K,) (`perception.fit_circles`)."""
    for k in range(first.shape[0]):
        i0, i1 = first[k], stop[k]
        n = i1 - i0
        mx, my = _mean(P, i0, i1)
        suu, svv, suv, ru, rv = 0.0, 0.0, 0.0, 0.0, 0.0
        for i in range(i0, i1):
            u, v = P[i, 0] - mx, P[i, 1] - my
            uu, vv = u * u, v * v
            suu += uu
            svv += vv
            suv += u * v
            ru += (uu + vv) * u
            rv += (uu + vv) * v
        det = suu * svv - suv * suv
        ok_det = det > 1e-9 * ((suu + svv) * (suu + svv))
        safe_det = det if ok_det else 1.0
        uc = 0.5 * (ru * svv - rv * suv) / safe_det
        vc = 0.5 * (rv * suu - ru * suv) / safe_det
        r = math.sqrt(uc * uc + vc * vc + (suu + svv) / n)
        cx, cy = mx + uc, my + vc
        sq = 0.0
        for i in range(i0, i1):
            e = math.hypot(P[i, 0] - cx, P[i, 1] - cy) - r
            sq += e * e
        rms = math.sqrt(sq / n)
        behind = (math.hypot(cx - origin[0], cy - origin[1])
                  > math.hypot(mx - origin[0], my - origin[1]))
        span = math.hypot(P[i1 - 1, 0] - P[i0, 0], P[i1 - 1, 1] - P[i0, 1])
        center[k, 0], center[k, 1], radius[k] = cx, cy, r
        fitted[k] = (ok_det and n >= max(min_points, 3) and r <= max_fit_radius and r <= span
                     and rms <= fit_tol and behind)


@numba.njit(**_JIT)
def _corner(P, i0, i1, origin, tol):  # pragma: no cover - compiled
    """The point of P[i0 + 1:i1] farthest from the chord P[i0]-P[i1] when it is farther than
    `tol` and behind the chord seen from `origin` (a corner seen from inside: the capsule
    grown to it bulges towards the sensor; in front of the chord, on a tree's arc, the
    capsule is tight where it reaches); else -1."""
    ax, ay = P[i0, 0], P[i0, 1]
    hx, hy = P[i1, 0] - ax, P[i1, 1] - ay
    far, d_far = -1, tol
    for j in range(i0 + 1, i1):
        x, y = _on_segment(P[j, 0], P[j, 1], ax, ay, hx, hy)
        d = math.hypot(P[j, 0] - x, P[j, 1] - y)
        if d > d_far:
            far, d_far = j, d
    if far >= 0 and ((hx * (P[far, 1] - ay) - hy * (P[far, 0] - ax))
                     * (hx * (origin[1] - ay) - hy * (origin[0] - ax))) >= 0:
        far = -1
    return far


@numba.njit(**_JIT)
def _cover_piece(P, ranges, i0, i1, k, origin, ray_step, fit_center, fit_radius, fitted,
                 center, radius, m):  # pragma: no cover - compiled
    """center[m], radius[m]: the circle covering points i0..i1 of cluster k."""
    if fitted[k]:
        cx, cy = fit_center[k, 0], fit_center[k, 1]
    else:
        # The sensor sees only the front of an object: the centre goes behind the piece by
        # half its chord, along the chord's normal on the far side (a wall seen at a
        # grazing angle is pushed into the wall, not along the ray). A straight piece of
        # chord L then protrudes ~0.21 L in front of the wall instead of L / 2, so
        # waypoints 0.5 m off a wall stay reachable when obstacles bound the regions.
        cx, cy = 0.5 * (P[i0, 0] + P[i1, 0]), 0.5 * (P[i0, 1] + P[i1, 1])
        hx, hy = P[i1, 0] - P[i0, 0], P[i1, 1] - P[i0, 1]
        chord = math.hypot(hx, hy)
        cm = max(chord, 1e-9)
        nx, ny = -hy / cm, hx / cm
        side = np.sign(nx * (cx - origin[0]) + ny * (cy - origin[1]))
        push = 0.5 * chord * (1.0 if side == 0 else side)
        cx, cy = cx + push * nx, cy + push * ny
    cover, pad = -np.inf, -np.inf
    for j in range(i0, i1 + 1):
        cover = max(cover, math.hypot(P[j, 0] - cx, P[j, 1] - cy))
        pad = max(pad, (0.5 * ray_step) * ranges[j])
    center[m, 0], center[m, 1] = cx, cy
    radius[m] = max(fit_radius[k], cover) if fitted[k] else cover + pad


@numba.njit(i8(R2, R1, RB1, RB1, RI1, RI1, RI1, R1, f8, f8, f8, R2, R1, RB1, W2, W1, WI1,
               WI1, WI1), **_JIT)
def cover_clusters(P, ranges, cont, starts, label, first, stop, origin, ray_step,
                   max_cluster_length, corner_tol, fit_center, fit_radius, fitted, center,
                   radius, start, end, cluster):  # pragma: no cover - compiled
    """The cover circles of the clusters (`perception.cover_clusters`) into `center` (N, 2),
    `radius`, `start`, `end`, `cluster` (N,); returns how many. `corner_tol` > 0: a piece of
    an unfitted cluster is split at its point farthest from its chord while that point is
    farther than `corner_tol` and behind the chord seen from `origin` (a corner seen from
    inside), pieces kept in point order."""
    N = P.shape[0]
    arc = np.empty(N)
    arc[0] = 0.0
    for i in range(N - 1):  # arc length along the points, not across cluster boundaries
        seg = math.hypot(P[i + 1, 0] - P[i, 0], P[i + 1, 1] - P[i, 1]) if cont[i] else 0.0
        arc[i + 1] = arc[i] + seg
    piece = np.zeros(N, dtype=np.int64)
    for k in range(first.shape[0]):
        a0 = arc[first[k]]
        total = -np.inf
        for i in range(first[k], stop[k]):
            arc[i] -= a0
            total = max(total, arc[i])
        if max_cluster_length > 0:
            n_pieces = 1.0 if fitted[k] else max(math.ceil(total / max_cluster_length - 1e-9),
                                                  1.0)
            piece_len = total / n_pieces if total > 0 else 1.0
            for i in range(first[k], stop[k]):
                piece[i] = int(min(math.floor(arc[i] / piece_len), n_pieces - 1))
    m = 0
    i0 = 0
    todo = np.empty((N, 2), dtype=np.int64)  # pieces still to split, the next on top
    for i in range(1, N + 1):
        if i < N and not starts[i] and piece[i] == piece[i - 1]:
            continue
        k = label[i0]
        todo[0, 0], todo[0, 1] = i0, i - 1
        n_todo = 1
        while n_todo > 0:
            n_todo -= 1
            j0, j1 = todo[n_todo, 0], todo[n_todo, 1]  # circle m covers points j0..j1
            far = _corner(P, j0, j1, origin, corner_tol) if corner_tol > 0 and not fitted[k] \
                else -1
            if far >= 0:
                todo[n_todo, 0], todo[n_todo, 1] = far + 1, j1
                todo[n_todo + 1, 0], todo[n_todo + 1, 1] = j0, far
                n_todo += 2
                continue
            _cover_piece(P, ranges, j0, j1, k, origin, ray_step, fit_center, fit_radius,
                         fitted, center, radius, m)
            start[m], end[m], cluster[m] = j0, j1 + 1, k
            m += 1
        i0 = i
    return m


@numba.njit(nt.void(R2, RI1, RI1, R2, R1, f8, WB1), **_JIT)
def off_peers(P, start, stop, pc, pr, margin, keep):  # pragma: no cover - compiled
    """keep[m]: whether some point of P[start[m]:stop[m]] lies farther than `margin` from every
    peer disc (`pc` (K, 2), `pr` (K,))."""
    for m in range(start.shape[0]):
        keep[m] = False
        for i in range(start[m], stop[m]):
            near = False
            for j in range(pc.shape[0]):
                if math.hypot(P[i, 0] - pc[j, 0], P[i, 1] - pc[j, 1]) <= pr[j] + margin:
                    near = True
                    break
            if not near:
                keep[m] = True
                break


@numba.njit(nt.void(R2, R2, R2, R2, R1, WB1), **_JIT)
def unseen(old, circles, returns, pc, pr, keep):  # pragma: no cover - compiled
    """Clear keep[m] for each remembered circle `old[m]` (x, y, r) that a current circle covers
    (with 0.1 m to spare), a current return lies in, or a peer disc (`pc`, `pr`) is within
    0.3 m of (`obstacles.CircleMemory`)."""
    for m in range(old.shape[0]):
        if not keep[m]:
            continue
        x, y, r = old[m, 0], old[m, 1], old[m, 2]
        for c in range(circles.shape[0]):
            if math.hypot(x - circles[c, 0], y - circles[c, 1]) + r <= circles[c, 2] + 0.1:
                keep[m] = False
                break
        if not keep[m]:
            continue
        for q in range(returns.shape[0]):
            if math.hypot(x - returns[q, 0], y - returns[q, 1]) <= r:
                keep[m] = False
                break
        if not keep[m]:
            continue
        for j in range(pc.shape[0]):
            if math.hypot(x - pc[j, 0], y - pc[j, 1]) < pr[j] + r + 0.3:
                keep[m] = False
                break


@numba.njit(nt.UniTuple(i8, 2)(RB1, R2, b1, f8, i8, WI1, WB1, WB1, WI1, WI1, WI1), **_JIT)
def cluster_runs(hit, points, full_circle, split_jump, bridge, idx, cont, starts, label, first,
                 stop):  # pragma: no cover - compiled
    """The runs of returns (`perception.cluster_scan`): ray indices in cluster order into
    `idx`, `cont` (point i + 1 continues point i's cluster), `starts`, `label` and each
    cluster's `first` / `stop`; returns (points, clusters). Two returns continue a run across at
    most `bridge` no-returns when they lie within `split_jump`; with `full_circle` a run
    through the last and the first ray is one cluster, numbered 0."""
    R = hit.shape[0]
    n = 0
    for r in range(R):
        if hit[r]:
            idx[n] = r
            n += 1
    if n == 0:
        return 0, 0
    breaks, last_break = 0, -1
    for i in range(n - 1):
        a, c = idx[i], idx[i + 1]
        jump = math.hypot(points[c, 0] - points[a, 0], points[c, 1] - points[a, 1])
        cont[i] = (c - a <= 1 + bridge) and (jump <= split_jump)
        if not cont[i]:
            breaks += 1
            last_break = i
    if (full_circle and n > 1 and hit[0] and hit[R - 1] and breaks > 0
            and math.hypot(points[R - 1, 0] - points[0, 0],
                           points[R - 1, 1] - points[0, 1]) <= split_jump):
        s = last_break + 1  # the last run, from s on, continues into the first
        idx[:n] = np.concatenate((idx[s:n], idx[:s]))
        c0 = cont[: n - 1].copy()
        cont[: n - 1 - s] = c0[s:]
        cont[n - 1 - s] = True
        cont[n - s: n - 1] = c0[: s - 1]
    K = 0
    for i in range(n):
        starts[i] = i == 0 or not cont[i - 1]
        if starts[i]:
            if K:
                stop[K - 1] = i
            first[K] = i
            K += 1
        label[i] = K - 1
    stop[K - 1] = n
    return n, K



@numba.njit(i8(R2, R2, R2, R1, R2, R1, f8, f8, f8, W2, W1), **_JIT)
def grid_discs(circles, points, pc, pr, old, old_stamps, now, memory, cell, discs, stamps
               ):  # pragma: no cover - compiled
    """The guidance's obstacles (`guidance.GridGuidance.obstacles`) into `discs` (x, y, r) and
    `stamps`; returns how many: this cycle's circles, its lidar `points` off every peer disc
    (`pc`, `pr`, with 0.15 m to spare) as discs of radius 0, and the `old` discs stamped after
    `now - memory`; the first of each grid cell of side `cell`, in the cells' key order."""
    m = 0
    for c in range(circles.shape[0]):
        discs[m, 0], discs[m, 1], discs[m, 2] = circles[c, 0], circles[c, 1], circles[c, 2]
        stamps[m] = now
        m += 1
    for q in range(points.shape[0]):
        near = False
        for j in range(pc.shape[0]):
            dx, dy = points[q, 0] - pc[j, 0], points[q, 1] - pc[j, 1]
            if math.sqrt(dx * dx + dy * dy) < pr[j] + 0.15:  # as np.linalg.norm rounds
                near = True
                break
        if not near:
            discs[m, 0], discs[m, 1], discs[m, 2] = points[q, 0], points[q, 1], 0.0
            stamps[m] = now
            m += 1
    for d in range(old.shape[0]):
        if old_stamps[d] > now - memory:
            discs[m, 0], discs[m, 1], discs[m, 2] = old[d, 0], old[d, 1], old[d, 2]
            stamps[m] = old_stamps[d]
            m += 1
    # one int64 key per cell, ordered as the (i, j) rows; a stable sort keeps each cell's first
    key = np.empty(m, dtype=np.int64)
    for d in range(m):
        key[d] = (np.int64(math.floor(discs[d, 0] / cell)) * (1 << 32)
                  + (np.int64(math.floor(discs[d, 1] / cell)) + (1 << 31)))
    order = np.argsort(key, kind="mergesort")
    kept = discs[:m].copy()
    kept_stamps = stamps[:m].copy()
    u = 0
    for r in range(m):
        d = order[r]
        if r and key[d] == key[order[r - 1]]:
            continue
        discs[u, 0], discs[u, 1], discs[u, 2] = kept[d, 0], kept[d, 1], kept[d, 2]
        stamps[u] = kept_stamps[d]
        u += 1
    return u


@numba.njit(nt.void(R2, R2, R2, R2, R1, R1, f8, f8, f8, W2, W1), **_JIT)
def obstacle_terms(R0, R1, prev, centers, radii, scale, k_p, threshold, speed_floor, H, g
                   ):  # pragma: no cover - compiled
    """The Gauss-Newton model of eq. 16-18 (`costs.obstacle_cost`) into `H` (2m, 2m) and `g`
    (2m,): at each sample s (`R0`, `R1` (S, m): position and velocity rows; `prev` (2, m)),
    phi = exp(-k_p gap) of every circle within `threshold`, weighted by `scale[s]` times the
    speed (floored at `speed_floor`); zero where no circle is near."""
    S, m = R0.shape
    H[:, :] = 0.0
    g[:] = 0.0
    for s in range(S):
        px, py, vx, vy = 0.0, 0.0, 0.0, 0.0
        for c in range(m):
            px += R0[s, c] * prev[0, c]
            py += R0[s, c] * prev[1, c]
            vx += R1[s, c] * prev[0, c]
            vy += R1[s, c] * prev[1, c]
        w = scale[s] * max(math.sqrt(vx * vx + vy * vy), speed_floor)
        gx, gy, hxx, hxy, hyy = 0.0, 0.0, 0.0, 0.0, 0.0
        for k in range(centers.shape[0]):
            dx, dy = px - centers[k, 0], py - centers[k, 1]
            d = math.sqrt(dx * dx + dy * dy)
            gap = d - radii[k]
            if not gap < threshold:
                continue
            phi = math.exp(-k_p * gap) * w
            if d > 1e-12:  # the normal is undefined at the centre itself
                nx, ny = dx / d, dy / d
            else:
                nx, ny = 0.0, 0.0
            gx += -k_p * phi * nx
            gy += -k_p * phi * ny
            c2 = k_p * k_p * phi
            hxx += c2 * nx * nx
            hxy += c2 * nx * ny
            hyy += c2 * ny * ny
        # linear term in p: gradient minus Hp p0; chain rule through p = [r c_x, r c_y]
        lx = gx - (hxx * px + hxy * py)
        ly = gy - (hxy * px + hyy * py)
        for i in range(m):
            ri = R0[s, i]
            g[i] += ri * lx
            g[m + i] += ri * ly
            for j in range(m):
                rr = ri * R0[s, j]
                H[i, j] += hxx * rr
                H[i, m + j] += hxy * rr
                H[m + i, j] += hxy * rr
                H[m + i, m + j] += hyy * rr


@numba.njit(nt.void(R2, RI1, RI1, R1, f8, i8, W2, W1, W1), **_JIT)
def disc_centres(P, first, stop, origin, radius, steps, center, rms, chord):  # pragma: no cover
    """Per cluster P[first[k]:stop[k]], the centre of a disc of `radius` whose near side
    returned those points, seen from `origin`, into `center` (K, 2), the rms of |p - c| -
    radius into `rms` and the distance between its end points into `chord`
    (`lost_peers.body_centre`): the points' mean pushed away from
    the sensor by the mean depth of a disc's front over their lateral half-width h, then (from
    two points on) `steps` Gauss-Newton steps on |p_i - c| = radius, kept while they stay
    behind the mean and within `radius` of the start."""
    for k in range(first.shape[0]):
        i0, i1 = first[k], stop[k]
        n = i1 - i0
        mx, my = _mean(P, i0, i1)
        ux, uy = mx - origin[0], my - origin[1]
        dist = math.hypot(ux, uy)
        chord[k] = math.hypot(P[i1 - 1, 0] - P[i0, 0], P[i1 - 1, 1] - P[i0, 1])
        if dist <= TINY:
            center[k, 0], center[k, 1] = mx, my
        else:
            ux, uy = ux / dist, uy / dist
            h = min(0.5 * chord[k], radius)
            if h <= TINY:
                push = radius
            else:
                push = (0.5 * math.sqrt(max(radius * radius - h * h, 0.0))
                        + radius * radius * math.asin(h / radius) / (2.0 * h))
            sx, sy = mx + ux * push, my + uy * push
            cx, cy = sx, sy
            ok = n >= 2
            for _ in range(steps if ok else 0):
                a11, a12, a22, g1, g2 = 0.0, 0.0, 0.0, 0.0, 0.0
                for i in range(i0, i1):
                    dx, dy = cx - P[i, 0], cy - P[i, 1]
                    d = math.hypot(dx, dy)
                    if d <= TINY:
                        ok = False
                        break
                    jx, jy, e = dx / d, dy / d, radius - d
                    a11 += jx * jx
                    a12 += jx * jy
                    a22 += jy * jy
                    g1 += jx * e
                    g2 += jy * e
                det = a11 * a22 - a12 * a12
                if not ok or det <= 1e-12:
                    ok = False
                    break
                cx += (a22 * g1 - a12 * g2) / det
                cy += (a11 * g2 - a12 * g1) / det
            if not (ok and (cx - mx) * ux + (cy - my) * uy > 0.0
                    and math.hypot(cx - sx, cy - sy) <= radius):
                cx, cy = sx, sy
            center[k, 0], center[k, 1] = cx, cy
        sq = 0.0
        for i in range(i0, i1):
            e = math.hypot(P[i, 0] - center[k, 0], P[i, 1] - center[k, 1]) - radius
            sq += e * e
        rms[k] = math.sqrt(sq / n)


@numba.njit(nt.void(R1, R1, f8, R1, f8, WB1, W2), **_JIT)
def ray_ends(lidar, angles, heading, origin, max_range, hit, ends):  # pragma: no cover - compiled
    """Which rays hit something (`perception.is_return`) into `hit` (R,), and where each ends
    into `ends` (R, 2): its return, or `max_range` along it for a no-return (eq. 1)."""
    for q in range(lidar.shape[0]):
        r = lidar[q]
        hit[q] = math.isfinite(r) and 0.0 <= r < 0.999 * max_range
        reach = r if hit[q] else max_range
        th = heading + angles[q]
        ends[q, 0] = origin[0] + reach * math.cos(th)
        ends[q, 1] = origin[1] + reach * math.sin(th)


@numba.njit(i8(R2, R1, RI1, RI1, RI1, RB1, RB1, R1, R2, f8, b1, f8, W2, W2, W1, W1), **_JIT)
def occluding_ends(P, ranges, pos, first, stop, fitted, hit, scan_ranges, scan_ends, ray_step,
                   full_circle, stub, point, direction, length, radius
                   ):  # pragma: no cover - compiled
    """The occluding ends of the clusters (`wall_ends.occluding_ends`) into `point` (E, 2),
    `direction`, `length`, `radius` (E,); returns how many. `pos[i]`: the sorted ray index of
    point i; `hit`, `scan_ranges`, `scan_ends`: every ray of the scan, sorted by angle."""
    n = hit.shape[0]
    m = 0
    for k in range(first.shape[0]):
        i0, i1 = first[k], stop[k]
        if fitted[k] or i1 - i0 < 2:
            continue
        for side in range(2):
            i = i0 if side == 0 else i1 - 1
            inward = 1 if side == 0 else -1
            j = pos[i] - inward  # the ray beside the end, outside the cluster
            if j < 0 or j >= n:
                if not full_circle:
                    continue
                j = j % n
            if hit[j] and scan_ranges[j] <= ranges[i]:
                continue  # something nearer hides the rest: not where the object ends
            far = i + inward
            ii = far + inward
            while i0 <= ii < i1 and math.hypot(P[ii, 0] - P[i, 0], P[ii, 1] - P[i, 1]) <= stub:
                far = ii
                ii += inward
            dx, dy = P[far, 0] - P[i, 0], P[far, 1] - P[i, 1]
            d = math.hypot(dx, dy)
            if d < TINY:
                continue
            if hit[j]:  # the return beside it on the surface's line: the surface goes on
                wx, wy = scan_ends[j, 0] - P[i, 0], scan_ends[j, 1] - P[i, 1]
                along = -(wx * dx + wy * dy) / d
                if along > 0.0 and abs(wx * dy - wy * dx) / d <= max(0.05, 0.1 * along):
                    continue
            point[m, 0], point[m, 1] = P[i, 0], P[i, 1]
            direction[m, 0], direction[m, 1] = dx / d, dy / d
            length[m] = min(d, stub)
            radius[m] = 0.5 * ray_step * ranges[i]
            m += 1
    return m


@numba.njit(nt.void(R2, R2, R1, R1, R1, R2, R2, R2, R2, R1, R2, R1, f8, f8, WB1, WB1), **_JIT)
def ends_unseen(point, direction, length, radius, origin, ray_ends, circles, returns, pc, pr,
                new_point, new_radius, start, tol, keep, shown):  # pragma: no cover - compiled
    """For each remembered wall end (`wall_ends.WallEndMemory`) with keep[e]: clear keep[e]
    when a new end (`new_point`, `new_radius`) overlaps it (it replaces it), a peer disc
    overlaps it, or a current ray (`origin` to `ray_ends`) crosses its stub (from `start`
    beyond the circle to `length` from the end, along `direction`) more than `tol` before its
    own end; set shown[e] when a current circle covers it or a current return lies in it (the
    scan sees it)."""
    ox, oy = origin[0], origin[1]
    for e in range(point.shape[0]):
        shown[e] = False
        s0 = radius[e] + start  # the stub starts beyond the circle
        if not keep[e]:
            continue
        x, y, r = point[e, 0], point[e, 1], radius[e]
        for c in range(new_point.shape[0]):
            if math.hypot(x - new_point[c, 0], y - new_point[c, 1]) <= r + new_radius[c]:
                keep[e] = False
                break
        if not keep[e]:
            continue
        for j in range(pc.shape[0]):
            if math.hypot(x - pc[j, 0], y - pc[j, 1]) < pr[j] + r:
                keep[e] = False
                break
        if not keep[e]:
            continue
        if length[e] > s0:
            ux, uy = direction[e, 0], direction[e, 1]
            ax, ay = x + s0 * ux, y + s0 * uy
            ex, ey = (length[e] - s0) * ux, (length[e] - s0) * uy
            for q in range(ray_ends.shape[0]):
                dx, dy = ray_ends[q, 0] - ox, ray_ends[q, 1] - oy
                den = dx * ey - dy * ex
                if abs(den) < TINY:
                    continue
                wx, wy = ax - ox, ay - oy
                t = (wx * ey - wy * ex) / den  # along the ray
                s = (wx * dy - wy * dx) / den  # along the stub
                if 0.0 <= s <= 1.0 and 0.0 <= t <= 1.0 and (1.0 - t) * math.hypot(dx, dy) > tol:
                    keep[e] = False
                    break
            if not keep[e]:
                continue
        for c in range(circles.shape[0]):
            if math.hypot(x - circles[c, 0], y - circles[c, 1]) + r <= circles[c, 2]:
                shown[e] = True
                break
        if shown[e]:
            continue
        for q in range(returns.shape[0]):
            if math.hypot(x - returns[q, 0], y - returns[q, 1]) <= r:
                shown[e] = True
                break


@numba.njit(nt.UniTuple(i8, 2)(R2, R2, R1, RI1, RI1, RI1, RB1, R1, R1, f8, R1, f8, f8, b1,
                               f8, R2, R1, f8, R2, f8, f8, R1, f8, f8, W2, W2), **_JIT)
def wall_end_step(state, P, ranges, pos, first, stop, fitted, lidar, angles, heading,
                  origin, max_range, ray_step, full_circle, stub, pc, pr, peer_margin, circles,
                  now, memory, position, start, tol, out_state,
                  out_circles):  # pragma: no cover - compiled
    """One scan into the wall-end memory (`wall_ends.WallEndMemory`): `state` rows
    (x, y, ux, uy, length, radius, seen) -> `out_state` (at most its length, nearest first
    when cut; this scan's ends first), and the remembered ends this scan does not show into
    `out_circles` (x, y, r). Returns (rows of out_state, rows of out_circles). The scan's rays
    are in ascending angle: `lidar`, `angles`; its clusters' points `P`."""
    R = lidar.shape[0]
    hit = np.empty(R, dtype=np.bool_)
    ends = np.empty((R, 2))
    ray_ends(lidar, angles, heading, origin, max_range, hit, ends)
    n_old = state.shape[0]
    K = first.shape[0]
    cp, cd = np.empty((2 * K, 2)), np.empty((2 * K, 2))
    cl, cr = np.empty(2 * K), np.empty(2 * K)
    m = occluding_ends(P, ranges, pos, first, stop, fitted, hit, lidar, ends, ray_step,
                       full_circle, stub, cp, cd, cl, cr)
    c = 0  # a peer's outline is no wall; a stub onto one would be cleared by its leaving
    for e in range(m):
        near, stub_near = False, False
        for j in range(pc.shape[0]):
            if math.hypot(cp[e, 0] - pc[j, 0], cp[e, 1] - pc[j, 1]) - pr[j] <= peer_margin:
                near = True
                break
            qx, qy = _on_segment(pc[j, 0], pc[j, 1], cp[e, 0], cp[e, 1], cl[e] * cd[e, 0],
                                 cl[e] * cd[e, 1])
            stub_near |= math.hypot(qx - pc[j, 0], qy - pc[j, 1]) - pr[j] <= peer_margin
        if not near:
            cp[c], cd[c], cr[c] = cp[e], cd[e], cr[e]
            cl[c] = 0.0 if stub_near else cl[e]
            c += 1
    keep = np.empty(n_old, dtype=np.bool_)
    shown = np.empty(n_old, dtype=np.bool_)
    for e in range(n_old):
        keep[e] = now - state[e, 6] <= memory + 1e-9
    ends_unseen(state[:, 0:2], state[:, 2:4], state[:, 4], state[:, 5], origin, ends, circles, P,
                pc, pr, cp[:c], cr[:c], start, tol, keep, shown)
    n = c
    for e in range(n_old):
        n += keep[e]
    rows = np.empty((n, 7))
    unseen = np.zeros(n, dtype=np.bool_)
    for e in range(c):
        rows[e, 0], rows[e, 1], rows[e, 2], rows[e, 3] = cp[e, 0], cp[e, 1], cd[e, 0], cd[e, 1]
        rows[e, 4], rows[e, 5], rows[e, 6] = cl[e], cr[e], now
    i = c
    for e in range(n_old):
        if keep[e]:
            rows[i] = state[e]
            if shown[e]:
                rows[i, 6] = now  # seen again: still there
            else:
                unseen[i] = True
            i += 1
    cap = out_state.shape[0]
    if n > cap:
        gap = np.empty(n)
        for e in range(n):
            gap[e] = math.hypot(rows[e, 0] - position[0], rows[e, 1] - position[1]) - rows[e, 5]
        take = np.sort(np.argsort(gap, kind="mergesort")[:cap])
    else:
        take = np.arange(n)
    k = 0
    for t in range(take.shape[0]):
        e = take[t]
        out_state[t] = rows[e]
        if unseen[e]:
            out_circles[k, 0], out_circles[k, 1], out_circles[k, 2] = rows[e, 0], rows[e, 1], \
                rows[e, 5]
            k += 1
    return take.shape[0], k
