"""Ego-centric, normalised features of one robot's observation, shared by every RL agent.

`EgoFeatures(layout)` turns the flat mrenv observation (decoded with `layout.unpack`) into a
fixed-size float32 vector in `[-clip, clip]`. Everything is expressed in the robot's heading
frame (x forward, y left) and scaled to O(1):

| block | size | content |
|---|---|---|
| own | 5 | velocity / max_speed (2), omega / max_omega, is_diff_drive, bounding radius (m) |
| target | 3 | unit vector to the next valid waypoint (2), min(distance, 3 m) / 3 m |
| waypoints | 4 K_w | per upcoming waypoint: offset / 10 m (2), time left / 20 s, valid |
| lidar | R + 1 | ranges / lidar range, scan age (s) |
| peers | 8 K | per peer row: present, relative position / 5 m (2), relative velocity / |
| | | max_speed (2), surface gap / 5 m, peer bounding radius (m), message age (s) |

For holonomic robots (world-frame acceleration commands) the policy acts in the same heading
frame and `to_env_action` rotates its output back into the world frame (norm clipped to 1). The
heading of a holonomic robot never changes, and in the intersection every robot starts facing
the junction, so the four arms look alike to the policy. With `action_mode="velocity"` (what the
committed checkpoints use) a holonomic policy commands a velocity `action * max_speed` and the
transform turns it into the env's acceleration, `(v_cmd - v) / (velocity_tau * max_accel)`
(norm clipped to 1): stopping or yielding is then the zero action. `"acceleration"` passes the
acceleration through (rotated). Differential-drive actions (v, omega) are body-frame velocity
commands already and pass through unchanged in both modes.

Both methods work on one observation `(size,)` or a batch `(B, size)`.
"""

from __future__ import annotations

import gymnasium
import numpy as np

from mrenv.observation import BODY_COLS, LIMIT_COLS, WAYPOINT_COLS, ObservationLayout
from mrenv.sensors import PEER_COLS, footprint_radius

OWN_DIM = 5
TARGET_DIM = 3
WAYPOINT_DIM = 4
PEER_DIM = 8


class EgoFeatures:
    """Observation -> ego-centric feature vector, and policy action -> env action."""

    def __init__(self, layout: ObservationLayout, waypoint_scale: float = 10.0,
                 time_scale: float = 20.0, peer_scale: float = 5.0, clip: float = 5.0,
                 rotate_actions: bool = True, action_mode: str = "acceleration",
                 velocity_tau: float = 0.1) -> None:
        if action_mode not in ("acceleration", "velocity"):
            raise ValueError(f"action_mode = {action_mode!r}; allowed: 'acceleration', "
                             "'velocity'")
        self.layout = layout
        self.waypoint_scale = float(waypoint_scale)
        self.time_scale = float(time_scale)
        self.peer_scale = float(peer_scale)
        self.clip = float(clip)
        self.rotate_actions = bool(rotate_actions)
        self.action_mode = action_mode
        self.velocity_tau = float(velocity_tau)
        k_w, r, k = layout.num_waypoints, layout.num_rays, layout.max_peers
        self.size = OWN_DIM + TARGET_DIM + WAYPOINT_DIM * k_w + r + 1 + PEER_DIM * k
        self.observation_space = gymnasium.spaces.Box(-self.clip, self.clip, shape=(self.size,),
                                                      dtype=np.float32)

    def config(self) -> dict[str, float | bool | str]:
        """The settings (saved next to a checkpoint)."""
        return {"waypoint_scale": self.waypoint_scale, "time_scale": self.time_scale,
                "peer_scale": self.peer_scale, "clip": self.clip,
                "rotate_actions": self.rotate_actions, "action_mode": self.action_mode,
                "velocity_tau": self.velocity_tau}

    # --- observation ----------------------------------------------------------------------
    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        single = obs.ndim == 1
        o = obs[None] if single else obs.reshape(-1, obs.shape[-1])
        f = self.layout.unpack(o)
        b = len(o)
        c, s = f["heading"][:, 0], f["heading"][:, 1]

        def rot(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            # world -> heading frame; x, y broadcast against (B,) or (B, K)
            cc = c.reshape(b, *([1] * (x.ndim - 1)))
            ss = s.reshape(b, *([1] * (x.ndim - 1)))
            return cc * x + ss * y, -ss * x + cc * y

        limits = f["limits"]
        is_dd = limits[:, LIMIT_COLS["is_diff_drive"]]
        vmax = np.maximum(limits[:, LIMIT_COLS["max_speed"]], 1e-6)
        omax = limits[:, LIMIT_COLS["max_omega"]]
        pos, vel = f["position"], f["velocity"]
        radius = f["body"][:, BODY_COLS["radius"]]
        parts = []
        vx, vy = rot(vel[:, 0], vel[:, 1])
        parts.append(np.column_stack((vx / vmax, vy / vmax,
                                      f["omega"][:, 0] / np.maximum(omax, 1e-6), is_dd, radius)))

        wps = f["waypoints"]  # (B, K_w, 4)
        valid = wps[..., WAYPOINT_COLS["valid"]] > 0.5
        first = np.argmax(valid, axis=1)
        tgt = wps[np.arange(b), first, WAYPOINT_COLS["x"]:WAYPOINT_COLS["y"] + 1]
        tgt = np.where(valid.any(axis=1)[:, None], tgt, pos)
        dx, dy = rot(tgt[:, 0] - pos[:, 0], tgt[:, 1] - pos[:, 1])
        dist = np.hypot(dx, dy)
        unit = np.column_stack((dx, dy)) / np.maximum(dist, 1e-6)[:, None]
        parts.append(np.column_stack((unit, np.minimum(dist, 3.0) / 3.0)))
        W = WAYPOINT_COLS
        wx, wy = rot(wps[..., W["x"]] - pos[:, None, 0], wps[..., W["y"]] - pos[:, None, 1])
        vm = valid.astype(np.float64)
        left = wps[..., W["time_left"]]
        parts.append(np.stack((wx * vm / self.waypoint_scale, wy * vm / self.waypoint_scale,
                               left * vm / self.time_scale, vm), axis=2).reshape(b, -1))

        parts.append(f["lidar"] / self.layout.lidar_range)
        parts.append(f["lidar_age"])

        p = f["peers"]  # (B, K, 11)
        present = p[..., PEER_COLS["present"]] > 0.5
        pm = present.astype(np.float64)
        rx, ry = rot(p[..., PEER_COLS["px"]] - pos[:, None, 0],
                     p[..., PEER_COLS["py"]] - pos[:, None, 1])
        rvx, rvy = rot(p[..., PEER_COLS["vx"]] - vel[:, None, 0],
                       p[..., PEER_COLS["vy"]] - vel[:, None, 1])
        p_radius = footprint_radius(p[..., PEER_COLS["length"]], p[..., PEER_COLS["width"]],
                                    p[..., PEER_COLS["is_box"]] > 0.5)
        gap = np.hypot(rx, ry) - p_radius - radius[:, None]
        sc = self.peer_scale
        parts.append((np.stack((pm, rx / sc, ry / sc, rvx / vmax[:, None], rvy / vmax[:, None],
                                gap / sc, p_radius, p[..., PEER_COLS["age"]]), axis=2)
                      * pm[..., None]).reshape(b, -1))

        out = np.clip(np.concatenate(parts, axis=1), -self.clip, self.clip).astype(np.float32)
        return out[0] if single else out.reshape(*obs.shape[:-1], self.size)

    # --- action ---------------------------------------------------------------------------
    def command_velocity(self, obs: np.ndarray, action: np.ndarray) -> np.ndarray:
        """The world-frame velocity one robot's policy action commands (velocity actions): a
        holonomic robot's `action * max_speed` turned to the world frame, a differential-drive
        robot's forward speed along its heading."""
        if self.action_mode != "velocity":
            raise ValueError("command_velocity needs action_mode='velocity'; this policy "
                             f"outputs {self.action_mode!r} actions")
        act = np.clip(np.asarray(action, dtype=np.float64).reshape(1, 2), -1.0, 1.0)
        f, world, holo = self._world_frame(np.asarray(obs, dtype=np.float64)[None], act)
        vmax = f["limits"][0, LIMIT_COLS["max_speed"]]
        if holo[0]:
            return world[0] * vmax
        return f["heading"][0] * act[0, 0] * vmax

    def _world_frame(self, o: np.ndarray, a: np.ndarray
                     ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
        """Rows `a` (B, 2) of clipped actions on observations `o` (B, D): the decoded fields,
        the actions turned from the heading frame to the world frame (holonomic rows clipped to
        norm 1) and which rows are holonomic."""
        f = self.layout.unpack(o)
        c, s = f["heading"][:, 0], f["heading"][:, 1]
        if not self.rotate_actions:
            c, s = np.ones_like(c), np.zeros_like(s)
        holo = f["limits"][:, LIMIT_COLS["is_diff_drive"]] < 0.5
        norm = np.hypot(a[:, 0], a[:, 1])
        scale = np.where(holo, 1.0 / np.maximum(norm, 1.0), 1.0)
        ax, ay = a[:, 0] * scale, a[:, 1] * scale
        return f, np.column_stack((c * ax - s * ay, s * ax + c * ay)), holo

    def to_env_action(self, obs: np.ndarray, action: np.ndarray) -> np.ndarray:
        """Policy action(s) -> env action(s): heading frame -> world frame for holonomic rows."""
        act = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        if not self.rotate_actions and self.action_mode == "acceleration":
            return act.astype(np.float32)
        obs = np.asarray(obs, dtype=np.float64)
        single = act.ndim == 1
        a = act[None] if single else act.reshape(-1, 2)
        o = obs[None] if single else obs.reshape(-1, obs.shape[-1])
        f, world, holo = self._world_frame(o, a)
        if self.action_mode == "velocity":
            limits = f["limits"]
            vmax = limits[:, LIMIT_COLS["max_speed"]]
            amax = limits[:, LIMIT_COLS["max_accel"]]
            acc = (world * vmax[:, None] - f["velocity"]) / (self.velocity_tau * amax[:, None])
            world = acc / np.maximum(np.hypot(acc[:, 0], acc[:, 1]), 1.0)[:, None]
        out = np.where(holo[:, None], world, a).astype(np.float32)
        return out[0] if single else out.reshape(act.shape)
