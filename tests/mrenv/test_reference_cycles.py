"""Envs are freed by reference counting alone: no reference cycles, so a user's loop that makes
a new env per episode does not grow until a late full collection (mrenv/world.py, 'No reference
cycles')."""

from __future__ import annotations

import gc
import pickle
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import pytest

import mrenv
from mrenv.world import World


@contextmanager
def no_automatic_gc() -> Iterator[None]:
    """Keep the collector off inside the block, after a young-generation collection: what the
    block allocates stays in generation 0, so `gc.collect(0)` at its end finds every cycle it
    left, without a full collection's walk over the whole suite's heap."""
    gc.collect(0)
    gc.disable()
    try:
        yield
    finally:
        gc.enable()


def episode(scenario: str, steps: int = 4, render: bool = False, **config: Any) -> None:
    """An env of `scenario`: reset, a few steps pushing every robot (into walls and each other),
    a second reset (a new physics world), one more step, then dropped without `close()`."""
    env = mrenv.parallel_env(scenario, render_mode="rgb_array" if render else None, **config)
    env.reset(seed=0)
    for _ in range(steps):
        if not env.agents:
            break
        env.step({a: np.ones(2) for a in env.agents})
    if render:
        env.render()
    env.reset(seed=1)
    env.step({a: -np.ones(2) for a in env.agents})


def garbage_of(make: Callable[[], None]) -> int:
    """Objects a full collection frees after `make()` ran (warmed up once, so that caches
    filled on first use do not count)."""
    make()
    with no_automatic_gc():
        make()
        return gc.collect(0)


@pytest.mark.parametrize("scenario", mrenv.scenario_names())
def test_an_env_of_every_scenario_leaves_no_reference_cycles(scenario: str) -> None:
    assert garbage_of(lambda: episode(scenario)) == 0


@pytest.mark.parametrize("config", [
    {"robot": "turtlebot3_burger", "collision_terminates": True},  # diff drive, robots retire
    {"team": ("asctec_firefly", "turtlebot3_waffle", "asctec_neo", "turtlebot3_burger"),
     "lidar": {"rate_hz": 5.0, "noise_std": 0.02, "dropout": 0.3},
     "link": {"latency_s": 0.2, "dropout": 0.5, "comm_range": 4.0, "silent": (1,)},
     "info_format": "flat", "inactive_actions": "ignore"},
], ids=["diff_drive_retiring", "mixed_team_faults"])
def test_envs_with_other_teams_and_sensors_leave_no_reference_cycles(config: dict) -> None:
    assert garbage_of(lambda: episode("intersection", steps=30, **config)) == 0


def test_a_rendered_env_leaves_no_reference_cycles() -> None:
    assert garbage_of(lambda: episode("maze", render=True)) == 0


def test_a_closed_world_is_empty_and_close_is_idempotent() -> None:
    env = mrenv.parallel_env("doorway")
    env.reset(seed=0)
    world: World = env.world
    world.close()
    world.close()
    assert not world.space.shapes and not world.space.bodies
    env.reset(seed=0)  # a new world: the env goes on
    env.step({a: np.zeros(2) for a in env.agents})


def test_a_pickled_env_leaves_no_reference_cycles_and_steps_on() -> None:
    def make() -> None:
        env = mrenv.parallel_env("intersection")
        env.reset(seed=0)
        env.step({a: np.ones(2) for a in env.agents})
        copy = pickle.loads(pickle.dumps(env))
        del env
        copy.step({a: np.ones(2) for a in copy.agents})

    assert garbage_of(make) == 0
