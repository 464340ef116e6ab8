"""ObservationLayout: the documented layout of the flat float32 observation, pack and unpack.

Every robot's observation is one flat `Box(float32)` vector in world-frame SI units:

| field | shape | meaning |
|---|---|---|
| `time` | (1,) | episode time (s) |
| `position` | (2,) | own position (m) |
| `velocity` | (2,) | own velocity (m/s) |
| `acceleration` | (2,) | own acceleration over the last step (m/s^2) |
| `heading` | (2,) | cos, sin of own heading |
| `omega` | (1,) | own yaw rate (rad/s) |
| `body` | (4,) | length, width, is_box, bounding radius (m) |
| `limits` | (4,) | is_diff_drive, max_speed, max_accel, max_omega |
| `waypoints` | (K_w, 4) | next waypoints: x, y, time left (s, negative when late), valid |
| `lidar` | (R,) | ranges (m), `range` where nothing is hit |
| `lidar_age` | (1,) | time since that scan was taken (s) |
| `peers` | (K, 11) | nearest heard peers: see `mrenv.sensors.PEER_FIELDS` |
| `priority` | (1,) | only with `LinkConfig(share_waypoint=True)`: own priority (lower goes first) |
| `peer_waypoints` | (K, 3) | only then: each peer row's current waypoint x, y and priority |

The layout also carries the static facts a consumer needs to decode it: ray angles relative to
the heading, the lidar range and the control period `dt`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mrenv.sensors import PEER_COLS, PEER_FIELDS, PEER_WAYPOINT_FIELDS

WAYPOINT_FIELDS = ("x", "y", "time_left", "valid")
BODY_FIELDS = ("length", "width", "is_box", "radius")
LIMIT_FIELDS = ("is_diff_drive", "max_speed", "max_accel", "max_omega")
# column of each named entry in its field, like `mrenv.sensors.PEER_COLS`
WAYPOINT_COLS = {name: i for i, name in enumerate(WAYPOINT_FIELDS)}
BODY_COLS = {name: i for i, name in enumerate(BODY_FIELDS)}
LIMIT_COLS = {name: i for i, name in enumerate(LIMIT_FIELDS)}


@dataclass(frozen=True)
class ObservationLayout:
    """Named fields of the flat observation vector, with pack/unpack in both directions."""

    num_waypoints: int
    num_rays: int
    max_peers: int
    ray_angles: tuple[float, ...]
    lidar_range: float
    dt: float = 0.04
    """Control period (s): the env's `config.dt`; the time between two observations."""
    share_waypoint: bool = False
    """`LinkConfig.share_waypoint`: the layout ends with `priority` and `peer_waypoints`."""
    fields: tuple[tuple[str, tuple[int, ...]], ...] = field(init=False)
    slices: dict[str, slice] = field(init=False, compare=False, repr=False)
    size: int = field(init=False)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"ObservationLayout.dt = {self.dt!r}; allowed: a finite value > 0")
        spec: tuple[tuple[str, tuple[int, ...]], ...] = (
            ("time", (1,)),
            ("position", (2,)),
            ("velocity", (2,)),
            ("acceleration", (2,)),
            ("heading", (2,)),
            ("omega", (1,)),
            ("body", (len(BODY_FIELDS),)),
            ("limits", (len(LIMIT_FIELDS),)),
            ("waypoints", (self.num_waypoints, len(WAYPOINT_FIELDS))),
            ("lidar", (self.num_rays,)),
            ("lidar_age", (1,)),
            ("peers", (self.max_peers, len(PEER_FIELDS))),
        ) + ((("priority", (1,)), ("peer_waypoints", (self.max_peers, len(PEER_WAYPOINT_FIELDS))))
             if self.share_waypoint else ())
        slices, start = {}, 0
        for name, shape in spec:
            size = int(np.prod(shape))
            slices[name] = slice(start, start + size)
            start += size
        object.__setattr__(self, "fields", spec)
        object.__setattr__(self, "slices", slices)
        object.__setattr__(self, "size", start)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(name for name, _ in self.fields)

    def shape_of(self, name: str) -> tuple[int, ...]:
        for n, shape in self.fields:
            if n == name:
                return shape
        raise KeyError(f"unknown observation field {name!r}; fields are {list(self.names)}")

    def unpack(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """Named views into `obs` (shape (size,) or (..., size)), each reshaped to its field."""
        obs = np.asarray(obs)
        if obs.shape[-1] != self.size:
            raise ValueError(
                f"observation has last dimension {obs.shape[-1]}, layout expects {self.size}"
            )
        lead = obs.shape[:-1]
        return {name: obs[..., self.slices[name]].reshape(*lead, *shape)
                for name, shape in self.fields}

    def pack(self, values: dict[str, np.ndarray], out: np.ndarray | None = None) -> np.ndarray:
        """Inverse of `unpack`: every field must be given with its shape (batch dims allowed)."""
        missing = sorted(set(self.names) - set(values))
        unknown = sorted(set(values) - set(self.names))
        if missing or unknown:
            raise ValueError(f"pack: missing fields {missing}, unknown fields {unknown}")
        first = np.asarray(values["time"])
        lead = first.shape[:-1]
        if out is None:
            out = np.zeros((*lead, self.size), dtype=np.float32)
        for name, _shape in self.fields:
            out[..., self.slices[name]] = np.asarray(values[name]).reshape(*lead, -1)
        return out

    def peers(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """Peer rows as named columns (each (..., K)), e.g. `peers(obs)['px']`."""
        rows = self.unpack(obs)["peers"]
        return {name: rows[..., PEER_COLS[name]] for name in PEER_FIELDS}

    def waypoints(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """Waypoint rows as named columns (each (..., K_w))."""
        rows = self.unpack(obs)["waypoints"]
        return {name: rows[..., i] for i, name in enumerate(WAYPOINT_FIELDS)}


STATE_ROBOT_FIELDS = ("px", "py", "vx", "vy", "cos", "sin", "wx", "wy", "time_left", "active")
"""Columns of one robot's row of `env.state()`: position, velocity, heading (cos, sin), current
waypoint (x, y) and the time left to its stamp (s, negative when late), active (1.0 or 0.0)."""
STATE_ROBOT_COLS = {name: i for i, name in enumerate(STATE_ROBOT_FIELDS)}


@dataclass(frozen=True)
class StateLayout:
    """Layout of the flat float32 `env.state()`: the episode time, then one row of
    `STATE_ROBOT_FIELDS` per robot in `possible_agents` order. A finished robot's row is zeros
    (so its `active` column is 0)."""

    num_robots: int
    size: int = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "size", 1 + self.num_robots * len(STATE_ROBOT_FIELDS))

    def unpack(self, state: np.ndarray) -> dict[str, np.ndarray]:
        """`time` (...,) and `robots` (..., N, len(STATE_ROBOT_FIELDS)) views into `state`."""
        state = np.asarray(state)
        if state.shape[-1] != self.size:
            raise ValueError(f"state has last dimension {state.shape[-1]}, layout expects "
                             f"{self.size}")
        lead = state.shape[:-1]
        return {"time": state[..., 0],
                "robots": state[..., 1:].reshape(*lead, self.num_robots, len(STATE_ROBOT_FIELDS))}
