"""ORCA (RVO2, through `pyrvo`) as a Policy fed the same observation as every other method.

Each `act` builds a fresh `pyrvo.RVOSimulator` from the robot's own observation only:

- **the robot** itself is agent 0, at its position with its velocity and bounding radius plus
  `margin`; its preferred velocity points to the next waypoint (the goal-seeking one: cruise
  speed, slowing on the final goal), rotated by a tiny deterministic angle (`bias` to the right,
  plus a per-episode offset drawn in `reset(seed)`) so that perfectly symmetric encounters do not
  deadlock;
- **peers** from the link rows: each present row becomes an agent at its position with its
  velocity as both current and preferred velocity (ORCA assumes they share the avoidance);
- **obstacles** from the lidar: the planner's obstacle circles (`planner.perception` stages:
  clusters of neighbouring returns, a fitted circle for a round one, circles over pieces of at
  most 0.6 m for walls, none on a heard peer), each becoming a circumscribed `sides`-gon
  (counter-clockwise, as RVO2 wants) - RVO2 only knows polygons.

One `do_step` gives agent 0's new velocity, which becomes the env's action: an acceleration
toward it (`(v_new - v) / tau`, holonomic) or (forward speed, turn rate) toward its direction
(differential drive).
"""

from __future__ import annotations

import math

import numpy as np

from baselines.goal_seeking import GoalSeekingPolicy, velocity_action
from mrenv.observation import BODY_COLS, LIMIT_COLS, ObservationLayout
from mrenv.sensors import PEER_COLS, footprint_radius
from planner.perception import cluster_scan, cover_clusters, drop_peers, fit_circles


def lidar_circles(pos: np.ndarray, heading: float, ranges: np.ndarray, angles: np.ndarray,
                  max_range: float, exclude: np.ndarray | None = None, gap: float = 0.5,
                  min_radius: float = 0.05, max_length: float = 0.6) -> np.ndarray:
    """(C, 3) circles x, y, r covering the lidar returns (world frame), in cluster order.

    The planner's perception stages (`planner.perception`), so ORCA and the QP planner see the
    same obstacles: returns are clustered (split at no-returns and where neighbouring points are
    more than `gap` apart), a round cluster becomes its fitted circle, any other is covered by
    circles over pieces no longer than `max_length`; circles all of whose points lie within an
    `exclude` circle (x, y, r: heard peers) are dropped. Radii are at least `min_radius`.
    A wall piece's circle sits behind the wall and protrudes ~0.21 `max_length` plus half a ray
    gap in front of it, so with 0.6 m pieces no circle reaches a robot not already touching it.
    """
    clusters = cluster_scan(ranges, angles, max_range, pos, heading, split_jump=gap)
    fits = fit_circles(clusters, max_fit_radius=0.5 * max_length)
    circles = cover_clusters(clusters, fits, max_length)
    if exclude is not None and len(exclude):
        ex = np.asarray(exclude, dtype=np.float64).reshape(-1, 3)
        circles = drop_peers(circles, clusters, ex[:, :2], ex[:, 2], peer_margin=0.0)
    # RVO2 needs polygons with some extent
    return np.column_stack((circles.center, np.maximum(circles.radius, min_radius)))


def circumscribed_polygon(circle: np.ndarray, sides: int = 8) -> list[tuple[float, float]]:
    """Vertices (counter-clockwise) of the regular `sides`-gon around circle (x, y, r)."""
    x, y, r = circle
    big = r / math.cos(math.pi / sides)
    phi = 2.0 * math.pi * np.arange(sides) / sides
    return [(float(x + big * math.cos(a)), float(y + big * math.sin(a))) for a in phi]


class ORCAPolicy:
    """ORCA (pyrvo / RVO2) driving one robot from its own observation. A `mrenv` Policy."""

    def __init__(self, layout: ObservationLayout, dt: float = 0.04, time_horizon: float = 2.0,
                 time_horizon_obst: float = 0.6, neighbor_dist: float = 8.0,
                 margin: float = 0.08, cruise: float = 0.5, tau: float = 0.1,
                 bias: float = 0.05, jitter: float = 0.02, sides: int = 8,
                 k_turn: float = 3.0, use_lidar: bool = True) -> None:
        import pyrvo  # optional dependency: pip install pyrvo (the RVO2 library)

        self._rvo = pyrvo
        self.layout = layout
        self.dt = float(dt)
        self.time_horizon, self.time_horizon_obst = time_horizon, time_horizon_obst
        self.neighbor_dist, self.margin = neighbor_dist, margin
        self.tau, self.bias, self.jitter, self.sides = tau, bias, jitter, sides
        self.k_turn, self.use_lidar = k_turn, use_lidar
        self.seeker = GoalSeekingPolicy(layout, cruise=cruise)
        self.angles = np.asarray(layout.ray_angles, dtype=np.float64)
        self.offset = bias
        self.last_circles = np.zeros((0, 3))

    def reset(self, seed: int | None = None) -> None:
        rng = np.random.default_rng(seed)
        self.offset = self.bias + (rng.uniform(-self.jitter, self.jitter) if self.jitter else 0.0)

    def new_velocity(self, observation: np.ndarray, preferred: np.ndarray | None = None
                     ) -> tuple[np.ndarray, dict]:
        """ORCA's velocity for this robot (world frame) and the decoded fields. `preferred`
        (world frame) replaces the goal-seeking preferred velocity (a shield for another
        policy's command, `baselines.mappo.policy.MappoPolicy(shield=True)`)."""
        f = self.layout.unpack(np.asarray(observation, dtype=np.float64))
        pos, vel = f["position"], f["velocity"]
        vmax = f["limits"][LIMIT_COLS["max_speed"]]
        radius = float(f["body"][BODY_COLS["radius"]]) + self.margin
        v_pref = self.seeker.desired_velocity(f) if preferred is None else \
            np.asarray(preferred, dtype=np.float64)
        c, s = math.cos(-self.offset), math.sin(-self.offset)  # rotate to the right
        v_pref = np.array([c * v_pref[0] - s * v_pref[1], s * v_pref[0] + c * v_pref[1]])

        peers = f["peers"]
        present = peers[:, PEER_COLS["present"]] > 0.5
        rows = peers[present]
        p_rad = footprint_radius(rows[:, PEER_COLS["length"]], rows[:, PEER_COLS["width"]],
                                 rows[:, PEER_COLS["is_box"]] > 0.5)
        p_pos = rows[:, [PEER_COLS["px"], PEER_COLS["py"]]]
        p_vel = rows[:, [PEER_COLS["vx"], PEER_COLS["vy"]]]

        sim = self._rvo.RVOSimulator(self.dt, self.neighbor_dist, max(len(rows), 1),
                                     self.time_horizon, self.time_horizon_obst, radius,
                                     float(vmax))
        sim.add_agent(tuple(pos), self.neighbor_dist, max(len(rows), 1), self.time_horizon,
                      self.time_horizon_obst, radius, float(vmax), tuple(vel))
        sim.set_agent_pref_velocity(0, tuple(v_pref))
        for k in range(len(rows)):
            j = sim.add_agent(tuple(p_pos[k]), self.neighbor_dist, max(len(rows), 1),
                              self.time_horizon, self.time_horizon_obst,
                              float(p_rad[k]) + self.margin, float(vmax), tuple(p_vel[k]))
            sim.set_agent_pref_velocity(j, tuple(p_vel[k]))
        if self.use_lidar:
            exclude = np.column_stack((p_pos, p_rad + 0.15)) if len(rows) else None
            heading = math.atan2(f["heading"][1], f["heading"][0])
            circles = lidar_circles(pos, heading, f["lidar"], self.angles,
                                    self.layout.lidar_range, exclude)
            self.last_circles = circles
            for circ in circles:
                sim.add_obstacle(circumscribed_polygon(circ, self.sides))
            if len(circles):
                sim.process_obstacles()
        sim.do_step()
        return np.array(sim.get_agent_velocity(0).to_tuple(), dtype=np.float64), f

    def act(self, observation: np.ndarray, preferred: np.ndarray | None = None) -> np.ndarray:
        """The env action toward ORCA's velocity (`preferred`: as in `new_velocity`)."""
        v_new, f = self.new_velocity(observation, preferred)
        return velocity_action(v_new, f, max(self.tau, self.dt), self.k_turn)
