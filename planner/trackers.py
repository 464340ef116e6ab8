"""Stage 7: the plan as this cycle's action (the control laws are in `planner.tracking`).

One tracker per drive, chosen once from `TrackingConfig`: PD plus feed-forward for holonomic
robots; for differential drive the paper's unicycle MPC (the offset-point law when its QP fails)
or the offset-point law alone. Without a plan the robot brakes.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from planner.config import TrackingConfig
from planner.deadline import TRACKER, Deadline
from planner.mpc import UnicycleMPC
from planner.observation import EgoObservation
from planner.polynomial import TrajectoryBasis
from planner.qp import QPStatus
from planner.tracking import brake_action, diff_drive_action, holonomic_action

Action = tuple[np.ndarray, str]  # the env action and the tracker that made it


class Tracker(Protocol):
    def track(self, coeffs: np.ndarray, ego: EgoObservation, deadline: Deadline) -> Action: ...

    def reset(self) -> None: ...


class HolonomicTracker:
    """State error against the plan now, feed-forward of its acceleration mid-period."""

    name = "pd"

    def __init__(self, basis: TrajectoryBasis, dt: float, config: TrackingConfig) -> None:
        self.cfg = config
        self.rows = np.vstack((basis.rows([0.0], 0), basis.rows([0.0], 1),
                               basis.rows([0.5 * dt], 2)))

    def reset(self) -> None:
        pass

    def track(self, coeffs: np.ndarray, ego: EgoObservation, deadline: Deadline) -> Action:
        p_ref, v_ref, a_ref = self.rows @ coeffs.reshape(2, -1).T
        return holonomic_action(ego.position, ego.velocity, p_ref, v_ref, a_ref, ego.max_accel,
                                self.cfg.kp, self.cfg.kd), self.name


class OffsetPointTracker:
    """The plan one control period ahead, tracked by the offset-point law."""

    name = "offset"

    def __init__(self, basis: TrajectoryBasis, dt: float, config: TrackingConfig) -> None:
        self.basis, self.dt, self.cfg = basis, dt, config

    def reset(self) -> None:
        pass

    def track(self, coeffs: np.ndarray, ego: EgoObservation, deadline: Deadline) -> Action:
        p_ref = self.basis.evaluate(coeffs, [self.dt], 0)[0]
        v_ref = self.basis.evaluate(coeffs, [self.dt], 1)[0]
        return diff_drive_action(ego.position, ego.heading, p_ref, v_ref, ego.max_speed,
                                 ego.max_omega, self.cfg.lookahead, self.cfg.kp / 3.0), self.name


class MPCTracker:
    """The paper's unicycle MPC on the plan; the offset-point law when its QP fails or when
    less than the deadline's reserve is left (the MPC's QP gets what is left as its limit)."""

    name = "mpc"

    def __init__(self, basis: TrajectoryBasis, dt: float, config: TrackingConfig,
                 backend: str) -> None:
        self.basis = basis
        self.mpc = UnicycleMPC(config.mpc_horizon, config.mpc_step, backend)
        self.offset = OffsetPointTracker(basis, dt, config)
        self.last_time = -math.inf

    def reset(self) -> None:
        self.mpc.reset()
        self.last_time = -math.inf

    def track(self, coeffs: np.ndarray, ego: EgoObservation, deadline: Deadline) -> Action:
        left = deadline.left()
        if left < deadline.reserve:
            deadline.note(TRACKER)
            return self.offset.track(coeffs, ego, deadline)
        mpc, v, heading = self.mpc, ego.velocity, ego.heading
        vmax, wmax = ego.max_speed, ego.max_omega
        p_ref = self.basis.evaluate(coeffs, mpc.times, 0)
        v_fwd = v[0] * math.cos(heading) + v[1] * math.sin(heading)
        elapsed = min(max(ego.time - self.last_time, 0.0), mpc.h * mpc.K)
        u, res = mpc.solve(ego.position, heading, v_fwd, ego.omega, p_ref, vmax, wmax,
                           ego.max_accel, elapsed, time_limit=left)
        self.last_time = ego.time
        if res.status is QPStatus.SOLVED and np.isfinite(u).all() and vmax > 0 and wmax > 0:
            return np.clip(u / (vmax, wmax), -1.0, 1.0).astype(np.float32), self.name
        if res.status is QPStatus.TIME_LIMIT:
            deadline.note(TRACKER)
        return self.offset.track(coeffs, ego, deadline)


def make_diff_drive_tracker(basis: TrajectoryBasis, dt: float, config: TrackingConfig,
                            backend: str) -> Tracker:
    if config.diff_drive == "mpc":
        return MPCTracker(basis, dt, config, backend)
    return OffsetPointTracker(basis, dt, config)


def brake(ego: EgoObservation, dt: float) -> Action:
    """The last resort: decelerate to rest along the current velocity."""
    return brake_action(ego.velocity, ego.max_accel, dt, ego.is_diff_drive), "brake"
