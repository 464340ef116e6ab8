"""pygame drawing of a scene snapshot: `rgb_array` frames and a `human` window, plus GIF/MP4 output.

A `Snapshot` is plain numpy data (walls, obstacles, robots, waypoints, lidar), so a recorded
episode can be re-rendered without the env. Policies may hand in `Overlay`s (a planned trajectory,
safe polygons, obstacle circles) through `env.set_overlays`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

PALETTE = [
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207),
]


@dataclass
class Overlay:
    """What a policy wants drawn for one robot: polylines (a plan), polygons (a safe region),
    circles (perceived obstacles). Coordinates in metres, world frame."""

    trajectory: np.ndarray | None = None  # (T, 2)
    polygons: Sequence[np.ndarray] = ()  # each (V, 2)
    circles: np.ndarray | None = None  # (M, 3) x, y, r
    label: str = ""


@dataclass
class Snapshot:
    """Everything drawn in one frame (plain arrays; picklable; what recordings store)."""

    time: float
    bounds: tuple[float, float, float, float]
    walls: np.ndarray
    circles: np.ndarray
    polygons: tuple[np.ndarray, ...]
    positions: np.ndarray
    headings: np.ndarray
    extents: np.ndarray
    is_box: np.ndarray
    active: np.ndarray
    waypoints: tuple[np.ndarray, ...]
    waypoint_index: np.ndarray
    lidar: np.ndarray | None = None
    ray_angles: np.ndarray | None = None
    contacts: int = 0
    extra: dict[str, Any] = field(default_factory=dict)


def snapshot(env: Any, with_lidar: bool = True) -> Snapshot:
    """Snapshot of a `MultiRobotEnv` or a PettingZoo wrapper of one (its ground truth, from
    `team_state()`; for drawing and recording only)."""
    from mrenv.team import base_env

    env = base_env(env)
    spec = env.scenario_spec
    team = env.team_state()
    return Snapshot(
        time=float(team.time),
        bounds=tuple(spec.bounds),
        walls=spec.walls,
        circles=spec.circles,
        polygons=spec.polygons,
        positions=team.positions,
        headings=team.headings,
        extents=team.extent,
        is_box=team.is_box,
        active=team.active,
        waypoints=tuple(team.route(i) for i in range(team.num_robots)),
        waypoint_index=team.waypoint_index,
        lidar=env.scan.copy() if with_lidar else None,
        ray_angles=np.asarray(env.layout.ray_angles) if with_lidar else None,
        contacts=int(team.robot_contacts.sum() + team.static_contacts.sum()),
    )


def _pygame():
    try:
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        import pygame
    except ImportError as exc:  # pragma: no cover - pygame is a core dependency
        raise ImportError("rendering needs pygame: pip install pygame") from exc
    return pygame


class Renderer:
    """Draws snapshots to an RGB array (`rgb_array`) or a window (`human`)."""

    def __init__(self, mode: str = "rgb_array", size: int = 600, fps: int = 25,
                 show_lidar: bool = True) -> None:
        self.mode = mode
        self.size = size
        self.fps = fps
        self.show_lidar = show_lidar
        self.pg = _pygame()
        self.pg.font.init()
        self._font = self.pg.font.SysFont(None, 16)
        self._window = None
        self._clock = None
        self._surface = self.pg.Surface((size, size))

    def _transform(self, bounds: tuple[float, float, float, float]):
        xmin, xmax, ymin, ymax = bounds
        scale = (self.size - 20) / max(xmax - xmin, ymax - ymin)
        cx, cy = 0.5 * (xmin + xmax), 0.5 * (ymin + ymax)
        half = 0.5 * self.size

        def to_px(p: np.ndarray) -> np.ndarray:
            p = np.asarray(p, dtype=np.float64)
            x = half + (p[..., 0] - cx) * scale
            y = half - (p[..., 1] - cy) * scale
            return np.stack((x, y), axis=-1)

        return to_px, scale

    def draw(self, snap: Snapshot, overlays: Mapping[str, Any] | None = None) -> np.ndarray | None:
        pg = self.pg
        surf = self._surface
        surf.fill((250, 250, 250))
        to_px, scale = self._transform(snap.bounds)
        for seg in snap.walls:
            a, b = to_px(seg[:2]), to_px(seg[2:])
            pg.draw.line(surf, (30, 30, 30), a, b, 3)
        for c in snap.circles:
            pg.draw.circle(surf, (110, 110, 110), to_px(c[:2]), max(1, c[2] * scale))
        for poly in snap.polygons:
            pg.draw.polygon(surf, (110, 110, 110), [tuple(p) for p in to_px(poly)])
        n = len(snap.positions)
        if self.show_lidar and snap.lidar is not None and snap.ray_angles is not None:
            for i in np.flatnonzero(snap.active):
                th = snap.headings[i] + snap.ray_angles
                ends = snap.positions[i] + snap.lidar[i][:, None] * np.column_stack(
                    (np.cos(th), np.sin(th)))
                o = to_px(snap.positions[i])
                for e in to_px(ends):
                    pg.draw.line(surf, (255, 205, 205), o, e, 1)
        for i in range(n):
            color = PALETTE[i % len(PALETTE)]
            wps = snap.waypoints[i]
            for k, w in enumerate(wps):
                done = k < snap.waypoint_index[i]
                p = to_px(w[:2])
                r = 5 if k == len(wps) - 1 else 3
                pg.draw.circle(surf, color, p, r, 0 if not done else 1)
                if snap.active[i] and not done:
                    txt = self._font.render(f"{w[2]:.1f}", True, color)
                    surf.blit(txt, (p[0] + 4, p[1] - 12))
        for agent, ov in (overlays or {}).items():
            i = int(str(agent).rsplit("_", 1)[-1]) if "_" in str(agent) else 0
            self._draw_overlay(ov, to_px, scale, PALETTE[i % len(PALETTE)])
        for i in range(n):
            if not snap.active[i]:
                continue
            color = PALETTE[i % len(PALETTE)]
            p = snap.positions[i]
            h = snap.headings[i]
            if snap.is_box[i]:
                hl, hw = 0.5 * snap.extents[i, 0], 0.5 * snap.extents[i, 1]
                c, s = math.cos(h), math.sin(h)
                corners = [p + np.array([sx * hl * c - sy * hw * s, sx * hl * s + sy * hw * c])
                           for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1))]
                pg.draw.polygon(surf, color, [tuple(q) for q in to_px(np.array(corners))])
                reach = hl
            else:
                reach = 0.5 * snap.extents[i, 0]
                pg.draw.circle(surf, color, to_px(p), max(2, reach * scale))
            tip = p + reach * np.array([math.cos(h), math.sin(h)])
            pg.draw.line(surf, (0, 0, 0), to_px(p), to_px(tip), 2)
        hud = self._font.render(f"t = {snap.time:5.2f} s   contacts {snap.contacts}", True,
                                (0, 0, 0))
        surf.blit(hud, (8, 6))
        if self.mode == "human":
            if self._window is None:
                pg.display.init()
                self._window = pg.display.set_mode((self.size, self.size))
                self._clock = pg.time.Clock()
            self._window.blit(surf, (0, 0))
            pg.event.pump()
            pg.display.flip()
            self._clock.tick(self.fps)
            return None
        return np.transpose(pg.surfarray.array3d(surf), (1, 0, 2)).copy()

    def _draw_overlay(self, ov: Any, to_px, scale: float, color: tuple[int, int, int]) -> None:
        pg = self.pg
        light = tuple(int(0.5 * c + 127) for c in color)
        for poly in getattr(ov, "polygons", ()) or ():
            if len(poly) >= 3:
                pg.draw.polygon(self._surface, light, [tuple(p) for p in to_px(poly)], 1)
        circles = getattr(ov, "circles", None)
        if circles is not None:
            for c in circles:
                pg.draw.circle(self._surface, (90, 90, 90), to_px(c[:2]), max(1, c[2] * scale), 1)
        traj = getattr(ov, "trajectory", None)
        if traj is not None and len(traj) >= 2:
            pg.draw.lines(self._surface, color, False, [tuple(p) for p in to_px(traj)], 2)

    def close(self) -> None:
        if self._window is not None:
            self.pg.display.quit()
            self._window = None


def write_video(frames: Iterable[np.ndarray], path: str | os.PathLike, fps: int = 25) -> str:
    """Write RGB frames to a GIF (by extension .gif) or an MP4 (needs imageio-ffmpeg)."""
    import imageio.v3 as iio

    frames = list(frames)
    if not frames:
        raise ValueError("write_video: no frames to write")
    path = os.fspath(path)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    if path.endswith(".gif"):
        iio.imwrite(path, np.stack(frames), duration=1000.0 / fps, loop=0)
    else:
        iio.imwrite(path, np.stack(frames), fps=fps)
    return path
