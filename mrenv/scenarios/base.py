"""Scenario base class, registry and the geometry helpers the scenarios share.

A scenario only builds geometry and samples tasks: it returns a `ScenarioSpec` (walls, unknown
obstacles, start poses and time-stamped waypoints), drawing all randomness from the generator it
is handed. The environment turns that into physics.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from mrenv.config import RobotSpec, from_dict
from mrenv.errors import ConfigError, ScenarioError


@dataclass(frozen=True)
class ScenarioSpec:
    """Everything a scenario decides for one episode (SI units, world frame).

    walls: (S, 4) segments x1, y1, x2, y2. circles: (C, 3) x, y, r. polygons: convex vertex
    arrays (V, 2). starts: (N, 2); headings: (N,); waypoints: one (W_i, 3) array x, y, t per robot.
    bounds: xmin, xmax, ymin, ymax of the drawable area.
    """

    walls: np.ndarray
    starts: np.ndarray
    headings: np.ndarray
    waypoints: tuple[np.ndarray, ...]
    bounds: tuple[float, float, float, float]
    circles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    polygons: tuple[np.ndarray, ...] = ()

    def polygon_segments(self) -> np.ndarray:
        """Edges of every polygon as (E, 4) segments."""
        segs = [np.concatenate((p, np.roll(p, -1, axis=0)), axis=1) for p in self.polygons]
        return np.concatenate(segs) if segs else np.zeros((0, 4))


_REGISTRY: dict[str, type[Scenario]] = {}


def register_scenario(cls: type[Scenario]) -> type[Scenario]:
    """Class decorator: make a Scenario subclass available under `cls.name`."""
    _REGISTRY[cls.name] = cls
    return cls


def scenario_names() -> list[str]:
    """Names of every registered scenario."""
    return sorted(_REGISTRY)


def make_scenario(name: str, options: Mapping[str, Any] | None = None) -> Scenario:
    if name not in _REGISTRY:
        raise ConfigError(f"unknown scenario {name!r}; allowed: {scenario_names()}")
    cls = _REGISTRY[name]
    return cls(from_dict(cls.Options, dict(options or {}), where=f"{name} options"))


class Scenario:
    """Base class: subclasses set `name`, an `Options` frozen dataclass and `build`."""

    name: ClassVar[str] = ""

    @dataclass(frozen=True)
    class Options:
        pass

    def env_defaults(self, dt: float) -> dict[str, Any]:
        """`EnvConfig` keys this scenario changes from the env's defaults (a benchmark's robot,
        team size or episode length); what the user passes wins. `dt` is the control period
        the env will use."""
        return {}

    def __init__(self, options: Any) -> None:
        self.options = options

    def build(self, specs: Sequence[RobotSpec], rng: np.random.Generator) -> ScenarioSpec:
        raise NotImplementedError


# --- shared helpers -------------------------------------------------------------------------------
def grid_slots(xmin: float, xmax: float, ymin: float, ymax: float, pitch: float) -> np.ndarray:
    """Centres of a square grid of `pitch` fitting in the box (may be empty)."""
    nx = int(math.floor((xmax - xmin) / pitch + 1e-9)) + 1 if xmax >= xmin else 0
    ny = int(math.floor((ymax - ymin) / pitch + 1e-9)) + 1 if ymax >= ymin else 0
    if nx <= 0 or ny <= 0:
        return np.zeros((0, 2))
    x0 = 0.5 * (xmin + xmax) - 0.5 * (nx - 1) * pitch
    y0 = 0.5 * (ymin + ymax) - 0.5 * (ny - 1) * pitch
    gx, gy = np.meshgrid(x0 + pitch * np.arange(nx), y0 + pitch * np.arange(ny), indexing="ij")
    return np.stack((gx.ravel(), gy.ravel()), axis=1)


def timed_path(points: np.ndarray, start_time: float, speed: float) -> np.ndarray:
    """Waypoints (W, 3): the points after the first, stamped at constant `speed` from start_time."""
    seg = np.hypot(*np.diff(points, axis=0).T)
    times = start_time + np.cumsum(seg) / speed
    return np.column_stack((points[1:], times))


def box_walls(xmin: float, xmax: float, ymin: float, ymax: float) -> np.ndarray:
    """Four wall segments around a rectangle."""
    return np.array([
        [xmin, ymin, xmax, ymin], [xmax, ymin, xmax, ymax],
        [xmax, ymax, xmin, ymax], [xmin, ymax, xmin, ymin],
    ], dtype=np.float64)


def check_clearance(starts: np.ndarray, radii: np.ndarray, what: str) -> None:
    """Raise ScenarioError if any two discs overlap."""
    d = np.hypot(*(starts[:, None, :] - starts[None, :, :]).transpose(2, 0, 1))
    need = radii[:, None] + radii[None, :]
    np.fill_diagonal(d, np.inf)
    bad = np.argwhere(d < need)
    if len(bad):
        i, j = bad[0]
        raise ScenarioError(
            f"{what}: robots {i} and {j} overlap (distance {d[i, j]:.3f} m < {need[i, j]:.3f} m)"
        )


def too_many(name: str, n: int, capacity: int, detail: str) -> ScenarioError:
    return ScenarioError(
        f"{name}: {n} robots do not fit; this geometry holds at most {capacity} ({detail})"
    )
