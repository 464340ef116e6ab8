"""QPPlanner: the paper's decentralized planner as a Policy that sees one robot's observation.

One `act` = one planning cycle (25 Hz by default), a pipeline of stages, each a module:

1. decode the observation by field names (`planner.observation`);
2. the lidar scan as obstacle circles, from the pose at scan time (`planner.obstacles`, section IV),
   and the peers no longer heard, followed in it, as peers (`planner.lost_peers`);
3. the aim: target waypoint (`planner.targets`), guidance around obstacles (`planner.guidance`),
   with `keep_right` a lane to the right of the way (`planner.lanes`), a step aside for a peer
   in a passage (`planner.give_way`), then the deadlock rule;
4. safe regions: peers forward-simulated (eq. 2), sizes inflated (section V-B), one polytope per
   sample time from separating hyperplanes (section V-C) (`planner.regions`);
5. the QP of eq. 22: derivative, terminal, waypoint and obstacle costs (eq. 12-18); waypoint,
   region and limit rows (eq. 19-21); the initial state (`planner.problem`);
6. solve with the fallback ladder: previous plan, relaxed limits, brake (`planner.solve`);
7. track the plan (`planner.trackers`).

Each option of `PlannerConfig` is resolved once into the component of its stage in `__init__`.
One `planner.deadline.Deadline` per call carries the decision's time budget through the stages.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from mrenv.observation import ObservationLayout
from planner.bezier import PiecewiseBezier
from planner.config import InitialAcceleration, PlannerConfig
from planner.deadline import LATE, Deadline
from planner.give_way import make_give_way
from planner.guidance import make_guidance
from planner.lanes import make_lanes
from planner.observation import EgoObservation, decode
from planner.obstacles import LidarObstacles
from planner.polynomial import PolynomialBasis
from planner.problem import (
    DerivativeLimits,
    InitialState,
    NullSpace,
    QPBuilder,
    WaypointTerm,
    make_waypoint_term,
)
from planner.regions import RegionRows, make_regions
from planner.solve import FallbackLadder, Solution, TrajectorySolver, make_solver
from planner.targets import make_deadlock_rule, make_target_rule
from planner.trackers import HolonomicTracker, brake, make_diff_drive_tracker

__all__ = ["Plan", "PlanStats", "QPPlanner", "halfplanes_polygon", "make_policies"]


@dataclass(frozen=True)
class PlanStats:
    """Numbers of one planning cycle, from the stages' records."""

    status: str = "none"  # the last QP solve's `QPStatus` value
    fallback: str = "none"  # the ladder's rung: 'none', 'static', 'previous', 'relaxed', 'brake'
    iterations: int = 0  # summed over the cycle's solves
    solve_time_s: float = 0.0
    total_time_s: float = 0.0
    primal_residual: float = math.inf
    num_peers: int = 0
    num_circles: int = 0
    qp_rows: int = 0  # rows passed to the backend in the last solve (all enabled ones, or the
    #                   working set with row selection)
    tracker: str = "pd"  # 'pd', 'mpc', 'offset' (also the MPC's fallback) or 'brake'
    tracker_time_s: float = 0.0
    deadline: str = "none"  # the `planner.deadline` events of this decision, '+'-joined

    @classmethod
    def of(cls, ego: EgoObservation, circles: np.ndarray, solution: Solution, tracker: str,
           tracker_time_s: float, total_time_s: float, deadline: str = "none") -> PlanStats:
        last = solution.attempts[-1]
        return cls(status=last.result.status.value, fallback=solution.fallback,
                   iterations=sum(a.result.iterations for a in solution.attempts),
                   solve_time_s=sum(a.result.solve_time_s for a in solution.attempts),
                   total_time_s=total_time_s, primal_residual=last.result.primal_residual,
                   num_peers=ego.peers.count, num_circles=len(circles), qp_rows=last.rows,
                   tracker=tracker, tracker_time_s=tracker_time_s, deadline=deadline)


@dataclass(frozen=True)
class Plan:
    """The last plan, for drawing and analysis (world frame, times from `t0`)."""

    t0: float
    coeffs: np.ndarray
    times: np.ndarray
    positions: np.ndarray
    polytopes: tuple[np.ndarray, np.ndarray]  # A (S, F, 2), b (S, F)
    circles: np.ndarray  # (M, 3) circles, or (M, 8) with their capsules (`planner.obstacles`)
    stats: PlanStats = PlanStats()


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


@dataclass(frozen=True)
class QPStack:
    """One robot kind's QP: its builder, the solver (in the null space of the builder's
    equality rows) and the fallback ladder."""

    builder: QPBuilder
    solver: TrajectorySolver
    ladder: FallbackLadder


class QPPlanner:
    """The decentralized QP planner of the paper for one robot (a `mrenv.Policy`).

    `QPPlanner(agent, layout, config=PlannerConfig())`: `layout` is the env's
    `ObservationLayout` (its `dt` is the control period, for tracking and the time shift between
    plans; `dt=` overrides it). After each `act`, `last_plan` holds the sampled trajectory, the
    safe polytope of every sample time, the obstacle circles and `PlanStats` (solve time, QP
    status, iterations, fallback).
    """

    def __init__(self, agent: str, layout: ObservationLayout,
                 config: PlannerConfig | None = None, dt: float | None = None) -> None:
        self.agent = agent
        self.layout = layout
        self.cfg = cfg = config or PlannerConfig()
        self.dt = float(layout.dt if dt is None else dt)
        traj = cfg.trajectory
        if traj.basis == "bezier":
            self.basis: PolynomialBasis | PiecewiseBezier = PiecewiseBezier(
                traj.bezier_segments, traj.degree, traj.horizon)
        else:
            self.basis = PolynomialBasis(traj.degree, traj.horizon)
        self.ts = traj.tau * np.arange(1, traj.num_samples + 1)
        self.nv = 2 * self.basis.m
        # one component per stage, chosen here once
        self.obstacles = LidarObstacles(cfg.perception, layout.ray_angles, layout.lidar_range)
        self.target = make_target_rule(cfg.waypoints, traj.horizon)
        self.deadlock = make_deadlock_rule(cfg.deadlock)
        self.guidance = make_guidance(cfg.guidance, layout.ray_angles, layout.lidar_range)
        self.lanes = make_lanes(cfg.waypoints.keep_right, cfg.waypoints.lane_gap,
                                cfg.regions.safety_margin)
        self.give_way = make_give_way(cfg.deadlock.give_way, cfg.deadlock.give_way_patience,
                                      cfg.regions.safety_margin, cfg.waypoints.lane_gap)
        self.regions, region_rows = make_regions(cfg.regions, self.basis, self.ts,
                                                 layout.max_peers, cfg.perception.max_circles)
        # one QP per robot kind, indexed by `is_diff_drive` like the trackers: a differential
        # drive's rate-limited wheels cannot jump the acceleration, so its plans may pin one
        # where a holonomic robot's do not
        parts = (make_waypoint_term(cfg.waypoints, self.basis, traj.horizon, layout.num_waypoints),
                 region_rows, DerivativeLimits(self.basis, self.ts, traj.limit_norm))
        holonomic = self._qp_stack(traj.initial_acceleration, parts)
        self.stacks = (holonomic, holonomic
                       if traj.diff_drive_initial_acceleration == traj.initial_acceleration
                       else self._qp_stack(traj.diff_drive_initial_acceleration, parts))
        self.trackers = (HolonomicTracker(self.basis, self.dt, cfg.tracking),
                         make_diff_drive_tracker(self.basis, self.dt, cfg.tracking,
                                                 cfg.solver.backend))
        self.last_plan: Plan | None = None
        self.last_accepted: tuple[float, np.ndarray] | None = None  # time, coeffs of a solve

    # the holonomic robot's QP by name (what tests and diagnostics reach for)
    @property
    def builder(self) -> QPBuilder:
        return self.stacks[False].builder

    @property
    def solver(self) -> TrajectorySolver:
        return self.stacks[False].solver

    @property
    def ladder(self) -> FallbackLadder:
        return self.stacks[False].ladder

    def _qp_stack(self, initial_acceleration: InitialAcceleration,
                  parts: tuple[WaypointTerm, RegionRows, DerivativeLimits]) -> QPStack:
        """The QP of plans that pin `initial_acceleration`, on the shared waypoint term, region
        rows and derivative limits."""
        cfg = self.cfg
        builder = QPBuilder(self.basis, self.ts, cfg.trajectory.n, cfg.costs, *parts,
                            InitialState(self.basis, initial_acceleration),
                            cfg.regions.safety_margin)
        solver = make_solver(cfg.solver, NullSpace(builder.A_eq), builder.num_rows)
        return QPStack(builder, solver, FallbackLadder(cfg.fallback, solver, builder, self.ts))

    # --- Policy protocol ----------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> None:
        self.last_plan = None
        self.last_accepted = None
        self.deadlock.reset()
        self.give_way.reset()
        self.guidance.reset()
        self.obstacles.reset()
        for stack in self.stacks:  # resetting a shared solver twice is harmless
            stack.solver.reset()
        for tracker in self.trackers:
            tracker.reset()

    def act(self, observation: np.ndarray) -> np.ndarray:
        t_start = time.perf_counter()
        deadline = Deadline(t_start, self.cfg.deadline.budget, self.cfg.deadline.tracker_reserve)
        ego = decode(observation, self.layout)
        last = self.last_accepted
        # the last accepted plan re-expressed from now: warm start, linearisation, fallback
        prev = self.basis.shift(last[1], ego.time - last[0]) if last is not None else None
        ego, circles = self.obstacles(ego)  # ego's peers now include its lost peers
        target = self.guidance(ego, self.target(ego), circles)
        target = self.give_way(ego, self.lanes(ego, target, circles), circles)
        target = self.deadlock.aim(ego, target, circles)
        regions = self.regions.build(ego, circles, prev)
        stack = self.stacks[ego.is_diff_drive]
        qp = stack.builder.build(ego, target, circles, regions, prev, last)
        solution = stack.ladder.solve(qp, ego, regions, prev,
                                     last[0] if last is not None else None, deadline)
        coeffs = solution.coeffs
        if coeffs is not None and solution.fallback in ("none", "static", "relaxed"):
            self.last_accepted = (ego.time, coeffs)
        t_track = time.perf_counter()
        if coeffs is not None:
            action, tracker = self.trackers[ego.is_diff_drive].track(coeffs, ego, deadline)
        else:
            action, tracker = brake(ego, self.dt)
        tracker_time = time.perf_counter() - t_track
        times = np.concatenate(([0.0], self.ts))
        positions = (self.basis.evaluate(coeffs, times) if coeffs is not None
                     else ego.position[None, :].copy())
        if deadline.left() < 0:
            deadline.note(LATE)
        stats = PlanStats.of(ego, circles, solution, tracker, tracker_time,
                             time.perf_counter() - t_start, deadline.summary())
        self.last_plan = Plan(t0=ego.time,
                              coeffs=coeffs if coeffs is not None else np.zeros(self.nv),
                              times=times, positions=positions,
                              polytopes=(solution.regions.A, solution.regions.b), circles=circles,
                              stats=stats)
        if not np.isfinite(action).all():  # never hand the env a NaN
            action = brake(ego, self.dt)[0]
        if not np.isfinite(action).all():
            action = np.zeros(2, dtype=np.float32)
        return action

    # --- drawing ------------------------------------------------------------------------------
    def overlay(self):
        """An `mrenv.render.Overlay` of the last plan (trajectory, first safe polygon, circles)."""
        from mrenv.render import Overlay

        plan = self.last_plan
        if plan is None:
            return Overlay()
        A, b = plan.polytopes
        poly = halfplanes_polygon(A[0], b[0], plan.positions[0], self.cfg.regions.reach / 2)
        return Overlay(trajectory=plan.positions, polygons=(poly,) if len(poly) else (),
                       circles=plan.circles, label=plan.stats.fallback)


def make_policies(env: Any, config: PlannerConfig | None = None) -> dict[str, QPPlanner]:
    """One QPPlanner per agent of `env` (a `mrenv.MultiRobotEnv`), `PlannerConfig()` (the best
    preset) unless `config` is given."""
    return {a: QPPlanner(a, env.layout, config) for a in env.possible_agents}
