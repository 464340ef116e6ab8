"""Antipodal swap on a circle inside a walled square arena."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mrenv.config import RobotSpec
from mrenv.errors import ConfigError
from mrenv.scenarios.base import (
    Scenario,
    ScenarioSpec,
    box_walls,
    register_scenario,
    timed_path,
    too_many,
)


@register_scenario
class CircleSwap(Scenario):
    """Robots evenly spaced on a circle, each going to the antipodal point.

    `radius=None` picks the smallest circle with `spacing` between neighbours (at least 2 m).
    `jitter` moves each start by up to that many metres (and the angle slot by a matching
    amount), which breaks the perfect symmetry that deadlocks reciprocal methods.
    """

    name = "circle_swap"

    @dataclass(frozen=True)
    class Options:
        radius: float | None = None
        spacing: float = 0.4
        jitter: float = 0.0
        speed_fraction: float = 0.5
        margin: float = 1.0

        def __post_init__(self) -> None:
            if self.radius is not None and not self.radius > 0:
                raise ConfigError(f"circle_swap.radius = {self.radius!r}; allowed: > 0 or None")
            if not 0 < self.speed_fraction <= 1:
                raise ConfigError(f"circle_swap.speed_fraction = {self.speed_fraction!r}; "
                                  "allowed: 0 < speed_fraction <= 1")
            if self.jitter < 0 or self.spacing < 0 or self.margin < 0:
                raise ConfigError("circle_swap.jitter, spacing and margin must be >= 0")

    def build(self, specs: Sequence[RobotSpec], rng: np.random.Generator) -> ScenarioSpec:
        o = self.options
        n = len(specs)
        rmax = max(s.bounding_radius for s in specs)
        chord = 2.0 * rmax + o.spacing + 2.0 * o.jitter
        needed = chord / (2.0 * math.sin(math.pi / n)) if n > 1 else 0.0
        radius = o.radius if o.radius is not None else max(2.0, needed)
        if n > 1 and radius < needed:
            capacity = int(math.pi / math.asin(min(1.0, chord / (2.0 * radius))))
            raise too_many(self.name, n, capacity, f"radius={radius} m, robot radius {rmax:.2f} m")
        angles = 2.0 * math.pi * np.arange(n) / n
        starts = radius * np.column_stack((np.cos(angles), np.sin(angles)))
        if o.jitter > 0:
            r = o.jitter * np.sqrt(rng.random(n))
            phi = rng.uniform(0, 2 * math.pi, n)
            starts += np.column_stack((r * np.cos(phi), r * np.sin(phi)))
        goals = -radius * np.column_stack((np.cos(angles), np.sin(angles)))
        headings = np.arctan2(goals[:, 1] - starts[:, 1], goals[:, 0] - starts[:, 0])
        waypoints = tuple(
            timed_path(np.array([starts[i], goals[i]]), 0.0, o.speed_fraction * s.max_speed)
            for i, s in enumerate(specs)
        )
        h = radius + rmax + o.jitter + o.margin
        return ScenarioSpec(walls=box_walls(-h, h, -h, h), starts=starts, headings=headings,
                            waypoints=waypoints, bounds=(-h - 0.3, h + 0.3, -h - 0.3, h + 0.3))
