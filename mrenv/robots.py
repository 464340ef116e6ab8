"""Robot models: turn normalised actions into body velocities, one physics substep at a time.

Both models are vectorised over the team (mixed teams allowed) and start from the velocity the
body has after the last step, so contact impulses computed by pymunk carry over.

- Holonomic (a multirotor at fixed altitude): action a in [-1, 1]^2 is an acceleration
  `a * max_accel`, its norm clipped to `max_accel`, applied as a force m a through every substep
  (Chipmunk moves positions before it updates velocities: p <- p + v h, then v <- v + a h, so
  from rest p = a h^2 K (K - 1) / 2 after K substeps), shortened so that the speed at the end of
  the step stays within `max_speed`; heading stays fixed.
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

    def plan_step(
        self, state: np.ndarray, cmd: np.ndarray, dt: float, substeps: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What to apply during the next control step, from the (N, 6) state at its start.

        Returns the constant acceleration of every robot (N, 2; zero for diff-drive rows) and,
        for the diff-drive robots in order, their velocity (substeps, D, 2) and yaw rate
        (substeps, D) for each substep.

        Holonomic speed limit: the acceleration is chosen so that the velocity at the end of the
        step is the projection of v + a dt onto the disc |v| <= max_speed (never a larger change
        than commanded, since the projection is non-expansive).
        """
        vel = state[:, 3:5]
        acc = np.where(self.holonomic[:, None], cmd, 0.0)
        v_end = vel + acc * dt
        speed = np.hypot(v_end[:, 0], v_end[:, 1])
        over = self.holonomic & (speed > self.max_speed)
        if over.any():
            v_lim = v_end[over] * (self.max_speed[over] / speed[over])[:, None]
            acc[over] = (v_lim - vel[over]) / dt
        dd = self.diff_drive
        nd = int(dd.sum())
        dd_vel = np.zeros((substeps, nd, 2))
        dd_omega = np.zeros((substeps, nd))
        if nd:
            h = dt / substeps
            angle = state[dd, 0].copy()
            c, s = np.cos(angle), np.sin(angle)
            v_fwd = vel[dd, 0] * c + vel[dd, 1] * s
            omega = state[dd, 5].copy()
            amax, alpha = self.max_accel[dd] * h, self.max_alpha[dd] * h
            vmax, wmax = self.max_speed[dd], self.max_omega[dd]
            for k in range(substeps):
                v_fwd = np.clip(v_fwd + np.clip(cmd[dd, 0] - v_fwd, -amax, amax), -vmax, vmax)
                omega = np.clip(omega + np.clip(cmd[dd, 1] - omega, -alpha, alpha), -wmax, wmax)
                dd_vel[k, :, 0] = v_fwd * np.cos(angle)
                dd_vel[k, :, 1] = v_fwd * np.sin(angle)
                dd_omega[k] = omega
                angle = angle + omega * h
        return acc, dd_vel, dd_omega
