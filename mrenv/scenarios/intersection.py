"""The paper's intersection: a cross-road formed by walls, robots crossing to other arms."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mrenv.config import RobotSpec, check_positive
from mrenv.errors import ConfigError
from mrenv.scenarios.base import (
    Scenario,
    ScenarioSpec,
    grid_slots,
    register_scenario,
    timed_path,
    too_many,
)

# Outward unit vector of each arm: east, north, west, south.
ARMS = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])


def _right_of(u: np.ndarray) -> np.ndarray:
    """Unit vector to the right of direction u (u rotated by -90 degrees)."""
    return np.array([u[1], -u[0]])


def _assignable(pending: np.ndarray, free: np.ndarray, choices: list[int]) -> bool:
    """Whether `pending[a]` robots per arm can still get goals among `free[d]` slots per arm,
    each on an arm a + c (c in `choices`): Hall's condition over every set of source arms."""
    for mask in range(1, 16):
        arms = [a for a in range(4) if mask >> a & 1]
        reach = {(a + c) % 4 for a in arms for c in choices}
        if pending[arms].sum() > free[list(reach)].sum():
            return False
    return True


def intersection_walls(half_width: float, arm_length: float) -> np.ndarray:
    """12 segments: two sides per arm from the junction corner outward, and an end cap per arm."""
    w, e = half_width, half_width + arm_length
    walls = []
    for sx in (1.0, -1.0):
        for sy in (1.0, -1.0):
            walls.append([sx * w, sy * w, sx * e, sy * w])
            walls.append([sx * w, sy * w, sx * w, sy * e])
    walls += [[e, -w, e, w], [-e, -w, -e, w], [-w, e, w, e], [-w, -e, w, -e]]
    return np.array(walls, dtype=np.float64)


@register_scenario
class Intersection(Scenario):
    """Four walled arms meeting in a square junction (the paper's cross-road).

    Robots start in the incoming (right-hand) lane of a random arm, facing the junction, and
    must reach a slot in the outgoing lane of another arm. Waypoints: the mouth of the own arm,
    the mouth of the destination arm, then the goal, stamped at `speed_fraction * max_speed`
    after a random start delay in [0, start_jitter]. Spawn slots and goal slots never overlap.
    """

    name = "intersection"

    @dataclass(frozen=True)
    class Options:
        arm_width: float = 4.0
        arm_length: float = 5.0
        speed_fraction: float = 0.5
        start_jitter: float = 2.0
        routes: str = "any"  # 'any' | 'straight' | 'turns'
        slot_clearance: float = 0.3

        def __post_init__(self) -> None:
            for name in ("arm_width", "arm_length", "speed_fraction"):
                check_positive("intersection", name, getattr(self, name))
            if self.speed_fraction > 1.0:
                raise ConfigError(f"intersection.speed_fraction = {self.speed_fraction!r}; "
                                  "allowed: 0 < speed_fraction <= 1")
            if self.routes not in ("any", "straight", "turns"):
                raise ConfigError(f"intersection.routes = {self.routes!r}; allowed: "
                                  "'any', 'straight', 'turns'")
            if self.start_jitter < 0 or self.slot_clearance < 0:
                raise ConfigError("intersection.start_jitter and slot_clearance must be >= 0")

    def lane_slots(self, rmax: float) -> np.ndarray:
        """(M, 2) local slots (distance from centre along the arm, offset into the lane)."""
        o = self.options
        w = 0.5 * o.arm_width
        pitch = 2.0 * rmax + o.slot_clearance
        edge = rmax + 0.5 * o.slot_clearance
        return grid_slots(w + 0.5 + edge, w + o.arm_length - edge, edge, w - edge, pitch)

    def build(self, specs: Sequence[RobotSpec], rng: np.random.Generator) -> ScenarioSpec:
        o = self.options
        n = len(specs)
        w = 0.5 * o.arm_width
        rmax = max(s.bounding_radius for s in specs)
        local = self.lane_slots(rmax)
        capacity = 4 * len(local)
        if n > capacity:
            raise too_many(self.name, n, capacity,
                           f"arm_width={o.arm_width}, arm_length={o.arm_length}, robot radius "
                           f"{rmax:.2f} m: {len(local)} slots per lane")
        picks = rng.choice(capacity, size=n, replace=False)
        arm_of, slot_of = picks // len(local), picks % len(local)
        free_goals = [list(rng.permutation(len(local))) for _ in range(4)]
        choices = {"straight": [2], "turns": [1, 3], "any": [1, 2, 3]}[o.routes]
        # destinations are drawn so that the robots still to come can always be served
        pending = np.bincount(arm_of, minlength=4)

        starts = np.zeros((n, 2))
        headings = np.zeros(n)
        waypoints = []
        for i, spec in enumerate(specs):
            a = int(arm_of[i])
            u = ARMS[a]
            n_in = _right_of(-u)
            s, lat = local[slot_of[i]]
            starts[i] = s * u + lat * n_in
            headings[i] = math.atan2(-u[1], -u[0])
            pending[a] -= 1
            free = np.array([len(g) for g in free_goals])
            options = []
            for c in choices:
                d = (a + c) % 4
                if free[d]:
                    free[d] -= 1
                    if _assignable(pending, free, choices):
                        options.append(c)
                    free[d] += 1
            if not options:
                raise too_many(self.name, n, capacity, "no free goal slot on any allowed arm")
            dest = (a + int(rng.choice(options))) % 4
            ud = ARMS[dest]
            n_out = _right_of(ud)
            gs, glat = local[free_goals[dest].pop()]
            path = np.array([starts[i], w * u + lat * n_in, w * ud + glat * n_out,
                             gs * ud + glat * n_out])
            t0 = rng.uniform(0.0, o.start_jitter) if o.start_jitter > 0 else 0.0
            waypoints.append(timed_path(path, t0, o.speed_fraction * spec.max_speed))
        e = w + o.arm_length
        return ScenarioSpec(
            walls=intersection_walls(w, o.arm_length),
            starts=starts,
            headings=headings,
            waypoints=tuple(waypoints),
            bounds=(-e - 0.5, e + 0.5, -e - 0.5, e + 0.5),
        )
