"""Policy protocol, `rollout()`, episode metrics and recordings.

A policy is any object with `reset(seed)` and `act(observation) -> action`; it sees only its own
robot's observation. `rollout` drives one episode with one policy per agent and returns an
`EpisodeResult` whose metrics every comparison in this project uses.
"""

from __future__ import annotations

import pickle
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from mrenv.team import base_env


@runtime_checkable
class Policy(Protocol):
    """What `rollout` drives: one instance per robot."""

    def reset(self, seed: int | None = None) -> None: ...

    def act(self, observation: np.ndarray) -> np.ndarray: ...


class RandomPolicy:
    """Uniform random actions in [-1, 1]^2 (a floor for comparisons)."""

    def __init__(self) -> None:
        self.rng = np.random.default_rng()

    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)

    def act(self, observation: np.ndarray) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, size=2).astype(np.float32)


@dataclass
class RobotMetrics:
    """Outcome of one robot in one episode (times in s, lengths in m)."""

    agent: str
    success: bool
    arrived: bool
    outcome: str
    robot_collisions: int
    static_collisions: int
    min_separation: float
    time_to_goal: float
    lateness: list[float]
    path_length: float
    straight_line: float
    rms_jerk: float
    timeout: bool


@dataclass
class EpisodeResult:
    """Per-robot metrics, episode aggregates and, when recorded, the frames of the episode."""

    scenario: str
    seed: int | None
    num_robots: int
    steps: int
    duration: float
    robots: list[RobotMetrics]
    decision_time_s: float
    wall_time_s: float
    frames: list[Any] = field(default_factory=list, repr=False)

    @property
    def success_rate(self) -> float:
        return float(np.mean([r.success for r in self.robots]))

    @property
    def robot_collisions(self) -> int:
        """Robot-robot contacts (each contact counted once, not once per robot)."""
        return sum(r.robot_collisions for r in self.robots) // 2

    @property
    def static_collisions(self) -> int:
        return sum(r.static_collisions for r in self.robots)

    @property
    def min_separation(self) -> float:
        return float(min(r.min_separation for r in self.robots))

    def summary(self) -> dict[str, float]:
        """Scalar aggregates of the episode (what comparisons tabulate)."""
        late = [x for r in self.robots for x in r.lateness if np.isfinite(x)]
        ratio = [r.path_length / r.straight_line for r in self.robots
                 if r.arrived and r.straight_line > 1e-6]
        return {
            "success_rate": self.success_rate,
            "robot_collisions": float(self.robot_collisions),
            "static_collisions": float(self.static_collisions),
            "timeout_rate": float(np.mean([r.timeout for r in self.robots])),
            "mean_lateness": float(np.mean(late)) if late else float("nan"),
            "p95_lateness": float(np.percentile(late, 95)) if late else float("nan"),
            "path_ratio": float(np.mean(ratio)) if ratio else float("nan"),
            "rms_jerk": float(np.mean([r.rms_jerk for r in self.robots])),
            "min_separation": self.min_separation,
            "decision_time_ms": 1e3 * self.decision_time_s,
            "steps": float(self.steps),
        }

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("frames")
        d["summary"] = self.summary()
        return d

    def save(self, path: str | Path) -> Path:
        """Pickle the result with its frames (re-render with `mrenv.rollout.render_recording`)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "wb") as fh:
            pickle.dump(self, fh)
        return path

    @staticmethod
    def load(path: str | Path) -> EpisodeResult:
        with open(path, "rb") as fh:
            return pickle.load(fh)


def _pairwise_gap(pos: np.ndarray, radius: np.ndarray, active: np.ndarray) -> np.ndarray:
    """Per robot, the smallest surface gap to any other active robot (inf when alone)."""
    d = np.hypot(pos[:, None, 0] - pos[None, :, 0], pos[:, None, 1] - pos[None, :, 1])
    gap = d - radius[:, None] - radius[None, :]
    mask = active[:, None] & active[None, :]
    np.fill_diagonal(mask, False)
    return np.where(mask, gap, np.inf).min(axis=1)


def rollout(
    env: Any,
    policies: Mapping[str, Policy] | Policy | Callable[[str], Policy],
    seed: int | None = None,
    record: bool = False,
    max_steps: int | None = None,
) -> EpisodeResult:
    """Run one episode of `env` (a `MultiRobotEnv`, or a PettingZoo parallel wrapper of one) and
    measure it.

    The episode is driven through `env` (so wrappers see every reset and step and the policies
    get the observations they return); the metrics come from the base env's `team_state()`.
    `policies` is a dict agent -> Policy, a single Policy shared by every robot (stateless ones
    only), or a factory agent -> Policy. Each policy is reset with `seed + robot index`. A policy
    that has `overlay()` gets it drawn when the env renders. `record=True` keeps a snapshot of
    every step in `result.frames` for re-rendering.
    """
    from mrenv.render import snapshot

    base = base_env(env)
    obs, _ = env.reset(seed=seed)
    agents = list(base.possible_agents)
    if isinstance(policies, Mapping):
        missing = [a for a in agents if a not in policies]
        if missing:
            raise ValueError(f"rollout: no policy for agents {missing}")
        pol = dict(policies)
    elif callable(policies) and not hasattr(policies, "act"):
        pol = {a: policies(a) for a in agents}
    else:
        pol = dict.fromkeys(agents, policies)
    for i, a in enumerate(agents):
        pol[a].reset(None if seed is None else seed + i)

    team = base.team_state()
    n = team.num_robots
    radius = team.radius
    min_sep = np.full(n, np.inf)
    path = np.zeros(n)
    start = team.positions
    acc_hist: list[np.ndarray] = []
    active_hist: list[np.ndarray] = []
    frames = [snapshot(base)] if record else []
    decide = 0.0
    decisions = 0
    steps = 0
    t_wall = time.perf_counter()
    limit = max_steps if max_steps is not None else base.config.max_cycles
    while env.agents and steps < limit:
        actions = {}
        t0 = time.perf_counter()
        for a in env.agents:
            actions[a] = pol[a].act(obs[a])
        decide += time.perf_counter() - t0
        decisions += len(actions)
        if base.render_mode is not None:  # overlays only matter to a renderer
            overlays = {a: pol[a].overlay() for a in env.agents if hasattr(pol[a], "overlay")}
            if overlays:
                base.set_overlays(overlays)
        was_active = team.active
        prev = team.positions
        obs, _, _, _, _ = env.step(actions)
        steps += 1
        team = base.team_state()
        path += np.where(was_active, np.hypot(*(team.positions - prev).T), 0.0)
        min_sep = np.minimum(min_sep, np.where(was_active, _pairwise_gap(
            team.positions, radius, was_active), np.inf))
        acc_hist.append(team.accelerations)
        active_hist.append(was_active)
        if record:
            frames.append(snapshot(base))
    wall = time.perf_counter() - t_wall

    robots = []
    acc = np.array(acc_hist) if acc_hist else np.zeros((0, n, 2))
    act = np.array(active_hist) if active_hist else np.zeros((0, n), dtype=bool)
    arrived_all = team.arrived
    for i, a in enumerate(agents):
        wps = team.route(i)
        arrived = bool(arrived_all[i])
        collisions = int(team.robot_contacts[i] + team.static_contacts[i])
        lateness = [float(x) for x in team.route_lateness(i)]
        steps_i = act[:, i]
        if steps_i.sum() >= 3:
            jerk = np.diff(acc[steps_i, i], axis=0) / base.config.dt
            rms_jerk = float(np.sqrt(np.mean(np.sum(jerk**2, axis=1))))
        else:
            rms_jerk = 0.0
        pts = np.vstack((start[i], wps[:, :2]))
        robots.append(RobotMetrics(
            agent=a,
            success=arrived and collisions == 0,
            arrived=arrived,
            outcome=team.outcomes[i],
            robot_collisions=int(team.robot_contacts[i]),
            static_collisions=int(team.static_contacts[i]),
            min_separation=float(min_sep[i]),
            time_to_goal=float(team.arrival[i, team.waypoint_count[i] - 1]),
            lateness=lateness,
            path_length=float(path[i]),
            straight_line=float(np.sum(np.hypot(*np.diff(pts, axis=0).T))),
            rms_jerk=rms_jerk,
            timeout=not arrived and team.outcomes[i] in ("timeout", "running"),
        ))
    return EpisodeResult(
        scenario=base.scenario_name, seed=seed, num_robots=n, steps=steps, duration=team.time,
        robots=robots, decision_time_s=decide / max(decisions, 1), wall_time_s=wall,
        frames=frames,
    )


def render_recording(result: EpisodeResult | str | Path, path: str | Path | None = None,
                     every: int = 1, fps: int = 25) -> list[np.ndarray]:
    """Re-render a recorded episode to frames, and to a GIF/MP4 when `path` is given."""
    from mrenv.render import Renderer, write_video

    if not isinstance(result, EpisodeResult):
        result = EpisodeResult.load(result)
    if not result.frames:
        raise ValueError("render_recording: the result holds no frames; rollout(record=True)")
    renderer = Renderer(mode="rgb_array")
    frames = [renderer.draw(s) for s in result.frames[::every]]
    if path is not None:
        write_video(frames, path, fps=max(1, fps // every))
    return frames
