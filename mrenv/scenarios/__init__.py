"""Scenario registry: each scenario builds geometry and samples tasks, nothing else."""

from mrenv.scenarios import circle_swap, doorway, intersection, obstacle_field  # noqa: F401
from mrenv.scenarios.base import (
    Scenario,
    ScenarioSpec,
    make_scenario,
    register_scenario,
    scenario_names,
)

__all__ = ["Scenario", "ScenarioSpec", "make_scenario", "register_scenario", "scenario_names"]
