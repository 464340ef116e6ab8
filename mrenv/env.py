"""The multi-robot ParallelEnv: reset / step, agent removal, observations, rewards and infos."""

from __future__ import annotations

import importlib.util
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any, NamedTuple

import gymnasium
import numpy as np
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from mrenv.config import EnvConfig, RobotSpec
from mrenv.errors import ActionError, ConfigError, MrenvError
from mrenv.observation import STATE_ROBOT_FIELDS, ObservationLayout, StateLayout
from mrenv.rewards import TERMS, reward_terms, total_reward
from mrenv.robots import TeamDynamics
from mrenv.scenarios import ScenarioSpec, make_scenario
from mrenv.sensors import PRIORITY_TIE, Lidar, PeerLink, priorities
from mrenv.tasks import TaskTracker
from mrenv.team import TeamState, readonly, readonly_copy
from mrenv.world import World

OUTCOMES = ("running", "arrived", "collided", "timeout")
# `MultiRobotEnv._infos` writes the reward terms' keys out, in this order
assert TERMS == ("progress", "arrival", "collision", "lateness", "effort")
"""Every outcome of a robot; `OUTCOME_CODES` numbers them for `info_format="flat"`."""
OUTCOME_CODES: dict[str, int] = {name: code for code, name in enumerate(OUTCOMES)}
"""The int code of each outcome in flat infos: running 0, arrived 1, collided 2, timeout 3."""
FLAT_INFO_KEYS: tuple[str, ...] = (
    "time", "outcome", "waypoint_index", "contacts_robot", "contacts_static",
    *(f"reward_{term}" for term in TERMS),
)
"""Keys of every per-agent info with `info_format="flat"`, at reset and at every step: `time`
(float, s), `outcome` (int, `OUTCOME_CODES`), `waypoint_index` (int), `contacts_robot` and
`contacts_static` (ints, contacts begun this step) and `reward_<term>` (floats, the reward terms
of `mrenv.rewards.TERMS`; 0.0 at reset)."""

PROBE_EPISODES = 4
"""Scenario builds (with their own generators, seeds 0..3) that the observation and state bounds
are derived from; the env's own generator is not touched."""
POSITION_MARGIN = 1.0
"""Metres added on every side of the scenario's extent for the position bounds."""
NOISE_SIGMAS = 8.0
"""Standard deviations of the link's position noise added to the peer position bounds."""


_PROBE_CACHE: dict[Any, tuple[np.ndarray, np.ndarray, float, float]] = {}

COMPILED = (os.environ.get("MRENV_COMPILED", "1") != "0"
            and importlib.util.find_spec("numba") is not None)
"""Whether new envs run the compiled (numba) step pieces: the lidar kernel (`mrenv.raycast`),
the observation rows with the ideal link's peer rows, the reward terms, the holonomic dynamics,
the waypoint distances and the actions' check and clip (`mrenv.kernels`). The environment
variable `MRENV_COMPILED=0` (or numba missing) selects the numpy code, which gives the same
episodes."""
_OBS_OFFSETS = {"time": 0, "position": 1, "velocity": 3, "acceleration": 5, "heading": 7,
                "omega": 9, "body": 10, "limits": 14, "waypoints": 18}
"""Where `mrenv.kernels.observation_rows` writes each field (the layout's first fields)."""


def _probe_extent(probe: Any, specs: tuple[RobotSpec, ...]
                  ) -> tuple[np.ndarray, np.ndarray, float, float]:
    """(xy low, xy high, earliest stamp or 0, latest stamp or 0) over `PROBE_EPISODES` builds
    of scenario `probe`; cached per scenario type, options and team."""
    try:
        key: Any = (type(probe), probe.options, specs)
        hit = _PROBE_CACHE.get(key)
    except TypeError:  # options that do not hash (a list value): no caching
        key, hit = None, None
    if hit is not None:
        return hit
    lo, hi = np.full(2, np.inf), np.full(2, -np.inf)
    t_lo, t_hi = 0.0, 0.0
    for k in range(PROBE_EPISODES):
        try:
            spec = probe.build(specs, np.random.default_rng(k))
        except MrenvError:
            continue
        b = spec.bounds
        pts = np.vstack((spec.starts, *(w[:, :2] for w in spec.waypoints),
                         [[b[0], b[2]], [b[1], b[3]]]))
        lo, hi = np.minimum(lo, pts.min(axis=0)), np.maximum(hi, pts.max(axis=0))
        stamps = np.concatenate([w[:, 2] for w in spec.waypoints])
        t_lo, t_hi = min(t_lo, float(stamps.min())), max(t_hi, float(stamps.max()))
    if not np.isfinite(lo).all():
        lo, hi = np.full(2, -1000.0), np.full(2, 1000.0)
    out = (lo, hi, t_lo, t_hi)
    if key is not None:
        if len(_PROBE_CACHE) >= 256:
            _PROBE_CACHE.clear()
        _PROBE_CACHE[key] = out
    return out


class _Bounds(NamedTuple):
    """Finite bounds of every observed and state quantity (see `MultiRobotEnv._derive_bounds`)."""

    xy_low: np.ndarray  # (2,) positions of robots and waypoints
    xy_high: np.ndarray
    speed: float  # |vx|, |vy|
    accel: float  # |ax|, |ay|
    omega: float  # |yaw rate|
    time: float  # episode length max_cycles * dt
    time_left: tuple[float, float]  # a waypoint's stamp minus the time


@dataclass(frozen=True)
class RobotState:
    """Ground truth of one robot, for evaluation and drawing (never part of an observation)."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    heading: float
    omega: float
    shape: str
    length: float
    width: float
    radius: float
    model: str
    active: bool


class _Contacts(NamedTuple):
    """Contacts that began during one step, per robot."""

    robot: np.ndarray
    static: np.ndarray


class _Progress(NamedTuple):
    """Waypoint events of one step, per robot."""

    dist_old: np.ndarray  # to the waypoint that was current before the step's update
    reached: np.ndarray  # waypoints reached this step
    reached_goal: np.ndarray  # active and the final waypoint now reached
    late: np.ndarray  # active, unfinished and past the current waypoint's stamp


class _Ends(NamedTuple):
    """Robots whose episode ends this step (a robot is in at most one of the two)."""

    terminated: np.ndarray
    truncated: np.ndarray


class MultiRobotEnv(ParallelEnv):
    """Teams of mobile robots on Pymunk physics with lidar, peer states and timed waypoints.

    Make one with `mrenv.parallel_env(scenario, render_mode=None, **config)`.

    **Agents** `robot_0 ... robot_{N-1}`. A robot that reaches its final waypoint is terminated and
    leaves `env.agents` (its body leaves the physics); with `collision_terminates=True` a robot
    that touches anything is terminated too. Every remaining robot is truncated at `max_cycles`.

    **Action** `Box(-1, 1, (2,), float32)` per robot, scaled by the robot's limits: an
    acceleration (holonomic) or (v, omega) (differential drive). Values outside [-1, 1] are
    clipped; NaN/inf, a wrong shape or an unknown or finished agent raise `ActionError`. An
    active agent missing from the action dict gets the zero action.

    **Observation** a flat `Box(float32)`; `env.layout` (an `ObservationLayout`) names its
    fields: own state, body and limits, the next waypoints with the time left to each, lidar
    ranges and scan age, and the nearest heard peers' time-stamped (p, v, a, size).

    **Reward** `sum(weight * term)` over the named terms in `mrenv.rewards` (progress, arrival,
    collision, lateness, effort); the terms are in `infos[agent]["reward_terms"]`.

    **Infos** per agent: `time`, `outcome` ('running', 'arrived', 'collided', 'timeout'),
    `waypoint_index`, `contacts` (robot / static contacts that began this step) and
    `reward_terms`; with `info_format="flat"` numbers only, under `FLAT_INFO_KEYS`.

    **Bounds** the observation space and `state_space` are finite (`_derive_bounds`) and every
    observation and state lies inside them.

    **State** `state()` is the team's ground truth as one flat float32 vector (`state_layout`,
    `state_space`) for centralised critics: the time, then per robot position, velocity,
    heading, current waypoint and its time left, active flag; finished robots are zero rows.

    **Ground truth** for evaluation and drawing: `team_state()` (a read-only `TeamState`:
    kinematics, sizes, contacts, outcomes and waypoint progress of every robot), also through
    wrappers with `mrenv.base_env(wrapped).team_state()`.

    **Seeding** all randomness (scenario sampling, sensor noise, link dropout) comes from the
    generator seeded by `reset(seed=...)`; the same seed and actions give bit-identical episodes.
    """

    metadata: dict[str, Any] = {
        "render_modes": ["human", "rgb_array"],
        "name": "mrenv_v0",
        "render_fps": 25,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        scenario: str = "intersection",
        render_mode: str | None = None,
        config: EnvConfig | Mapping[str, Any] | None = None,
        scenario_options: Mapping[str, Any] | None = None,
        **kwargs: Any,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(f"render_mode = {render_mode!r}; allowed: None, "
                              f"{self.metadata['render_modes']}")
        env_keys = {f.name for f in fields(EnvConfig)}
        probe = make_scenario(scenario)
        scen_keys = {f.name for f in fields(probe.Options)}
        cfg_dict: dict[str, Any] = {}
        if isinstance(config, EnvConfig):
            cfg_dict = {f.name: getattr(config, f.name) for f in fields(EnvConfig)}
        elif config is not None:
            cfg_dict = dict(config)
        scen_dict = dict(scenario_options or {})
        for key, value in kwargs.items():
            if key in env_keys:
                cfg_dict[key] = value
            elif key in scen_keys:
                scen_dict[key] = value
            else:
                raise ConfigError(
                    f"unknown config key {key!r} for scenario {scenario!r}; allowed: env keys "
                    f"{sorted(env_keys)} and {scenario} keys {sorted(scen_keys)}"
                )
        dt = cfg_dict.get("dt", EnvConfig.__dataclass_fields__["dt"].default)
        cfg_dict = {**probe.env_defaults(dt), **cfg_dict}
        self.config = EnvConfig.from_dict(cfg_dict)
        self.scenario_name = scenario
        self.scenario = make_scenario(scenario, scen_dict)
        self.render_mode = render_mode
        self.metadata = dict(self.metadata, render_fps=max(1, round(1.0 / self.config.dt)))

        cfg = self.config
        self.specs: tuple[RobotSpec, ...] = cfg.robot_specs()
        self.n = cfg.num_robots
        self.possible_agents = [f"robot_{i}" for i in range(self.n)]
        self.agent_index = {a: i for i, a in enumerate(self.possible_agents)}
        self.compiled = COMPILED
        self.lidar = Lidar(cfg.lidar, cfg.dt, compiled=self.compiled)
        self.layout = ObservationLayout(
            num_waypoints=cfg.num_waypoints_obs,
            num_rays=cfg.lidar.num_rays,
            max_peers=cfg.link.max_peers,
            ray_angles=tuple(float(a) for a in self.lidar.angles),
            lidar_range=float(cfg.lidar.range),
            dt=float(cfg.dt),
            share_waypoint=cfg.link.share_waypoint,
        )
        self.dynamics = TeamDynamics(self.specs)
        self._extent = np.array([s.extent for s in self.specs])
        self._is_box = np.array([s.shape == "box" for s in self.specs], dtype=np.float64)
        self._radius = np.array([s.bounding_radius for s in self.specs])
        self._box_mask = self._is_box.astype(bool)
        self._limits = np.column_stack((
            self.dynamics.diff_drive.astype(np.float64), self.dynamics.max_speed,
            self.dynamics.max_accel, self.dynamics.max_omega,
        ))
        self._circle_robot = np.array([s.shape == "circle" for s in self.specs])
        self._flat_info = cfg.info_format == "flat"
        self._ignore_inactive = cfg.inactive_actions == "ignore"
        self._bounds = self._derive_bounds(make_scenario(scenario, scen_dict))
        self._obs_space = self._make_obs_space()
        # clip limits: the float32 bounds as float64, so a clipped value casts to within them
        self._obs_low = self._obs_space.low.astype(np.float64)
        self._obs_high = self._obs_space.high.astype(np.float64)
        self.state_layout = StateLayout(self.n)
        self.state_space = self._make_state_space()
        self._state_low = self.state_space.low.astype(np.float64)
        self._state_high = self.state_space.high.astype(np.float64)
        sl = self.layout.slices
        self._obs_template = np.zeros((self.n, self.layout.size))
        self._obs_template[:, sl["body"]] = np.column_stack((self._extent, self._is_box,
                                                             self._radius))
        self._obs_template[:, sl["limits"]] = self._limits
        if any(sl[k].start != v for k, v in _OBS_OFFSETS.items()):  # pragma: no cover
            raise RuntimeError("ObservationLayout changed: update mrenv.kernels.observation_rows")
        self._reward_weights = np.array([getattr(cfg.reward, t) for t in TERMS])
        self._max_tol = max(cfg.waypoint_tolerance, cfg.goal_tolerance)
        self._kernels: Any = None
        if self.compiled:
            from mrenv import kernels

            self._kernels = kernels
        self._holonomic_kernel = self.compiled and bool(self.dynamics.holonomic.all())
        self._no_dd = (np.zeros((cfg.substeps, 0, 2)), np.zeros((cfg.substeps, 0)))
        self._all_idx = list(range(self.n))
        self._no_reached = np.zeros(self.n, dtype=np.int64)  # shared by every step: never
        self._no_goal = np.zeros(self.n, dtype=bool)  # written to (read-only arrays would
        # make the kernels compile a second time, for read-only types)
        self._no_ends = _Ends(np.zeros(self.n, dtype=bool), np.zeros(self.n, dtype=bool))
        self._no_contacts = _Contacts(np.zeros(self.n, dtype=np.int64),
                                      np.zeros(self.n, dtype=np.int64))
        self._peer_shape = np.zeros((self.n, self.layout.slices["peers"].stop
                                     - self.layout.slices["peers"].start))
        self._act_space = gymnasium.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.agents: list[str] = []
        self.overlays: dict[str, Any] = {}
        self._renderer: Any = None
        self.np_random, _ = seeding.np_random(None)
        self._seed_used: int | None = None

    # --- spaces -------------------------------------------------------------------------------
    def _derive_bounds(self, probe: Any) -> _Bounds:
        """Finite bounds from the scenario's extent, the robots' limits and the episode length.

        - positions (robots, waypoints, peers): the scenario's `bounds` (and every start and
          waypoint) over `PROBE_EPISODES` builds of a fresh copy of the scenario, plus
          `POSITION_MARGIN` on every side; 0 always inside;
        - velocity components: twice the team's largest `max_speed` (inelastic contacts do not
          push a body past the fastest one); acceleration: the largest change of such a velocity
          in one step, `2 * speed / dt`;
        - yaw rate: the largest `max_omega`, and for a diff-drive robot its `max_omega` plus
          `2 * speed / k` (k its radius of gyration: what one contact impulse can add); holonomic
          robots never turn;
        - times (time, lidar and peer ages): `[0, max_cycles * dt]`; a waypoint's time left:
          from `-max_cycles * dt` (below the earliest stamp seen when that is negative) to twice
          the later of the latest stamp seen and the episode length.

        Probe builds that raise `MrenvError` are skipped (a scenario that cannot hold the team
        still raises at `reset`); when none succeeds the extent is +-1000 m.
        """
        cfg = self.config
        lo, hi, t_lo, t_hi = _probe_extent(probe, self.specs)
        horizon = cfg.max_cycles * cfg.dt
        speed = 2.0 * float(self.dynamics.max_speed.max())
        omega = float(self.dynamics.max_omega.max())
        for s in self.specs:
            if s.model == "diff_drive":
                k2 = (s.length**2 + s.width**2) / 12.0 if s.shape == "box" else 0.5 * s.radius**2
                omega = max(omega, s.max_omega + 2.0 * speed / np.sqrt(k2))
        return _Bounds(
            xy_low=np.minimum(lo - POSITION_MARGIN, 0.0),
            xy_high=np.maximum(hi + POSITION_MARGIN, 0.0),
            speed=speed,
            accel=2.0 * speed / cfg.dt,
            omega=float(omega),
            time=horizon,
            time_left=(t_lo - horizon, 2.0 * max(t_hi, horizon)),
        )

    def _make_obs_space(self) -> gymnasium.spaces.Box:
        """Finite bounds per field (`_derive_bounds`); zero padding is inside them too."""
        lay, b = self.layout, self._bounds
        low, high = np.zeros(lay.size), np.zeros(lay.size)

        def put(name: str, lo: Any, hi: Any) -> None:
            shape = lay.shape_of(name)
            low[lay.slices[name]] = np.broadcast_to(lo, shape).ravel()
            high[lay.slices[name]] = np.broadcast_to(hi, shape).ravel()

        ext, rad = self._extent.max(axis=0), float(self._radius.max())
        dyn = self.dynamics
        t, v, a = b.time, b.speed, b.accel
        put("time", 0.0, t)
        put("position", b.xy_low, b.xy_high)
        put("velocity", -v, v)
        put("acceleration", -a, a)
        put("heading", -1.0, 1.0)
        put("omega", -b.omega, b.omega)
        put("body", 0.0, [ext[0], ext[1], 1.0, rad])
        put("limits", 0.0, [1.0, dyn.max_speed.max(), dyn.max_accel.max(), dyn.max_omega.max()])
        tl_lo, tl_hi = b.time_left
        put("waypoints", [b.xy_low[0], b.xy_low[1], tl_lo, 0.0],
            [b.xy_high[0], b.xy_high[1], tl_hi, 1.0])
        put("lidar", 0.0, lay.lidar_range)
        put("lidar_age", 0.0, t)
        noise = NOISE_SIGMAS * self.config.link.noise_std
        pv = v + 0.1 * noise
        put("peers",
            [0.0, b.xy_low[0] - noise, b.xy_low[1] - noise, -pv, -pv, -a, -a, 0.0, 0.0, 0.0, 0.0],
            [1.0, b.xy_high[0] + noise, b.xy_high[1] + noise, pv, pv, a, a, ext[0], ext[1], 1.0,
             t])
        if lay.share_waypoint:  # priorities: stamps (>= 0) plus the index tie-break
            top = tl_hi + PRIORITY_TIE * self.n
            put("priority", 0.0, top)
            put("peer_waypoints", [b.xy_low[0], b.xy_low[1], 0.0],
                [b.xy_high[0], b.xy_high[1], top])
        return gymnasium.spaces.Box(low.astype(np.float32), high.astype(np.float32),
                                    dtype=np.float32)

    def _make_state_space(self) -> gymnasium.spaces.Box:
        """Bounds of `state()`: the observation's bounds of the same quantities."""
        b = self._bounds
        tl_lo, tl_hi = b.time_left
        v = b.speed
        row_lo = [b.xy_low[0], b.xy_low[1], -v, -v, -1.0, -1.0, b.xy_low[0], b.xy_low[1], tl_lo,
                  0.0]
        row_hi = [b.xy_high[0], b.xy_high[1], v, v, 1.0, 1.0, b.xy_high[0], b.xy_high[1], tl_hi,
                  1.0]
        assert len(row_lo) == len(STATE_ROBOT_FIELDS)
        low = np.concatenate(([0.0], np.tile(row_lo, self.n)))
        high = np.concatenate(([b.time], np.tile(row_hi, self.n)))
        return gymnasium.spaces.Box(low.astype(np.float32), high.astype(np.float32),
                                    dtype=np.float32)

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        return self._obs_space

    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        return self._act_space

    # --- reset --------------------------------------------------------------------------------
    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        if seed is not None or self._seed_used is None:
            self.np_random, self._seed_used = seeding.np_random(seed)
        cfg = self.config
        spec = self.scenario.build(self.specs, self.np_random)
        self.scenario_spec: ScenarioSpec = spec
        self.world = World(self.specs, cfg.dt / cfg.substeps)
        for seg in spec.walls:
            self.world.add_wall(seg[:2], seg[2:])
        for c in spec.circles:
            self.world.add_circle(c[:2], c[2])
        for poly in spec.polygons:
            self.world.add_polygon(poly)
        self.world.add_robots(spec.starts, spec.headings)
        self._static_segments = np.vstack((spec.walls, spec.polygon_segments()))
        self._static_circles = np.asarray(spec.circles, dtype=np.float64).reshape(-1, 3)
        self._static_segment_owner = np.full(len(self._static_segments), -1)
        self._static_circle_owner = np.full(len(self._static_circles), -1)
        self._all_circles = bool(self._circle_robot.all())

        n = self.n
        self.time = 0.0
        self.cycle = 0
        # views of one (N, 6) array laid out as `World.read_state`'s, as after every step
        # (the compiled kernels then see one array layout, and compile once)
        state0 = np.zeros((n, 6))
        state0[:, 0] = spec.headings
        state0[:, 1:3] = spec.starts
        self.heading = state0[:, 0]
        self.pos = state0[:, 1:3]
        self.vel = state0[:, 3:5]
        self.omega = state0[:, 5]
        self.acc = np.zeros((n, 2))
        self.active = np.ones(n, dtype=bool)
        self.outcome = ["running"] * n
        self.robot_contacts = np.zeros(n, dtype=np.int64)
        self.static_contacts = np.zeros(n, dtype=np.int64)
        self.contact_log: list[tuple[float, int, int]] = []
        self.tasks = TaskTracker(spec.waypoints, cfg.waypoint_tolerance, cfg.goal_tolerance)
        self.link = PeerLink(cfg.link, n, self._extent, self._is_box)
        self.scan = np.full((n, cfg.lidar.num_rays), cfg.lidar.range)
        self.scan_time = -math.inf
        self.last_actions = np.zeros((n, 2))
        self._target = self.tasks.target()  # current waypoints, until one is reached
        self._running = self.active & ~self.tasks.done  # active and unfinished
        self._waypoint_rows: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._state: np.ndarray | None = None  # the world's state after the last step
        self._term_table: np.ndarray | None = None  # the last step's reward terms (_rewards)
        self._scene: tuple | None = None  # see scene_primitives
        self._prev_dist = self._distance()
        self._set_team()
        self.overlays = {}
        self._sense()
        obs = self._observe(self._stepping)
        infos = {a: self._info(i, None) for i, a in enumerate(self.agents)}
        if self.render_mode == "human":
            self.render()
        return obs, infos

    # --- step ---------------------------------------------------------------------------------
    def _check_actions(self, actions: Mapping[str, Any]) -> np.ndarray:
        if not isinstance(actions, Mapping):
            raise ActionError(
                f"actions must be a dict agent -> action, got {type(actions).__name__}"
            )
        if list(actions) == self._names:  # the usual call: every active agent, in order
            out = self._stack_actions(actions.values())
            if out is not None:
                return out
        if self._ignore_inactive and not self.active.all():  # drop finished robots' actions
            actions = {agent: act for agent, act in actions.items()
                       if agent not in self.agent_index or self.active[self.agent_index[agent]]}
        index = self.agent_index
        idx = [index.get(agent, -1) for agent in actions]
        if idx and min(idx) >= 0 and (len(self.agents) == self.n or self.active[idx].all()):
            try:  # fast path: one conversion and one check for the whole team
                stacked = np.array(list(actions.values()), dtype=np.float64)
            except (TypeError, ValueError):
                stacked = None
            if (stacked is not None and stacked.shape == (len(idx), 2)
                    and np.isfinite(stacked).all()):
                if idx == self._all_idx:  # every robot, in order
                    out = stacked
                else:
                    out = np.zeros((self.n, 2))
                    out[idx] = stacked
                # np.clip's values from two ufuncs (finite input), at half its overhead
                return np.minimum(np.maximum(out, -1.0, out=out), 1.0, out=out)
        out = np.zeros((self.n, 2))
        for agent, act in actions.items():  # slow path: find and name the bad entry
            i = self.agent_index.get(agent)
            if i is None:
                raise ActionError(f"unknown agent {agent!r}; agents are {self.possible_agents}")
            if not self.active[i]:
                raise ActionError(f"agent {agent!r} is no longer active ({self.outcome[i]}); "
                                  f"active agents are {self.agents}")
            try:
                a = np.asarray(act, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise ActionError(f"action for {agent!r} is not numeric: {act!r}") from exc
            if a.shape != (2,):
                raise ActionError(f"action for {agent!r} has shape {a.shape}; expected (2,)")
            if not np.isfinite(a).all():
                raise ActionError(f"action for {agent!r} contains NaN or inf: {a.tolist()}; "
                                  "allowed: finite values (clipped to [-1, 1])")
            out[i] = a
        return np.clip(out, -1.0, 1.0)

    def _stack_actions(self, values: Any) -> np.ndarray | None:
        """The clipped (N, 2) actions from the actions of every active agent, in order; None
        where one is not a finite pair of numbers (the slow path then names it)."""
        try:
            stacked = np.array(list(values), dtype=np.float64)
        except (TypeError, ValueError):
            return None
        if stacked.shape != (len(self._stepping), 2):
            return None
        everyone = self._stepping is self._all_idx
        out = stacked if everyone else np.zeros((self.n, 2))
        if self._kernels is not None:  # the checks, the scatter and the clip in one loop
            return out if self._kernels.clip_actions(stacked, self._stepping_arr, out) else None
        if not np.isfinite(stacked).all():
            return None
        if not everyone:
            out[self._stepping_arr] = stacked
        # np.clip's values from two ufuncs (finite input), at half its overhead
        return np.minimum(np.maximum(out, -1.0, out=out), 1.0, out=out)

    def step(self, actions: Mapping[str, Any]) -> tuple[
        dict[str, np.ndarray], dict[str, float], dict[str, bool], dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """One control step of every active robot; PettingZoo's (obs, rewards, terminations,
        truncations, infos), each keyed by the agents that were active before the step."""
        if not self.agents:
            raise ActionError("step() called on a finished episode; call reset() first")
        acts = self._check_actions(actions)
        self._simulate(acts)
        contacts = self._contacts()
        progress = self._tasks()
        terms, rewards = self._rewards(acts, contacts, progress)
        ends = self._terminations(contacts, progress)
        self._sense()
        out = self._assemble(terms, rewards, ends, contacts)
        self._retire(ends)
        if self.render_mode == "human":
            self.render()
        return out

    # --- step stages (in the order `step` runs them) --------------------------------------------
    def _simulate(self, acts: np.ndarray) -> None:
        """Physics over one control period under the clipped actions; updates the kinematics."""
        cfg = self.config
        v_start = self.vel  # never written to: `read_state` returns a new array
        # the world's state is the one read after the last step (nothing moves the bodies
        # between steps but `_retire`, which drops it)
        state = self._state
        if state is None:
            state = self.world.read_state()
        if self._holonomic_kernel:
            accel = np.empty((self.n, 2))
            self._kernels.holonomic_accel(acts, state[:, 3:5], self.dynamics.max_accel,
                                          self.dynamics.max_speed, cfg.dt, accel)
            dd_vel, dd_omega = self._no_dd
        else:
            cmd = self.dynamics.commands(acts)
            accel, dd_vel, dd_omega = self.dynamics.plan_step(state, cmd, cfg.dt, cfg.substeps)
        self.world.step(accel, dd_vel, dd_omega)
        state = self._state = self.world.read_state()
        self.heading = state[:, 0]
        self.pos = state[:, 1:3]
        self.vel = state[:, 3:5]
        self.omega = state[:, 5]
        self.acc = (self.vel - v_start) / cfg.dt
        self.time = round(self.time + cfg.dt, 12)
        self.cycle += 1
        self.last_actions = acts

    def _contacts(self) -> _Contacts:
        """Contacts that began during the step: logged, counted per robot and returned."""
        popped = self.world.pop_contacts()
        if not popped:
            return self._no_contacts
        new_robot = np.zeros(self.n, dtype=np.int64)
        new_static = np.zeros(self.n, dtype=np.int64)
        for c in popped:
            self.contact_log.append((self.time, c.a, c.b))
            if c.is_static:
                new_static[c.a] += 1
            else:
                new_robot[c.a] += 1
                new_robot[c.b] += 1
        self.robot_contacts += new_robot
        self.static_contacts += new_static
        return _Contacts(new_robot, new_static)

    def _distance(self) -> np.ndarray:
        """`tasks.distance(pos)`, from the cached current waypoints."""
        tgt, pos = self._target, self.pos
        return np.hypot(pos[:, 0] - tgt[:, 0], pos[:, 1] - tgt[:, 1])

    def _tasks(self) -> _Progress:
        """Advance every active robot past the waypoints it reached."""
        tasks = self.tasks
        # only a running robot can reach a waypoint: one parked at its goal is never near
        if self._kernels is not None:
            dist_old = np.empty(self.n)
            near = self._kernels.waypoint_distance(self.pos, self._target, self._running,
                                                   self._max_tol, dist_old)
        else:
            dist_old = self._distance()
            near = bool(((dist_old <= self._max_tol) & self._running).any())
        self._moved_on = False
        if near:  # else no waypoint can be reached: nothing to update
            reached = tasks.update(self.pos, self.time, self.active, dist_old)
            self._moved_on = bool(reached.any())
        else:
            reached = self._no_reached
        if self._moved_on:
            self._target = tasks.target()
            self._waypoint_rows = None
            done = tasks.index >= tasks.count  # tasks.done
            reached_goal = done & self.active
            self._running = self.active & ~done
        else:  # nobody moved on, so nobody finished
            reached_goal = self._no_goal
        late = self._running & (self.time > self._target[:, 2])
        return _Progress(dist_old, reached, reached_goal, late)

    def _rewards(self, acts: np.ndarray, contacts: _Contacts,
                 progress: _Progress) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """Reward terms and their weighted sum per robot (rows of inactive robots are unused)."""
        cfg = self.config
        if self._kernels is not None:
            table = np.empty((len(TERMS) + 1, self.n))
            self._kernels.reward_table(self._prev_dist, progress.dist_old, progress.reached,
                                       progress.reached_goal, contacts.robot + contacts.static,
                                       progress.late, acts, cfg.dt, self._reward_weights, table)
            terms = dict(zip(TERMS, table))
            total = table[len(TERMS)]
            self._term_table = table
        else:
            self._term_table = None
            terms = reward_terms(self._prev_dist, progress.dist_old, progress.reached,
                                 progress.reached_goal, contacts.robot + contacts.static,
                                 progress.late, acts, cfg.dt)
            total = total_reward(terms, cfg.reward)
        # to the waypoint now current: the same as dist_old unless a robot moved on
        self._prev_dist = self._distance() if self._moved_on else progress.dist_old
        return terms, total

    def _terminations(self, contacts: _Contacts, progress: _Progress) -> _Ends:
        """Who ends this step and why; sets their outcome."""
        cfg = self.config
        if not (self._moved_on or cfg.collision_terminates or self.cycle >= cfg.max_cycles):
            return self._no_ends  # nobody arrived, collisions do not end, time is not up
        terminated = progress.reached_goal.copy()
        if self._moved_on:
            for i in np.flatnonzero(progress.reached_goal):
                self.outcome[i] = "arrived"
        if cfg.collision_terminates:
            crashed = (self.active & ~progress.reached_goal
                       & ((contacts.robot + contacts.static) > 0))
            for i in np.flatnonzero(crashed):
                self.outcome[i] = "collided"
            terminated |= crashed
        if self.cycle >= cfg.max_cycles:
            truncated = self.active & ~terminated
            for i in np.flatnonzero(truncated):
                self.outcome[i] = "timeout"
        else:
            truncated = np.zeros(self.n, dtype=bool)
        return _Ends(terminated, truncated)

    def _assemble(self, terms: dict[str, np.ndarray], rewards_arr: np.ndarray, ends: _Ends,
                  contacts: _Contacts) -> tuple[
        dict[str, np.ndarray], dict[str, float], dict[str, bool], dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """The per-agent dicts `step` returns, for the robots that stepped (the team before
        `_retire`)."""
        steps, names = self._stepping, self._names
        obs = self._observe(steps)
        rewards = dict(zip(names, self._stepping_values(rewards_arr)))
        if ends is self._no_ends:
            terms_out = dict.fromkeys(names, False)
            truncs = dict.fromkeys(names, False)
        else:
            terms_out = dict(zip(names, self._stepping_values(ends.terminated)))
            truncs = dict(zip(names, self._stepping_values(ends.truncated)))
        infos = self._infos(names, steps, terms, contacts)
        return obs, rewards, terms_out, truncs, infos

    def _stepping_values(self, values: np.ndarray) -> list:
        """The Python values of the stepping robots' entries of `values` (N,), in order."""
        if self._stepping is self._all_idx:
            return values.tolist()
        return values[self._stepping_arr].tolist()

    def _retire(self, ends: _Ends) -> None:
        """Robots that ended leave `agents` and the physics."""
        if ends is self._no_ends:
            return
        ended = ends.terminated | ends.truncated
        if not ended.any():
            return
        for i in np.flatnonzero(ended):
            self.active[i] = False
            self.world.remove_robot(int(i))
        self._state = None  # removal parks the bodies: read the state afresh
        self._scene = None  # and the lidar no longer sees them
        self._running = self.active & ~self.tasks.done
        self._set_team()

    def _set_team(self) -> None:
        """`agents` and what every step needs of them, kept until the team next changes:
        the active robots' indices (`_all_idx` while all are), as an array and as names."""
        if self.active.all():
            self._stepping = self._all_idx
        else:
            self._stepping = np.flatnonzero(self.active).tolist()
        self._stepping_arr = np.array(self._stepping, dtype=np.int64)
        self.agents = [self.possible_agents[i] for i in self._stepping]
        self._names = list(self.agents)  # `agents` is public: the step's keys are kept apart

    # --- sensing and observations -------------------------------------------------------------
    def scene_primitives(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """What the lidar sees now: (segments (S, 4), their owners (S,), circles (C, 3), their
        owners (C,)); the static scene (owner -1) plus every active robot's footprint (owner:
        the robot's index). Arrays may be shared with the env: do not write to them."""
        scene = self._scene
        if scene is None:  # the parts that change only when a robot leaves
            act = self.active
            ci = np.flatnonzero(self._circle_robot & act)
            n_sc = len(self._static_circles)
            fixed = np.empty((n_sc + len(ci), 3))
            fixed[:n_sc] = self._static_circles
            fixed[n_sc:, 2] = self._radius[ci]
            circ_owner = np.concatenate((self._static_circle_owner, ci))
            bi = np.flatnonzero(~self._circle_robot & act)
            seg_owner = np.concatenate((self._static_segment_owner, np.repeat(bi, 4)))
            scene = self._scene = (ci, n_sc, fixed, circ_owner, bi, seg_owner,
                                   0.5 * self._extent[bi, 0], 0.5 * self._extent[bi, 1])
        ci, n_sc, fixed, circ_owner, bi, seg_owner, half_l, half_w = scene
        circles = fixed.copy()
        circles[n_sc:, 0:2] = self.pos[ci]
        if self._all_circles:
            return self._static_segments, self._static_segment_owner, circles, circ_owner
        c, s = np.cos(self.heading[bi]), np.sin(self.heading[bi])
        corners = np.stack([
            self.pos[bi] + np.column_stack((sx * half_l * c - sy * half_w * s,
                                            sx * half_l * s + sy * half_w * c))
            for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1))
        ], axis=1)  # (B, 4, 2)
        box_segs = np.concatenate((corners, np.roll(corners, -1, axis=1)), axis=2).reshape(-1, 4)
        segs = np.vstack((self._static_segments, box_segs))
        return segs, seg_owner, circles, circ_owner

    def _sense(self) -> None:
        if self.lidar.due(self.time, self.scan_time):
            segs, so, circles, co = self.scene_primitives()
            # the whole team: owners are the robots' indices, as the scan numbers them
            if self._stepping is self._all_idx:
                self.scan[:] = self.lidar.scan(self.pos, self.heading, segs, circles, so, co,
                                               self.np_random)
            else:
                idx = self._stepping_arr  # the active robots (the team changes after sensing)
                if len(idx):
                    self.scan[idx] = self.lidar.scan(self.pos[idx], self.heading[idx], segs,
                                                     circles, so, co, self.np_random,
                                                     self_id=idx)
            self.scan_time = self.time
        # the shared waypoints: the current ones (`_target`), as sent and as the robot's own
        self._shared = priorities(self._target) if self.link.share else None
        self.link.update(self.time, self.pos, self.vel, self.acc, self.active, self.np_random,
                         self._shared)

    def _waypoint_base(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`tasks.upcoming(0.0, K)` (x, y, stamp, valid; zero rows invalid), its valid mask and
        stamps: they change only when a waypoint is reached, so they are cached."""
        cached = self._waypoint_rows
        if cached is None:
            base = self.tasks.upcoming(0.0, self.layout.num_waypoints)  # time left = stamp
            cached = self._waypoint_rows = (base, base[..., 3] > 0.0, base[..., 2].copy())
        return cached

    def _upcoming(self) -> np.ndarray:
        """`tasks.upcoming(time, K)`, from the cached rows: only the time left is computed."""
        base, valid, stamp = self._waypoint_base()
        out = base.copy()
        np.subtract(stamp, self.time, out=out[..., 2], where=valid)  # invalid rows stay 0
        return out

    def _peer_rows(self, compiled: bool) -> tuple[np.ndarray, np.ndarray | None]:
        """The (N, K * 11) peer rows and, with shared waypoints, their (N, K, 3) rows."""
        if self.link.share:
            peers, shared = self.link.rows_and_waypoints(self.time, self.pos)
        else:
            peers, shared = self.link.rows(self.time, self.pos, compiled=compiled), None
        return peers.reshape(self.n, -1), shared

    def _put_shared(self, o: np.ndarray, peer_waypoints: np.ndarray) -> None:
        """Write `priority` and `peer_waypoints` (`LinkConfig.share_waypoint`) into the rows
        `o`, clipped to the observation's bounds."""
        sl, n = self.layout.slices, self.n
        assert self._shared is not None  # set by `_sense` whenever the link shares
        for name, value in (("priority", self._shared[:, 2:3]),
                            ("peer_waypoints", peer_waypoints.reshape(n, -1))):
            s = sl[name]
            o[:, s] = np.clip(value, self._obs_low[s], self._obs_high[s])

    def _observe(self, idx: Any) -> dict[str, np.ndarray]:
        """Observations of the robots `idx` (a list or array of indices), keyed by agent."""
        kern = self._kernels
        n = self.n
        if kern is not None:
            o32 = np.empty((n, self.layout.size), dtype=np.float32)
            link = self.link
            now = link._now if link.ideal and not link.share else None
            shared = None
            if now is not None and now[1] is self.pos and now[2] is self.vel \
                    and now[3] is self.acc:  # the ideal link's rows, inside the same loop
                peers, active, sending, peer_age = self._peer_shape, now[4], now[5], \
                    self.time - now[0]
            else:
                peers, shared = self._peer_rows(compiled=True)
                active = sending = self.active
                peer_age = 0.0
            kern.observation_rows(self._obs_template, self.time, self.pos, self.vel, self.acc,
                                  np.cos(self.heading), np.sin(self.heading), self.omega,
                                  self._waypoint_base()[0].reshape(n, -1), self.scan,
                                  self.time - self.scan_time, peers, peers is self._peer_shape,
                                  active, sending, self._extent, self._is_box, peer_age,
                                  self._obs_low, self._obs_high, o32)
            if shared is not None:
                self._put_shared(o32, shared)
            return self._keyed(idx, o32)
        lay, sl = self.layout, self.layout.slices
        o = self._obs_template.copy()  # body and limits never change
        o[:, sl["time"]] = self.time
        o[:, sl["position"]] = self.pos
        o[:, sl["velocity"]] = self.vel
        o[:, sl["acceleration"]] = self.acc
        h = o[:, sl["heading"]]
        np.cos(self.heading, out=h[:, 0])
        np.sin(self.heading, out=h[:, 1])
        o[:, sl["omega"]] = self.omega[:, None]
        o[:, sl["waypoints"]] = self.tasks.upcoming(self.time, lay.num_waypoints).reshape(n, -1)
        o[:, sl["lidar"]] = self.scan
        o[:, sl["lidar_age"]] = self.time - self.scan_time
        o[:, sl["peers"]], shared = self._peer_rows(compiled=False)
        if shared is not None:
            self._put_shared(o, shared)
        # inside the observation space by construction, up to the link noise's Gaussian tails
        # and a robot pushed through a wall
        np.maximum(o, self._obs_low, out=o)
        np.minimum(o, self._obs_high, out=o)
        return self._keyed(idx, o.astype(np.float32))

    def _keyed(self, idx: Any, rows: np.ndarray) -> dict[str, np.ndarray]:
        """rows[i] of the robots `idx`, keyed by agent."""
        if idx is self._stepping:
            if idx is self._all_idx:
                return dict(zip(self._names, rows))
            return dict(zip(self._names, rows[self._stepping_arr]))
        agents = self.possible_agents
        return {agents[i]: rows[i] for i in idx}

    def _infos(self, names: list[str], steps: list[int], terms: dict[str, np.ndarray],
               contacts: _Contacts) -> dict[str, dict[str, Any]]:
        """`_info` of every agent that stepped, from lists built once for all of them."""
        time = self.time
        outcome = self.outcome
        wp = self.tasks.index.tolist()
        rc = contacts.robot.tolist()
        sc = contacts.static.tolist()
        table = self._term_table
        if table is None or tuple(terms) != TERMS:
            table = np.array([terms[t] for t in TERMS])
        # one row of Python floats per robot: progress, arrival, collision, lateness, effort
        per_robot = table[:len(TERMS)].T.tolist()
        if self._flat_info:
            ftime = float(time)
            codes = OUTCOME_CODES
            return {a: {"time": ftime, "outcome": codes[outcome[i]], "waypoint_index": wp[i],
                        "contacts_robot": rc[i], "contacts_static": sc[i],
                        "reward_progress": r[0], "reward_arrival": r[1],
                        "reward_collision": r[2], "reward_lateness": r[3],
                        "reward_effort": r[4]}
                    for a, i, r in zip(names, steps, [per_robot[i] for i in steps])}
        return {a: {"time": time, "outcome": outcome[i], "waypoint_index": wp[i],
                    "contacts": {"robot": rc[i], "static": sc[i]},
                    "reward_terms": {"progress": r[0], "arrival": r[1], "collision": r[2],
                                     "lateness": r[3], "effort": r[4]}}
                for a, i, r in zip(names, steps, [per_robot[i] for i in steps])}

    def _info(self, i: int, terms: dict[str, list[float]] | None, robot_c: int = 0,
              static_c: int = 0) -> dict[str, Any]:
        if self._flat_info:
            info: dict[str, Any] = {
                "time": float(self.time),
                "outcome": OUTCOME_CODES[self.outcome[i]],
                "waypoint_index": int(self.tasks.index[i]),
                "contacts_robot": int(robot_c),
                "contacts_static": int(static_c),
            }
            for term in TERMS:
                info[f"reward_{term}"] = 0.0 if terms is None else float(terms[term][i])
            return info
        return {
            "time": self.time,
            "outcome": self.outcome[i],
            "waypoint_index": int(self.tasks.index[i]),
            "contacts": {"robot": int(robot_c), "static": int(static_c)},
            "reward_terms": {} if terms is None else {k: v[i] for k, v in terms.items()},
        }

    # --- evaluation and drawing ---------------------------------------------------------------
    def robot_states(self) -> dict[str, RobotState]:
        """Ground truth of every robot (active or not), for evaluation and drawing."""
        out = {}
        for i, agent in enumerate(self.possible_agents):
            s = self.specs[i]
            out[agent] = RobotState(
                position=self.pos[i].copy(), velocity=self.vel[i].copy(),
                acceleration=self.acc[i].copy(), heading=float(self.heading[i]),
                omega=float(self.omega[i]), shape=s.shape, length=float(self._extent[i, 0]),
                width=float(self._extent[i, 1]), radius=float(self._radius[i]), model=s.model,
                active=bool(self.active[i]),
            )
        return out

    def team_state(self) -> TeamState:
        """Read-only ground truth of the whole team now (see `mrenv.team.TeamState`)."""
        if not hasattr(self, "tasks"):
            raise MrenvError("team_state() called before reset(); call reset() first")
        tk = self.tasks
        return TeamState(
            time=self.time,
            cycle=self.cycle,
            possible_agents=tuple(self.possible_agents),
            positions=readonly_copy(self.pos),
            velocities=readonly_copy(self.vel),
            accelerations=readonly_copy(self.acc),
            headings=readonly_copy(self.heading),
            omegas=readonly_copy(self.omega),
            # constants of the env or of the episode: read-only views, no copy
            radius=readonly(self._radius.view()),
            extent=readonly(self._extent.view()),
            is_box=readonly(self._box_mask.view()),
            active=readonly_copy(self.active),
            outcomes=tuple(self.outcome),
            robot_contacts=readonly_copy(self.robot_contacts),
            static_contacts=readonly_copy(self.static_contacts),
            waypoints=readonly(tk.points.view()),
            waypoint_count=readonly(tk.count.view()),
            waypoint_index=readonly_copy(tk.index),
            arrival=readonly_copy(tk.arrival),
            lateness=readonly(tk.arrival - tk.points[..., 2]),
        )

    def state(self) -> np.ndarray:
        """Ground truth of the team as one flat float32 vector inside `state_space` (for
        centralised critics; `state_layout.unpack` names it): the time, then per robot
        `STATE_ROBOT_FIELDS` (position, velocity, cos / sin heading, current waypoint x, y and
        the time left to its stamp, active 1.0); a finished robot's row is zeros."""
        if not hasattr(self, "tasks"):
            raise MrenvError("state() called before reset(); call reset() first")
        rows = np.zeros((self.n, len(STATE_ROBOT_FIELDS)))
        rows[:, 0:2] = self.pos
        rows[:, 2:4] = self.vel
        rows[:, 4] = np.cos(self.heading)
        rows[:, 5] = np.sin(self.heading)
        target = self.tasks.target()
        rows[:, 6:8] = target[:, 0:2]
        rows[:, 8] = target[:, 2] - self.time
        rows[:, 9] = 1.0
        rows[~self.active] = 0.0
        out = np.concatenate(([self.time], rows.ravel()))
        np.clip(out, self._state_low, self._state_high, out=out)
        return out.astype(np.float32)

    def waypoints(self, agent: str) -> np.ndarray:
        """The full (W, 3) waypoints x, y, t of an agent (the observation shows the next few)."""
        i = self.agent_index[agent]
        return self.tasks.points[i, : self.tasks.count[i]].copy()

    def set_overlays(self, overlays: Mapping[str, Any]) -> None:
        """Drawings a policy hands in for the next render (see `mrenv.render.Overlay`)."""
        self.overlays = dict(overlays)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; pass render_mode=...")
            return None
        if self._renderer is None:
            from mrenv.render import Renderer

            self._renderer = Renderer(mode=self.render_mode, fps=self.metadata["render_fps"])
        from mrenv.render import snapshot

        return self._renderer.draw(snapshot(self), self.overlays)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_renderer"] = None
        state["_kernels"] = None  # a module: imported again on unpickling
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        if self.__dict__.get("compiled"):
            from mrenv import kernels

            self._kernels = kernels
