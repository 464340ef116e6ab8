"""ORCA (RVO2, through `pyrvo`) as a Policy fed the same observation as every other method.

Each `act` builds a fresh `pyrvo.RVOSimulator` from the robot's own observation only:

- **the robot** itself is agent 0, at its position with its velocity and bounding radius plus
  `margin`; its preferred velocity points to the next waypoint (the goal-seeking one: cruise
  speed, slowing on the final goal), rotated by a tiny deterministic angle (`bias` to the right,
  plus a per-episode offset drawn in `reset(seed)`) so that perfectly symmetric encounters do not
  deadlock;
- **peers** from the link rows: each present row becomes an agent at its position with its
  velocity as both current and preferred velocity (ORCA assumes they share the avoidance);
- **obstacles** from the lidar: hit points that do not belong to a heard peer are grouped into
  runs of neighbouring rays, the runs are cut into chunks no wider than half their distance, and
  each chunk's enclosing circle becomes a circumscribed `sides`-gon (counter-clockwise, as RVO2
  wants) - RVO2 only knows polygons.

One `do_step` gives agent 0's new velocity, which becomes the env's action: an acceleration
toward it (`(v_new - v) / tau`, holonomic) or (forward speed, turn rate) toward its direction
(differential drive).
"""

from __future__ import annotations

import math

import numpy as np

from baselines.goal_seeking import GoalSeekingPolicy, velocity_action
from mrenv.observation import ObservationLayout
from mrenv.sensors import PEER_COLS, footprint_radius


def lidar_circles(pos: np.ndarray, heading: float, ranges: np.ndarray, angles: np.ndarray,
                  max_range: float, exclude: np.ndarray | None = None, gap: float = 0.5,
                  min_radius: float = 0.05) -> np.ndarray:
    """(C, 3) circles x, y, r covering the lidar hit points (world frame).

    Hits within `exclude` circles (x, y, r: heard peers) are dropped; neighbouring hits closer
    than `gap` form a run; a run is cut into chunks whose width stays below half their distance
    from the robot, so that no circle reaches the robot.
    """
    ranges = np.asarray(ranges, dtype=np.float64)
    hit = ranges < max_range - 1e-6
    theta = heading + np.asarray(angles, dtype=np.float64)
    pts = pos[None, :] + ranges[:, None] * np.column_stack((np.cos(theta), np.sin(theta)))
    if exclude is not None and len(exclude):
        d = np.hypot(pts[:, None, 0] - exclude[None, :, 0], pts[:, None, 1] - exclude[None, :, 1])
        hit &= ~(d <= exclude[None, :, 2]).any(axis=1)
    idx = np.flatnonzero(hit)
    if not len(idx):
        return np.zeros((0, 3))
    n = len(ranges)
    full = n > 1 and abs((angles[-1] - angles[0]) + (angles[1] - angles[0]) - 2 * math.pi) < 1e-6
    # start the runs after a break so a run wrapping past ray 0 stays whole
    if full and hit.all():
        order = np.arange(n)
    else:
        start = 0
        if full:
            misses = np.flatnonzero(~hit)
            start = int(misses[0]) + 1 if len(misses) else 0
        order = np.roll(np.arange(n), -start)
        order = order[hit[order]]
    spacing = (angles[1] - angles[0]) if n > 1 else 0.1
    circles = []
    chunk: list[int] = []

    def flush() -> None:
        if not chunk:
            return
        p = pts[chunk]
        centre = 0.5 * (p[0] + p[-1])
        rad = float(np.max(np.hypot(*(p - centre).T)))
        r_ray = 0.5 * float(ranges[chunk].min()) * abs(spacing)
        circles.append((centre[0], centre[1], max(rad + r_ray, min_radius)))
        chunk.clear()

    for k in order:
        if chunk:
            prev = chunk[-1]
            near = math.hypot(*(pts[k] - pts[prev])) <= gap
            width = math.hypot(*(pts[k] - pts[chunk[0]]))
            if not near or width > 0.5 * min(ranges[chunk].min(), ranges[k]):
                flush()
        chunk.append(int(k))
    flush()
    return np.array(circles, dtype=np.float64).reshape(-1, 3)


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

    def new_velocity(self, observation: np.ndarray) -> tuple[np.ndarray, dict]:
        """ORCA's velocity for this robot (world frame) and the decoded fields."""
        f = self.layout.unpack(np.asarray(observation, dtype=np.float64))
        pos, vel = f["position"], f["velocity"]
        _, vmax, _, _ = f["limits"]
        radius = float(f["body"][3]) + self.margin
        v_pref = self.seeker.desired_velocity(f)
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

    def act(self, observation: np.ndarray) -> np.ndarray:
        v_new, f = self.new_velocity(observation)
        return velocity_action(v_new, f, max(self.tau, self.dt), self.k_turn)
