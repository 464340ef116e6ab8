"""Compiled (numba, `cache=True`) stages of `mrenv.vector` over K worlds at once.

`observe` writes what `MultiRobotEnv._observe` writes for every robot of every world, field by
field, with the same float64 arithmetic (the waypoint rows of `TaskTracker.upcoming`, the peer
rows of an ideal `PeerLink.rows`: heard peers sorted by `hypot` distance, ties by index, as a
stable argsort orders them), then clips to the observation bounds and rounds to float32 as numpy
does. Cosine and sine of the headings come in from numpy. `unpack_state` spreads the bodies'
state read into the kinematic arrays; `step_outcomes` computes the rewards and the ends of a step
(with `mrenv.kernels.reward_table`). Each stands for a run of small numpy calls whose cost, per
call, exceeded their arithmetic, with the same operations in the same order (bit-identical).
Kernels write into `out` arguments and return nothing. Imported when a `MultiRobotVectorEnv` is
built, not with `mrenv` (`import numba` costs a few tenths of a second).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from mrenv.kernels import clip_unit, reward_table


@numba.njit(cache=True, nogil=True, boundscheck=False)
def observe(template, low, high, offs, time, pos, vel, acc, cos_h, sin_h, omega,
            points, count, index, num_wp, scan, scan_age, active, sending, footprint,
            max_peers, emit, peers_in, out):  # pragma: no cover - compiled
    """out (K, N, D) float32. offs: start columns of time, position, velocity, acceleration,
    heading, omega, waypoints, lidar, lidar_age, peers. points (K*N, W, 3), count and index
    (K*N,) are the stacked `TaskTracker` arrays. An ideal link: active robot i hears every
    other `sending` robot (both (K, N) bool), a peer row holding the sender's p, v, a and
    footprint (K, N, 3: length, width, is_box); a non-empty `peers_in` (K, N, max_peers * 11)
    gives the peer rows instead. emit (K, N): rows to write (others are zeros)."""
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
                    row[c + 1] = pos[k, s, 0]
                    row[c + 2] = pos[k, s, 1]
                    row[c + 3] = vel[k, s, 0]
                    row[c + 4] = vel[k, s, 1]
                    row[c + 5] = acc[k, s, 0]
                    row[c + 6] = acc[k, s, 1]
                    for f in range(3):
                        row[c + 7 + f] = footprint[k, s, f]
                    row[c + 10] = 0.0  # an ideal link's message is sent at the time it is read
            for j in range(d):
                v = row[j]
                if v < low[j]:
                    v = low[j]
                if v > high[j]:
                    v = high[j]
                out[k, i, j] = v


@numba.njit(cache=True, nogil=True, boundscheck=False, error_model="numpy")
def unpack_state(state, acts, dt, heading, pos, vel, omega, acc,
                 last_actions):  # pragma: no cover - compiled
    """The (K, N, 6) bodies' state read (angle, x, y, vx, vy, omega) into heading, pos, vel
    and omega; acc = (new vel - old vel) / dt (as numpy subtracts, then divides);
    last_actions = acts. Replaces seven numpy calls of every vector step. Returns whether
    some heading changed (holonomic robots never turn)."""
    turned = False
    for k in range(state.shape[0]):
        for i in range(state.shape[1]):
            vx = state[k, i, 3]
            vy = state[k, i, 4]
            acc[k, i, 0] = (vx - vel[k, i, 0]) / dt
            acc[k, i, 1] = (vy - vel[k, i, 1]) / dt
            if state[k, i, 0] != heading[k, i]:
                turned = True
            heading[k, i] = state[k, i, 0]
            pos[k, i, 0] = state[k, i, 1]
            pos[k, i, 1] = state[k, i, 2]
            vel[k, i, 0] = vx
            vel[k, i, 1] = vy
            omega[k, i] = state[k, i, 5]
            last_actions[k, i, 0] = acts[k, i, 0]
            last_actions[k, i, 1] = acts[k, i, 1]
    return turned


@numba.njit(cache=True, nogil=True, boundscheck=False, error_model="numpy")
def step_outcomes(act, index, count, time, target, dist_old, reached, new_robot, new_static,
                  actions, dt, weights, moved_on, pos, collision_terminates, cycle, max_cycles,
                  prev_dist, table, reached_goal, terminated,
                  truncated):  # pragma: no cover - compiled
    """`MultiRobotVectorEnv.step` after the task update, for the K*N robots (world m // N):
    reached_goal (done and stepping), the reward `table` of `mrenv.kernels.reward_table` (its
    terms then their sum; zeros for the robots not in `act`), `prev_dist` for the next step
    (the distance to the new target when some robot `moved_on`, else `dist_old`), terminated
    and truncated (K*N bool), with the numpy code's operations. Returns whether any robot
    ended (terminated or truncated)."""
    n = new_robot.shape[1]
    total = act.shape[0]
    late = np.empty(total, dtype=np.bool_)
    contacts = np.empty(total, dtype=np.int64)
    for m in range(total):
        w = m // n
        done = index[m] >= count[m]
        reached_goal[m] = done and act[m]
        late[m] = act[m] and not done and time[w] > target[m, 2]
        contacts[m] = new_robot[w, m - w * n] + new_static[w, m - w * n]
    reward_table(prev_dist, dist_old, reached, reached_goal, contacts, late, actions, dt,
                 weights, table)
    any_end = False
    for m in range(total):
        w = m // n
        if not act[m]:  # a robot that did not step: zero terms and reward (np.where's zeros)
            for q in range(table.shape[0]):
                table[q, m] = 0.0
        if moved_on:
            prev_dist[m] = math.hypot(pos[m, 0] - target[m, 0], pos[m, 1] - target[m, 1])
        else:
            prev_dist[m] = dist_old[m]
        end = reached_goal[m] or (collision_terminates and act[m] and contacts[m] > 0)
        terminated[m] = end
        truncated[m] = act[m] and not end and cycle[w] >= max_cycles
        any_end = any_end or end or truncated[m]
    return any_end


@numba.njit(cache=True, nogil=True, boundscheck=False)
def clip_active(actions, active, out):  # pragma: no cover - compiled
    """out (K, N, 2) = actions clipped to [-1, 1] (`mrenv.kernels.clip_unit`) for the
    `active` (K, N) robots, 0 for the others whatever they hold; returns -1, or the flat index
    k * N + i of the first active robot whose row is not finite (out is then partly written)."""
    n = active.shape[1]
    for k in range(active.shape[0]):
        for i in range(n):
            if not active[k, i]:
                out[k, i, 0] = 0.0
                out[k, i, 1] = 0.0
                continue
            for c in range(2):
                v = actions[k, i, c]
                if not math.isfinite(v):
                    return k * n + i
                out[k, i, c] = clip_unit(v)
    return -1
