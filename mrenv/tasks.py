"""Time-stamped waypoint tasks: progress through the list, arrival times and lateness.

Each robot has an ordered list of waypoints (x, y, t). A waypoint counts as reached when the robot
centre comes within `waypoint_tolerance` of it (`goal_tolerance` for the last one); lateness is
arrival time minus the waypoint's timestamp (negative when early).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


class TaskTracker:
    """Waypoint progress of a team, vectorised over robots (lists padded to the longest)."""

    def __init__(
        self,
        waypoints: Sequence[np.ndarray],
        waypoint_tolerance: float,
        goal_tolerance: float,
    ) -> None:
        n = len(waypoints)
        self.count = np.array([len(w) for w in waypoints], dtype=np.int64)
        if (self.count < 1).any():
            raise ValueError("every robot needs at least one waypoint")
        wmax = int(self.count.max())
        self.points = np.zeros((n, wmax, 3))
        for i, w in enumerate(waypoints):
            self.points[i, : len(w)] = w
            self.points[i, len(w):] = w[-1]  # padding repeats the goal
        self.index = np.zeros(n, dtype=np.int64)
        self.arrival = np.full((n, wmax), np.nan)
        self.tol_wp = float(waypoint_tolerance)
        self.tol_goal = float(goal_tolerance)

    @property
    def done(self) -> np.ndarray:
        """Robots that reached their final waypoint."""
        return self.index >= self.count

    def target(self) -> np.ndarray:
        """(N, 3) current waypoint of each robot (the goal once done)."""
        idx = np.minimum(self.index, self.count - 1)
        return self.points[np.arange(len(idx)), idx]

    def distance(self, pos: np.ndarray) -> np.ndarray:
        tgt = self.target()
        return np.hypot(pos[:, 0] - tgt[:, 0], pos[:, 1] - tgt[:, 1])

    def update(self, pos: np.ndarray, time: float | np.ndarray, active: np.ndarray,
               dist: np.ndarray | None = None) -> np.ndarray:
        """Advance past every waypoint reached at `time`; returns the count reached per robot.

        `time` is one float, or one per robot (N,) (robots of several worlds stacked, as
        `mrenv.vector` does). `dist` may pass in `distance(pos)` when the caller has it already.
        """
        per_robot = np.ndim(time) > 0
        reached = np.zeros(len(pos), dtype=np.int64)
        rows = np.arange(len(pos))
        for k in range(self.points.shape[1]):
            live = active & ~self.done
            if not live.any():
                break
            d = dist if (k == 0 and dist is not None) else self.distance(pos)
            last = self.index == self.count - 1
            tol = np.where(last, self.tol_goal, self.tol_wp)
            hit = live & (d <= tol)
            if not hit.any():
                break
            self.arrival[rows[hit], self.index[hit]] = time[hit] if per_robot else time
            self.index[hit] += 1
            reached += hit
        return reached

    def upcoming(self, time: float | np.ndarray, k: int) -> np.ndarray:
        """(N, k, 4) rows x, y, time left, valid for the next k waypoints of each robot; `time`
        one float or one per robot (N,)."""
        if np.ndim(time) > 0:
            time = np.asarray(time)[:, None]
        n, wmax = self.points.shape[:2]
        idx = self.index[:, None] + np.arange(k)[None, :]
        valid = idx < self.count[:, None]
        pts = self.points[np.arange(n)[:, None], np.minimum(idx, wmax - 1)]
        out = np.zeros((n, k, 4))
        out[..., 0:2] = pts[..., 0:2]
        out[..., 2] = pts[..., 2] - time
        out[..., 3] = valid
        out[~valid] = 0.0
        return out

    def lateness(self, i: int) -> np.ndarray:
        """Arrival minus timestamp for each waypoint of robot i (nan where not reached)."""
        c = self.count[i]
        return self.arrival[i, :c] - self.points[i, :c, 2]
