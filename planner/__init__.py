"""planner: the decentralized QP trajectory planner of Arvindh et al. as an mrenv Policy.

    import mrenv, planner
    env = mrenv.parallel_env("intersection", num_robots=8)
    policies = planner.make_policies(env, planner.PlannerConfig.paper())
    result = mrenv.rollout(env, policies, seed=0)
"""

from planner.config import PlannerConfig
from planner.mpc import UnicycleMPC
from planner.policy import Plan, PlanStats, QPPlanner, make_policies

__all__ = ["Plan", "PlanStats", "PlannerConfig", "QPPlanner", "UnicycleMPC", "make_policies"]
