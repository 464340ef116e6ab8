"""Robot models: turn normalised actions into body velocities, one physics substep at a time.

Both models are vectorised over the team (mixed teams allowed) and act on the velocity the body
has after the last substep, so contact impulses computed by pymunk carry over.

- Holonomic (a multirotor at fixed altitude): action a in [-1, 1]^2 is an acceleration
  `a * max_accel`, its norm clipped to `max_accel`. Per substep h (semi-implicit Euler, as pymunk
  integrates): v <- v + a h, then |v| clipped to `max_speed`; heading stays fixed.
- Differential drive (a ground robot): action (v, omega) in [-1, 1]^2 is a command
  `(v * max_speed, omega * max_omega)`; the forward speed and yaw rate move toward it at most
  `max_accel * h` and `max_alpha * h` per substep. The wheels allow no sideways slip, so the body
  velocity is the forward speed along the heading.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mrenv.config import RobotSpec


class TeamDynamics:
    """Vectorised dynamics for a team of robots described by `specs`."""

    def __init__(self, specs: Sequence[RobotSpec]) -> None:
        self.specs = tuple(specs)
        self.holonomic = np.array([s.model == "holonomic" for s in specs])
        self.diff_drive = ~self.holonomic
        self.max_speed = np.array([s.max_speed for s in specs], dtype=np.float64)
        self.max_accel = np.array([s.max_accel for s in specs], dtype=np.float64)
        self.max_omega = np.array([s.max_omega for s in specs], dtype=np.float64)
        self.max_alpha = np.array([s.max_alpha for s in specs], dtype=np.float64)

    def commands(self, actions: np.ndarray) -> np.ndarray:
        """Scale clipped actions (N, 2) in [-1, 1] to physical commands (N, 2).

        Holonomic rows become an acceleration (m/s^2) with norm <= max_accel; diff-drive rows
        become (v m/s, omega rad/s).
        """
        cmd = np.empty_like(actions, dtype=np.float64)
        acc = actions * self.max_accel[:, None]
        norm = np.hypot(acc[:, 0], acc[:, 1])
        scale = np.minimum(1.0, self.max_accel / np.maximum(norm, 1e-12))
        cmd[:] = acc * scale[:, None]
        cmd[self.diff_drive, 0] = actions[self.diff_drive, 0] * self.max_speed[self.diff_drive]
        cmd[self.diff_drive, 1] = actions[self.diff_drive, 1] * self.max_omega[self.diff_drive]
        return cmd

    def substep(
        self, state: np.ndarray, cmd: np.ndarray, h: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Velocities (N, 2) and yaw rates (N,) to apply for the next substep of length h.

        `state` is the (N, 6) array angle, x, y, vx, vy, omega from `World.read_state`.
        """
        angle = state[:, 0]
        vel = state[:, 3:5].copy()
        omega = state[:, 5].copy()

        # holonomic: integrate acceleration, clip speed
        holo = self.holonomic
        v_h = vel[holo] + cmd[holo] * h
        speed = np.hypot(v_h[:, 0], v_h[:, 1])
        vmax = self.max_speed[holo]
        v_h *= np.minimum(1.0, vmax / np.maximum(speed, 1e-12))[:, None]
        vel[holo] = v_h
        omega[holo] = 0.0

        dd = self.diff_drive
        if dd.any():
            c, s = np.cos(angle[dd]), np.sin(angle[dd])
            v_fwd = vel[dd, 0] * c + vel[dd, 1] * s
            dv = np.clip(cmd[dd, 0] - v_fwd, -self.max_accel[dd] * h, self.max_accel[dd] * h)
            v_fwd = np.clip(v_fwd + dv, -self.max_speed[dd], self.max_speed[dd])
            dw = np.clip(cmd[dd, 1] - omega[dd], -self.max_alpha[dd] * h, self.max_alpha[dd] * h)
            omega[dd] = np.clip(omega[dd] + dw, -self.max_omega[dd], self.max_omega[dd])
            vel[dd, 0] = v_fwd * c
            vel[dd, 1] = v_fwd * s
        return vel, omega
