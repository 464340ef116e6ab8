"""Fuzzing: random env configs, teams, sensors, link faults, actions and seeds, and the checks
every episode must pass. One sampler for the property tests (tests/mrenv/test_fuzz.py, driven by
hypothesis) and the long run (benchmarks/fuzz.py, driven by numpy).

    from mrenv.testing import RngChooser, run_case, sample_case
    case = sample_case(RngChooser(np.random.default_rng(0)))
    report = run_case(case)          # raises FuzzFailure naming the case on any violation

`sample_case` draws through a `Chooser` (four primitives: an int, a real, a choice, a flag), so
that hypothesis can drive it and shrink a failure to small choices; `RngChooser` draws them from
a numpy generator. Every sampled config is valid: what the env may refuse on purpose is a team
that does not fit the scenario (`ScenarioError` at reset, counted as `refused`) and the bad
actions the runner injects (`ActionError`, required). Anything else is a failure.

The checks of `run_case`, at reset and after every step:

- every observation is float32, finite and inside `observation_space`; `state()` is finite and
  inside `state_space`; rewards are finite floats, infos have their format's keys;
- the returned dicts are keyed by the agents that stepped; robots that ended leave `agents`; the
  episode ends at `max_cycles`; stepping a finished episode raises `ActionError`;
- no robot through a wall: between two steps no robot's centre crosses a static wall or polygon
  edge (the segment from its old to its new centre meets none), and no centre lies inside a
  static circle or polygon;
- valid actions of any finite value (1e300, subnormals, ints, lists, float32...) are accepted
  and clipped; NaN / inf / wrong shapes / unknown agents / non-dicts raise `ActionError` and
  leave the env exactly as it was (same `state()` and time); an action for a finished robot
  raises unless `inactive_actions="ignore"`;
- with a planner (`make_policies`, e.g. `planner.make_policies`), every action it returns is
  finite, of shape (2,) and inside the action space.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, TypeVar

import numpy as np

from mrenv.config import ROBOT_PRESETS
from mrenv.errors import ActionError, ScenarioError
from mrenv.scenarios import scenario_names

T = TypeVar("T")

SCENARIOS: tuple[str, ...] = tuple(scenario_names())
"""Every registered scenario."""
ACTION_MODES: tuple[str, ...] = ("uniform", "extreme", "huge", "zero", "mixed_types", "sparse",
                                 "planner")
"""How a case's valid actions are drawn: uniform in [-1, 1]; the corners and 0 of [-1, 1]^2;
huge finite values (|a| up to 1e300, subnormals, -0.0); all zeros; valid values as ints, lists,
tuples, float32 / float16 arrays; a random subset of the agents (the others get 0); the planner."""
BAD_ACTIONS: tuple[str, ...] = ("nan", "inf", "shape", "text", "none", "unknown_agent",
                                "not_a_dict", "nested")
"""Kinds of invalid actions the runner injects (each must raise `ActionError`)."""


class Chooser(Protocol):
    """Where `sample_case` takes its random choices from."""

    def integer(self, lo: int, hi: int) -> int:
        """An int in [lo, hi]."""
        ...

    def real(self, lo: float, hi: float) -> float:
        """A float in [lo, hi]."""
        ...

    def choice(self, options: Sequence[T]) -> T:
        """One of `options`."""
        ...

    def flag(self, p: float = 0.5) -> bool:
        """True with probability about `p`."""
        ...


class RngChooser:
    """A `Chooser` drawing from a numpy generator (the benchmark's driver)."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def integer(self, lo: int, hi: int) -> int:
        return int(self.rng.integers(lo, hi + 1))

    def real(self, lo: float, hi: float) -> float:
        return float(self.rng.uniform(lo, hi))

    def choice(self, options: Sequence[T]) -> T:
        return options[int(self.rng.integers(len(options)))]

    def flag(self, p: float = 0.5) -> bool:
        return bool(self.rng.random() < p)


@dataclass(frozen=True)
class FuzzCase:
    """One fuzzed episode: `mrenv.parallel_env(scenario, **config)`, `reset(seed=seed)`, then
    up to `steps` steps of `actions` (drawn from `action_seed`), with an invalid action of a
    `BAD_ACTIONS` kind tried before a step with probability `bad_rate`."""

    scenario: str
    config: Mapping[str, Any]
    seed: int
    steps: int
    actions: str
    action_seed: int
    bad_rate: float = 0.0

    @property
    def planner(self) -> bool:
        """Whether the planner chooses the actions."""
        return self.actions == "planner"

    def reproducer(self) -> str:
        """Python that rebuilds this case."""
        config = re.sub(r"\binf\b", "math.inf", repr(dict(self.config)))
        extra = ", make_policies=planner.make_policies" if self.planner else ""
        return (f"mrenv.testing.run_case(mrenv.testing.FuzzCase(scenario={self.scenario!r}, "
                f"config={config}, seed={self.seed}, steps={self.steps}, "
                f"actions={self.actions!r}, action_seed={self.action_seed}, "
                f"bad_rate={self.bad_rate!r}){extra})")


@dataclass
class CaseReport:
    """What one case did (all checks passed)."""

    refused: bool = False
    """The scenario could not hold the team (`ScenarioError` at reset)."""
    steps: int = 0
    robot_steps: int = 0
    bad_actions: int = 0
    """Invalid actions injected (each raised `ActionError`)."""
    planner_actions: int = 0
    ended: bool = False
    """The episode ended (every robot terminated or truncated) within the case's steps."""
    min_wall_clearance: float = math.inf
    """Smallest distance from a robot's centre to a static wall or edge over its bounding
    radius (below 1: the footprint may touch; 0 would be a centre on the wall)."""
    counts: dict[str, int] = field(default_factory=dict)
    """Outcomes of the robots at the end ('arrived', 'collided', 'timeout', 'running')."""


class FuzzFailure(AssertionError):
    """A check of `run_case` failed; the message names the check, the step and the case."""


# --- sampling --------------------------------------------------------------------------------


def _custom_robot(ch: Chooser) -> dict[str, Any]:
    """A random valid RobotSpec as a dict (sometimes over a preset)."""
    shape = ch.choice(("circle", "box"))
    spec: dict[str, Any] = {"model": ch.choice(("holonomic", "diff_drive")), "shape": shape}
    if ch.flag(0.3):
        spec["preset"] = ch.choice(tuple(sorted(ROBOT_PRESETS)))
        if spec["preset"].startswith("turtlebot") and shape == "circle":
            spec["radius"] = ch.real(0.05, 0.4)
        elif shape == "box":
            spec["length"], spec["width"] = ch.real(0.05, 0.6), ch.real(0.05, 0.6)
        return spec
    if shape == "circle":
        spec["radius"] = ch.real(0.05, 0.5)
    else:
        spec["length"], spec["width"] = ch.real(0.05, 0.7), ch.real(0.05, 0.7)
    spec.update(mass=ch.real(0.2, 5.0), max_speed=ch.real(0.05, 3.0),
                max_accel=ch.real(0.1, 8.0), max_omega=ch.real(0.2, 6.0),
                max_alpha=ch.real(0.5, 12.0))
    return spec


def _robot(ch: Chooser) -> str | dict[str, Any]:
    return ch.choice(tuple(sorted(ROBOT_PRESETS))) if ch.flag(0.6) else _custom_robot(ch)


def _maybe(ch: Chooser, p: float, draw: Callable[[], T], default: T) -> T:
    return draw() if ch.flag(p) else default


def _scenario_options(ch: Chooser, scenario: str) -> dict[str, Any]:
    """A few of the scenario's own options, within what it validates."""
    out: dict[str, Any] = {}
    if not ch.flag(0.4):
        return out
    if scenario == "intersection":
        out.update(arm_width=ch.real(1.5, 6.0), routes=ch.choice(("any", "straight", "turns")),
                   start_jitter=ch.real(0.0, 3.0))
    elif scenario == "circle_swap":
        out.update(radius=_maybe(ch, 0.5, lambda: ch.real(0.5, 8.0), None),
                   jitter=ch.real(0.0, 0.3))
    elif scenario == "doorway":
        out.update(door_factor=ch.real(1.05, 1.95), room_width=ch.real(2.0, 8.0))
    elif scenario == "forest_swap":
        out.update(num_obstacles=ch.integer(0, 60), rotate=ch.flag(), radius=ch.real(2.0, 6.0))
    elif scenario == "maze":
        out.update(density=ch.choice(("sparse", "dense")))
    elif scenario == "obstacle_field":
        out.update(num_obstacles=ch.integer(0, 14), polygon_fraction=ch.real(0.0, 1.0))
    return out


def sample_config(ch: Chooser, scenario: str, max_steps: int = 40) -> dict[str, Any]:
    """Keyword arguments of `mrenv.parallel_env(scenario, ...)`: team, robot models and shapes,
    control period, lidar (rays, range, field of view, rate, noise, dropout), link (range,
    peers, rate, latency, loss, noise, silent robots), info format, inactive actions, collision
    termination, waypoints, rewards and the scenario's own options; all valid."""
    n = ch.choice((1, 2, 3, 4, 4, 6, 8, 8, 12, 16))
    cfg: dict[str, Any] = {"num_robots": n}
    if ch.flag(0.25):
        cfg["team"] = tuple(_robot(ch) for _ in range(n))
    elif ch.flag(0.8):
        cfg["robot"] = _robot(ch)
    dt = ch.choice((0.04, 0.04, 0.02, 0.05, 0.1))
    cfg["dt"] = dt
    cfg["substeps"] = math.ceil(round(dt / 0.01, 9)) + ch.integer(0, 2)
    cfg["max_cycles"] = ch.integer(1, max_steps) if ch.flag(0.7) else 1000
    cfg["lidar"] = {
        "num_rays": ch.integer(1, 72),
        "range": ch.real(0.3, 10.0),
        "fov": 2.0 * math.pi if ch.flag(0.6) else ch.real(0.1, 2.0 * math.pi),
        "rate_hz": _maybe(ch, 0.4, lambda: ch.real(0.5, 60.0), None),
        "noise_std": _maybe(ch, 0.4, lambda: ch.real(0.0, 0.3), 0.0),
        "dropout": _maybe(ch, 0.4, lambda: ch.real(0.0, 0.95), 0.0),
    }
    cfg["link"] = {
        "comm_range": _maybe(ch, 0.4, lambda: ch.real(0.3, 10.0), math.inf),
        "max_peers": ch.integer(1, 10),
        "rate_hz": _maybe(ch, 0.3, lambda: ch.real(0.5, 50.0), None),
        "latency_s": _maybe(ch, 0.4, lambda: ch.real(0.0, 1.0), 0.0),
        "dropout": _maybe(ch, 0.4, lambda: ch.real(0.0, 0.95), 0.0),
        "noise_std": _maybe(ch, 0.3, lambda: ch.real(0.0, 0.5), 0.0),
        "silent": tuple(i for i in range(n) if ch.flag(0.2)),
        "silent_after": ch.real(0.0, 2.0),
    }
    cfg["info_format"] = ch.choice(("nested", "flat"))
    cfg["inactive_actions"] = ch.choice(("raise", "ignore"))
    cfg["collision_terminates"] = ch.flag(0.3)
    cfg["num_waypoints_obs"] = ch.integer(1, 5)
    cfg["waypoint_tolerance"] = ch.real(0.05, 1.0)
    cfg["goal_tolerance"] = ch.real(0.05, 1.0)
    if ch.flag(0.2):
        cfg["reward"] = {k: ch.real(-20.0, 20.0)
                         for k in ("progress", "arrival", "collision", "lateness", "effort")}
    cfg.update(_scenario_options(ch, scenario))
    return cfg


def sample_case(ch: Chooser, *, planner_rate: float = 0.1, max_steps: int = 40,
                planner_steps: int = 8, bad_rate: float = 0.1) -> FuzzCase:
    """A random valid `FuzzCase`: a scenario, `sample_config`, a seed and an action mode (the
    planner with probability `planner_rate`, for at most `planner_steps` steps)."""
    scenario = ch.choice(SCENARIOS)
    config = sample_config(ch, scenario, max_steps)
    planner = ch.flag(planner_rate)
    actions = "planner" if planner else ch.choice(ACTION_MODES[:-1])
    steps = ch.integer(1, planner_steps if planner else max_steps)
    return FuzzCase(scenario=scenario, config=config, seed=ch.integer(0, 2**31 - 1),
                    steps=steps, actions=actions, action_seed=ch.integer(0, 2**31 - 1),
                    bad_rate=bad_rate if ch.flag(0.5) else 0.0)


# --- actions ---------------------------------------------------------------------------------


def valid_action(mode: str, rng: np.random.Generator) -> Any:
    """One valid (finite, shape (2,)) action of `mode` (not 'planner' or 'sparse')."""
    if mode == "zero":
        return np.zeros(2)
    if mode == "extreme":
        return rng.choice(np.array([-1.0, 0.0, 1.0]), size=2)
    if mode == "huge":
        vals = np.array([1e300, -1e300, 1e30, -1e30, np.finfo(np.float64).max,
                         -np.finfo(np.float64).max, 5e-324, -0.0, 1.0 + 1e-12, -1e6])
        return rng.choice(vals, size=2)
    if mode == "mixed_types":
        a = rng.uniform(-3.0, 3.0, size=2)
        kind = int(rng.integers(6))
        return [a.astype(np.float32), a.astype(np.float16), a.round().astype(np.int64),
                a.tolist(), tuple(a.tolist()), [int(round(v)) for v in a]][kind]
    return rng.uniform(-1.0, 1.0, size=2)


def bad_action(kind: str, agents: Sequence[str], rng: np.random.Generator) -> Any:
    """An action dict (or non-dict) of `BAD_ACTIONS` kind `kind` that must raise ActionError."""
    acts: dict[str, Any] = {a: rng.uniform(-1.0, 1.0, 2) for a in agents}
    victim = agents[int(rng.integers(len(agents)))]
    if kind == "nan":
        acts[victim] = np.array([np.nan, 0.0])[rng.permutation(2)]
    elif kind == "inf":
        acts[victim] = np.array([np.inf if rng.random() < 0.5 else -np.inf, 0.5])
    elif kind == "shape":
        acts[victim] = [np.zeros(3), np.zeros(1), np.zeros((2, 2)), np.float64(0.3),
                        np.zeros(0)][int(rng.integers(5))]
    elif kind == "text":
        acts[victim] = "forward"
    elif kind == "none":
        acts[victim] = None
    elif kind == "unknown_agent":
        acts["robot_9999"] = np.zeros(2)
    elif kind == "nested":
        acts[victim] = [[0.1, 0.2], [0.3]]
    else:  # not_a_dict
        return [acts[a] for a in agents]
    return acts


# --- checks ----------------------------------------------------------------------------------


def _cross(ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray) -> np.ndarray:
    return ax * by - ay * bx


def crossings(p0: np.ndarray, p1: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """(K,) bool: the move p0[k] -> p1[k] meets a segment of `segments` (S, 4) (its end on the
    segment counts, its start does not; moves along a segment do not)."""
    if not len(segments) or not len(p0):
        return np.zeros(len(p0), dtype=bool)
    d = (p1 - p0)[:, None, :]  # (K, 1, 2)
    a, e = segments[None, :, 0:2], (segments[:, 2:4] - segments[:, 0:2])[None]  # (1, S, 2)
    w = a - p0[:, None, :]
    denom = _cross(d[..., 0], d[..., 1], e[..., 0], e[..., 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        t = _cross(w[..., 0], w[..., 1], e[..., 0], e[..., 1]) / denom  # along the move
        u = _cross(w[..., 0], w[..., 1], d[..., 0], d[..., 1]) / denom  # along the segment
    hit = (denom != 0) & (t > 0.0) & (t <= 1.0) & (u >= 0.0) & (u <= 1.0)
    return hit.any(axis=1)


def segment_distance(p: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """(K,) distance from each point of `p` (K, 2) to the nearest segment (inf for none)."""
    if not len(segments):
        return np.full(len(p), np.inf)
    a, b = segments[None, :, 0:2], segments[None, :, 2:4]
    e = b - a
    ee = np.maximum((e * e).sum(-1), 1e-300)
    t = np.clip(((p[:, None, :] - a) * e).sum(-1) / ee, 0.0, 1.0)
    q = a + t[..., None] * e
    return np.hypot(*(p[:, None, :] - q).transpose(2, 0, 1)).min(axis=1)


def inside_obstacles(p: np.ndarray, circles: np.ndarray,
                     polygons: Sequence[np.ndarray]) -> np.ndarray:
    """(K,) bool: the point lies strictly inside a static circle or convex polygon."""
    out = np.zeros(len(p), dtype=bool)
    if len(circles):
        d = np.hypot(p[:, None, 0] - circles[None, :, 0], p[:, None, 1] - circles[None, :, 1])
        out |= (d < circles[None, :, 2] - 1e-9).any(axis=1)
    for poly in polygons:
        e = np.roll(poly, -1, axis=0) - poly  # (V, 2)
        w = p[:, None, :] - poly[None]  # (K, V, 2)
        c = _cross(e[None, :, 0], e[None, :, 1], w[..., 0], w[..., 1])
        out |= (c > 1e-9).all(axis=1) | (c < -1e-9).all(axis=1)
    return out


class _Checker:
    """The per-step checks of one case's env."""

    def __init__(self, case: FuzzCase, env: Any) -> None:
        from mrenv.env import FLAT_INFO_KEYS

        self.case, self.env = case, env
        spec = env.scenario_spec
        self.walls = np.vstack((np.asarray(spec.walls, dtype=np.float64).reshape(-1, 4),
                                spec.polygon_segments()))
        self.circles = np.asarray(spec.circles, dtype=np.float64).reshape(-1, 3)
        self.polygons = [np.asarray(p, dtype=np.float64) for p in spec.polygons]
        self.radius = np.array([s.bounding_radius for s in env.specs])
        self.flat_keys = set(FLAT_INFO_KEYS)
        self.pos = env.team_state().positions.copy()
        self.report = CaseReport()
        self.check_positions(np.arange(env.n), self.pos, self.pos, "reset")

    def fail(self, what: str, where: str) -> FuzzFailure:
        return FuzzFailure(f"{what} ({where}); reproduce: {self.case.reproducer()}")

    def check_positions(self, idx: np.ndarray, old: np.ndarray, new: np.ndarray,
                        where: str) -> None:
        if not np.isfinite(new).all():
            raise self.fail(f"non-finite robot position {new.tolist()}", where)
        crossed = crossings(old[idx], new[idx], self.walls)
        if crossed.any():
            k = int(idx[np.flatnonzero(crossed)[0]])
            raise self.fail(f"robot {k} crossed a wall: {old[k].tolist()} -> {new[k].tolist()}",
                            where)
        inside = inside_obstacles(new[idx], self.circles, self.polygons)
        if inside.any():
            k = int(idx[np.flatnonzero(inside)[0]])
            raise self.fail(f"robot {k}'s centre {new[k].tolist()} is inside an obstacle", where)
        if len(idx):
            clear = segment_distance(new[idx], self.walls) / self.radius[idx]
            self.report.min_wall_clearance = min(self.report.min_wall_clearance,
                                                 float(clear.min()))

    def check_obs(self, obs: Mapping[str, np.ndarray], agents: Sequence[str], where: str) -> None:
        env = self.env
        if set(obs) != set(agents):
            raise self.fail(f"observations for {sorted(obs)}, expected {sorted(agents)}", where)
        for agent, o in obs.items():
            space = env.observation_space(agent)
            if not (isinstance(o, np.ndarray) and o.dtype == np.float32
                    and o.shape == space.shape):
                raise self.fail(f"{agent}'s observation is {type(o).__name__} "
                                f"{getattr(o, 'dtype', '')} {getattr(o, 'shape', '')}", where)
            if not np.isfinite(o).all():
                bad = np.flatnonzero(~np.isfinite(o))[:5].tolist()
                raise self.fail(f"{agent}'s observation is not finite at {bad}", where)
            if not space.contains(o):
                out = np.flatnonzero((o < space.low) | (o > space.high))[:5].tolist()
                raise self.fail(f"{agent}'s observation outside observation_space at {out}",
                                where)
        state = env.state()
        if not (np.isfinite(state).all() and env.state_space.contains(state)):
            raise self.fail("state() not finite or outside state_space", where)

    def check_infos(self, infos: Mapping[str, Any], agents: Sequence[str], where: str) -> None:
        if set(infos) != set(agents):
            raise self.fail(f"infos for {sorted(infos)}, expected {sorted(agents)}", where)
        for agent, info in infos.items():
            if self.env.config.info_format == "flat":
                if set(info) != self.flat_keys or not all(
                        isinstance(v, (int, float)) and math.isfinite(v) for v in info.values()):
                    raise self.fail(f"{agent}'s flat info {info!r}", where)
            elif not {"time", "outcome", "waypoint_index", "contacts", "reward_terms"} <= set(
                    info):
                raise self.fail(f"{agent}'s info {info!r}", where)

    def check_step(self, before: Sequence[str], out: tuple, where: str) -> None:
        env = self.env
        obs, rewards, terms, truncs, infos = out
        for name, d in (("rewards", rewards), ("terminations", terms),
                        ("truncations", truncs)):
            if set(d) != set(before):
                raise self.fail(f"{name} for {sorted(d)}, expected {sorted(before)}", where)
        if not all(isinstance(r, float) and math.isfinite(r) for r in rewards.values()):
            raise self.fail(f"rewards {rewards!r}", where)
        self.check_obs(obs, before, where)
        self.check_infos(infos, before, where)
        ended = {a for a in before if terms[a] or truncs[a]}
        if set(env.agents) != set(before) - ended:
            raise self.fail(f"agents {env.agents} after {sorted(ended)} ended", where)
        if env.cycle >= env.config.max_cycles and env.agents:
            raise self.fail(f"agents {env.agents} left after max_cycles", where)
        idx = np.array([env.agent_index[a] for a in before], dtype=np.int64)
        new = env.team_state().positions
        self.check_positions(idx, self.pos, new, where)
        self.pos = new.copy()


def _try_bad(env: Any, checker: _Checker, kind: str, rng: np.random.Generator,
             where: str) -> None:
    """Step with an invalid action of `kind`: it must raise ActionError and change nothing."""
    state, time = env.state().tobytes(), env.team_state().time
    try:
        env.step(bad_action(kind, list(env.agents), rng))
    except ActionError:
        pass
    else:
        raise checker.fail(f"a {kind!r} action was accepted", where)
    if env.state().tobytes() != state or env.team_state().time != time:
        raise checker.fail(f"a rejected {kind!r} action changed the env", where)
    checker.report.bad_actions += 1


def run_case(case: FuzzCase, make_policies: Callable[[Any], Mapping[str, Any]] | None = None
             ) -> CaseReport:
    """Run `case` with every check of this module; raise `FuzzFailure` (naming the check, the
    step and a reproducer) on the first violation, or let an unexpected exception through.
    `make_policies(env)` (e.g. `planner.make_policies`) is needed for planner cases."""
    import mrenv

    env = mrenv.parallel_env(case.scenario, **dict(case.config))
    try:
        try:
            obs, infos = env.reset(seed=case.seed)
        except ScenarioError:
            return CaseReport(refused=True)
        rng = np.random.default_rng(case.action_seed)
        checker = _Checker(case, env)
        checker.check_obs(obs, env.possible_agents, "reset")
        checker.check_infos(infos, env.possible_agents, "reset")
        policies: Mapping[str, Any] = {}
        if case.planner:
            if make_policies is None:
                raise ValueError("a planner case needs make_policies (planner.make_policies)")
            policies = make_policies(env)
            for k, p in enumerate(policies.values()):
                p.reset(seed=case.seed + k)
        space = env.action_space(env.possible_agents[0])
        report = checker.report
        finished: list[str] = []
        for step in range(case.steps):
            where = f"step {step}"
            if not env.agents:
                break
            if case.bad_rate and rng.random() < case.bad_rate:
                _try_bad(env, checker, BAD_ACTIONS[int(rng.integers(len(BAD_ACTIONS)))], rng,
                         where)
            acts: dict[str, Any] = {}
            for agent in env.agents:
                if case.planner:
                    a = policies[agent].act(obs[agent])
                    if not (isinstance(a, np.ndarray) and a.shape == (2,)
                            and np.isfinite(a).all() and space.contains(a.astype(np.float32))):
                        raise checker.fail(f"planner {agent} returned {a!r}", where)
                    report.planner_actions += 1
                    acts[agent] = a
                elif case.actions == "sparse":
                    if rng.random() < 0.5:
                        acts[agent] = valid_action("uniform", rng)
                else:
                    acts[agent] = valid_action(case.actions, rng)
            if finished and rng.random() < 0.3:  # an action for a robot that already finished
                late = dict(acts, **{finished[0]: np.zeros(2)})
                if env.config.inactive_actions == "raise":
                    _expect_action_error(env, checker, late, where)
                else:
                    acts = late
            before = list(env.agents)
            out = env.step(acts)
            checker.check_step(before, out, where)
            obs = out[0]
            finished += [a for a in before if a not in env.agents]
            report.steps += 1
            report.robot_steps += len(before)
        if not env.agents:
            report.ended = True
            try:
                env.step({})
            except ActionError:
                pass
            else:
                raise checker.fail("step() on a finished episode was accepted", "end")
        team = env.team_state()
        for o in team.outcomes:
            report.counts[o] = report.counts.get(o, 0) + 1
        return report
    finally:
        env.close()


def _expect_action_error(env: Any, checker: _Checker, acts: Mapping[str, Any],
                         where: str) -> None:
    state = env.state().tobytes()
    try:
        env.step(acts)
    except ActionError:
        pass
    else:
        raise checker.fail("an action for a finished robot was accepted with "
                           "inactive_actions='raise'", where)
    if env.state().tobytes() != state:
        raise checker.fail("a rejected action for a finished robot changed the env", where)
    checker.report.bad_actions += 1
