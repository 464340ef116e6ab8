"""Trajectory -> action: the low-level trackers between the plan and the env's action.

- Holonomic: feed-forward acceleration of the plan plus PD on the position and velocity error,
  a = a_ref + kp (p_ref - p) + kd (v_ref - v), normalised by max_accel.
- Differential drive: the paper tracks with an MPC (2 s horizon at 10 Hz), `planner.mpc`. Here
  is the alternative without a solver (and the MPC's fallback), the point-offset
  feedback-linearising law: a point a distance `l` ahead of the axle moves with
  p_l' = R(theta) [v, l omega], so commanding p_l' = v_ref + kp (p_ref - p) gives (v, omega) in
  closed form, exact for the kinematic unicycle (the offset point converges to the reference
  shifted by l along the heading); the env's rate limits do the rest. `benchmarks/tracking.py`
  compares the two.
"""

from __future__ import annotations

import math

import numpy as np


def holonomic_action(
    p: np.ndarray, v: np.ndarray, p_ref: np.ndarray, v_ref: np.ndarray, a_ref: np.ndarray,
    max_accel: float, kp: float, kd: float,
) -> np.ndarray:
    """Normalised acceleration action in [-1, 1]^2 (norm <= 1)."""
    ax = float(a_ref[0] + kp * (p_ref[0] - p[0]) + kd * (v_ref[0] - v[0]))
    ay = float(a_ref[1] + kp * (p_ref[1] - p[1]) + kd * (v_ref[1] - v[1]))
    if not (max_accel > 0 and math.isfinite(ax) and math.isfinite(ay)):
        return np.zeros(2, dtype=np.float32)
    ax, ay = ax / max_accel, ay / max_accel
    norm = math.hypot(ax, ay)
    if norm > 1.0:
        ax, ay = ax / norm, ay / norm
    return np.array((ax, ay), dtype=np.float32)


def diff_drive_action(
    p: np.ndarray, heading: float, p_ref: np.ndarray, v_ref: np.ndarray,
    max_speed: float, max_omega: float, lookahead: float, kp: float,
) -> np.ndarray:
    """Normalised (v, omega) action for a unicycle tracking (p_ref, v_ref) with offset point."""
    c, s = math.cos(heading), math.sin(heading)
    # The reference of the offset point is the plan shifted along the robot's own heading: the
    # plan's direction is undefined (and flips) when it is nearly at rest.
    u = v_ref + kp * (p_ref - p)
    v_cmd = c * u[0] + s * u[1]
    w_cmd = (-s * u[0] + c * u[1]) / lookahead
    v_cmd = float(np.clip(np.nan_to_num(v_cmd), -max_speed, max_speed))
    w_cmd = float(np.clip(np.nan_to_num(w_cmd), -max_omega, max_omega))
    return np.array([v_cmd / max_speed, w_cmd / max_omega], dtype=np.float32)


def brake_action(v: np.ndarray, max_accel: float, dt: float, is_diff_drive: bool) -> np.ndarray:
    """The last-resort action: decelerate to rest along the current velocity (ours)."""
    if is_diff_drive:
        return np.zeros(2, dtype=np.float32)  # v command 0: the env's rate limit brakes
    speed = math.hypot(v[0], v[1])
    if not (speed >= 1e-9 and math.isfinite(speed) and max_accel > 0):  # also NaN-safe
        return np.zeros(2, dtype=np.float32)
    a = -v / max(dt, 1e-9)
    norm = math.hypot(a[0], a[1])
    if norm > max_accel:
        a = a * (max_accel / norm)
    return (a / max_accel).astype(np.float32)
