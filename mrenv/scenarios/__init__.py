"""Scenario registry: each scenario builds geometry and samples tasks, nothing else."""

from mrenv.scenarios import (  # noqa: F401
    circle_swap,
    doorway,
    forest_swap,
    intersection,
    maze,
    obstacle_field,
)
from mrenv.scenarios.base import (
    Scenario,
    ScenarioSpec,
    make_scenario,
    register_scenario,
    scenario_names,
)

__all__ = ["Scenario", "ScenarioSpec", "make_scenario", "register_scenario", "scenario_names"]
