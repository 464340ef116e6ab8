"""Baselines for mrenv: RL agents (SB3, parameter-shared) and classical peers.

Every method is a `mrenv.rollout.Policy` (`reset(seed)`, `act(observation) -> action`) that sees
only its own robot's observation. `make_policy_factory(name, env)` builds one per agent:

| name | policy |
|---|---|
| `goal_seeking` | `GoalSeekingPolicy`: PD toward the next waypoint, no avoidance (the floor) |
| `orca` | `ORCAPolicy`: ORCA through pyrvo (RVO2), peers from the link, obstacles from lidar |
| `ppo` | `SB3Policy` with the committed checkpoint for the env's scenario and robot count |
| `mappo` | `MappoPolicy`: the committed MAPPO actor (one for every scenario and team size) |
| `mappo_shield` | the same actor behind an ORCA safety layer (`MappoPolicy(shield=True)`) |
| `random` | `mrenv.RandomPolicy`: uniform random actions |
| `qp` | the decentralized QP planner (`planner.make_policies`) |
"""

from __future__ import annotations

from typing import Any

from baselines.features import EgoFeatures
from baselines.goal_seeking import GoalSeekingPolicy

POLICY_NAMES = ("goal_seeking", "orca", "ppo", "mappo", "mappo_shield", "random", "qp")


def __getattr__(name: str) -> Any:
    # heavy / optional imports (torch, pyrvo) stay lazy
    if name == "ORCAPolicy":
        from baselines.orca import ORCAPolicy

        return ORCAPolicy
    if name == "SB3Policy":
        from baselines.sb3.policy import SB3Policy

        return SB3Policy
    if name == "SingleAgentEnv":
        from baselines.single_agent import SingleAgentEnv

        return SingleAgentEnv
    raise AttributeError(f"module 'baselines' has no attribute {name!r}")


def make_policy_factory(name: str, env: Any, **options: Any) -> dict[str, Any]:
    """One Policy per agent of `env` (a `mrenv.MultiRobotEnv`) for method `name`.

    `options` go to the policy constructor (`model_path=` for 'ppo', `checkpoint=` (a folder)
    for 'mappo', a `PlannerConfig` as `config=` for 'qp').
    """
    agents = list(env.possible_agents)
    if name == "goal_seeking":
        return {a: GoalSeekingPolicy(env.layout, **options) for a in agents}
    if name == "orca":
        from baselines.orca import ORCAPolicy

        options.setdefault("dt", env.config.dt)
        return {a: ORCAPolicy(env.layout, **options) for a in agents}
    if name == "ppo":
        from baselines.sb3.policy import make_sb3_policies

        return make_sb3_policies(env, **options)
    if name in ("mappo", "mappo_shield"):
        from baselines.mappo.policy import make_mappo_policies

        return make_mappo_policies(env, shield=name == "mappo_shield", **options)
    if name == "random":
        from mrenv.rollout import RandomPolicy

        return {a: RandomPolicy() for a in agents}
    if name == "qp":
        try:
            from planner.policy import make_policies
        except ImportError as exc:
            raise ImportError(
                f"policy 'qp' needs the `planner` package, which failed to import: {exc}. "
                "Install the project with its dependencies (pip install -e .)"
            ) from exc
        return dict(make_policies(env, options.get("config")))
    raise ValueError(f"unknown policy {name!r}; allowed: {list(POLICY_NAMES)}")


__all__ = [
    "POLICY_NAMES", "EgoFeatures", "GoalSeekingPolicy", "ORCAPolicy", "SB3Policy",
    "SingleAgentEnv", "make_policy_factory",
]
