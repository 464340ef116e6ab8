"""RLlib adapter: an mrenv scenario as an RLlib `MultiAgentEnv` (new API stack, ray 2.61).

    from ray.rllib.algorithms.ppo import PPOConfig
    from mrenv.integrations import rllib

    rllib.register()                                   # RLlib env name "mrenv"
    config = (PPOConfig()
              .environment("mrenv", env_config={"scenario": "intersection", "num_robots": 4})
              .multi_agent(policies={"shared"},
                           policy_mapping_fn=lambda agent_id, episode, **kw: "shared"))

`env_creator(config)` takes a dict: `scenario` (a name of `mrenv.scenario_names()`, default
"intersection"), `render_mode`, and any keyword of `mrenv.parallel_env` (`EnvConfig` fields and
the scenario's own options). The env is built with `info_format="flat"` (numeric infos) and
`inactive_actions="ignore"` unless the config says otherwise.

Episode ends (RLlib's `__all__`): a robot that arrives (or collides, with
`collision_terminates=True`) gets its last observation with `terminated=True`, then leaves
`agents` and appears in no later step, so RLlib never acts for it again. When the last robot
leaves, exactly one of `terminateds["__all__"]` and `truncateds["__all__"]` is True:
`truncateds` when any robot was cut by `max_cycles` on that step (so RLlib still bootstraps
their values), `terminateds` when every robot ended on its own. On the step where one robot
arrives as the others are truncated, each robot keeps its own flag.

RLlib 2.61's `MultiAgentEpisode` marks the whole episode terminated once every agent is done
and any one of them terminated (now or earlier), and then marks every robot of the last step
terminated too, so robots cut by `max_cycles` after a teammate arrived would not be
bootstrapped. Add `TimeoutsTruncated` to the algorithm's callbacks
(`config.callbacks(TimeoutsTruncated)`) to keep those robots truncated only (it reads the
`outcome` of their last info).

Importing this module imports Ray (the `ray` or `marl` extra).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields
from typing import Any

import gymnasium
import numpy as np

try:
    from ray.rllib.callbacks.callbacks import RLlibCallback
    from ray.rllib.env.multi_agent_env import MultiAgentEnv
except ImportError as exc:  # pragma: no cover - depends on the installed extras
    raise ImportError(
        "mrenv.integrations.rllib needs RLlib: pip install 'mrenv[ray]' (ray[rllib]==2.61.0)"
    ) from exc

import mrenv
from mrenv.config import EnvConfig
from mrenv.env import OUTCOME_CODES, MultiRobotEnv
from mrenv.errors import ConfigError
from mrenv.scenarios import make_scenario

DEFAULT_NAME = "mrenv"
"""The RLlib env name `register()` uses unless told otherwise."""
ADAPTER_DEFAULTS: dict[str, Any] = {"info_format": "flat", "inactive_actions": "ignore"}
"""Env options the adapter sets unless the config names them."""


def _allowed_keys(scenario: str) -> tuple[set[str], set[str]]:
    env_keys = {f.name for f in fields(EnvConfig)}
    scen_keys = {f.name for f in fields(make_scenario(scenario).Options)}
    return env_keys, scen_keys


def validate_config(config: Mapping[str, Any] | None) -> tuple[str, str | None, dict[str, Any]]:
    """(scenario, render_mode, env keywords) of an RLlib env config; raises `ConfigError`
    naming the bad key or value and what is allowed."""
    if config is None:
        config = {}
    if not isinstance(config, Mapping):
        raise ConfigError(f"rllib env config must be a dict, got {type(config).__name__}: "
                          f"{config!r}")
    cfg = dict(config)
    scenario = cfg.pop("scenario", "intersection")
    names = mrenv.scenario_names()
    if not isinstance(scenario, str) or scenario not in names:
        raise ConfigError(f"rllib env config: scenario = {scenario!r}; allowed: {names}")
    render_mode = cfg.pop("render_mode", None)
    allowed_modes = MultiRobotEnv.metadata["render_modes"]
    if render_mode is not None and render_mode not in allowed_modes:
        raise ConfigError(f"rllib env config: render_mode = {render_mode!r}; allowed: None, "
                          f"{allowed_modes}")
    env_keys, scen_keys = _allowed_keys(scenario)
    bad = sorted(k for k in cfg if not isinstance(k, str) or (k not in env_keys
                                                              and k not in scen_keys))
    if bad:
        raise ConfigError(
            f"rllib env config: unknown key(s) {bad} for scenario {scenario!r}; allowed: "
            f"'scenario', 'render_mode', env keys {sorted(env_keys)} and {scenario} keys "
            f"{sorted(scen_keys)}")
    return scenario, render_mode, {**ADAPTER_DEFAULTS, **cfg}


class MrenvMultiAgentEnv(MultiAgentEnv):
    """One `mrenv.MultiRobotEnv` as an RLlib `MultiAgentEnv` (see the module docstring).

    `par_env` is the wrapped PettingZoo env (its `layout`, `team_state()`, `state()` ...);
    `state()` and `state_space` pass through for centralised critics.
    """

    metadata: dict[str, Any] = dict(MultiRobotEnv.metadata)

    def __init__(self, config: Mapping[str, Any] | None = None) -> None:
        super().__init__()
        scenario, render_mode, kwargs = validate_config(config)
        try:
            self.par_env = mrenv.parallel_env(scenario, render_mode=render_mode, **kwargs)
        except ConfigError as exc:
            raise ConfigError(f"rllib env config: {exc}") from exc
        self.scenario = scenario
        self.render_mode = render_mode
        self.metadata = dict(self.par_env.metadata)
        self.possible_agents = list(self.par_env.possible_agents)
        self.agents = []
        self.observation_spaces = {a: self.par_env.observation_space(a)
                                   for a in self.possible_agents}
        self.action_spaces = {a: self.par_env.action_space(a) for a in self.possible_agents}
        self.state_space: gymnasium.spaces.Box = self.par_env.state_space

    def reset(self, *, seed: int | None = None, options: dict | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Observations and infos of every robot."""
        obs, infos = self.par_env.reset(seed=seed, options=options)
        self.agents = list(self.par_env.agents)
        return obs, infos

    def step(self, action_dict: Mapping[str, Any]) -> tuple[
        dict[str, np.ndarray], dict[str, float], dict[str, bool], dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """One step of the robots still in the episode; per-robot dicts keyed by the robots
        that acted, plus `__all__` in `terminateds` and `truncateds` (module docstring)."""
        obs, rewards, terms, truncs, infos = self.par_env.step(action_dict)
        self.agents = list(self.par_env.agents)
        over = not self.agents
        cut = any(truncs.values())
        terms["__all__"] = over and not cut
        truncs["__all__"] = over and cut
        return obs, rewards, terms, truncs, infos

    def state(self) -> np.ndarray:
        """The team's ground truth (`MultiRobotEnv.state`)."""
        return self.par_env.state()

    def render(self) -> np.ndarray | None:
        """The wrapped env's frame: an RGB array with `render_mode="rgb_array"`, drawn to the
        window with "human", None (and a warning) without a render mode."""
        return self.par_env.render()

    def close(self) -> None:
        self.par_env.close()


def _timed_out(info: Any) -> bool:
    if not isinstance(info, Mapping):
        return False
    outcome = info.get("outcome")
    return outcome in (OUTCOME_CODES["timeout"], "timeout") and not isinstance(outcome, bool)


class TimeoutsTruncated(RLlibCallback):
    """Robots whose episode ended at `max_cycles` (outcome "timeout") stay truncated, not
    terminated, in RLlib's episodes, so their last value is bootstrapped (module docstring)."""

    def on_episode_end(self, *, episode: Any, **kwargs: Any) -> None:
        for sa_episode in getattr(episode, "agent_episodes", {}).values():
            if not (sa_episode.is_terminated and sa_episode.is_truncated):
                continue
            try:
                info = sa_episode.get_infos(-1)
            except IndexError:
                continue
            if _timed_out(info):
                sa_episode.is_terminated = False


def env_creator(config: Mapping[str, Any] | None = None) -> MrenvMultiAgentEnv:
    """RLlib's env creator: `config` holds `scenario` plus `mrenv.parallel_env` keywords
    (RLlib passes an `EnvContext`, a dict); unknown keys or values raise `ConfigError`."""
    return MrenvMultiAgentEnv(config)


def register(name: str = DEFAULT_NAME) -> str:
    """Register `env_creator` with Ray Tune's registry as `name`; returns the name, for
    `AlgorithmConfig.environment(name, env_config={...})`."""
    if not isinstance(name, str) or not name:
        raise ConfigError(f"register(name={name!r}): expected a non-empty string")
    from ray.tune.registry import register_env

    register_env(name, env_creator)
    return name


__all__ = ["ADAPTER_DEFAULTS", "DEFAULT_NAME", "MrenvMultiAgentEnv", "TimeoutsTruncated",
           "env_creator", "register", "validate_config"]
