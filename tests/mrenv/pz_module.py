"""Module-shaped factories for PettingZoo's `max_cycles_test`, which calls `mod.env(max_cycles=)`
and `mod.parallel_env(max_cycles=)`.

`for_scenario(name, **config)` returns a module object bound to one scenario; the module-level
`env` / `parallel_env` use the small default below.
"""

from __future__ import annotations

import types
from typing import Any

import mrenv

DEFAULT_SCENARIO = "circle_swap"
SMALL = {"num_robots": 3, "lidar": {"num_rays": 16}}


def parallel_env(scenario: str = DEFAULT_SCENARIO, **config: Any):
    return mrenv.parallel_env(scenario, **{**SMALL, **config})


def env(scenario: str = DEFAULT_SCENARIO, **config: Any):
    return mrenv.env(scenario, **{**SMALL, **config})


def for_scenario(name: str, **base: Any) -> types.ModuleType:
    """A module with `env()` and `parallel_env()` building scenario `name`."""
    mod = types.ModuleType(f"pz_module_{name}")
    mod.parallel_env = lambda **config: parallel_env(name, **{**base, **config})
    mod.env = lambda **config: env(name, **{**base, **config})
    return mod
