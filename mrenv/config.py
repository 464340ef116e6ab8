"""Configuration: frozen dataclasses, validated, with `from_dict` rejecting unknown keys.

Everything the environment can be told lives here. Nested sections (robot specs, lidar, link,
rewards) are dataclasses of their own; `EnvConfig.from_dict` accepts plain dicts for them.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any, Literal, TypeVar

import numpy as np

from mrenv.errors import ConfigError

T = TypeVar("T")

RobotModel = Literal["holonomic", "diff_drive"]
RobotShape = Literal["circle", "box"]
InfoFormat = Literal["nested", "flat"]
InactiveActions = Literal["raise", "ignore"]
INFO_FORMATS: tuple[str, ...] = ("nested", "flat")
"""`EnvConfig.info_format` values: per-agent infos as nested dicts with strings (the default) or
as one flat dict of numbers with the same keys at reset and at every step."""
INACTIVE_ACTIONS: tuple[str, ...] = ("raise", "ignore")
"""`EnvConfig.inactive_actions` values: an action for a robot that already finished raises
`ActionError` (the default) or is dropped."""


def from_dict(cls: type[T], data: Mapping[str, Any] | T, *, where: str | None = None) -> T:
    """Build dataclass `cls` from a mapping, recursing into dataclass-typed fields.

    Unknown keys raise ConfigError naming them and listing the allowed keys.
    """
    if isinstance(data, cls):
        return data
    where = where or cls.__name__
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: expected a mapping or {cls.__name__}, got {data!r}")
    known = {f.name: f for f in fields(cls) if f.init}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise ConfigError(
            f"{where}: unknown key(s) {unknown}; allowed keys are {sorted(known)}"
        )
    kwargs: dict[str, Any] = {}
    nested = getattr(cls, "_nested", {})
    for key, value in data.items():
        sub = nested.get(key)
        if sub is not None and isinstance(value, Mapping):
            value = from_dict(sub, value, where=f"{where}.{key}")
        kwargs[key] = value
    try:
        return cls(**kwargs)
    except TypeError as exc:  # wrong types that dataclass construction itself rejects
        raise ConfigError(f"{where}: {exc}") from exc


def check(cond: bool, where: str, name: str, value: Any, allowed: str) -> None:
    """Raise ConfigError naming `where.name = value` and what is allowed unless `cond`."""
    if not cond:
        raise ConfigError(f"{where}.{name} = {value!r} is invalid; allowed: {allowed}")


def check_positive(where: str, name: str, value: Any) -> None:
    ok = isinstance(value, (int, float)) and math.isfinite(value) and value > 0
    check(ok, where, name, value, "a finite number > 0")


def check_non_negative(where: str, name: str, value: Any, finite: bool = True) -> None:
    ok = isinstance(value, (int, float)) and value >= 0 and (math.isfinite(value) or not finite)
    check(ok, where, name, value, "a number >= 0" + (" (finite)" if finite else ""))


@dataclass(frozen=True)
class RobotSpec:
    """Physical description of one robot: model, footprint and limits (SI units).

    A `circle` uses `radius`; a `box` uses `length` (along the heading) and `width`.
    Holonomic robots are commanded by acceleration (<= `max_accel`); differential-drive robots
    by (v, omega) with |v| <= `max_speed`, |omega| <= `max_omega`, and rate limits
    `max_accel` (linear) and `max_alpha` (angular).
    """

    name: str = "custom"
    model: RobotModel = "holonomic"
    shape: RobotShape = "circle"
    radius: float = 0.3
    length: float = 0.0
    width: float = 0.0
    mass: float = 1.0
    max_speed: float = 1.0
    max_accel: float = 2.0
    max_omega: float = 2.0
    max_alpha: float = 4.0

    def __post_init__(self) -> None:
        w = f"RobotSpec({self.name})"
        check(self.model in ("holonomic", "diff_drive"), w, "model", self.model,
               "'holonomic' or 'diff_drive'")
        check(self.shape in ("circle", "box"), w, "shape", self.shape, "'circle' or 'box'")
        if self.shape == "circle":
            check_positive(w, "radius", self.radius)
        else:
            check_positive(w, "length", self.length)
            check_positive(w, "width", self.width)
        for name in ("mass", "max_speed", "max_accel", "max_omega", "max_alpha"):
            check_positive(w, name, getattr(self, name))

    @property
    def bounding_radius(self) -> float:
        """Radius of the smallest circle around the footprint (a box: half its diagonal)."""
        if self.shape == "circle":
            return float(self.radius)
        return 0.5 * math.hypot(self.length, self.width)

    @property
    def extent(self) -> tuple[float, float]:
        """(length, width) of the footprint; a circle gives its diameter twice."""
        if self.shape == "circle":
            return (2.0 * self.radius, 2.0 * self.radius)
        return (float(self.length), float(self.width))


# Spec-sheet sizes and limits. Turtlebot3: ROBOTIS e-Manual (Burger 138 x 178 mm, 0.22 m/s,
# 2.84 rad/s, 1 kg; Waffle 281 x 306 mm, 0.26 m/s, 1.82 rad/s, 1.8 kg); the sheet gives no
# acceleration limits, the ones below are the rates its teleop profile uses (about 1 m/s^2).
# AscTec Firefly / Neo: radius over the propeller tips of the RotorS models (arm + rotor),
# take-off mass; speed and acceleration are the operational limits of indoor flights at fixed
# altitude (the airframes allow far more: 15 m/s), as used in RotorS waypoint tracking.
ROBOT_PRESETS: dict[str, RobotSpec] = {
    "turtlebot3_burger": RobotSpec(
        name="turtlebot3_burger", model="diff_drive", shape="box", length=0.138, width=0.178,
        mass=1.0, max_speed=0.22, max_accel=1.0, max_omega=2.84, max_alpha=5.0,
    ),
    "turtlebot3_waffle": RobotSpec(
        name="turtlebot3_waffle", model="diff_drive", shape="box", length=0.281, width=0.306,
        mass=1.8, max_speed=0.26, max_accel=1.0, max_omega=1.82, max_alpha=4.0,
    ),
    "asctec_firefly": RobotSpec(
        name="asctec_firefly", model="holonomic", shape="circle", radius=0.33, mass=1.6,
        max_speed=2.0, max_accel=3.0,
    ),
    "asctec_neo": RobotSpec(
        name="asctec_neo", model="holonomic", shape="circle", radius=0.40, mass=2.4,
        max_speed=2.0, max_accel=3.0,
    ),
}


def robot_spec(value: str | RobotSpec | Mapping[str, Any]) -> RobotSpec:
    """A RobotSpec from a preset name, a RobotSpec, or a dict of RobotSpec fields."""
    if isinstance(value, RobotSpec):
        return value
    if isinstance(value, str):
        if value not in ROBOT_PRESETS:
            raise ConfigError(
                f"unknown robot preset {value!r}; allowed: {sorted(ROBOT_PRESETS)}"
            )
        return ROBOT_PRESETS[value]
    if isinstance(value, Mapping):
        data = dict(value)
        base = data.pop("preset", None)
        if base is None:
            return from_dict(RobotSpec, data)
        allowed = {f.name for f in fields(RobotSpec)}
        unknown = sorted(set(data) - allowed)
        if unknown:
            raise ConfigError(
                f"RobotSpec: unknown key(s) {unknown}; allowed keys are {sorted(allowed)}"
            )
        return dataclasses.replace(robot_spec(base), **data)
    raise ConfigError(f"robot spec {value!r} must be a preset name, RobotSpec or dict")


@dataclass(frozen=True)
class LidarConfig:
    """2D lidar shared by every robot. Rays start at the robot centre, angles relative to heading.

    `rate_hz=None` scans every control step; otherwise the observation holds the last scan and its
    age between scans (the paper's lidar ran at 5 Hz against 25 Hz planning). A ray that hits
    nothing within `range` returns `range` exactly. `dropout` is the probability that a ray
    independently returns no hit (`range`) in a scan, drawn from the env's seeded generator (the
    one of the range noise); at 0 no random numbers are drawn.
    """

    num_rays: int = 64
    range: float = 6.0
    fov: float = 2.0 * math.pi
    rate_hz: float | None = None
    noise_std: float = 0.0
    dropout: float = 0.0

    def __post_init__(self) -> None:
        w = "LidarConfig"
        check(isinstance(self.num_rays, int) and self.num_rays >= 1, w, "num_rays",
               self.num_rays, "an int >= 1")
        check_positive(w, "range", self.range)
        check(isinstance(self.fov, (int, float)) and 0 < self.fov <= 2 * math.pi + 1e-9, w,
               "fov", self.fov, "0 < fov <= 2*pi")
        if self.rate_hz is not None:
            check_positive(w, "rate_hz", self.rate_hz)
        check_non_negative(w, "noise_std", self.noise_std)
        check(isinstance(self.dropout, (int, float)) and not isinstance(self.dropout, bool)
              and 0.0 <= self.dropout < 1.0, w, "dropout", self.dropout, "0 <= dropout < 1")

    @classmethod
    def paper(cls) -> LidarConfig:
        """The paper's setting: scans at 5 Hz while the planner runs at 25 Hz."""
        return cls(rate_hz=5.0)


@dataclass(frozen=True)
class LinkConfig:
    """Peer-state messages: each robot receives (p, v, a, size, timestamp) of its peers.

    Peers beyond `comm_range` are not heard; the `max_peers` nearest heard ones fill the peer rows.
    `rate_hz=None` sends every step. `latency_s` delays delivery, `dropout` drops each message with
    that probability, `noise_std` adds Gaussian noise to position (and a tenth of it to velocity).
    The robots listed in `silent` (by index) stop sending altogether from episode time
    `silent_after` on: their peers forget them at once (as when a robot leaves the episode) and
    hear nothing more; their own observations are unaffected.

    `share_waypoint` (off: the paper's states-only message): each message also carries the
    sender's current waypoint and its priority, the waypoint's stamp plus `PRIORITY_TIE` s
    times the sender's index (lower goes first; distinct for every pair). The observation then
    ends with `priority` (the robot's own) and `peer_waypoints` (one row per peer row: x, y,
    priority), see `mrenv.observation`. The planner decodes it into `PeerStates.waypoints` /
    `priorities` and `EgoObservation.priority`; no stage of `PlannerConfig.best()` uses it yet
    (two ways of giving way by priority were measured and not kept: docs/decisions.md).
    """

    comm_range: float = math.inf
    max_peers: int = 7
    rate_hz: float | None = None
    latency_s: float = 0.0
    dropout: float = 0.0
    noise_std: float = 0.0
    silent: tuple[int, ...] = ()
    silent_after: float = 0.0
    share_waypoint: bool = False

    def __post_init__(self) -> None:
        w = "LinkConfig"
        check(isinstance(self.comm_range, (int, float)) and self.comm_range > 0, w,
               "comm_range", self.comm_range, "a number > 0 (inf allowed)")
        check(isinstance(self.max_peers, int) and self.max_peers >= 1, w, "max_peers",
               self.max_peers, "an int >= 1")
        if self.rate_hz is not None:
            check_positive(w, "rate_hz", self.rate_hz)
        check_non_negative(w, "latency_s", self.latency_s)
        check(isinstance(self.dropout, (int, float)) and 0.0 <= self.dropout < 1.0, w,
               "dropout", self.dropout, "0 <= dropout < 1")
        check_non_negative(w, "noise_std", self.noise_std)
        if isinstance(self.silent, list):
            object.__setattr__(self, "silent", tuple(self.silent))
        check(isinstance(self.silent, tuple) and all(
            isinstance(i, (int, np.integer)) and not isinstance(i, bool) and i >= 0
            for i in self.silent), w, "silent", self.silent,
            "a tuple of robot indices (ints >= 0)")
        object.__setattr__(self, "silent", tuple(int(i) for i in self.silent))
        check(isinstance(self.silent_after, (int, float)) and not isinstance(
            self.silent_after, bool) and math.isfinite(self.silent_after)
            and self.silent_after >= 0, w, "silent_after", self.silent_after,
            "a finite number >= 0 (episode time, s)")
        check(isinstance(self.share_waypoint, bool), w, "share_waypoint", self.share_waypoint,
              "True or False")


@dataclass(frozen=True)
class RewardConfig:
    """Weights of the named reward terms; reward = sum(weight * term). See `mrenv.rewards`."""

    progress: float = 1.0
    arrival: float = 5.0
    collision: float = 10.0
    lateness: float = 0.5
    effort: float = 0.01

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            check(isinstance(v, (int, float)) and math.isfinite(v), "RewardConfig", f.name, v,
                   "a finite number")


@dataclass(frozen=True)
class EnvConfig:
    """Everything about an episode except the scenario's own geometry options.

    `robot` names the preset (or spec) of every robot; `team` lists one per robot for mixed
    teams and then must have `num_robots` entries. `dt` is the control period (25 Hz default);
    physics runs `substeps` times per control step and must run at 100 Hz or faster.

    For MARL libraries: `info_format="flat"` gives per-agent infos of numbers only, with the same
    keys at reset and at every step (`mrenv.env.FLAT_INFO_KEYS`); `inactive_actions="ignore"`
    drops actions for robots that already finished instead of raising `ActionError` (TorchRL,
    RLlib and others send an action for every agent).
    """

    num_robots: int = 4
    max_cycles: int = 1000
    dt: float = 0.04
    substeps: int = 4
    robot: str | RobotSpec = "asctec_firefly"
    team: tuple[str | RobotSpec, ...] = ()
    lidar: LidarConfig = field(default_factory=LidarConfig)
    link: LinkConfig = field(default_factory=LinkConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    num_waypoints_obs: int = 3
    waypoint_tolerance: float = 0.4
    goal_tolerance: float = 0.25
    collision_terminates: bool = False
    info_format: InfoFormat = "nested"
    inactive_actions: InactiveActions = "raise"

    _nested = {"lidar": LidarConfig, "link": LinkConfig, "reward": RewardConfig}

    def __post_init__(self) -> None:
        w = "EnvConfig"
        check(isinstance(self.num_robots, int) and self.num_robots >= 1, w, "num_robots",
               self.num_robots, "an int >= 1")
        check(isinstance(self.max_cycles, int) and self.max_cycles >= 1, w, "max_cycles",
               self.max_cycles, "an int >= 1")
        check_positive(w, "dt", self.dt)
        check(isinstance(self.substeps, int) and self.substeps >= 1, w, "substeps",
               self.substeps, "an int >= 1")
        check(self.dt / self.substeps <= 0.01 + 1e-12, w, "substeps", self.substeps,
               f"enough substeps for physics at >= 100 Hz (dt/substeps <= 0.01; dt={self.dt})")
        robot_spec(self.robot)
        if self.team:
            check(len(self.team) == self.num_robots, w, "team", self.team,
                   f"one robot spec per robot ({self.num_robots} entries) or empty")
            for entry in self.team:
                robot_spec(entry)
        check(isinstance(self.num_waypoints_obs, int) and self.num_waypoints_obs >= 1, w,
               "num_waypoints_obs", self.num_waypoints_obs, "an int >= 1")
        check_positive(w, "waypoint_tolerance", self.waypoint_tolerance)
        check_positive(w, "goal_tolerance", self.goal_tolerance)
        check(isinstance(self.info_format, str) and self.info_format in INFO_FORMATS, w,
              "info_format", self.info_format,
              "'nested' (dicts with strings, the default) or 'flat' (numbers only, fixed keys)")
        check(isinstance(self.inactive_actions, str) and self.inactive_actions in INACTIVE_ACTIONS,
              w, "inactive_actions", self.inactive_actions,
              "'raise' (ActionError for a finished robot, the default) or 'ignore' (drop its "
              "action)")
        for name, cls in self._nested.items():
            check(isinstance(getattr(self, name), cls), w, name, getattr(self, name),
                   f"a {cls.__name__} or a dict of its fields")
        check(all(i < self.num_robots for i in self.link.silent), w, "link.silent",
              self.link.silent, f"robot indices below num_robots ({self.num_robots})")

    def robot_specs(self) -> tuple[RobotSpec, ...]:
        """The spec of each robot, in agent order."""
        if self.team:
            return tuple(robot_spec(e) for e in self.team)
        return (robot_spec(self.robot),) * self.num_robots

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> EnvConfig:
        """Build from a dict; unknown keys raise ConfigError listing the allowed ones."""
        data = dict(data)
        if "team" in data and data["team"] is not None:
            data["team"] = tuple(data["team"])
        return from_dict(cls, data)

    @staticmethod
    def keys() -> list[str]:
        return [f.name for f in fields(EnvConfig)]
