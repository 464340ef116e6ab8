"""TeamState: a read-only picture of the whole team at one instant, and `base_env` to reach it.

`env.team_state()` is the public way to read the env's ground truth (positions, sizes, contacts,
outcomes, waypoint progress) for evaluation and drawing; nothing of it is part of an observation.
Every array is indexed by robot (`possible_agents` order) and is read-only; the arrays are copies
or views of episode constants, so a state taken earlier does not change when the env steps on.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from mrenv.env import MultiRobotEnv


def readonly(a: np.ndarray) -> np.ndarray:
    """`a` marked read-only (in place; pass a copy when the original must stay writeable)."""
    a.flags.writeable = False
    return a


def readonly_copy(a: np.ndarray, dtype: Any = None) -> np.ndarray:
    """A read-only copy of `a`."""
    return readonly(np.array(a, dtype=dtype, copy=True))


@dataclass(frozen=True, eq=False)
class TeamState:
    """Ground truth of every robot (active or not) at `time`; shapes use N robots, W waypoints.

    Waypoint rows are padded to the longest route (padding repeats the goal, with nan arrival and
    lateness); `route(i)` gives robot i's own rows.
    """

    time: float
    """Episode time (s)."""
    cycle: int
    """Control steps taken since reset."""
    possible_agents: tuple[str, ...]
    """Agent names, in the index order of every array."""
    positions: np.ndarray
    """(N, 2) centre (m)."""
    velocities: np.ndarray
    """(N, 2) velocity (m/s)."""
    accelerations: np.ndarray
    """(N, 2) mean acceleration over the last step (m/s^2)."""
    headings: np.ndarray
    """(N,) heading (rad)."""
    omegas: np.ndarray
    """(N,) yaw rate (rad/s)."""
    radius: np.ndarray
    """(N,) bounding radius of the footprint (m)."""
    extent: np.ndarray
    """(N, 2) footprint length, width (m); a circle gives its diameter twice."""
    is_box: np.ndarray
    """(N,) bool, box footprint (else circle)."""
    active: np.ndarray
    """(N,) bool, still in the episode (in `env.agents`)."""
    outcomes: tuple[str, ...]
    """Per robot 'running', 'arrived', 'collided' or 'timeout'."""
    robot_contacts: np.ndarray
    """(N,) robot-robot contacts that began so far (a contact counts for both robots)."""
    static_contacts: np.ndarray
    """(N,) robot-static (walls, obstacles) contacts that began so far."""
    waypoints: np.ndarray
    """(N, W, 3) waypoint x, y, timestamp t (m, s), padded."""
    waypoint_count: np.ndarray
    """(N,) number of real waypoints of each robot."""
    waypoint_index: np.ndarray
    """(N,) index of the next waypoint to reach (== waypoint_count once the goal is reached)."""
    arrival: np.ndarray
    """(N, W) time each waypoint was reached (nan where not reached)."""
    lateness: np.ndarray
    """(N, W) arrival minus timestamp (s, negative when early; nan where not reached)."""

    @property
    def num_robots(self) -> int:
        return len(self.possible_agents)

    @property
    def arrived(self) -> np.ndarray:
        """(N,) bool, reached the final waypoint."""
        return readonly(self.waypoint_index >= self.waypoint_count)

    def index(self, agent: str | int) -> int:
        """Row of `agent` (a name, or an index passed through)."""
        if isinstance(agent, str):
            return self.possible_agents.index(agent)
        return int(agent)

    def route(self, agent: str | int) -> np.ndarray:
        """(W_i, 3) the real waypoints of one robot (a read-only view)."""
        i = self.index(agent)
        return self.waypoints[i, : self.waypoint_count[i]]

    def route_lateness(self, agent: str | int) -> np.ndarray:
        """(W_i,) lateness at each real waypoint of one robot (nan where not reached)."""
        i = self.index(agent)
        return self.lateness[i, : self.waypoint_count[i]]


def base_env(env: Any) -> MultiRobotEnv:
    """The `MultiRobotEnv` under any PettingZoo wrappers (`.unwrapped`, else the `.env` chain).

    Raises TypeError when there is none.
    """
    from mrenv.env import MultiRobotEnv

    seen = 0
    cur = env
    while not isinstance(cur, MultiRobotEnv):
        inner = getattr(cur, "unwrapped", None)
        if inner is None or inner is cur:
            inner = next((getattr(cur, k) for k in ("env", "aec_env", "par_env")
                          if hasattr(cur, k)), None)
        seen += 1
        if inner is None or inner is cur or seen > 64:
            raise TypeError(f"{type(env).__name__} is not a MultiRobotEnv nor a wrapper of one")
        cur = inner
    return cur
