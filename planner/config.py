"""PlannerConfig: every setting of the QP planner, with the paper's numbers as a preset."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

from mrenv.config import check, check_non_negative, check_positive, from_dict
from mrenv.errors import ConfigError

_CHOICES = {
    "basis": ("polynomial", "bezier"),
    "prediction": ("constant_acceleration", "constant_velocity", "paper"),
    "region_mode": ("supporting", "buffered"),
    "limit_norm": ("box", "octagon"),
    "waypoint_mode": ("equality", "soft"),
    "backend": ("proxsuite", "daqp"),
    "initial_acceleration": ("measured", "plan", "free"),
    "dd_tracker": ("mpc", "offset"),
}


@dataclass(frozen=True)
class PlannerConfig:
    """Settings of `QPPlanner`. Times in s, distances in m.

    Trajectory: one polynomial of degree 2n-1 per axis over `horizon` (eq. 10-11), or with
    `basis='bezier'` `bezier_segments` Bezier pieces whose control points carry the safety
    constraints (safe between samples, the paper's future work). Samples every `tau` for the peer
    prediction, the safe regions (eq. 20) and the derivative limits (eq. 21).

    Costs (eq. 12-18): `q_nm1` and `q_n` weigh the integrated squared (n-1)th and nth derivatives;
    `q_final` the terminal position toward the target waypoint (`q_final_vel` the terminal
    velocity when the target is the goal); `q_obs`, `k_p` and `obstacle_threshold` the obstacle
    potential. `initial_acceleration`: the initial state pins the measured acceleration
    ('measured', the paper's state x = [p v a]), the previous plan's ('plan') or none ('free';
    a measured acceleration the plan cannot undo within one sample makes the QP infeasible, as
    measured with the rate-limited differential drive).
    `waypoint_mode='equality'` pins waypoints whose time is inside the horizon (eq. 19);
    'soft' penalises them with `q_waypoint` instead.

    `row_selection`: solve on the rows that can be active and check the rest (exact, see
    `planner.row_selection`): a one-sided row (a polytope face) starts in the working set when
    its slack at the previous plan is below `row_keep_distance` (m), a two-sided one (a limit)
    when it uses more than half its range.

    Fallback ladder when the QP fails: follow the previous plan for at most `hold_time` (with
    `check_previous`, only while it still lies in the current safe regions), then re-solve with
    the derivative limits relaxed by `relax_factor` (the paper's two steps), then brake (ours).
    `deadlock_time > 0` turns on a right-hand rule: a robot stuck that long aims
    `deadlock_angle` rad to the right of its target for that long; with `deadlock_wall_aware`
    to the left when a lidar circle comes within `deadlock_wall_clearance` of the right-hand
    aim 1 m ahead and the left is clearer.

    Tracking: holonomic robots use PD (`kp`, `kd`) plus the plan's acceleration. Differential
    drive robots use `dd_tracker`: 'mpc' (the paper's: a unicycle MPC over `mpc_horizon` at
    steps of `mpc_step`, on the same backend; the offset-point law if its QP fails) or 'offset'
    (the offset-point law alone, offset `dd_lookahead`, gain `kp / 3`).
    """

    n: int = 3
    horizon: float = 3.0
    tau: float = 0.1
    basis: str = "polynomial"
    bezier_segments: int = 3
    q_nm1: float = 1.0
    q_n: float = 0.1
    q_final: float = 20.0
    q_final_vel: float = 5.0
    q_obs: float = 1.0
    k_p: float = 4.0
    obstacle_threshold: float = 0.75
    q_waypoint: float = 50.0
    waypoint_mode: str = "equality"
    initial_acceleration: str = "measured"
    prediction: str = "constant_acceleration"
    region_mode: str = "supporting"
    region_reach: float = 8.0
    safety_margin: float = 0.05
    obstacle_hyperplanes: bool = False
    limit_norm: str = "box"
    max_circles: int = 12
    split_jump: float = 0.3
    max_cluster_length: float = 0.0
    backend: str = "proxsuite"
    row_selection: bool = False
    row_keep_distance: float = 0.3
    hold_time: float = 0.4
    check_previous: bool = False
    deadlock_time: float = 0.0
    deadlock_angle: float = 0.8
    deadlock_wall_aware: bool = True
    deadlock_wall_clearance: float = 0.5
    relax_factor: float = 1.5
    kp: float = 6.0
    kd: float = 4.0
    dd_tracker: str = "mpc"
    mpc_horizon: float = 2.0
    mpc_step: float = 0.1
    dd_lookahead: float = 0.1

    def __post_init__(self) -> None:
        for key, allowed in _CHOICES.items():
            value = getattr(self, key)
            if value not in allowed:
                raise ConfigError(f"PlannerConfig.{key} = {value!r}; allowed: {list(allowed)}")
        if not (isinstance(self.n, int) and self.n >= 2):
            raise ConfigError(f"PlannerConfig.n = {self.n!r}; allowed: an int >= 2 "
                              "(degree 2n-1 >= 3 to pin position, velocity and acceleration)")
        for key in ("horizon", "tau", "k_p", "relax_factor", "region_reach", "dd_lookahead",
                    "mpc_horizon", "mpc_step"):
            check_positive("PlannerConfig", key, getattr(self, key))
        if self.mpc_step > self.mpc_horizon:
            raise ConfigError(f"PlannerConfig.mpc_step = {self.mpc_step} exceeds "
                              f"mpc_horizon = {self.mpc_horizon}")
        if self.mpc_horizon > self.horizon:
            raise ConfigError(f"PlannerConfig.mpc_horizon = {self.mpc_horizon} exceeds the plan's "
                              f"horizon = {self.horizon}")
        if self.tau > self.horizon:
            raise ConfigError(f"PlannerConfig.tau = {self.tau} exceeds horizon = {self.horizon}")
        for key in ("deadlock_time", "deadlock_angle", "q_nm1", "q_n", "q_final", "q_final_vel",
                    "q_obs", "q_waypoint", "obstacle_threshold", "safety_margin", "hold_time",
                    "kp", "kd", "deadlock_wall_clearance", "split_jump", "max_cluster_length",
                    "row_keep_distance"):
            check_non_negative("PlannerConfig", key, getattr(self, key))
        check(isinstance(self.max_circles, int) and self.max_circles >= 0, "PlannerConfig",
              "max_circles", self.max_circles, "an int >= 0")
        check(isinstance(self.bezier_segments, int) and self.bezier_segments >= 1,
              "PlannerConfig", "bezier_segments", self.bezier_segments, "an int >= 1")

    @property
    def degree(self) -> int:
        return 2 * self.n - 1

    @property
    def num_samples(self) -> int:
        return int(round(self.horizon / self.tau))

    @classmethod
    def paper(cls) -> PlannerConfig:
        """The paper's method and numbers: t_h = 3 s, tau = 0.1 s, obstacle threshold 0.75 m,
        degree 2n-1 polynomial, supporting hyperplanes, per-axis derivative limits, waypoints as
        equalities, obstacles as a soft cost only, one cluster = one circle (no splitting beyond
        the no-return gaps), fallback: previous solution then relaxed limits.

        The forward model is constant-acceleration kinematics p + v t + a t^2 / 2: the paper
        prints a t^2 (eq. 2), which doubles the acceleration's effect; `prediction='paper'`
        reproduces it as printed.
        """
        return cls(split_jump=1e9, max_cluster_length=0.0)

    @classmethod
    def best(cls) -> PlannerConfig:
        """Our options beyond the paper: reciprocal (buffered) regions, lidar clusters split at
        range jumps and into short pieces, obstacles also as hyperplane constraints, the
        octagon speed limit (a true norm bound), soft waypoints, the previous plan followed
        only while still safe, a right-hand rule against deadlocks, the initial acceleration
        taken from the previous plan, the daqp backend (faster and, on the QPs recorded
        from the planner, more reliable than proxsuite) and row selection (exact, faster)."""
        return cls(region_mode="buffered", split_jump=0.3, max_cluster_length=0.6,
                   obstacle_hyperplanes=True, limit_norm="octagon", waypoint_mode="soft",
                   check_previous=True, deadlock_time=1.0, initial_acceleration="plan",
                   backend="daqp", row_selection=True)

    def replace(self, **changes: Any) -> PlannerConfig:
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> PlannerConfig:
        return from_dict(cls, data)

    @staticmethod
    def keys() -> list[str]:
        return [f.name for f in fields(PlannerConfig)]
