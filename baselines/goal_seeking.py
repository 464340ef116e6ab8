"""Goal seeking: a PD controller toward the next waypoint, with no avoidance at all (the floor).

Holonomic robots: desired velocity toward the next valid waypoint at `cruise * max_speed`,
slowed near the final goal so that the robot can stop on it (`min(gain * d, sqrt(a d))`), and
an acceleration command `(v_des - v) / tau` (the D term is the velocity feedback), its norm
clipped to `max_accel`.

Differential drive: turn toward the waypoint (`omega = k_turn * heading error`) and drive with
`v = v_des * cos(error)` (zero while the waypoint is behind, so the robot turns in place).
"""

from __future__ import annotations

import math

import numpy as np

from mrenv.observation import LIMIT_COLS, WAYPOINT_COLS, ObservationLayout


def velocity_action(v_des: np.ndarray, f: dict[str, np.ndarray], tau: float,
                    k_turn: float) -> np.ndarray:
    """The env action that steers toward world-frame velocity `v_des` (decoded fields `f`).

    Holonomic: acceleration (v_des - v) / tau, norm clipped to max_accel. Differential drive:
    omega = k_turn * heading error, v = |v_des| cos(error) (turn in place while it is behind).
    Shared by goal seeking and ORCA.
    """
    limits = f["limits"]
    is_dd, vmax, amax, omax = (limits[LIMIT_COLS[k]] for k in
                               ("is_diff_drive", "max_speed", "max_accel", "max_omega"))
    if is_dd > 0.5:
        c, s = f["heading"]
        speed = float(np.hypot(*v_des))
        if speed < 1e-9:
            return np.zeros(2, dtype=np.float32)
        err = math.atan2(v_des[1], v_des[0]) - math.atan2(s, c)
        err = (err + math.pi) % (2.0 * math.pi) - math.pi
        v = speed * max(math.cos(err), 0.0)
        return np.clip([v / vmax, k_turn * err / omax], -1.0, 1.0).astype(np.float32)
    a = (v_des - f["velocity"]) / (tau * amax)
    norm = float(np.hypot(*a))
    if norm > 1.0:
        a = a / norm
    return a.astype(np.float32)


def next_target(f: dict[str, np.ndarray]) -> tuple[np.ndarray, bool]:
    """(x, y) of the next valid waypoint in decoded fields `f`, and whether it is the last one."""
    wps = f["waypoints"]
    valid = wps[:, WAYPOINT_COLS["valid"]] > 0.5
    if not valid.any():
        return f["position"].copy(), True
    k = int(np.argmax(valid))
    is_last = k + 1 >= len(wps) or not valid[k + 1]
    return wps[k, WAYPOINT_COLS["x"]:WAYPOINT_COLS["y"] + 1].copy(), is_last


class GoalSeekingPolicy:
    """PD toward the next waypoint; ignores peers and obstacles. A `mrenv.rollout.Policy`."""

    def __init__(self, layout: ObservationLayout, cruise: float = 0.5, gain: float = 2.0,
                 tau: float = 0.25, k_turn: float = 3.0) -> None:
        self.layout = layout
        self.cruise, self.gain, self.tau, self.k_turn = cruise, gain, tau, k_turn

    def reset(self, seed: int | None = None) -> None:
        """Stateless; nothing to reset."""

    def desired_velocity(self, f: dict[str, np.ndarray]) -> np.ndarray:
        """World-frame velocity the controller steers toward."""
        pos = f["position"]
        _, vmax, amax, _ = f["limits"]
        target, is_last = next_target(f)
        err = target - pos
        dist = float(np.hypot(*err))
        speed = self.cruise * vmax
        if is_last:
            speed = min(speed, self.gain * dist, math.sqrt(max(amax * dist, 0.0)))
        return err / max(dist, 1e-9) * speed

    def act(self, observation: np.ndarray) -> np.ndarray:
        f = self.layout.unpack(np.asarray(observation, dtype=np.float64))
        return velocity_action(self.desired_velocity(f), f, self.tau, self.k_turn)
