"""mrenv: multi-robot PettingZoo environments on Pymunk physics.

    import mrenv
    env = mrenv.parallel_env("intersection", num_robots=8, render_mode="rgb_array")
    obs, infos = env.reset(seed=0)
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils.conversions import parallel_to_aec

from mrenv.config import (
    ROBOT_PRESETS,
    EnvConfig,
    LidarConfig,
    LinkConfig,
    RewardConfig,
    RobotSpec,
    robot_spec,
)
from mrenv.env import FLAT_INFO_KEYS, OUTCOME_CODES, MultiRobotEnv, RobotState
from mrenv.errors import ActionError, ConfigError, MrenvError, ScenarioError
from mrenv.observation import ObservationLayout, StateLayout
from mrenv.scenarios import scenario_names
from mrenv.team import TeamState, base_env

__version__ = "0.1.0"


def parallel_env(scenario: str = "intersection", render_mode: str | None = None,
                 **config: Any) -> MultiRobotEnv:
    """A native PettingZoo ParallelEnv for `scenario` (see `scenario_names()`).

    Keyword arguments are `EnvConfig` fields (num_robots, max_cycles, dt, substeps, robot, team,
    lidar, link, reward, ...) or the scenario's own options (e.g. arm_width for intersection);
    an unknown key raises ConfigError listing both sets.
    """
    return MultiRobotEnv(scenario=scenario, render_mode=render_mode, **config)


def env(scenario: str = "intersection", render_mode: str | None = None, **config: Any):
    """The AEC form of `parallel_env` (PettingZoo's parallel_to_aec conversion); `state()` and
    `state_space` pass through to the parallel env's."""
    return parallel_to_aec(parallel_env(scenario, render_mode=render_mode, **config))


SINGLE_AGENT_IDS: dict[str, str] = {
    name: f"mrenv/SingleAgent-{name}-v0" for name in scenario_names()
}
"""Gymnasium id of the single-agent wrapper (`baselines.single_agent.SingleAgentEnv`) per
scenario, registered on `import mrenv`: `gymnasium.make("mrenv/SingleAgent-intersection-v0",
num_robots=4)` (keywords as for `SingleAgentEnv`). Without importing mrenv first, prefix the
module: `gymnasium.make("mrenv:mrenv/SingleAgent-intersection-v0")`."""


def _register() -> None:
    import gymnasium
    import pettingzoo

    for name in scenario_names():
        for kind, fn in (("parallel", "parallel_env"), ("aec", "env")):
            try:
                pettingzoo.register(kind, f"mrenv/{name}-v0", entry_point=f"mrenv:{fn}",
                                    kwargs={"scenario": name})
            except Exception:  # already registered (re-import)
                pass
        # an entry-point string: nothing of baselines is imported until gymnasium.make
        if SINGLE_AGENT_IDS[name] not in gymnasium.registry:
            gymnasium.register(SINGLE_AGENT_IDS[name],
                               entry_point="baselines.single_agent:SingleAgentEnv",
                               kwargs={"scenario": name})


_register()

from mrenv.rollout import EpisodeResult, Policy, RandomPolicy, rollout  # noqa: E402
from mrenv.vector import MultiRobotVectorEnv, VectorConfig, vector_env  # noqa: E402

__all__ = [
    "ROBOT_PRESETS", "ActionError", "ConfigError", "EnvConfig", "EpisodeResult", "LidarConfig",
    "LinkConfig", "MrenvError", "MultiRobotEnv", "ObservationLayout", "Policy", "RandomPolicy",
    "RewardConfig", "RobotSpec", "RobotState", "ScenarioError", "TeamState", "base_env", "env",
    "parallel_env", "robot_spec", "rollout", "scenario_names",
    "FLAT_INFO_KEYS", "OUTCOME_CODES", "SINGLE_AGENT_IDS", "StateLayout",
    "MultiRobotVectorEnv", "VectorConfig", "vector_env",
]
