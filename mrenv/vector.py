"""K worlds of one scenario stepped together with arrays: `mrenv.vector_env(scenario, num_envs=K)`.

    import mrenv
    venv = mrenv.vector_env("intersection", num_envs=16, num_robots=8)
    obs, infos = venv.reset(seed=0)                      # obs (K, N, D) float32
    obs, rew, term, trunc, infos = venv.step(actions)    # actions (K, N, 2)

Every world is a `MultiRobotEnv` (`venv.envs[k]`), reset by its own `reset` (so scenario
sampling and every random draw are the env's own), but stepped by array-level stages over all K
worlds at once: one dynamics call, one batched lidar call (`mrenv.raycast.cast_rays_batch`), one
pass over tasks, rewards, terminations and observations. Only pymunk's step, its state read and
its contact list run once per world. The per-world envs stay consistent: their kinematics, scan,
contacts and task progress are views into the stacked arrays, so `venv.envs[k].team_state()` is
world k's ground truth at any time. Episodes are **bit-identical** to those of K separate
`parallel_env`s with the seeds below, stepped with the same actions and reset when their last
robot finishes (tests/mrenv/test_vector_env.py).

**Robots** world k, robot i is row `[k, i]` of every array; `venv.active` (K, N) bool says who
is still running. A robot that arrives (or collides with `collision_terminates=True`) is
terminated and leaves its world, every remaining robot is truncated at `max_cycles`, as in
`MultiRobotEnv`.

**Actions** (K, N, 2), any real dtype, clipped to [-1, 1]. Rows of inactive robots are ignored
whatever they hold (NaN included); a NaN or inf in an active robot's row, a wrong shape or a
non-numeric array raise `ActionError` naming the world and robot.

**Step returns** `obs` (K, N, D) float32, `rewards` (K, N) float64, `terminated` and `truncated`
(K, N) bool, `infos` (a dict of arrays). For the robots that were active when `step` was called
these are exactly what `MultiRobotEnv.step` returns for them; `terminated` / `truncated` is True
on the one step on which a robot ends. Robots that had finished before the step get zeros: obs 0,
reward 0, False, False.

**Automatic reset (same step)** when the last robot of world k ends, world k is reset within the
same `step` call: `obs[k]` is the first observation of its new episode and `active[k]` is all
True again, while the observation the step produced goes to `infos["final_obs"][k]` (K, N, D),
with `infos["_final_obs"]` (K,) True for the worlds reset. Both keys are present only on steps on
which some world reset; a `final_obs` row is the robot's last real observation where it ended on
this step and zeros where it had finished earlier (its last observation was then returned on the
step it ended). `rewards`, `terminated`, `truncated` and every other info describe the step
taken, before any reset. With `vector_env(..., autoreset=False)` a finished world stays
finished instead (its rows zeros and False, its physics not stepped) until
`reset(mask=...)` resets the worlds where the (K,) mask is True (continuing their generators
unless seeds are given); the TorchRL batched env (`mrenv.integrations.torchrl_vector`) runs so.

**Infos** arrays: `time` (K,) s and `cycle` (K,) of each world after the step; per robot (K, N)
`outcome` (`mrenv.OUTCOME_CODES`), `waypoint_index`, `contacts_robot` and `contacts_static`
(contacts begun this step) and `reward_<term>` for every term of `mrenv.rewards.TERMS` (0 for
robots that did not step). `reset` returns the same keys (time 0, zero contacts and terms).
`agent_info(infos, k, i)` turns them into the per-agent dict `MultiRobotEnv` would return;
`reset_infos` holds the infos of the start of every world's current episode (those `reset`
returned, rows replaced when a world resets automatically).

**Seeding** `reset(seed=s)` resets world k with seed `s + k`; `reset(seed=[s_0, ..., s_{K-1}])`
gives each world its own (None entries allowed); `reset()` without a seed continues every
world's generator (a world never seeded before draws fresh entropy). An automatic reset
continues that world's generator: world k then goes through exactly the episodes of
`parallel_env(...)` reset once with `s + k` and then with `reset()` each time its agents run out.

**Workers** `vector_env(..., workers=W)` spreads the worlds over W processes (contiguous blocks,
world k keeps seed `s + k`); the results are the same arrays, bit-identical to `workers=1`.
"""

from __future__ import annotations

import math
import multiprocessing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NoReturn

import gymnasium
import numpy as np

from mrenv.config import EnvConfig
from mrenv.env import OUTCOME_CODES, OUTCOMES, MultiRobotEnv
from mrenv.errors import ActionError, ConfigError, MrenvError
from mrenv.rewards import TERMS, reward_terms, total_reward
from mrenv.robots import TeamDynamics
from mrenv.sensors import PEER_FIELDS, PeerLink
from mrenv.tasks import TaskTracker

START_METHODS: tuple[str, ...] = tuple(multiprocessing.get_all_start_methods())
"""Process start methods `VectorConfig.start_method` accepts on this platform."""

_TERM_KEYS = tuple(f"reward_{term}" for term in TERMS)  # the infos key of each reward term

STEP_INFO_KEYS: tuple[str, ...] = (
    "time", "cycle", "outcome", "waypoint_index", "contacts_robot", "contacts_static",
    *_TERM_KEYS,
)
"""Keys of the infos dict of `reset` and of every `step` (plus `final_obs` / `_final_obs` on
steps that reset a world)."""


@dataclass(frozen=True)
class VectorConfig:
    """How many worlds and how they are run (the worlds' own settings are `EnvConfig`'s).

    `num_envs` K >= 1 worlds; `workers` W processes (1: all in this process, the default;
    2 <= W <= K: contiguous blocks of worlds in W subprocesses); `start_method` of those
    processes (None: the platform's default; one of `START_METHODS`); `autoreset` (default
    True) resets a world within the step on which its last robot ends, else the world stays
    finished (its rows zeros) until `reset(mask=...)` resets it.
    """

    num_envs: int
    workers: int = 1
    start_method: str | None = None
    autoreset: bool = True

    def __post_init__(self) -> None:
        k = self.num_envs
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
            raise ConfigError(f"num_envs = {k!r} is invalid; allowed: an int >= 1")
        w = self.workers
        if isinstance(w, bool) or not isinstance(w, (int, np.integer)) or not 1 <= w <= k:
            raise ConfigError(f"workers = {w!r} is invalid; allowed: an int from 1 to "
                              f"num_envs ({k})")
        if self.start_method is not None and self.start_method not in START_METHODS:
            raise ConfigError(f"start_method = {self.start_method!r} is invalid; allowed: None "
                              f"or one of {list(START_METHODS)}")
        if not isinstance(self.autoreset, (bool, np.bool_)):
            raise ConfigError(f"autoreset = {self.autoreset!r} is invalid; allowed: True or False")
        object.__setattr__(self, "num_envs", int(k))
        object.__setattr__(self, "workers", int(w))
        object.__setattr__(self, "autoreset", bool(self.autoreset))


def vector_env(scenario: str = "intersection", num_envs: int = 1, *, workers: int = 1,
               start_method: str | None = None, autoreset: bool = True,
               **config: Any) -> VectorEnv:
    """K = `num_envs` worlds of `scenario` stepped together (see the module docstring).

    `config` holds `EnvConfig` fields and scenario options, as for `mrenv.parallel_env`;
    `workers` > 1 spreads the worlds over that many processes (`ProcessVectorEnv`);
    `autoreset=False` leaves finished worlds to `reset(mask=...)` (`VectorConfig`).
    """
    cfg = VectorConfig(num_envs, workers, start_method, autoreset)
    if cfg.workers == 1:
        return MultiRobotVectorEnv(scenario, cfg.num_envs, autoreset=cfg.autoreset, **config)
    return ProcessVectorEnv(scenario, cfg, **config)


def _world_seeds(seed: int | Sequence[int | None] | None, k: int) -> list[int | None]:
    """Seed of each world: `seed + k`, a sequence given per world, or None for all."""
    if seed is None:
        return [None] * k
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
        return [int(seed) + j for j in range(k)]
    if isinstance(seed, Sequence) and not isinstance(seed, str):
        if len(seed) != k:
            raise ConfigError(f"reset(seed=...) got {len(seed)} seeds for {k} worlds; allowed: "
                              "an int (world k uses seed + k), one seed per world, or None")
        return [None if s is None else int(s) for s in seed]
    raise ConfigError(f"seed = {seed!r} is invalid; allowed: an int, a sequence of one int (or "
                      "None) per world, or None")


class VectorEnv:
    """What every vector env of mrenv offers: spaces, sizes, `reset`, `step`, `active`.

    Spaces: `single_observation_space` / `single_action_space` of one robot (those of
    `MultiRobotEnv`), `observation_space` (K, N, D) and `action_space` (K, N, 2) of the batch.
    """

    num_envs: int
    num_robots: int
    possible_agents: list[str]
    scenario_name: str
    config: EnvConfig
    layout: Any
    single_observation_space: gymnasium.spaces.Box
    single_action_space: gymnasium.spaces.Box
    observation_space: gymnasium.spaces.Box
    action_space: gymnasium.spaces.Box

    def _init_spaces(self, probe: MultiRobotEnv, num_envs: int) -> None:
        self.num_envs = num_envs
        self.num_robots = probe.n
        self.possible_agents = list(probe.possible_agents)
        self.scenario_name = probe.scenario_name
        self.config = probe.config
        self.layout = probe.layout
        agent = probe.possible_agents[0]
        obs1, act1 = probe.observation_space(agent), probe.action_space(agent)
        self.single_observation_space = obs1
        self.single_action_space = act1
        shape = (num_envs, probe.n)
        self.observation_space = gymnasium.spaces.Box(
            np.broadcast_to(obs1.low, (*shape, *obs1.shape)),
            np.broadcast_to(obs1.high, (*shape, *obs1.shape)), dtype=np.float32)
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, shape=(*shape, 2), dtype=np.float32)
        self._flat_info = probe.config.info_format == "flat"

    def agent_info(self, infos: Mapping[str, Any], k: int, i: int) -> dict[str, Any]:
        """Robot i of world k's entry of `infos` as the per-agent dict `MultiRobotEnv` returns
        (nested or flat, following `config.info_format`)."""
        terms = {term: float(infos[f"reward_{term}"][k, i]) for term in TERMS}
        code = int(infos["outcome"][k, i])
        robot_c, static_c = int(infos["contacts_robot"][k, i]), int(infos["contacts_static"][k, i])
        t = float(infos["time"][k])
        if self._flat_info:
            out: dict[str, Any] = {"time": t, "outcome": code,
                                   "waypoint_index": int(infos["waypoint_index"][k, i]),
                                   "contacts_robot": robot_c, "contacts_static": static_c}
            out.update({f"reward_{term}": v for term, v in terms.items()})
            return out
        return {"time": t, "outcome": OUTCOMES[code],
                "waypoint_index": int(infos["waypoint_index"][k, i]),
                "contacts": {"robot": robot_c, "static": static_c},
                "reward_terms": terms if int(infos["cycle"][k]) > 0 else {}}

    def __enter__(self) -> VectorEnv:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:  # pragma: no cover - overridden
        pass


def _action_array(actions: Any, shape: tuple[int, int, int]) -> np.ndarray:
    """`actions` as a float64 array of `shape` (num_envs, num_robots, 2), else ActionError."""
    try:
        a = np.asarray(actions, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ActionError(f"actions are not numeric: {type(actions).__name__}") from exc
    if a.shape != shape:
        raise ActionError(f"actions have shape {a.shape}; expected (num_envs, num_robots, 2)"
                          f" = {shape}")
    return a


class MultiRobotVectorEnv(VectorEnv):
    """K worlds of one scenario in this process, stepped with arrays (the module docstring).

    Make one with `mrenv.vector_env(scenario, num_envs=K, **config)`, or from K envs built
    alike with `MultiRobotVectorEnv.from_envs(envs)`.
    """

    def __init__(self, scenario: str = "intersection", num_envs: int = 1,
                 envs: Sequence[MultiRobotEnv] | None = None, *, autoreset: bool = True,
                 **config: Any) -> None:
        vcfg = VectorConfig(num_envs if envs is None else max(1, len(envs)),
                            autoreset=autoreset)
        if envs is None:
            envs = [MultiRobotEnv(scenario=scenario, **config) for _ in range(vcfg.num_envs)]
        self._setup(list(envs), vcfg.autoreset)

    @classmethod
    def from_envs(cls, envs: Sequence[MultiRobotEnv],
                  autoreset: bool = True) -> MultiRobotVectorEnv:
        """A vector env over `envs` (distinct `MultiRobotEnv`s of one scenario and config, not
        wrapped); they are reset by `reset` and then owned by the vector env."""
        self = cls.__new__(cls)
        self._setup(list(envs), VectorConfig(max(1, len(envs)), autoreset=autoreset).autoreset)
        return self

    def _setup(self, envs: list[MultiRobotEnv], autoreset: bool) -> None:
        if not envs:
            raise ConfigError("num_envs = 0 is invalid; allowed: an int >= 1")
        for e in envs:
            if not isinstance(e, MultiRobotEnv):
                raise ConfigError(f"a vector env steps MultiRobotEnv worlds, got "
                                  f"{type(e).__name__} (unwrap it with mrenv.base_env)")
        if len({id(e) for e in envs}) != len(envs):
            raise ConfigError("the worlds of a vector env must be distinct env objects")
        e0 = envs[0]
        for e in envs[1:]:
            if (e.scenario_name != e0.scenario_name or e.config != e0.config
                    or e.scenario.options != e0.scenario.options):
                raise ConfigError("every world of a vector env needs the same scenario, scenario "
                                  "options and config")
        if e0.config.link.share_waypoint:
            raise ConfigError("link.share_waypoint = True is not supported by the vector env "
                              "(its compiled observation has the states-only peer rows); "
                              "allowed: False, or mrenv.parallel_env for shared waypoints")
        self.envs = envs
        self.autoreset = autoreset
        # the compiled kernels, bound once: an import statement in the step costs a microsecond
        from mrenv import _vector_kernels
        from mrenv.raycast import cast_rays_batch, cast_rays_into

        self._vk = _vector_kernels
        self._cast_rays_batch = cast_rays_batch
        self._cast_rays_into = cast_rays_into
        k, n = len(envs), e0.n
        self._init_spaces(e0, k)
        cfg = e0.config
        self._dt = float(cfg.dt)
        self._substeps = int(cfg.substeps)
        self._max_cycles = int(cfg.max_cycles)
        self._collision_terminates = bool(cfg.collision_terminates)
        self._dyn = TeamDynamics(e0.specs * k)
        self._nd = int(e0.dynamics.diff_drive.sum())  # diff-drive robots per world
        r = cfg.lidar.num_rays
        self._pos = np.zeros((k, n, 2))
        self._vel = np.zeros((k, n, 2))
        self._acc = np.zeros((k, n, 2))
        self._heading = np.zeros((k, n))
        self._omega = np.zeros((k, n))
        self._active = np.zeros((k, n), dtype=bool)
        self._scan = np.zeros((k, n, r))
        self._robot_contacts = np.zeros((k, n), dtype=np.int64)
        self._static_contacts = np.zeros((k, n), dtype=np.int64)
        self._last_actions = np.zeros((k, n, 2))
        self._prev_dist = np.zeros((k, n))
        self._outcome = np.zeros((k, n), dtype=np.int64)
        self._state = np.zeros((k, n, 6))  # the last read of each world's bodies
        self._time = np.zeros(k)
        self._cycle = np.zeros(k, dtype=np.int64)
        self._scan_time = np.full(k, -math.inf)
        self._tasks = TaskTracker([np.zeros((1, 3))] * (k * n), cfg.waypoint_tolerance,
                                  cfg.goal_tolerance)
        self._task_w = np.full(k, -1, dtype=np.int64)  # route length of each adopted world
        self._target = np.zeros((k * n, 3))  # tasks.target(), refreshed when a robot moves on
        self._no_reached = np.zeros(k * n, dtype=np.int64)
        self._max_tol = max(cfg.waypoint_tolerance, cfg.goal_tolerance)
        # the env's compiled elementwise kernels (mrenv.kernels), None with MRENV_COMPILED=0
        self._kernels = getattr(e0, "_kernels", None)
        self._holonomic_kernel = self._kernels is not None and bool(e0.dynamics.holonomic.all())
        self._reward_weights = np.array([getattr(cfg.reward, t) for t in TERMS])
        self._no_dd = (np.zeros((self._substeps, 0, 2)), np.zeros((self._substeps, 0)))
        self._accel = np.zeros((k * n, 2))  # holonomic_accel's output, world w's rows below
        self._accel_of = list(self._accel.reshape(k, n, 2))
        self._state_of = list(self._state)  # world w's (N, 6) rows, read into in place
        self._all_worlds = np.ones(k, dtype=bool)
        self._all_true = [True] * k
        self._no_age = np.zeros(k)  # the lidar's age in every world when it scans every step
        self._no_dd_of = [self._no_dd] * k
        self._trig_fresh = False  # whether _dirs, _cos_h, _sin_h follow the current headings
        # time -> the time a step later, round(time + dt, 12) as MultiRobotEnv rounds it: the
        # worlds go through the same few times, and round(x, 12) costs half a microsecond
        self._next_time: dict[float, float] = {}
        self._ready = False
        # lidar scene: static primitives padded with NaN rows (never hit), then the robots'
        self._lidar_range = float(cfg.lidar.range)
        self._angles = e0.lidar.angles
        self._period = e0.lidar.period
        self._circle_robot = e0._circle_robot
        self._box_robot = ~e0._circle_robot
        self._n_circ_robots = int(self._circle_robot.sum())
        self._n_box_robots = n - self._n_circ_robots
        self._half_l = 0.5 * e0._extent[self._box_robot, 0]
        self._half_w = 0.5 * e0._extent[self._box_robot, 1]
        self._robot_radius = e0._radius[self._circle_robot]
        self._static_s = -1  # padded static rows per world (allocated at the first adoption)
        self._static_c = -1
        probe_link = PeerLink(cfg.link, n, e0._extent, e0._is_box)
        self._ideal_link = probe_link.ideal
        self._silent = probe_link.silent
        self._link_cfg = cfg.link
        self._footprint = np.zeros((k, n, 3))  # length, width, is_box of every robot
        self._footprint[..., 0:2] = e0._extent
        self._footprint[..., 2] = e0._is_box
        self._noise = float(cfg.lidar.noise_std)
        self._dropout = float(cfg.lidar.dropout)
        self._obs_template = e0._obs_template
        self._obs_low = e0._obs_low
        self._obs_high = e0._obs_high
        sl = e0.layout.slices
        self._offs = np.array([sl[f].start for f in (
            "time", "position", "velocity", "acceleration", "heading", "omega", "waypoints",
            "lidar", "lidar_age", "peers")], dtype=np.int64)
        self._no_peers = np.zeros((0, n, cfg.link.max_peers * len(PEER_FIELDS)))
        self._num_wp = e0.layout.num_waypoints
        self._world_of = np.repeat(np.arange(k, dtype=np.int64), n)
        self._robot_of = np.tile(np.arange(n, dtype=np.int64), k)
        self._all_robots = np.arange(k * n, dtype=np.int64)
        self._dirs = np.zeros((k * n, 2, r))  # ray directions of every robot, by heading
        self._dirs_heading = np.full(k * n, np.nan)
        self._cos_h = np.zeros(k * n)
        self._sin_h = np.zeros(k * n)
        # (K*N, ...) and (K, N) views of the stacked arrays, made once: a reshape costs a call
        self._pos_flat = self._pos.reshape(k * n, 2)
        self._state_vel = self._state.reshape(k * n, 6)[:, 3:5]
        self._prev_flat = self._prev_dist.reshape(k * n)
        self._scan_flat = self._scan.reshape(k * n, r)
        self._heading_flat = self._heading.reshape(k * n)
        self._cos_kn = self._cos_h.reshape(k, n)
        self._sin_kn = self._sin_h.reshape(k, n)
        self._wp_index = self._tasks.index.reshape(k, n)
        self._all_circles = bool(self._circle_robot.all())
        self._circles_active: np.ndarray | None = None  # the mask the robot radii were set for
        self._circles_all = False  # whether that mask was all True

    # --- state of the worlds ------------------------------------------------------------------
    @property
    def active(self) -> np.ndarray:
        """(K, N) bool: the robots still running (a copy)."""
        return self._active.copy()

    def team_state(self, k: int) -> Any:
        """World k's `TeamState` (its ground truth now)."""
        return self.envs[k].team_state()

    def _grow_tasks(self, w: int) -> None:
        """Room for routes of `w` waypoints (padding repeats each goal); every adopted world's
        task arrays are re-pointed at the new ones."""
        tk = self._tasks
        old = tk.points.shape[1]
        if w <= old:
            return
        tk.points = np.concatenate((tk.points, np.repeat(tk.points[:, -1:], w - old, axis=1)),
                                   axis=1)
        tk.arrival = np.concatenate((tk.arrival, np.full((len(tk.points), w - old), np.nan)),
                                    axis=1)
        for k in np.flatnonzero(self._task_w >= 0):
            self._point_tasks(int(k))

    def _point_tasks(self, k: int) -> None:
        """World k's `TaskTracker` arrays as views of the stacked ones."""
        t, tk, n, w = self.envs[k].tasks, self._tasks, self.num_robots, int(self._task_w[k])
        rows = slice(k * n, (k + 1) * n)
        t.index = tk.index[rows]
        t.arrival = tk.arrival[rows, :w]
        t.points = tk.points[rows, :w]
        t.count = tk.count[rows]

    def _grow_scene(self, s: int, c: int) -> None:
        """Room for `s` static segments and `c` static circles per world."""
        k = self.num_envs
        if s <= self._static_s and c <= self._static_c:
            return
        s, c = max(s, self._static_s), max(c, self._static_c)
        nb, nc = 4 * self._n_box_robots, self._n_circ_robots
        segs = np.full((k, s + nb, 4), np.nan)
        circ = np.full((k, c + nc, 3), np.nan)
        if self._static_s >= 0:
            segs[:, : self._static_s] = self._segs[:, : self._static_s]
            circ[:, : self._static_c] = self._circ[:, : self._static_c]
        seg_owner = np.full(s + nb, -1, dtype=np.int64)
        seg_owner[s:] = np.repeat(np.flatnonzero(self._box_robot), 4)
        circ_owner = np.full(c + nc, -1, dtype=np.int64)
        circ_owner[c:] = np.flatnonzero(self._circle_robot)
        self._segs, self._circ = segs, circ
        self._circles_active = None  # robot radii to be written again
        self._seg_owner = np.tile(seg_owner, k)
        self._circ_owner = np.tile(circ_owner, k)
        self._seg_off = np.arange(k + 1, dtype=np.int64) * (s + nb)
        self._segs_flat = segs.reshape(-1, 4)
        self._circ_flat = circ.reshape(-1, 3)
        self._circ_off = np.arange(k + 1, dtype=np.int64) * (c + nc)
        self._static_s, self._static_c = s, c

    def _adopt(self, k: int) -> None:
        """After `envs[k].reset()`: copy world k's episode state into the stacked arrays and make
        the env's own attributes views of them."""
        env, n = self.envs[k], self.num_robots
        rows = slice(k * n, (k + 1) * n)
        for name, arr in (("pos", self._pos), ("vel", self._vel), ("acc", self._acc),
                          ("heading", self._heading), ("omega", self._omega),
                          ("active", self._active), ("scan", self._scan),
                          ("robot_contacts", self._robot_contacts),
                          ("static_contacts", self._static_contacts),
                          ("last_actions", self._last_actions), ("_prev_dist", self._prev_dist)):
            arr[k] = getattr(env, name)
            setattr(env, name, arr[k])
        self._outcome[k] = [OUTCOME_CODES[o] for o in env.outcome]
        self._time[k] = env.time
        self._cycle[k] = env.cycle
        self._scan_time[k] = env.scan_time
        self._state[k] = env.world.read_state()
        self._trig_fresh = False  # world k's headings are new
        t = env.tasks
        w = t.points.shape[1]
        self._grow_tasks(w)
        tk = self._tasks
        tk.points[rows, :w] = t.points
        tk.points[rows, w:] = t.points[:, -1:]
        tk.count[rows] = t.count
        tk.index[rows] = t.index
        tk.arrival[rows] = np.nan
        tk.arrival[rows, :w] = t.arrival
        self._task_w[k] = w
        self._point_tasks(k)
        self._target[rows] = tk.points[np.arange(rows.start, rows.stop),
                                       np.minimum(tk.index[rows], tk.count[rows] - 1)]
        # the lidar's static scene of this episode
        segs, circles = env._static_segments, env._static_circles
        self._grow_scene(len(segs), len(circles))
        self._segs[k, : self._static_s] = np.nan
        self._segs[k, : len(segs)] = segs
        self._circ[k, : self._static_c] = np.nan
        self._circ[k, : len(circles)] = circles

    # --- reset ----------------------------------------------------------------------------------
    def reset(self, seed: int | Sequence[int | None] | None = None,
              options: dict | None = None,
              mask: Sequence[bool] | np.ndarray | None = None,
              ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Reset every world (world k with `seed + k`, see the module docstring), or with
        `mask` (K,) bool only the worlds where it is True (seeds as before, for those worlds);
        returns obs (K, N, D) float32 and the infos arrays (`reset_infos`). With a mask, the
        other worlds' rows are their last observations and the infos of their last reset."""
        k_all = self.num_envs
        seeds = _world_seeds(seed, k_all)
        if mask is None:
            which = np.ones(k_all, dtype=bool)
        else:
            which = np.asarray(mask, dtype=bool).reshape(-1)
            if which.shape != (k_all,):
                raise ConfigError(f"reset(mask=...) has shape {np.shape(mask)}; expected "
                                  f"({k_all},): one bool per world")
            if not self._ready and not which.all():
                raise MrenvError("the first reset() must reset every world (mask=None)")
        obs = (np.zeros(self.observation_space.shape, dtype=np.float32) if not self._ready
               else self._last_obs.copy())
        for k in np.flatnonzero(which):
            obs[k] = self._reset_world(int(k), seeds[k], options)
        n = self.num_robots
        if not self._ready:
            self.reset_infos = {
                "time": np.zeros(k_all), "cycle": np.zeros(k_all, dtype=np.int64),
                "outcome": np.zeros((k_all, n), dtype=np.int64),
                "waypoint_index": np.zeros((k_all, n), dtype=np.int64),
                "contacts_robot": np.zeros((k_all, n), dtype=np.int64),
                "contacts_static": np.zeros((k_all, n), dtype=np.int64),
                **{f"reward_{term}": np.zeros((k_all, n)) for term in TERMS},
            }
        self._ready = True
        self._note_reset(which)
        self._last_obs = obs
        return obs.copy(), {key: v.copy() for key, v in self.reset_infos.items()}

    def _note_reset(self, which: np.ndarray) -> None:
        """`reset_infos` rows of the worlds just reset: their episode's start."""
        wp = self._tasks.index.reshape(self.num_envs, self.num_robots)
        for key, v in self.reset_infos.items():
            if key == "waypoint_index":
                v[which] = wp[which]
            elif key == "time":
                v[which] = self._time[which]
            elif key == "outcome":
                v[which] = self._outcome[which]
            else:
                v[which] = 0

    def _reset_world(self, k: int, seed: int | None, options: dict | None) -> np.ndarray:
        env = self.envs[k]
        kw: dict[str, Any] = {"seed": seed}
        if options:
            kw["options"] = options
        obs, _ = env.reset(**kw)
        self._adopt(k)
        return np.stack([obs[a] for a in env.possible_agents])

    # --- step -----------------------------------------------------------------------------------
    def _check_actions(self, actions: Any, everyone: bool | None = None) -> np.ndarray:
        """`actions` checked and clipped, zeros in the rows of inactive robots; `everyone`:
        whether every robot is active (None: look)."""
        a = _action_array(actions, (self.num_envs, self.num_robots, 2))
        act = self._active
        if self._kernels is not None:  # the check, the clip and the zeros in one pass
            out = np.empty(a.shape)
            bad = self._vk.clip_active(a, act, out)
            if bad < 0:
                return out
            self._raise_action(a, *divmod(bad, self.num_robots))
        if everyone is None:
            everyone = bool(act.all())
        if everyone and np.isfinite(a).all():
            return np.clip(a, -1.0, 1.0)
        ok = np.isfinite(a).all(axis=2)
        if not ok[act].all():
            self._raise_action(a, *(int(x[0]) for x in np.nonzero(act & ~ok)))
        out = np.where(act[..., None], a, 0.0)
        np.clip(out, -1.0, 1.0, out=out)
        return out

    def _raise_action(self, a: np.ndarray, k: int, i: int) -> NoReturn:
        raise ActionError(f"action of world {k}, {self.possible_agents[i]!r} contains NaN or "
                          f"inf: {a[k, i].tolist()}; allowed: finite values (clipped to "
                          "[-1, 1]); rows of inactive robots are ignored")

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                          dict[str, np.ndarray]]:
        """One control step of every world (see the module docstring for what is returned)."""
        if not self._ready:
            raise MrenvError("step() called before reset(); call reset() first")
        everyone = bool(self._active.all())  # every robot of every world steps
        acts = self._check_actions(actions, everyone)
        k, n = self.num_envs, self.num_robots
        stepping = self._active.copy()
        popped = self._simulate(acts, everyone)
        new_robot, new_static = self._contacts(popped)
        tk = self._tasks
        pos = self._pos_flat
        act = stepping.reshape(-1)
        # tasks: MultiRobotEnv._tasks over all worlds (TaskTracker.distance, with the target
        # kept: unless a waypoint is reached it is also the target after the update)
        tgt = self._target  # every robot's current waypoint, kept until it moves on
        kern = self._kernels
        dist_old = np.empty(k * n)
        if kern is not None:
            near = kern.waypoint_distance(pos, tgt, act, self._max_tol, dist_old)
        else:
            np.hypot(pos[:, 0] - tgt[:, 0], pos[:, 1] - tgt[:, 1], out=dist_old)
            near = bool(((dist_old <= self._max_tol) & act).any())
        moved_on = False
        if near:  # else no waypoint can be reached: nothing to update
            reached = tk.update(pos, np.repeat(self._time, n), act, dist_old)
            moved_on = bool(reached.any())
        else:
            reached = self._no_reached
        if moved_on:
            tgt = self._target = tk.target()
        if kern is not None:  # rewards, terminations: one compiled pass
            table = np.empty((len(TERMS) + 1, k, n))  # the terms' and rewards' (K, N) rows
            reached_goal = np.empty(k * n, dtype=bool)
            terminated = np.empty(k * n, dtype=bool)
            truncated = np.empty(k * n, dtype=bool)
            vk = self._vk
            any_ended = vk.step_outcomes(
                act, tk.index, tk.count, self._time, tgt, dist_old, reached, new_robot,
                new_static, acts.reshape(-1, 2), self._dt, self._reward_weights, moved_on, pos,
                self._collision_terminates, self._cycle, self._max_cycles, self._prev_flat,
                table.reshape(len(TERMS) + 1, k * n), reached_goal, terminated, truncated)
            terms = dict(zip(TERMS, table))
            rewards = table[len(TERMS)]
        else:
            rewards, terms, reached_goal, terminated, truncated = self._outcomes(
                act, tgt, dist_old, reached, moved_on, new_robot, new_static, acts)
            any_ended = bool((terminated | truncated).any())
        self._sense(everyone)
        obs = self._observe(stepping)
        terminated = terminated.reshape(k, n)
        truncated = truncated.reshape(k, n)
        if any_ended:
            self._retire(terminated, truncated, collided=~reached_goal.reshape(k, n))
        infos: dict[str, np.ndarray] = {
            "time": self._time.copy(), "cycle": self._cycle.copy(),
            "outcome": self._outcome.copy(),
            "waypoint_index": self._wp_index.copy(),
        }
        # rows of robots that did not step are zeros
        if kern is not None:  # (K, N) rows already, with step_outcomes's zeros
            for term, key in zip(TERMS, _TERM_KEYS):
                infos[key] = terms[term]
        elif everyone:
            rewards = rewards.reshape(k, n)
            for term, key in zip(TERMS, _TERM_KEYS):
                infos[key] = terms[term].reshape(k, n)
        else:
            rewards = np.where(act, rewards, 0.0).reshape(k, n)
            for term, key in zip(TERMS, _TERM_KEYS):
                infos[key] = np.where(act, terms[term], 0.0).reshape(k, n)
        if everyone:
            infos["contacts_robot"], infos["contacts_static"] = new_robot, new_static
        else:
            infos["contacts_robot"] = np.where(stepping, new_robot, 0)
            infos["contacts_static"] = np.where(stepping, new_static, 0)
        if not any_ended or not self.autoreset:
            self._last_obs = obs
            return obs, rewards, terminated, truncated, infos
        done_worlds = (terminated | truncated).any(axis=1) & ~self._active.any(axis=1)
        if done_worlds.any():
            final = np.zeros_like(obs)
            for w in np.flatnonzero(done_worlds):
                final[w] = obs[w]
                obs[w] = self._reset_world(int(w), None, None)
            self._note_reset(done_worlds)
            infos["final_obs"] = final
            infos["_final_obs"] = done_worlds
        self._last_obs = obs
        return obs, rewards, terminated, truncated, infos

    def _outcomes(self, act: np.ndarray, tgt: np.ndarray, dist_old: np.ndarray,
                  reached: np.ndarray, moved_on: bool, new_robot: np.ndarray,
                  new_static: np.ndarray, acts: np.ndarray) -> tuple[Any, ...]:
        """The numpy code of `mrenv._vector_kernels.step_outcomes` (MRENV_COMPILED=0): rewards,
        terms, reached_goal, terminated, truncated of the K*N robots; updates `_prev_dist`."""
        k, n, tk = self.num_envs, self.num_robots, self._tasks
        pos = self._pos.reshape(k * n, 2)
        time_r = np.repeat(self._time, n)
        done = tk.index >= tk.count  # tk.done
        reached_goal = done & act
        late = act & ~done & (time_r > tgt[:, 2])
        # rewards: MultiRobotEnv._rewards
        contacts = (new_robot + new_static).reshape(-1)
        prev = self._prev_dist.reshape(-1)
        terms = reward_terms(prev, dist_old, reached, reached_goal, contacts, late,
                             acts.reshape(-1, 2), self._dt)
        rewards = total_reward(terms, self.config.reward)
        prev[:] = np.hypot(pos[:, 0] - tgt[:, 0], pos[:, 1] - tgt[:, 1]) if moved_on else dist_old
        # terminations: MultiRobotEnv._terminations
        terminated = reached_goal.copy()
        if self._collision_terminates:
            terminated |= act & ~reached_goal & (contacts > 0)
        if (self._cycle >= self._max_cycles).any():
            truncated = act & ~terminated & np.repeat(self._cycle >= self._max_cycles, n)
        else:
            truncated = np.zeros(k * n, dtype=bool)
        return rewards, terms, reached_goal, terminated, truncated

    def _simulate(self, acts: np.ndarray, everyone: bool = False) -> list[tuple[int, Any, list]]:
        """`MultiRobotEnv._simulate` of every world: one dynamics call for all, then pymunk;
        returns (world, env, contacts) for the worlds whose pymunk step began contacts (popped
        in the same pass over the worlds, for `_contacts`). `everyone`: every robot active."""
        k, n, nd = self.num_envs, self.num_robots, self._nd
        if self._holonomic_kernel:  # mrenv.kernels.holonomic_accel: commands + plan_step
            self._kernels.holonomic_accel(acts.reshape(k * n, 2), self._state_vel,
                                          self._dyn.max_accel, self._dyn.max_speed, self._dt,
                                          self._accel)
            world_accel = self._accel_of
            dd = self._no_dd_of  # no diff-drive robot: the same empty arrays for every world
        else:
            cmd = self._dyn.commands(acts.reshape(k * n, 2))
            accel, dd_vel, dd_omega = self._dyn.plan_step(self._state.reshape(k * n, 6), cmd,
                                                          self._dt, self._substeps)
            world_accel = accel.reshape(k, n, 2)
            dd = [(dd_vel[:, w * nd:(w + 1) * nd], dd_omega[:, w * nd:(w + 1) * nd])
                  for w in range(k)]
        dt = self._dt
        state = self._state_of
        times = self._time.tolist()
        next_time = self._next_time
        if len(next_time) > 100_000:  # episodes that never end: keep the memo small
            next_time.clear()
        # a finished world (autoreset=False) stands still
        running = self._all_worlds if everyone else self._active.any(axis=1)
        popped = []
        for w, (env, runs) in enumerate(zip(self.envs, self._all_true if everyone
                                            else running.tolist())):
            if not runs:
                continue
            world = env.world
            world.step(world_accel[w], *dd[w])
            world.read_state(out=state[w])
            cs = world.pop_contacts()
            if cs:
                popped.append((w, env, cs))
            t = next_time.get(times[w])
            if t is None:
                t = next_time[times[w]] = round(times[w] + dt, 12)
            times[w] = t
            env.time = t
            env.cycle += 1
        self._time[:] = times
        self._cycle += running
        # heading, pos, vel, omega from the state read; acc = (new vel - old vel) / dt
        if self._vk.unpack_state(self._state, acts, dt, self._heading, self._pos, self._vel,
                                 self._omega, self._acc, self._last_actions):
            self._trig_fresh = False  # some heading changed
        return popped

    def _contacts(self, popped: list[tuple[int, Any, list]]) -> tuple[np.ndarray, np.ndarray]:
        """`MultiRobotEnv._contacts` of every world from the contacts `_simulate` popped:
        (K, N) contacts begun this step."""
        k, n = self.num_envs, self.num_robots
        new_robot = np.zeros((k, n), dtype=np.int64)
        new_static = np.zeros((k, n), dtype=np.int64)
        for w, env, cs in popped:
            t = env.time
            for c in cs:
                env.contact_log.append((t, c.a, c.b))
                if c.is_static:
                    new_static[w, c.a] += 1
                else:
                    new_robot[w, c.a] += 1
                    new_robot[w, c.b] += 1
        if popped:
            self._robot_contacts += new_robot
            self._static_contacts += new_static
        return new_robot, new_static

    def _retire(self, terminated: np.ndarray, truncated: np.ndarray,
                collided: np.ndarray) -> None:
        """Outcomes of the robots that ended; they leave their world (`MultiRobotEnv._retire`)."""
        for w, i in zip(*np.nonzero(terminated | truncated)):
            env = self.envs[w]
            if truncated[w, i]:
                name = "timeout"
            elif collided[w, i]:
                name = "collided"
            else:
                name = "arrived"
            env.outcome[i] = name
            self._outcome[w, i] = OUTCOME_CODES[name]
            self._active[w, i] = False
            env.world.remove_robot(int(i))
        for w in np.flatnonzero((terminated | truncated).any(axis=1)):
            env = self.envs[w]
            env.agents = [a for a in env.agents if env.active[env.agent_index[a]]]

    # --- sensing and observations ---------------------------------------------------------------
    def _sense(self, everyone: bool = False) -> None:
        """`MultiRobotEnv._sense` of every world: one lidar call for all the worlds due
        (`everyone`: every robot is active)."""
        if self._period == 0.0:  # every world scans every step
            self._scan_worlds(self._all_worlds, everyone)
            self._scan_time[:] = self._time
            for env in self.envs:
                env.scan_time = env.time  # the float _simulate set (== self._time[w])
        else:
            due = (self._scan_time == -math.inf) | (
                self._time - self._scan_time >= self._period - 1e-9)
            if due.any():
                self._scan_worlds(due)
                self._scan_time[due] = self._time[due]
                for w in np.flatnonzero(due):
                    self.envs[w].scan_time = float(self._time[w])
        if not self._ideal_link:  # each world's link (its draws follow its lidar's)
            for env in self.envs:
                env.link.update(env.time, env.pos, env.vel, env.acc, env.active, env.np_random)

    def _scan_worlds(self, due: np.ndarray, everyone: bool = False) -> None:
        k = self.num_envs
        scans_all = everyone and due is self._all_worlds  # every robot scans
        scan_mask = self._active if due is self._all_worlds else self._active & due[:, None]
        if not scans_all and not scan_mask.any():
            return
        pos, heading, act = self._pos, self._heading, self._active
        if self._n_circ_robots:
            rc = self._circ[:, self._static_c:]
            if self._all_circles:
                rc[..., 0:2] = pos
            else:
                rc[..., 0:2] = pos[:, self._circle_robot]
            if self._circles_active is not None and not (everyone and self._circles_all) \
                    and not np.array_equal(self._circles_active, act):
                self._circles_active = None
            if self._circles_active is None:  # radius, NaN for robots that left (never hit)
                rc[..., 2] = np.where(act[:, self._circle_robot], self._robot_radius, np.nan)
                self._circles_active = act.copy()
                self._circles_all = bool(act.all())  # the radii were set with everyone in
        if self._n_box_robots:
            bi = self._box_robot
            half_l, half_w = self._half_l, self._half_w
            c, s = np.cos(heading[:, bi]), np.sin(heading[:, bi])
            p = pos[:, bi]
            corners = np.stack([
                p + np.stack((sx * half_l * c - sy * half_w * s,
                              sx * half_l * s + sy * half_w * c), axis=-1)
                for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1))
            ], axis=2)  # (K, B, 4, 2)
            box = np.concatenate((corners, np.roll(corners, -1, axis=2)), axis=3)
            box[~act[:, bi]] = np.nan
            self._segs[:, self._static_s:] = box.reshape(k, -1, 4)
        self._update_trig()
        scan = self._scan_flat
        flat = (self._all_robots if scans_all or scan_mask.all()
                else np.flatnonzero(scan_mask.reshape(-1)))
        if self._noise > 0.0 or self._dropout > 0.0:  # each world's draws, from its generator
            ranges = self._cast_rays_batch(self._pos_flat[flat], self._dirs[flat],
                                           self._world_of[flat], self._robot_of[flat],
                                           self._lidar_range, self._segs_flat, self._seg_off,
                                           self._seg_owner, self._circ_flat, self._circ_off,
                                           self._circ_owner)
            lo = 0
            world_of = self._world_of[flat]
            for w in np.flatnonzero(due):
                m = int(np.count_nonzero(world_of == w))
                if not m:
                    continue
                ranges[lo:lo + m] = self._noisy(ranges[lo:lo + m], self.envs[w].np_random)
                lo += m
            scan[flat] = ranges
        else:  # the rows of the robots scanned, in place (the arrays are the kernel's types)
            self._cast_rays_into(self._pos_flat, self._dirs, self._world_of, self._robot_of,
                                 self._lidar_range, self._segs_flat, self._seg_off,
                                 self._seg_owner, self._circ_flat, self._circ_off,
                                 self._circ_owner, flat, scan)

    def _update_trig(self) -> None:
        """Ray directions and cos / sin of every robot's heading, recomputed for the robots whose
        heading changed (holonomic robots never turn)."""
        if self._trig_fresh:  # no heading changed since the last call
            return
        self._trig_fresh = True
        h = self._heading_flat
        turned = np.flatnonzero(h != self._dirs_heading)
        if len(turned):
            theta = h[turned, None] + self._angles[None, :]
            self._dirs[turned, 0] = np.cos(theta)
            self._dirs[turned, 1] = np.sin(theta)
            self._cos_h[turned] = np.cos(h[turned])
            self._sin_h[turned] = np.sin(h[turned])
            self._dirs_heading[turned] = h[turned]

    def _noisy(self, ranges: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Range noise and ray dropout as `mrenv.sensors.Lidar.scan` draws them."""
        rmax = self._lidar_range
        if self._noise > 0.0:
            hit = ranges < rmax
            noise = rng.normal(0.0, self._noise, size=ranges.shape)
            ranges = np.where(hit, np.clip(ranges + noise, 0.0, rmax), ranges)
        if self._dropout > 0.0:
            ranges = np.where(rng.random(ranges.shape) < self._dropout, rmax, ranges)
        return ranges

    def _observe(self, emit: np.ndarray) -> np.ndarray:
        """`MultiRobotEnv._observe` of every world: (K, N, D) float32, zeros where `emit` is
        False. One compiled pass (`mrenv._vector_kernels.observe`); the peer rows of a link
        that is not ideal come from each world's `PeerLink.rows`."""
        k, n = self.num_envs, self.num_robots
        self._update_trig()
        act = self._active
        sending = act
        cfg = self._link_cfg
        if cfg.silent:
            quiet = self._time >= cfg.silent_after - 1e-9
            sending = act & ~(self._silent[None, :] & quiet[:, None])
        if self._ideal_link:
            peers_in = self._no_peers
        else:
            peers_in = np.stack([env.link.rows(env.time, env.pos) for env in self.envs]
                                ).reshape(k, n, -1)
        tk = self._tasks
        # every world scanned this step without a lidar rate: time - scan_time is 0 everywhere
        scan_age = self._no_age if self._period == 0.0 else self._time - self._scan_time
        out = np.empty((k, n, self._obs_template.shape[1]), dtype=np.float32)
        self._vk.observe(self._obs_template, self._obs_low, self._obs_high, self._offs,
                         self._time, self._pos, self._vel, self._acc,
                         self._cos_kn, self._sin_kn, self._omega,
                         tk.points, tk.count, tk.index,
                         self._num_wp, self._scan, scan_age, act, sending,
                         self._footprint, self._link_cfg.max_peers, emit, peers_in, out)
        return out

    def close(self) -> None:
        for env in self.envs:
            env.close()


# --- worlds in worker processes ---------------------------------------------------------------


def _worker(conn: Any, scenario: str, num_envs: int, autoreset: bool,
            config: dict[str, Any]) -> None:
    """Serve one block of worlds: ('reset', (seeds, options, mask)), ('step', actions),
    ('call', (k, method, args)), ('close', None)."""
    venv: MultiRobotVectorEnv | None = None
    try:
        venv = MultiRobotVectorEnv(scenario, num_envs, autoreset=autoreset, **config)
        conn.send(("ok", None))
        while True:
            cmd, data = conn.recv()
            try:
                if cmd == "step":
                    out: Any = (*venv.step(data), venv._active.copy())
                elif cmd == "reset":
                    out = (*venv.reset(seed=data[0], options=data[1], mask=data[2]),
                           venv._active.copy())
                elif cmd == "call":
                    k, name, args = data
                    out = getattr(venv.envs[k], name)(*args)
                elif cmd == "close":
                    conn.send(("ok", None))
                    break
                else:  # pragma: no cover - protocol error
                    raise MrenvError(f"unknown worker command {cmd!r}")
            except Exception as exc:  # sent back and raised in the parent
                conn.send(("error", exc))
                continue
            conn.send(("ok", out))
    except (EOFError, KeyboardInterrupt):  # pragma: no cover - parent gone
        pass
    except Exception as exc:  # pragma: no cover - construction failed
        conn.send(("error", exc))
    finally:
        if venv is not None:
            venv.close()
        conn.close()


class ProcessVectorEnv(VectorEnv):
    """The worlds of a `MultiRobotVectorEnv` spread over worker processes, in contiguous blocks
    (`vector_env(..., workers=W)`); same API and bit-identical results. The per-world envs live
    in the workers: `call(k, method, *args)` runs a method of world k's env there."""

    def __init__(self, scenario: str, cfg: VectorConfig, **config: Any) -> None:
        probe = MultiRobotEnv(scenario=scenario, **config)  # validates the config here
        self._init_spaces(probe, cfg.num_envs)
        probe.close()
        self.autoreset = cfg.autoreset
        sizes = [len(b) for b in np.array_split(np.arange(cfg.num_envs), cfg.workers)]
        self._bounds = np.concatenate(([0], np.cumsum(sizes))).astype(int)
        ctx = multiprocessing.get_context(cfg.start_method)
        self._conns: list[Any] = []
        self._procs: list[Any] = []
        self._active = np.zeros((cfg.num_envs, self.num_robots), dtype=bool)
        self._closed = False
        try:
            for size in sizes:
                parent, child = ctx.Pipe()
                proc = ctx.Process(target=_worker,
                                   args=(child, scenario, size, cfg.autoreset, config),
                                   daemon=True)
                proc.start()
                child.close()
                self._conns.append(parent)
                self._procs.append(proc)
            for conn in self._conns:
                self._recv(conn)
        except BaseException:
            self.close()
            raise

    @property
    def active(self) -> np.ndarray:
        """(K, N) bool: the robots still running (a copy)."""
        return self._active.copy()

    @staticmethod
    def _recv(conn: Any) -> Any:
        status, out = conn.recv()
        if status == "error":
            raise out
        return out

    def _gather(self, results: list[Any]) -> tuple[Any, ...]:
        k = self.num_envs
        *arrays, infos_list, active = zip(*results)
        self._active = np.concatenate(active)
        merged = [np.concatenate(a) for a in arrays]
        infos: dict[str, np.ndarray] = {key: np.concatenate([i[key] for i in infos_list])
                                        for key in STEP_INFO_KEYS}
        if any("_final_obs" in i for i in infos_list):
            final = np.zeros((k, *merged[0].shape[1:]), dtype=np.float32)
            mask = np.zeros(k, dtype=bool)
            for b, i in enumerate(infos_list):
                if "_final_obs" in i:
                    lo, hi = self._bounds[b], self._bounds[b + 1]
                    final[lo:hi] = i["final_obs"]
                    mask[lo:hi] = i["_final_obs"]
            infos["final_obs"], infos["_final_obs"] = final, mask
        return (*merged, infos)

    def reset(self, seed: int | Sequence[int | None] | None = None,
              options: dict | None = None,
              mask: Sequence[bool] | np.ndarray | None = None,
              ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """As `MultiRobotVectorEnv.reset` (world k gets `seed + k` in whichever worker)."""
        seeds = _world_seeds(seed, self.num_envs)
        if mask is not None:
            mask = np.asarray(mask, dtype=bool).reshape(-1)
            if mask.shape != (self.num_envs,):
                raise ConfigError(f"reset(mask=...) has shape {mask.shape}; expected "
                                  f"({self.num_envs},): one bool per world")
        for b, conn in enumerate(self._conns):
            lo, hi = self._bounds[b], self._bounds[b + 1]
            conn.send(("reset", (seeds[lo:hi], options, None if mask is None else mask[lo:hi])))
        obs, infos = self._gather([self._recv(c) for c in self._conns])
        return obs, infos

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                          dict[str, np.ndarray]]:
        """As `MultiRobotVectorEnv.step`; every worker steps its block at the same time."""
        a = _action_array(actions, (self.num_envs, self.num_robots, 2))
        for b, conn in enumerate(self._conns):
            conn.send(("step", a[self._bounds[b]:self._bounds[b + 1]]))
        results, error = [], None
        for b, conn in enumerate(self._conns):
            try:
                results.append(self._recv(conn))
            except ActionError as exc:  # name the world in the whole batch
                error = error or ActionError(f"{exc} (world numbers within worker block "
                                             f"{b}, worlds {self._bounds[b]}..."
                                             f"{self._bounds[b + 1] - 1})")
        if error is not None:
            raise error
        return self._gather(results)

    def call(self, k: int, method: str, *args: Any) -> Any:
        """`envs[k].<method>(*args)` run in the worker holding world k (e.g. 'team_state')."""
        b = int(np.searchsorted(self._bounds, k, side="right") - 1)
        if not 0 <= k < self.num_envs:
            raise IndexError(f"world {k} out of range 0..{self.num_envs - 1}")
        self._conns[b].send(("call", (k - int(self._bounds[b]), method, args)))
        return self._recv(self._conns[b])

    def team_state(self, k: int) -> Any:
        """World k's `TeamState`, from its worker."""
        return self.call(k, "team_state")

    def close(self) -> None:
        if getattr(self, "_closed", True):
            return
        self._closed = True
        for conn in self._conns:
            try:
                conn.send(("close", None))
                conn.recv()
            except (OSError, EOFError, BrokenPipeError):
                pass
            conn.close()
        for proc in self._procs:
            proc.join(timeout=5)
            if proc.is_alive():  # pragma: no cover - a stuck worker
                proc.terminate()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # pragma: no cover - interpreter shutdown
            pass
