"""A PettingZoo ParallelEnv that draws a scenario and a team size at every reset (MAPPO training).

`MixedTeamEnv(mix, max_robots=12, env_config)` keeps one `mrenv` env per (scenario, robots)
entry of `mix` and, at each `reset`, draws an entry (by its weight) from its own seeded
generator. It always has `max_robots` possible agents `robot_0 ... robot_{max_robots-1}`: the
first `robots` take part, the others are absent from the start (not in `agents`; zero
observation at reset). Every agent sees the `EgoFeatures` of its own observation (fixed size:
the link's `max_peers` rows do not depend on the team size), and acts in the features' action
convention (`to_env_action`), so one parameter-shared actor drives every team size.

`state()` is the critic's input: the drawn env's `state()` padded to `max_robots` rows, scaled
to O(1) (positions and waypoints / `POSITION_SCALE`, velocities / `SPEED_SCALE`, time and time
left / `TIME_SCALE`), followed by a one-hot of the scenario and `robots / max_robots`.

Infos (numbers only, every agent at reset): `outcome` (`mrenv.OUTCOME_CODES`) and `contacts`
(robot and static contacts begun this step).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv

import mrenv
from baselines.features import EgoFeatures
from mrenv.env import OUTCOME_CODES
from mrenv.observation import STATE_ROBOT_COLS, STATE_ROBOT_FIELDS

POSITION_SCALE = 10.0
SPEED_SCALE = 2.0
TIME_SCALE = 30.0


def parse_mix(mix: Sequence[Mapping[str, Any]] | Sequence[Sequence[Any]]
              ) -> list[tuple[str, int, float]]:
    """(scenario, robots, weight) rows from dicts `{scenario, robots, weight}` or triples."""
    out = []
    for row in mix:
        if isinstance(row, Mapping):
            scen, n, w = row["scenario"], row["robots"], row.get("weight", 1.0)
        else:
            scen, n, w = row
        if scen not in mrenv.scenario_names():
            raise ValueError(f"mix: unknown scenario {scen!r}; allowed: {mrenv.scenario_names()}")
        if not (isinstance(n, int) and n >= 1) or not float(w) > 0:
            raise ValueError(f"mix: robots must be an int >= 1 and weight > 0, got {row!r}")
        out.append((str(scen), int(n), float(w)))
    if not out:
        raise ValueError("mix: needs at least one (scenario, robots, weight) entry")
    return out


class MixedTeamEnv(ParallelEnv):
    """Scenario and team size drawn per episode; `max_robots` agent slots (see module doc)."""

    metadata = {"name": "mrenv_mixed_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(self, mix: Sequence[Any], max_robots: int = 12,
                 env_config: Mapping[str, Any] | None = None,
                 features: Mapping[str, Any] | None = None, seed: int | None = None) -> None:
        self.mix = parse_mix(mix)
        self.max_robots = int(max_robots)
        too_big = [m for m in self.mix if m[1] > self.max_robots]
        if too_big:
            raise ValueError(f"mix entries {too_big} have more robots than max_robots="
                             f"{self.max_robots}")
        self.env_config = dict(env_config or {})
        self.scenarios = sorted({s for s, _, _ in self.mix})
        self._weights = np.array([w for _, _, w in self.mix]) / sum(w for _, _, w in self.mix)
        self._envs: dict[tuple[str, int], Any] = {}
        self.possible_agents = [f"robot_{i}" for i in range(self.max_robots)]
        self.agents: list[str] = []
        probe = self._env(*self.mix[0][:2])
        self.features = EgoFeatures(probe.layout, **dict(features or {}))
        for s, n, _ in self.mix:  # every entry must give the same feature size
            if EgoFeatures(self._env(s, n).layout, **dict(features or {})).size != \
                    self.features.size:
                raise ValueError(f"mix entry ({s}, {n}) gives another observation layout; "
                                 "use the same lidar / link / waypoint settings everywhere")
        self._obs_space = self.features.observation_space
        self._act_space = gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float32)
        k = len(STATE_ROBOT_FIELDS)
        self.state_size = 1 + self.max_robots * k + len(self.scenarios) + 1
        self.state_space = gymnasium.spaces.Box(-np.inf, np.inf, (self.state_size,), np.float32)
        self._rng = np.random.default_rng(seed)
        self.current: tuple[str, int] = self.mix[0][:2]
        self._raw: dict[str, np.ndarray] = {}

    def _env(self, scenario: str, robots: int) -> Any:
        key = (scenario, robots)
        if key not in self._envs:
            self._envs[key] = mrenv.parallel_env(scenario, num_robots=robots,
                                                 inactive_actions="ignore", **self.env_config)
        return self._envs[key]

    @property
    def env(self) -> Any:
        """The mrenv env of the current episode."""
        return self._env(*self.current)

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        return self._obs_space

    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        return self._act_space

    def reset(self, seed: int | None = None, options: dict | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        k = int(self._rng.choice(len(self.mix), p=self._weights))
        self.current = self.mix[k][:2]
        obs, _ = self.env.reset(seed=int(self._rng.integers(2**31)))
        self.agents = list(obs)
        self._raw = obs
        feats = self._features(obs)
        zero = np.zeros(self._obs_space.shape, np.float32)
        out = {a: feats.get(a, zero) for a in self.possible_agents}
        infos = {a: {"outcome": 0, "contacts": 0} for a in self.possible_agents}
        return out, infos

    def _features(self, raw: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        if not raw:
            return {}
        names = list(raw)
        f = self.features(np.stack([raw[a] for a in names]))
        return dict(zip(names, f))

    def step(self, actions: Mapping[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        live = [a for a in self.agents if a in actions]
        env_actions: dict[str, np.ndarray] = {}
        if live:
            raw = np.stack([self._raw[a] for a in live])
            act = np.stack([np.asarray(actions[a], dtype=np.float32) for a in live])
            env_actions = dict(zip(live, self.features.to_env_action(raw, act)))
        obs, rew, term, trunc, info = self.env.step(env_actions)
        self._raw = {a: obs[a] for a in self.env.agents}
        self.agents = list(self.env.agents)
        infos = {a: {"outcome": OUTCOME_CODES[i["outcome"]],
                     "contacts": int(sum(i["contacts"].values()))} for a, i in info.items()}
        return self._features(obs), rew, term, trunc, infos

    def state(self) -> np.ndarray:
        env = self.env
        s = env.state_layout.unpack(env.state())
        rows = np.zeros((self.max_robots, len(STATE_ROBOT_FIELDS)), np.float32)
        r = s["robots"].astype(np.float32).copy()
        c = STATE_ROBOT_COLS
        for name in ("px", "py", "wx", "wy"):
            r[:, c[name]] /= POSITION_SCALE
        for name in ("vx", "vy"):
            r[:, c[name]] /= SPEED_SCALE
        r[:, c["time_left"]] /= TIME_SCALE
        rows[:len(r)] = r
        onehot = np.zeros(len(self.scenarios), np.float32)
        onehot[self.scenarios.index(self.current[0])] = 1.0
        return np.concatenate(([s["time"] / TIME_SCALE], rows.ravel(), onehot,
                               [self.current[1] / self.max_robots])).astype(np.float32)

    def close(self) -> None:
        for env in self._envs.values():
            env.close()
