"""Stage 1 of a planning cycle: decode one robot's flat observation by field names.

The planner sees nothing but this observation (that is what makes it decentralized). `decode`
turns it into an `EgoObservation` (float64, world frame, SI units) with the peers' messages as
`PeerStates`; every later stage reads these names, never observation columns by index.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from mrenv.observation import BODY_COLS, LIMIT_COLS, WAYPOINT_COLS, ObservationLayout
from mrenv.sensors import PEER_COLS, PEER_WAYPOINT_FIELDS, footprint_radius

PEER_WAYPOINT_COLS = {name: i for i, name in enumerate(PEER_WAYPOINT_FIELDS)}


def _pair(cols: dict[str, int], first: str) -> slice:
    """Columns `first` and the one after it (x, y of a vector)."""
    return slice(cols[first], cols[first] + 2)


@dataclass(frozen=True)
class Waypoints:
    """The next K_w waypoints in order: `points` (K_w, 2), `time_left` (K_w,) until each one's
    stamp (negative when late), `valid` (K_w,) which rows hold one."""

    points: np.ndarray
    time_left: np.ndarray
    valid: np.ndarray


@dataclass(frozen=True)
class PeerStates:
    """The received messages, one row per peer slot (K = the layout's `max_peers`).

    `present` (K,) marks filled slots; `positions`, `velocities`, `accelerations` (K, 2) are the
    states as sent, `ages` (K,) how old they are (s), `radii` (K,) the footprints' bounding
    radii (the env sends a circle's diameter as length and width, a box's two sides).
    With `LinkConfig(share_waypoint=True)`: `waypoints` (K, 2) each sender's current waypoint,
    `priorities` (K,) its priority (lower goes first; inf in empty slots); else None.
    """

    present: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    ages: np.ndarray
    radii: np.ndarray
    waypoints: np.ndarray | None = None
    priorities: np.ndarray | None = None

    @property
    def count(self) -> int:
        return int(self.present.sum())


@dataclass(frozen=True)
class EgoObservation:
    """One robot's observation, decoded. Limits come from the robot's own spec."""

    time: float
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    heading: float
    omega: float
    radius: float  # bounding radius of the own footprint
    is_diff_drive: bool
    max_speed: float
    max_accel: float
    max_omega: float
    waypoints: Waypoints
    lidar: np.ndarray  # (R,) ranges
    lidar_age: float
    peers: PeerStates
    priority: float | None = None  # the ego's own, as its peers see it (shared waypoints only)


def decode(observation: np.ndarray, layout: ObservationLayout) -> EgoObservation:
    """Decode a flat observation of `layout` (any float dtype) into an `EgoObservation`."""
    o = layout.unpack(np.asarray(observation, dtype=np.float64))
    rows = o["peers"]
    limits, wps = o["limits"], o["waypoints"]
    peers = PeerStates(
        present=rows[:, PEER_COLS["present"]] > 0.5,
        positions=rows[:, _pair(PEER_COLS, "px")],
        velocities=rows[:, _pair(PEER_COLS, "vx")],
        accelerations=rows[:, _pair(PEER_COLS, "ax")],
        ages=rows[:, PEER_COLS["age"]],
        radii=footprint_radius(rows[:, PEER_COLS["length"]], rows[:, PEER_COLS["width"]],
                               rows[:, PEER_COLS["is_box"]] > 0.5),
    )
    priority = None
    if layout.share_waypoint:
        shared = o["peer_waypoints"]
        prio = np.where(peers.present, shared[:, PEER_WAYPOINT_COLS["priority"]], np.inf)
        peers = replace(peers, waypoints=shared[:, _pair(PEER_WAYPOINT_COLS, "wx")],
                        priorities=prio)
        priority = float(o["priority"][0])
    return EgoObservation(
        time=float(o["time"][0]),
        position=o["position"],
        velocity=o["velocity"],
        acceleration=o["acceleration"],
        heading=math.atan2(o["heading"][1], o["heading"][0]),
        omega=float(o["omega"][0]),
        radius=float(o["body"][BODY_COLS["radius"]]),
        is_diff_drive=bool(limits[LIMIT_COLS["is_diff_drive"]] > 0.5),
        max_speed=float(limits[LIMIT_COLS["max_speed"]]),
        max_accel=float(limits[LIMIT_COLS["max_accel"]]),
        max_omega=float(limits[LIMIT_COLS["max_omega"]]),
        waypoints=Waypoints(points=wps[:, _pair(WAYPOINT_COLS, "x")],
                            time_left=wps[:, WAYPOINT_COLS["time_left"]],
                            valid=wps[:, WAYPOINT_COLS["valid"]] > 0.5),
        lidar=o["lidar"],
        lidar_age=float(o["lidar_age"][0]),
        peers=peers,
        priority=priority,
    )
