"""Random unknown circular and polygonal obstacles in a walled arena, random start/goal pairs."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mrenv.config import RobotSpec
from mrenv.errors import ConfigError, ScenarioError
from mrenv.scenarios.base import Scenario, ScenarioSpec, box_walls, register_scenario, timed_path


@register_scenario
class ObstacleField(Scenario):
    """A square arena with `num_obstacles` random obstacles (circles and convex polygons).

    Robots know obstacles only through their lidar. Starts and goals keep `clearance` from
    obstacles, walls and each other; each goal is at least `min_travel` from its start.
    """

    name = "obstacle_field"

    @dataclass(frozen=True)
    class Options:
        size: float = 12.0
        num_obstacles: int = 8
        obstacle_radius: tuple[float, float] = (0.3, 0.8)
        polygon_fraction: float = 0.5
        clearance: float = 0.3
        min_travel: float = 4.0
        speed_fraction: float = 0.5
        max_tries: int = 2000

        def __post_init__(self) -> None:
            if not self.size > 0:
                raise ConfigError(f"obstacle_field.size = {self.size!r}; allowed: > 0")
            if not (isinstance(self.num_obstacles, int) and self.num_obstacles >= 0):
                raise ConfigError(f"obstacle_field.num_obstacles = {self.num_obstacles!r}; "
                                  "allowed: an int >= 0")
            lo, hi = self.obstacle_radius
            if not 0 < lo <= hi:
                raise ConfigError(f"obstacle_field.obstacle_radius = {self.obstacle_radius!r}; "
                                  "allowed: (lo, hi) with 0 < lo <= hi")
            if not 0 <= self.polygon_fraction <= 1:
                raise ConfigError("obstacle_field.polygon_fraction must be in [0, 1]")
            if not 0 < self.speed_fraction <= 1:
                raise ConfigError("obstacle_field.speed_fraction must be in (0, 1]")

    def build(self, specs: Sequence[RobotSpec], rng: np.random.Generator) -> ScenarioSpec:
        o = self.options
        n = len(specs)
        h = 0.5 * o.size
        radii = np.array([s.bounding_radius for s in specs])
        circles, polygons, discs = [], [], []  # discs: (x, y, r) bounding every obstacle
        for _ in range(o.num_obstacles):
            r = rng.uniform(*o.obstacle_radius)
            c = rng.uniform(-h + r + 1.0, h - r - 1.0, size=2)
            if rng.random() < o.polygon_fraction:
                k = int(rng.integers(3, 7))
                phi = rng.uniform(0, 2 * math.pi) + 2 * math.pi * np.arange(k) / k
                polygons.append(c + r * np.column_stack((np.cos(phi), np.sin(phi))))
            else:
                circles.append([c[0], c[1], r])
            discs.append([c[0], c[1], r])
        obs = np.array(discs).reshape(-1, 3)

        def free(p: np.ndarray, r: float, taken: list[tuple[np.ndarray, float]]) -> bool:
            if np.any(np.abs(p) > h - r - o.clearance):
                return False
            if len(obs) and np.any(np.hypot(*(obs[:, :2] - p).T) < obs[:, 2] + r + o.clearance):
                return False
            return all(np.hypot(*(q - p)) >= r + rq + o.clearance for q, rq in taken)

        taken: list[tuple[np.ndarray, float]] = []
        starts, goals = np.zeros((n, 2)), np.zeros((n, 2))
        for i in range(n):
            for _ in range(o.max_tries):
                s = rng.uniform(-h, h, size=2)
                if free(s, radii[i], taken):
                    break
            else:
                raise ScenarioError(f"obstacle_field: no free start for robot {i} of {n} after "
                                    f"{o.max_tries} tries (size={o.size}, "
                                    f"num_obstacles={o.num_obstacles}); use fewer robots")
            taken.append((s, radii[i]))
            starts[i] = s
        goal_taken: list[tuple[np.ndarray, float]] = []
        for i in range(n):
            for _ in range(o.max_tries):
                g = rng.uniform(-h, h, size=2)
                if np.hypot(*(g - starts[i])) >= o.min_travel and free(g, radii[i], goal_taken):
                    break
            else:
                raise ScenarioError(f"obstacle_field: no free goal for robot {i} of {n} at least "
                                    f"{o.min_travel} m from its start after {o.max_tries} tries")
            goal_taken.append((g, radii[i]))
            goals[i] = g
        headings = np.arctan2(goals[:, 1] - starts[:, 1], goals[:, 0] - starts[:, 0])
        waypoints = tuple(
            timed_path(np.array([starts[i], goals[i]]), 0.0, o.speed_fraction * s.max_speed)
            for i, s in enumerate(specs)
        )
        return ScenarioSpec(walls=box_walls(-h, h, -h, h), starts=starts, headings=headings,
                            waypoints=waypoints, bounds=(-h - 0.3, h + 0.3, -h - 0.3, h + 0.3),
                            circles=np.array(circles).reshape(-1, 3), polygons=tuple(polygons))
