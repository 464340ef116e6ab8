"""Stage 3: what the plan aims at — the target waypoint, then the deadlock rule.

`select_target` reads the time-stamped waypoints; a `DeadlockRule` may then move the aim (and
keeps its own state across cycles, advanced exactly once per cycle by `QPPlanner.act`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from planner.config import DeadlockConfig, WaypointConfig
from planner.observation import EgoObservation, Waypoints


@dataclass(frozen=True)
class Target:
    """The terminal target (eq. 14), whether the plan should come to rest there (the goal, or a
    waypoint to turn back at: then the terminal velocity is weighed too), and the waypoints
    timed inside the horizon as (xy, time) pairs."""

    point: np.ndarray
    stop: bool
    inside: tuple[tuple[np.ndarray, float], ...]


def select_target(waypoints: Waypoints, position: np.ndarray, horizon: float) -> Target:
    """The first waypoint stamped beyond the horizon (the goal once all are inside).

    An overdue waypoint has not been reached yet (the env counts them in order): it becomes the
    target itself and nothing later is pinned until it is reached.
    """
    valid = np.flatnonzero(waypoints.valid)
    if len(valid) == 0:
        return Target(np.asarray(position, dtype=np.float64), True, ())
    points, left = waypoints.points[valid], waypoints.time_left[valid]
    # the observation shows K_w rows; the goal is surely among them when some are invalid
    goal_visible = len(valid) < len(waypoints.valid)
    if left[0] <= 0.0:
        return Target(points[0].astype(np.float64), goal_visible and len(valid) == 1, ())
    inside = tuple((xy, float(t)) for xy, t in zip(points, left) if t <= horizon)
    beyond = np.flatnonzero(left > horizon)
    if len(beyond):
        return Target(points[beyond[0]].astype(np.float64), False, inside)
    return Target(points[-1].astype(np.float64), goal_visible, inside)


class TargetRule(Protocol):
    def __call__(self, ego: EgoObservation) -> Target: ...


class BeyondHorizon:
    """The paper's reading: `select_target` on the observed stamps."""

    def __init__(self, horizon: float) -> None:
        self.horizon = horizon

    def __call__(self, ego: EgoObservation) -> Target:
        return select_target(ego.waypoints, ego.position, self.horizon)


class TimedPath:
    """Ours: the waypoints re-timed to be feasible, and the target where that timed path is at
    the horizon's end.

    Along the path from the robot through its next waypoints, waypoint k gets the arrival time
    a_k = max(stamp_k, a_{k-1} + |w_k - w_{k-1}| / (catch_up * max_speed)), a_0 = 0 at the
    robot: never before its stamp (an early robot holds its schedule), never faster than
    catch-up speed (a late one hurries). The waypoints with a_k inside the horizon are the
    waypoint term's; the terminal target is the path's point at the horizon's end (between
    waypoints by time), so the plan keeps moving through a waypoint instead of stopping at it —
    unless the path turns back there (the robot passed it by): then the plan stops at it.
    """

    def __init__(self, horizon: float, catch_up: float, lead: float = 0.0) -> None:
        self.horizon, self.catch_up, self.lead = horizon, catch_up, lead

    def __call__(self, ego: EgoObservation) -> Target:
        wps = ego.waypoints
        valid = np.flatnonzero(wps.valid)
        if len(valid) == 0:
            return Target(np.asarray(ego.position, dtype=np.float64), True, ())
        points = wps.points[valid].astype(np.float64)
        goal_visible = len(valid) < len(wps.valid)
        speed = max(self.catch_up * ego.max_speed, 1e-6)
        T = self.horizon
        prev_p, prev_t = np.asarray(ego.position, dtype=np.float64), 0.0
        inside = []
        heading_in = None
        for xy, stamp in zip(points, wps.time_left[valid]):
            step = xy - prev_p
            if heading_in is not None and float(step @ heading_in) < 0.0:
                # the path turns back at the last waypoint (one passed by, say): stop there
                # first; aiming beyond it pulls the plan both ways and the robot stands still
                return Target(prev_p, True, tuple(inside))
            seg = math.hypot(step[0], step[1])
            t = max(float(stamp) - self.lead, prev_t + seg / speed)
            if t > T:  # the path crosses the horizon's end on this segment
                f = (T - prev_t) / (t - prev_t)
                return Target(prev_p + f * step, False, tuple(inside))
            inside.append((xy, t))
            prev_p, prev_t, heading_in = xy, t, step
        return Target(points[-1], goal_visible, tuple(inside))


def make_target_rule(config: WaypointConfig, horizon: float) -> TargetRule:
    if config.target == "timed_path":
        return TimedPath(horizon, config.catch_up, config.lead)
    return BeyondHorizon(horizon)


class DeadlockRule(Protocol):
    """Moves the aim when the robot is stuck; `aim` is called once per cycle."""

    def aim(self, ego: EgoObservation, target: Target, circles: np.ndarray) -> Target: ...

    def reset(self) -> None: ...


class NoDeadlockRule:
    """The paper: aim at the target."""

    def aim(self, ego: EgoObservation, target: Target, circles: np.ndarray) -> Target:
        return target

    def reset(self) -> None:
        pass


def rotate(d: np.ndarray, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([c * d[0] - s * d[1], s * d[0] + c * d[1]])


def clearance(p: np.ndarray, d: np.ndarray, circles: np.ndarray) -> float:
    """Free distance to the obstacle circles (x, y, r) around the point 1 m from p along d."""
    q = p + d / max(math.hypot(d[0], d[1]), 1e-9)
    return float((np.hypot(circles[:, 0] - q[0], circles[:, 1] - q[1]) - circles[:, 2]).min())


def on_schedule(waypoints: Waypoints, position: np.ndarray, speed: float) -> bool:
    """Whether the next waypoint (the first valid one) can still be reached by its stamp at
    `speed`: it is not overdue and its distance over its time left is below `speed`."""
    valid = np.flatnonzero(waypoints.valid)
    if not len(valid):
        return False
    left = float(waypoints.time_left[valid[0]])
    gap = waypoints.points[valid[0]] - position
    return left > 0.0 and math.hypot(gap[0], gap[1]) < speed * left


class RightHandRule:
    """Right-hand rule (ours): a robot nearly still (< 10 % of its top speed) for `time` while
    its target is over a metre away, and not merely waiting (`on_schedule` at `waiting_speed`
    times its top speed), aims `angle` to the side of its target for `time`.

    The side is the right, so robots that all turn right circulate instead of pushing against
    each other's regions; with `wall_aware` it is the left when an obstacle circle comes within
    `wall_clearance` of the point 1 m along the right-turned aim and the left-turned one is
    clearer: turning into a wall frees nothing.
    """

    def __init__(self, config: DeadlockConfig) -> None:
        self.cfg = config
        self.reset()

    def reset(self) -> None:
        self.moving_since = 0.0
        self.escape_until = -math.inf
        self.side = -1.0

    @property
    def escaping(self) -> bool:
        return math.isfinite(self.escape_until)

    def aim(self, ego: EgoObservation, target: Target, circles: np.ndarray) -> Target:
        cfg = self.cfg
        p, v, tgt, now = ego.position, ego.velocity, target.point, ego.time
        far = math.hypot(tgt[0] - p[0], tgt[1] - p[1]) > 1.0
        slow = math.hypot(v[0], v[1]) < 0.1 * ego.max_speed
        # the schedule is read only for a robot that looks stuck
        if not (far and slow and not on_schedule(ego.waypoints, p,
                                                 cfg.waiting_speed * ego.max_speed)):
            self.moving_since = now
        if now < self.escape_until:
            pass
        elif now - self.moving_since >= cfg.time:
            self.escape_until = now + cfg.time
            self.moving_since = now
            self.side = -1.0
            if cfg.wall_aware and len(circles):
                clear = [clearance(p, rotate(tgt - p, side * cfg.angle), circles)
                         for side in (-1.0, 1.0)]
                if clear[0] < cfg.wall_clearance and clear[1] > clear[0]:
                    self.side = 1.0
        else:
            return target
        inside = target.inside if cfg.waypoints_while_escaping else ()
        return Target(p + rotate(tgt - p, self.side * cfg.angle), target.stop, inside)


def make_deadlock_rule(config: DeadlockConfig) -> DeadlockRule:
    return RightHandRule(config) if config.rule == "right_hand" else NoDeadlockRule()
