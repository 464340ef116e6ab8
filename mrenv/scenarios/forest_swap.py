"""LSC-DR's forest benchmark: an antipodal swap on a circle through random static trees.

Also home of the settings that LSC-DR's 2D benchmarks (`forest_swap` and `maze`) share:
`BENCHMARK_ROBOT`, `EPISODE_SECONDS` and `benchmark_env`, which both scenarios give as their
`EnvConfig` defaults (`Scenario.env_defaults`): `mrenv.parallel_env("forest_swap")` is LSC-DR's
setting, and any key passed explicitly (`num_robots=6`, `robot="asctec_firefly"`) wins.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mrenv.config import RobotSpec, check, check_non_negative, check_positive
from mrenv.errors import ScenarioError
from mrenv.scenarios.base import (
    Scenario,
    ScenarioSpec,
    box_walls,
    register_scenario,
    timed_path,
    too_many,
)

BENCHMARK_ROBOT: dict[str, Any] = {
    "model": "holonomic", "shape": "circle", "radius": 0.15, "max_speed": 1.0, "max_accel": 2.0,
}
"""The robot of LSC-DR's 2D benchmarks, as `EnvConfig.robot` overrides (a dict of RobotSpec
fields)."""

EPISODE_SECONDS = 60.0
"""Episode length of LSC-DR's 2D benchmarks (s): `max_cycles = 60 / dt` (1500 at dt 0.04)."""

BENCHMARK_ROBOTS = 10
"""Team size of LSC-DR's 2D benchmarks."""


def benchmark_env(dt: float = 0.04) -> dict[str, Any]:
    """`EnvConfig` keywords of LSC-DR's 2D benchmarks: 10 robots of `BENCHMARK_ROBOT`,
    `dt` and a 60 s episode (`max_cycles = round(60 / dt)`).

    Use as `mrenv.parallel_env("maze", density="dense", **benchmark_env())`; later keywords
    override (`{**benchmark_env(), "num_robots": 6}`).
    """
    check_positive("benchmark_env", "dt", dt)
    return {"num_robots": BENCHMARK_ROBOTS, "robot": dict(BENCHMARK_ROBOT), "dt": dt,
            "max_cycles": max(1, round(EPISODE_SECONDS / dt))}


def _radius_range(where: str, name: str, value: Any) -> tuple[float, float]:
    """A validated (lo, hi) pair with 0 < lo <= hi, as a tuple of floats."""
    ok = (isinstance(value, (tuple, list)) and len(value) == 2
          and all(isinstance(v, (int, float)) and math.isfinite(v) for v in value)
          and 0 < value[0] <= value[1])
    check(ok, where, name, value, "(lo, hi) with 0 < lo <= hi")
    return (float(value[0]), float(value[1]))


class BenchmarkDefaults:
    """Mixin of LSC-DR's scenarios: their `EnvConfig` defaults are `benchmark_env`'s."""

    def env_defaults(self, dt: float) -> dict[str, Any]:
        defaults = benchmark_env(dt)
        del defaults["dt"]
        return defaults


@register_scenario
class ForestSwap(BenchmarkDefaults, Scenario):
    """Robots evenly spaced on a circle of `radius`, each going to the antipodal point, through
    `num_obstacles` random circular trees (radius drawn from `obstacle_radius`) that the robots
    know only through their lidar.

    The trees lie wholly inside the circle, at least `clearance` (surface to surface) from
    every start and goal, and at least `obstacle_gap` apart from each other (they never
    overlap). `rotate=True` turns the formation by a random angle each episode. The goal is
    the only waypoint, stamped at `speed_fraction * max_speed` along the straight line. A
    walled square arena lies `margin` beyond the robots.

    Defaults to LSC-DR's setting: 10 robots of `BENCHMARK_ROBOT` (radius 0.15 m, 1 m/s,
    2 m/s^2) and a 60 s episode (`benchmark_env`).
    """

    name = "forest_swap"

    @dataclass(frozen=True)
    class Options:
        radius: float = 4.0
        num_obstacles: int = 40
        obstacle_radius: tuple[float, float] = (0.15, 0.3)
        clearance: float = 0.3
        obstacle_gap: float = 0.0
        rotate: bool = True
        speed_fraction: float = 0.5
        margin: float = 1.0
        max_tries: int = 20000

        def __post_init__(self) -> None:
            w = "forest_swap"
            check_positive(w, "radius", self.radius)
            count = self.num_obstacles
            check(isinstance(count, int) and not isinstance(count, bool) and count >= 0, w,
                  "num_obstacles", count, "an int >= 0")
            object.__setattr__(self, "obstacle_radius",
                               _radius_range(w, "obstacle_radius", self.obstacle_radius))
            for name in ("clearance", "obstacle_gap", "margin"):
                check_non_negative(w, name, getattr(self, name))
            check(isinstance(self.rotate, bool), w, "rotate", self.rotate, "True or False")
            check(isinstance(self.speed_fraction, (int, float))
                  and 0 < self.speed_fraction <= 1, w, "speed_fraction",
                  self.speed_fraction, "0 < speed_fraction <= 1")
            check(isinstance(self.max_tries, int) and self.max_tries >= 1, w, "max_tries",
                  self.max_tries, "an int >= 1")

    def build(self, specs: Sequence[RobotSpec], rng: np.random.Generator) -> ScenarioSpec:
        o = self.options
        n = len(specs)
        rmax = max(s.bounding_radius for s in specs)
        chord = 2.0 * rmax + o.clearance  # neighbours on the circle keep `clearance` apart
        if n > 1 and 2.0 * o.radius * math.sin(math.pi / n) < chord:
            capacity = int(math.pi / math.asin(min(1.0, chord / (2.0 * o.radius))))
            raise too_many(self.name, n, capacity,
                           f"radius={o.radius} m, robot radius {rmax:.2f} m, "
                           f"clearance {o.clearance} m")
        phase = rng.uniform(0.0, 2.0 * math.pi) if o.rotate else 0.0
        angles = phase + 2.0 * math.pi * np.arange(n) / n
        unit = np.column_stack((np.cos(angles), np.sin(angles)))
        starts, goals = o.radius * unit, -o.radius * unit
        circles = self.place_trees(np.vstack((starts, goals)), rmax, rng)
        headings = angles + math.pi
        waypoints = tuple(
            timed_path(np.array([starts[i], goals[i]]), 0.0, o.speed_fraction * s.max_speed)
            for i, s in enumerate(specs)
        )
        h = o.radius + rmax + o.margin
        return ScenarioSpec(walls=box_walls(-h, h, -h, h), starts=starts, headings=headings,
                            waypoints=waypoints, bounds=(-h - 0.3, h + 0.3, -h - 0.3, h + 0.3),
                            circles=circles)

    def place_trees(self, keep_out: np.ndarray, rmax: float,
                    rng: np.random.Generator) -> np.ndarray:
        """(num_obstacles, 3) trees x, y, r by rejection sampling: inside the circle, clear of
        the discs of radius `rmax` around `keep_out` (starts and goals) by `clearance`, and
        `obstacle_gap` apart. Raises ScenarioError when `max_tries` draws do not place them."""
        o = self.options
        lo, hi = o.obstacle_radius
        trees = np.zeros((o.num_obstacles, 3))
        placed, tries = 0, 0
        while placed < o.num_obstacles:
            if tries >= o.max_tries:
                raise ScenarioError(
                    f"forest_swap: placed {placed} of num_obstacles={o.num_obstacles} trees in "
                    f"{o.max_tries} tries (radius={o.radius} m, obstacle_radius={(lo, hi)}, "
                    f"clearance={o.clearance} m, obstacle_gap={o.obstacle_gap} m); use fewer "
                    "or smaller trees or a larger radius")
            tries += 1
            r = rng.uniform(lo, hi)
            reach = o.radius - r  # the whole tree inside the circle
            if reach <= 0:
                continue
            rho, phi = reach * math.sqrt(rng.random()), rng.uniform(0.0, 2.0 * math.pi)
            c = np.array([rho * math.cos(phi), rho * math.sin(phi)])
            if np.any(np.hypot(*(keep_out - c).T) < r + rmax + o.clearance):
                continue
            other = trees[:placed]
            if np.any(np.hypot(*(other[:, :2] - c).T) < other[:, 2] + r + o.obstacle_gap):
                continue
            trees[placed] = (c[0], c[1], r)
            placed += 1
        return trees
