"""A single-agent Gymnasium view of an mrenv scenario: one learning robot, the rest scripted.

    env = SingleAgentEnv("intersection", num_robots=4)          # peers: goal seeking
    env = SingleAgentEnv("circle_swap", others="orca", num_robots=2)

The learning robot (`agent`, default `robot_0`) sees `EgoFeatures` of its own observation
(`features=None`: the raw flat observation) and acts through `EgoFeatures.to_env_action`; the
other robots are driven by `others`: a policy name for `baselines.make_policy_factory`, a dict
agent -> Policy, or a callable `env -> dict`. The episode ends when the learning robot is
terminated (arrived, or collided with `collision_terminates=True`) or truncated (`max_cycles`);
robots that finish before it simply leave. Reward and info are the learning robot's own.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import gymnasium
import numpy as np

import mrenv
from baselines.features import EgoFeatures


class SingleAgentEnv(gymnasium.Env):
    """One robot of a `MultiRobotEnv` as a `gymnasium.Env`; the other robots run `others`.

    Registered with Gymnasium per scenario on `import mrenv` (`mrenv.SINGLE_AGENT_IDS`):
    `gymnasium.make("mrenv/SingleAgent-intersection-v0", num_robots=4, render_mode="rgb_array")`.
    """

    metadata: dict[str, Any] = {
        "render_modes": list(mrenv.MultiRobotEnv.metadata["render_modes"]),
        "render_fps": mrenv.MultiRobotEnv.metadata["render_fps"],
    }

    def __init__(self, scenario: str = "intersection", agent: str = "robot_0",
                 others: str | Mapping[str, Any] | Callable[[Any], Mapping[str, Any]] = (
                     "goal_seeking"),
                 features: str | None = "ego", render_mode: str | None = None,
                 **config: Any) -> None:
        self.env = mrenv.parallel_env(scenario, render_mode=render_mode, **config)
        if agent not in self.env.possible_agents:
            raise ValueError(f"agent = {agent!r}; allowed: {self.env.possible_agents}")
        self.agent = agent
        self.render_mode = render_mode
        self.metadata = dict(self.env.metadata)
        self.features = EgoFeatures(self.env.layout) if features == "ego" else None
        self.observation_space = (self.features.observation_space if self.features is not None
                                  else self.env.observation_space(agent))
        self.action_space = self.env.action_space(agent)
        if isinstance(others, str):
            from baselines import make_policy_factory

            pols = make_policy_factory(others, self.env)
        elif isinstance(others, Mapping):
            pols = dict(others)
        else:
            pols = dict(others(self.env))
        self.others = {a: p for a, p in pols.items() if a != agent}
        missing = [a for a in self.env.possible_agents if a != agent and a not in self.others]
        if missing:
            raise ValueError(f"SingleAgentEnv: no policy for agents {missing}")
        self._obs: dict[str, np.ndarray] = {}

    def _view(self, raw: np.ndarray) -> np.ndarray:
        if self.features is None:
            return np.asarray(raw, dtype=np.float32)
        return self.features(raw)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        env_seed = int(self.np_random.integers(0, 2**31 - 1))
        obs, infos = self.env.reset(seed=env_seed, options=options)
        for i, a in enumerate(self.env.possible_agents):
            if a in self.others:
                self.others[a].reset(env_seed + i)
        self._obs = obs
        return self._view(obs[self.agent]), dict(infos[self.agent])

    def step(self, action: np.ndarray):
        raw = self._obs[self.agent]
        act = np.asarray(action, dtype=np.float32)
        if self.features is not None:
            act = self.features.to_env_action(raw, act)
        actions = {self.agent: act}
        for a in self.env.agents:
            if a != self.agent:
                actions[a] = self.others[a].act(self._obs[a])
        obs, rew, term, trunc, info = self.env.step(actions)
        self._obs = obs
        return (self._view(obs[self.agent]), float(rew[self.agent]), bool(term[self.agent]),
                bool(trunc[self.agent]), dict(info[self.agent]))

    def render(self):
        return self.env.render()

    def close(self) -> None:
        self.env.close()
