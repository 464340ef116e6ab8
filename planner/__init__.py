"""planner: the decentralized QP trajectory planner of Arvindh et al. as an mrenv Policy.

    import mrenv, planner
    env = mrenv.parallel_env("intersection", num_robots=8)
    policies = planner.make_policies(env)  # PlannerConfig(): the best preset
    result = mrenv.rollout(env, policies, seed=0)
"""

from planner.config import (
    CostConfig,
    DeadlineConfig,
    DeadlockConfig,
    FallbackConfig,
    GuidanceConfig,
    PerceptionConfig,
    PlannerConfig,
    RegionConfig,
    SolverConfig,
    TrackingConfig,
    TrajectoryConfig,
    WaypointConfig,
)
from planner.mpc import UnicycleMPC
from planner.policy import Plan, PlanStats, QPPlanner, make_policies

__all__ = [
    "CostConfig",
    "DeadlineConfig",
    "DeadlockConfig",
    "FallbackConfig",
    "GuidanceConfig",
    "PerceptionConfig",
    "Plan",
    "PlanStats",
    "PlannerConfig",
    "QPPlanner",
    "RegionConfig",
    "SolverConfig",
    "TrackingConfig",
    "TrajectoryConfig",
    "UnicycleMPC",
    "WaypointConfig",
    "make_policies",
]
