"""Two rooms joined by a doorway narrower than two robots side by side; the teams swap rooms."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mrenv.config import RobotSpec, check_positive
from mrenv.errors import ConfigError
from mrenv.scenarios.base import (
    Scenario,
    ScenarioSpec,
    box_walls,
    grid_slots,
    register_scenario,
    timed_path,
    too_many,
)


@register_scenario
class Doorway(Scenario):
    """Rooms left and right of a wall at x = 0 with a gap of `door_factor` robot diameters.

    Even robots start in the left room, odd ones in the right; each must reach a slot in the other
    room. Waypoints: in front of the door, through it, then the goal. The door passages are
    scheduled one robot at a time, `headway` seconds apart, so the timestamps are achievable.
    """

    name = "doorway"

    @dataclass(frozen=True)
    class Options:
        room_width: float = 5.0
        room_height: float = 6.0
        door_factor: float = 1.6
        headway: float = 2.0
        speed_fraction: float = 0.5
        slot_clearance: float = 0.3

        def __post_init__(self) -> None:
            if not 1.0 < self.door_factor < 2.0:
                raise ConfigError(f"doorway.door_factor = {self.door_factor!r}; allowed: 1 < "
                                  "door_factor < 2 (a gap for one robot, not two abreast)")
            for name in ("room_width", "room_height", "headway", "speed_fraction"):
                check_positive("doorway", name, getattr(self, name))

    def build(self, specs: Sequence[RobotSpec], rng: np.random.Generator) -> ScenarioSpec:
        o = self.options
        n = len(specs)
        rmax = max(s.bounding_radius for s in specs)
        gap = o.door_factor * 2.0 * rmax
        W, H = o.room_width, 0.5 * o.room_height
        pitch = 2.0 * rmax + o.slot_clearance
        edge = rmax + o.slot_clearance
        right = grid_slots(1.0 + edge, W - edge, -H + edge, H - edge, pitch)
        left = right * np.array([-1.0, 1.0])
        n_left, n_right = (n + 1) // 2, n // 2
        if n > len(left):  # each room holds its starts and the other team's goals
            raise too_many(self.name, n, len(left),
                           f"room {W} x {o.room_height} m, robot radius {rmax:.2f} m")
        starts = np.zeros((n, 2))
        goals = np.zeros((n, 2))
        ls = rng.permutation(len(left))
        rs = rng.permutation(len(right))
        # starts and goals use disjoint slots on each side
        starts[0::2] = left[ls[:n_left]]
        goals[0::2] = right[rs[len(rs) - n_left:]]
        starts[1::2] = right[rs[:n_right]]
        goals[1::2] = left[ls[len(ls) - n_right:]]
        order = np.argsort(np.hypot(starts[:, 0], starts[:, 1]), kind="stable")
        waypoints: list[np.ndarray] = [np.zeros((0, 3))] * n
        d = rmax + 0.3
        door_free = -np.inf  # when the previous robot is scheduled in front of the door
        for i in order:
            side = np.sign(starts[i, 0])
            v = o.speed_fraction * specs[i].max_speed
            front, back = np.array([side * d, 0.0]), np.array([-side * d, 0.0])
            path = np.array([starts[i], front, back, goals[i]])
            t_front = np.hypot(*(front - starts[i])) / v
            door_free = max(t_front, door_free + o.headway)
            waypoints[i] = timed_path(path, door_free - t_front, v)
        walls = np.vstack((
            box_walls(-W, W, -H, H),
            [[0.0, -H, 0.0, -0.5 * gap], [0.0, 0.5 * gap, 0.0, H]],
        ))
        headings = np.where(starts[:, 0] < 0, 0.0, np.pi)
        return ScenarioSpec(walls=walls, starts=starts, headings=headings,
                            waypoints=tuple(waypoints),
                            bounds=(-W - 0.3, W + 0.3, -H - 0.3, H + 0.3))
