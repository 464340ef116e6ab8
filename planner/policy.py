"""QPPlanner: the paper's decentralized planner as a Policy that sees one robot's observation.

One `act` = one planning cycle (25 Hz by default):

1. decode the observation with the env's `ObservationLayout` (own state, waypoints, lidar, peers);
2. forward-simulate each received peer over the horizon (eq. 2), inflate sizes (section V-B) and
   build one polytope per sample time from separating hyperplanes (section V-C, Algorithm 1);
3. turn the lidar scan into obstacle circles (section IV, eq. 1);
4. assemble the QP (eq. 22): derivative cost (eq. 12-13), terminal cost (eq. 14-15), obstacle
   cost quadratised around the previous plan (eq. 16-18); initial state, waypoints (eq. 19), safe
   regions (eq. 20), derivative limits (eq. 21);
5. solve (proxsuite, warm started; or daqp), check the result, fall back when it fails;
6. track the plan: PD + feed-forward (holonomic), or for differential drive the unicycle MPC
   (the paper's) or the offset-point law.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mrenv.observation import ObservationLayout
from planner import constraints as K
from planner import costs
from planner.bezier import PiecewiseBezier
from planner.config import PlannerConfig
from planner.mpc import UnicycleMPC
from planner.perception import scan_to_circles
from planner.polynomial import PolynomialBasis
from planner.prediction import peer_radius, predict_peers
from planner.qp import QPResult, QPStatus, make_backend
from planner.row_selection import RowSelectingSolver
from planner.safe_region import safe_polytopes, segment_polytopes
from planner.tracking import brake_action, diff_drive_action, holonomic_action

FALLBACKS = ("none", "previous", "relaxed", "brake")


@dataclass
class PlanStats:
    """Numbers of one planning cycle."""

    status: str = "none"
    fallback: str = "none"
    iterations: int = 0
    solve_time_s: float = 0.0
    total_time_s: float = 0.0
    primal_residual: float = math.inf
    num_peers: int = 0
    num_circles: int = 0
    qp_rows: int = 0  # rows passed to the backend in the last solve (all enabled ones, or the
    #                   working set with row selection)
    tracker: str = "pd"  # 'pd', 'mpc', 'offset' (also the MPC's fallback) or 'brake'
    tracker_time_s: float = 0.0


@dataclass
class Plan:
    """The last plan, for drawing and analysis (world frame, times from `t0`)."""

    t0: float
    coeffs: np.ndarray
    times: np.ndarray
    positions: np.ndarray
    polytopes: tuple[np.ndarray, np.ndarray]  # A (S, F, 2), b (S, F)
    circles: np.ndarray  # (M, 3)
    stats: PlanStats = field(default_factory=PlanStats)


def halfplanes_polygon(A: np.ndarray, b: np.ndarray, center: np.ndarray,
                       reach: float) -> np.ndarray:
    """Vertices of {x : A x <= b} clipped to a square of half-size `reach` (Sutherland-Hodgman)."""
    poly = center + reach * np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
    for a, bb in zip(A, b):
        if not np.isfinite(bb) or not a.any():
            continue
        val = poly @ a - bb
        out = []
        for i in range(len(poly)):
            p, q = poly[i], poly[(i + 1) % len(poly)]
            vp, vq = val[i], val[(i + 1) % len(poly)]
            if vp <= 0:
                out.append(p)
            if (vp <= 0) != (vq <= 0):
                out.append(p + (q - p) * (vp / (vp - vq)))
        if not out:
            return np.zeros((0, 2))
        poly = np.array(out)
    return poly


def _rotate(d: np.ndarray, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([c * d[0] - s * d[1], s * d[0] + c * d[1]])


def _clearance(p: np.ndarray, d: np.ndarray, circles: np.ndarray) -> float:
    """Free distance to the obstacle circles (x, y, r) around the point 1 m from p along d."""
    q = p + d / max(math.hypot(d[0], d[1]), 1e-9)
    return float((np.hypot(circles[:, 0] - q[0], circles[:, 1] - q[1]) - circles[:, 2]).min())


class QPPlanner:
    """The decentralized QP planner of the paper for one robot (a `mrenv.Policy`).

    `QPPlanner(agent, layout, config=PlannerConfig.paper(), dt=0.04)`: `layout` is the env's
    `ObservationLayout`; `dt` the control period (for tracking and the time shift between plans).
    After each `act`, `last_plan` holds the sampled trajectory, the safe polytope of every sample
    time, the obstacle circles and `PlanStats` (solve time, QP status, iterations, fallback).
    """

    def __init__(self, agent: str, layout: ObservationLayout,
                 config: PlannerConfig | None = None, dt: float = 0.04) -> None:
        self.agent = agent
        self.layout = layout
        self.cfg = cfg = config or PlannerConfig.paper()
        self.dt = float(dt)
        if cfg.basis == "bezier":
            self.basis: Any = PiecewiseBezier(cfg.bezier_segments, cfg.degree, cfg.horizon)
        else:
            self.basis = PolynomialBasis(cfg.degree, cfg.horizon)
        self.ts = cfg.tau * np.arange(1, cfg.num_samples + 1)
        self.nv = 2 * self.basis.m
        # buffered regions only need the peers' positions now (one polytope for every sample)
        self._pred_ts = np.zeros(1) if cfg.region_mode == "buffered" else self.ts
        self.ray_angles = np.asarray(layout.ray_angles)
        self.lidar_range = float(layout.lidar_range)
        self.faces = layout.max_peers + (cfg.max_circles if cfg.obstacle_hyperplanes else 0) + 4
        H_der, _ = costs.derivative_cost(self.basis, cfg.q_nm1, cfg.q_n, cfg.n)
        self._w_obs = costs.quadrature_weights(self.ts, cfg.horizon)
        self._H_der = np.asarray(H_der)
        if cfg.basis == "bezier":
            cont = self.basis.continuity()
            self._eq_extra = cont
        else:
            self._eq_extra = K.empty_block(self.basis)
        self._limit_rows = K.derivative_limits(self.basis, self.ts, 1.0, 1.0, cfg.limit_norm)[0]
        n_wp = 2 * layout.num_waypoints if cfg.waypoint_mode == "equality" else 0
        self._on_control_points = cfg.basis == "bezier"
        if self._on_control_points:
            # Safety on the control points: by the convex hull property each whole segment then
            # lies in its polytope, between samples too (the paper's future work). Buffered
            # regions are the same polytope at every sample, so one per segment is exact;
            # per-sample (supporting) regions become one swept polytope per segment
            # (`segment_polytopes`), used at every sample of that segment.
            h = cfg.horizon / cfg.bezier_segments
            mids = h * (np.arange(cfg.bezier_segments) + 0.5)
            self._seg_sample = np.abs(self.ts[None, :] - mids[:, None]).argmin(axis=1)
            eps = 1e-9 * cfg.horizon
            self._segments = [
                (int(k), np.flatnonzero((self.ts >= j * h - eps) & (self.ts <= (j + 1) * h + eps)))
                for j, k in enumerate(self._seg_sample)]
            self._sample_segment = np.minimum((self.ts - eps) // h, cfg.bezier_segments - 1
                                              ).astype(int)
            region_rows = cfg.bezier_segments * (cfg.degree + 1) * self.faces
        else:
            region_rows = self.ts.size * self.faces
        self._n_rows = n_wp + region_rows + self._limit_rows.shape[0]
        # The equality rows (initial state, Bezier continuity) have a constant matrix: eliminate
        # them once, D = D_p(b) + N z, and solve the QP in z. It is smaller and, unlike the full
        # problem (Hessian eigenvalues from 1e-9 to 1e2: p, v coefficients carry no curvature),
        # well conditioned; proxsuite called feasible full problems infeasible.
        A_eq = self._equality_matrix()
        _, sv, vt = np.linalg.svd(A_eq)
        rank = int(np.sum(sv > 1e-10 * sv[0]))
        self._N = vt[rank:].T  # (nv, nz) null-space basis
        self._A_pinv = np.linalg.pinv(A_eq)
        self._n_state = A_eq.shape[0] - self._eq_extra[0].shape[0]  # 2 per pinned derivative
        # tracking rows (holonomic): p and v now, a mid-period
        self._R_track = np.vstack((self.basis.rows([0.0], 0), self.basis.rows([0.0], 1),
                                   self.basis.rows([0.5 * self.dt], 2)))
        self.nz = self._N.shape[1]
        self.backend = (RowSelectingSolver(cfg.backend, self.nz, self._n_rows)
                        if cfg.row_selection else make_backend(cfg.backend, self.nz, self._n_rows))
        self.mpc = (UnicycleMPC(cfg.mpc_horizon, cfg.mpc_step, cfg.backend)
                    if cfg.dd_tracker == "mpc" else None)
        self._mpc_time = -math.inf
        self.last_plan: Plan | None = None
        self._prev_ok: tuple[float, np.ndarray] | None = None  # time and coeffs of last solve
        self._moving_since = 0.0
        self._escape_until = -math.inf
        self._escape_side = -1.0

    # --- Policy protocol ----------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> None:
        self.last_plan = None
        self._prev_ok = None
        self._moving_since = 0.0
        self._escape_until = -math.inf
        self._escape_side = -1.0
        self.backend.reset()
        self._mpc_time = -math.inf
        if self.mpc is not None:
            self.mpc.reset()

    def act(self, observation: np.ndarray) -> np.ndarray:
        t_start = time.perf_counter()
        cfg = self.cfg
        o = self.layout.unpack(np.asarray(observation, dtype=np.float64))
        now = float(o["time"][0])
        p, v = o["position"], o["velocity"]
        heading = math.atan2(o["heading"][1], o["heading"][0])
        is_dd = bool(o["limits"][0] > 0.5)
        vmax, amax, wmax = (float(x) for x in o["limits"][1:4])
        r_ego = float(o["body"][3]) + cfg.safety_margin
        a = self._clip(o["acceleration"], amax)
        if cfg.initial_acceleration == "plan" and self._prev_ok is not None:
            a = self._clip(self.basis.evaluate(self._prev_ok[1], [now - self._prev_ok[0]], 2)[0],
                           amax)
        v0 = self._clip(v, vmax)

        # previous plan re-expressed from now (warm start, obstacle linearisation, fallback)
        prev = None
        stats = PlanStats()
        if self._prev_ok is not None:
            prev = self.basis.shift(self._prev_ok[1], now - self._prev_ok[0])
        ref = (self.basis.evaluate(prev, self.ts) if prev is not None
               else np.tile(p, (len(self.ts), 1)))

        # peers: prediction (eq. 2) and sizes (section V-B)
        peers = o["peers"]
        present = peers[:, 0] > 0.5
        radii = peer_radius(peers[:, 7], peers[:, 8], peers[:, 9] > 0.5)
        pred = predict_peers(peers[:, 1:3], peers[:, 3:5], peers[:, 5:7], peers[:, 10],
                             self._pred_ts, model=cfg.prediction)

        # lidar -> obstacle circles (section IV), from the pose at scan time: a scan older than
        # this cycle (lidar slower than planning, which the paper names as a cause of
        # collisions) is placed by extrapolating the robot back over the scan's age
        age = float(o["lidar_age"][0])
        scan_p, scan_heading = p, heading
        if age > 0.0:
            scan_p = p - v * age
            scan_heading = heading - float(o["omega"][0]) * age
        centers, cradii = scan_to_circles(
            o["lidar"], self.ray_angles, self.lidar_range, scan_p, scan_heading,
            split_jump=cfg.split_jump, max_cluster_length=cfg.max_cluster_length,
            peer_positions=peers[present, 1:3], peer_radii=radii[present],
            max_circles=cfg.max_circles,
        )
        circles = np.column_stack((centers, cradii)) if len(cradii) else np.zeros((0, 3))

        # safe polytopes (section V-C)
        A, b = self._polytopes(p, ref, r_ego, pred, radii, present, circles)

        H, g = self._costs(o, p, prev, circles, r_ego, now)
        C, l, u = self._rows(o, A, b, vmax, amax, 1.0)
        b_eq = self._equality_rhs(p, v0, a)

        stats.num_peers, stats.num_circles = int(present.sum()), len(cradii)
        res = self._solve(H, g, C, l, u, b_eq, prev, stats)
        coeffs = self._accept(res, stats)
        if coeffs is None:
            coeffs = self._fallback(prev, now, stats, H, g, o, A, b, vmax, amax, b_eq)
        if coeffs is not None and stats.fallback in ("none", "relaxed"):
            self._prev_ok = (now, coeffs)
        t_track = time.perf_counter()
        if coeffs is not None:
            action = self._track(coeffs, o, now, heading, is_dd, vmax, amax, wmax, stats)
        else:
            action = brake_action(v, amax, self.dt, is_dd)
            stats.tracker = "brake"
        stats.tracker_time_s = time.perf_counter() - t_track
        positions = (self.basis.evaluate(coeffs, np.concatenate(([0.0], self.ts)))
                     if coeffs is not None else p[None, :].copy())
        stats.total_time_s = time.perf_counter() - t_start
        self.last_plan = Plan(t0=now, coeffs=coeffs if coeffs is not None else np.zeros(self.nv),
                              times=np.concatenate(([0.0], self.ts)), positions=positions,
                              polytopes=(A, b), circles=circles, stats=stats)
        if not np.isfinite(action).all():  # never hand the env a NaN
            action = brake_action(v, amax, self.dt, is_dd)
        if not np.isfinite(action).all():
            action = np.zeros(2, dtype=np.float32)
        return action

    # --- QP assembly --------------------------------------------------------------------------
    @staticmethod
    def _clip(x: np.ndarray, limit: float) -> np.ndarray:
        limit = max(limit, 0.0)  # a garbage negative limit must not raise or flip x
        norm = math.hypot(x[0], x[1])
        return x * (limit / norm) if norm > limit else x.copy()

    def _polytopes(self, p, ref, r_ego, pred, radii, present, circles):
        """Safe polytopes. 'supporting' (paper): per sample, ego reference vs predicted peer.
        'buffered': both robots' positions now (the peer's extrapolated by its message age) for
        every sample, as buffered Voronoi cells: the two robots then build the same plane with
        opposite normals, so their regions are disjoint even though each predicts the other
        differently."""
        cfg = self.cfg
        buffered = cfg.region_mode == "buffered"
        if buffered:  # pred holds the peers at t = 0 only
            ref = p[None, :]
        obs_c = circles if cfg.obstacle_hyperplanes else np.zeros((0, 3))
        A, b = safe_polytopes(
            ego_ref=ref, ego_radius=r_ego, peer_centers=pred, peer_radii=radii,
            peer_mask=present, mode=cfg.region_mode, obstacle_circles=obs_c,
            max_obstacles=cfg.max_circles if cfg.obstacle_hyperplanes else 0,
            reach=cfg.region_reach, current=p,
        )
        if buffered:  # the same polytope at every sample time
            S = len(self.ts)
            A, b = np.repeat(A, S, axis=0), np.repeat(b, S, axis=0)
        elif self._on_control_points:  # one swept polytope per Bezier segment
            A, b = segment_polytopes(A, b, pred, radii, present, r_ego, self._segments, p)
            A, b = A[self._sample_segment], b[self._sample_segment]
        return A, b

    def _target(self, o) -> tuple[np.ndarray, bool, list[tuple[np.ndarray, float]]]:
        """Terminal target, whether it is the goal, and the waypoints inside the horizon.

        The target is the first waypoint stamped beyond the horizon (the goal once all are
        inside). An overdue waypoint has not been reached yet (the env counts them in order):
        it becomes the target itself and nothing later is pinned until it is reached.
        """
        wps = o["waypoints"]
        valid = np.flatnonzero(wps[:, 3] > 0.5)
        if len(valid) == 0:
            return np.asarray(o["position"], dtype=np.float64), True, []
        rows = wps[valid]
        # the observation shows K_w rows; the goal is surely among them when some are invalid
        goal_visible = len(valid) < len(wps)
        T = self.cfg.horizon
        if rows[0, 2] <= 0.0:
            return rows[0, 0:2].astype(np.float64), goal_visible and len(rows) == 1, []
        inside = [(w[0:2], float(w[2])) for w in rows if w[2] <= T]
        beyond = rows[rows[:, 2] > T]
        if len(beyond):
            return beyond[0, 0:2].astype(np.float64), False, inside
        return rows[-1, 0:2].astype(np.float64), goal_visible, inside

    def _escape(self, p, v, vmax, tgt, now, circles=None):
        """Right-hand rule against deadlocks (ours, `deadlock_time` > 0): a robot that has been
        nearly still for `deadlock_time` while its target is more than a metre away aims
        `deadlock_angle` to the side of its target for `deadlock_time`. The side is the right,
        so that robots that all turn right circulate instead of pushing against each other's
        regions; with `deadlock_wall_aware` it is the left when an obstacle circle (`circles`)
        comes within `deadlock_wall_clearance` of the point 1 m along the right-turned aim and
        the left-turned one is clearer: turning into a wall frees nothing."""
        cfg = self.cfg
        if cfg.deadlock_time <= 0:
            return tgt
        far = math.hypot(tgt[0] - p[0], tgt[1] - p[1]) > 1.0
        slow = math.hypot(v[0], v[1]) < 0.1 * vmax
        if not (far and slow):
            self._moving_since = now
        if now < self._escape_until:
            pass
        elif now - self._moving_since >= cfg.deadlock_time:
            self._escape_until = now + cfg.deadlock_time
            self._moving_since = now
            self._escape_side = -1.0
            if cfg.deadlock_wall_aware and circles is not None and len(circles):
                clear = [_clearance(p, _rotate(tgt - p, side * cfg.deadlock_angle), circles)
                         for side in (-1.0, 1.0)]
                if clear[0] < cfg.deadlock_wall_clearance and clear[1] > clear[0]:
                    self._escape_side = 1.0
        else:
            return tgt
        return p + _rotate(tgt - p, self._escape_side * cfg.deadlock_angle)

    def _costs(self, o, p, prev, circles, r_ego, now):
        cfg = self.cfg
        tgt, is_goal, inside = self._target(o)
        tgt = self._escape(p, o["velocity"], float(o["limits"][1]), tgt, now, circles)
        terms = [(self._H_der, np.zeros(self.nv)),
                 costs.terminal_cost(self.basis, tgt, cfg.q_final,
                                     cfg.q_final_vel if is_goal else 0.0)]
        if cfg.waypoint_mode == "soft":
            for xy, t in inside:
                r = self.basis.rows2([t], 0)[0]  # (2, nv)
                terms.append((2.0 * cfg.q_waypoint * r.T @ r, -2.0 * cfg.q_waypoint * r.T @ xy))
        if len(circles) and cfg.q_obs > 0:
            base = prev if prev is not None else self._hold(p)
            terms.append(costs.obstacle_cost(self.basis, base, circles[:, :2],
                                             circles[:, 2] + r_ego, self.ts, cfg.q_obs, cfg.k_p,
                                             cfg.obstacle_threshold, weights=self._w_obs))
        H, g = costs.stack_costs(*terms)
        return H + 1e-8 * np.eye(self.nv), g

    def _hold(self, p: np.ndarray) -> np.ndarray:
        """Coefficients of the trajectory that stays at p."""
        return np.linalg.lstsq(self.basis.rows2(self.ts, 0).reshape(-1, self.nv),
                               np.tile(p, len(self.ts)), rcond=None)[0]

    def _rows(self, o, A, b, vmax, amax, relax):
        cfg = self.cfg
        blocks = []
        if cfg.waypoint_mode == "equality":
            k = self.layout.num_waypoints
            Cw = np.zeros((2 * k, self.nv))
            lw = np.full(2 * k, -np.inf)
            uw = np.full(2 * k, np.inf)
            wps = o["waypoints"]
            for i, w in enumerate(wps):
                if w[3] > 0.5 and 0.0 < w[2] <= cfg.horizon:
                    Cw[2 * i: 2 * i + 2] = self.basis.rows2([w[2]], 0)[0]
                    lw[2 * i: 2 * i + 2] = w[0:2]
                    uw[2 * i: 2 * i + 2] = w[0:2]
            blocks.append((Cw, lw, uw))
        if self._on_control_points:
            k = self._seg_sample
            blocks.append(K.control_point_regions(self.basis, A[k], b[k]))
        else:
            blocks.append(K.safe_regions(self.basis, self.ts, A, b))
        lim = self._limit_rows
        nvrows = lim.shape[0] // 2
        scale = np.concatenate((np.full(nvrows, vmax), np.full(lim.shape[0] - nvrows, amax)))
        apothem = 1.0 if cfg.limit_norm == "box" else math.cos(math.pi / 8)
        bound = scale * apothem * relax
        blocks.append((lim, -bound, bound))
        return K.stack_constraints(*blocks)

    def _equality_matrix(self) -> np.ndarray:
        """Initial state (eq. 22's x(t_1) = x_0) and the basis' own equalities: a constant
        matrix. With `initial_acceleration='free'` only p and v are pinned."""
        a0 = None if self.cfg.initial_acceleration == "free" else np.zeros(2)
        C0 = K.initial_state(self.basis, np.zeros(2), np.zeros(2), a0)[0]
        return np.vstack((C0, self._eq_extra[0]))

    def _equality_rhs(self, p, v0, a0):
        """The right-hand side of the equality rows for the state (p, v0, a0)."""
        state = np.concatenate((p, v0, a0))[: self._n_state]
        return np.concatenate((state, self._eq_extra[1]))

    def _solve(self, H, g, C, l, u, b_eq, prev, stats) -> QPResult:
        """Eq. 22 in the null space of the equalities: D = D_p + N z."""
        d_p = self._A_pinv @ b_eq
        N = self._N
        Hz = N.T @ H @ N
        gz = N.T @ (H @ d_p + g)
        Cz = C @ N
        off = C @ d_p
        lz, uz = l - off, u - off
        if self.cfg.row_selection:
            res = self.backend.solve(0.5 * (Hz + Hz.T), gz, Cz, lz, uz, self._keep(C, l, u, prev))
            stats.qp_rows = self.backend.last_rows
        else:
            res = self.backend.solve(0.5 * (Hz + Hz.T), gz, Cz, lz, uz)
            stats.qp_rows = int(np.count_nonzero((l > -np.inf) | (u < np.inf)))
        if res.x is not None:
            res.x = d_p + N @ res.x
        return res

    def _keep(self, C, l, u, prev) -> np.ndarray:
        """Initial working set of row selection: every row without a previous plan; else
        one-sided rows with slack below `row_keep_distance` at the previous plan, two-sided rows
        beyond half their range, and equalities."""
        if prev is None:
            return np.ones(len(l), dtype=bool)
        with np.errstate(invalid="ignore"):
            Cx = C @ prev
            slack = np.minimum(u - Cx, Cx - l)
            two_sided = np.isfinite(l) & np.isfinite(u)
            margin = np.where(two_sided, 0.25 * (u - l), self.cfg.row_keep_distance)
            return (slack < margin) | (two_sided & (u <= l))

    def _accept(self, res: QPResult, stats: PlanStats) -> np.ndarray | None:
        stats.status = res.status.value
        stats.iterations += res.iterations
        stats.solve_time_s += res.solve_time_s
        stats.primal_residual = res.primal_residual
        if res.status is QPStatus.SOLVED and res.x is not None and np.isfinite(res.x).all():
            return res.x
        return None

    def _fallback(self, prev, now, stats, H, g, o, A, b, vmax, amax, b_eq):
        """The ladder: previous plan (bounded time), relaxed limits (paper), brake (ours)."""
        cfg = self.cfg
        if prev is not None and self._prev_ok is not None and \
                now - self._prev_ok[0] <= cfg.hold_time + 1e-4 and \
                (not cfg.check_previous or self._inside(prev, A, b)):
            stats.fallback = "previous"
            return prev
        C, l, u = self._rows(o, A, b, vmax, amax, cfg.relax_factor)
        res = self._solve(H, g, C, l, u, b_eq, prev, stats)
        x = self._accept(res, stats)
        if x is not None:
            stats.fallback = "relaxed"
            return x
        stats.fallback = "brake"
        return None

    def _inside(self, coeffs: np.ndarray, A: np.ndarray, b: np.ndarray) -> bool:
        """Whether a trajectory keeps every sample inside its current polytope (times in the
        observation are float32, hence the 1e-4 s slack on `hold_time` above)."""
        pts = self.basis.evaluate(coeffs, self.ts)
        return bool(np.all(np.einsum("sfa,sa->sf", A, pts) <= b + 1e-6))

    # --- tracking -----------------------------------------------------------------------------
    def _track(self, coeffs, o, now, heading, is_dd, vmax, amax, wmax, stats) -> np.ndarray:
        cfg = self.cfg
        p, v = o["position"], o["velocity"]
        if is_dd and self.mpc is not None:
            mpc = self.mpc
            p_ref = self.basis.evaluate(coeffs, mpc.times, 0)
            v_fwd = v[0] * math.cos(heading) + v[1] * math.sin(heading)
            elapsed = min(max(now - self._mpc_time, 0.0), mpc.h * mpc.K)
            u, res = mpc.solve(p, heading, v_fwd, float(o["omega"][0]), p_ref, vmax, wmax, amax,
                               elapsed)
            self._mpc_time = now
            if res.status is QPStatus.SOLVED and np.isfinite(u).all() and vmax > 0 and wmax > 0:
                stats.tracker = "mpc"
                u = np.clip(u / (vmax, wmax), -1.0, 1.0)
                return u.astype(np.float32)
        if is_dd:  # the plan one control period ahead, tracked by the offset-point law
            stats.tracker = "offset"
            p_ref = self.basis.evaluate(coeffs, [self.dt], 0)[0]
            v_ref = self.basis.evaluate(coeffs, [self.dt], 1)[0]
            return diff_drive_action(p, heading, p_ref, v_ref, vmax, wmax, cfg.dd_lookahead,
                                     cfg.kp / 3.0)
        # state error against the plan now, feed-forward of its acceleration mid-period
        p_ref, v_ref, a_ref = self._R_track @ coeffs.reshape(2, -1).T
        return holonomic_action(p, v, p_ref, v_ref, a_ref, amax, cfg.kp, cfg.kd)

    # --- drawing ------------------------------------------------------------------------------
    def overlay(self):
        """An `mrenv.render.Overlay` of the last plan (trajectory, first safe polygon, circles)."""
        from mrenv.render import Overlay

        plan = self.last_plan
        if plan is None:
            return Overlay()
        A, b = plan.polytopes
        poly = halfplanes_polygon(A[0], b[0], plan.positions[0], self.cfg.region_reach / 2)
        return Overlay(trajectory=plan.positions, polygons=(poly,) if len(poly) else (),
                       circles=plan.circles, label=plan.stats.fallback)


def make_policies(env: Any, config: PlannerConfig | None = None) -> dict[str, QPPlanner]:
    """One QPPlanner per agent of `env` (a `mrenv.MultiRobotEnv`)."""
    return {a: QPPlanner(a, env.layout, config, dt=env.config.dt) for a in env.possible_agents}
