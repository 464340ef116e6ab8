"""What the benchmark scripts share: the ground intersection, a recording Policy wrapper and
the per-episode outcome numbers."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

# the Turtlebots' intersection: 2 m wide, 2.5 m long arms (the default one is for Fireflies)
GROUND_GEOMETRY = {"arm_width": 2.0, "arm_length": 2.5}


class Observed:
    """A Policy that runs `policy` and then calls `after(policy, observation)` on each act."""

    def __init__(self, policy: Any, after: Callable[[Any, np.ndarray], None]) -> None:
        self.policy, self.after = policy, after

    def reset(self, seed: int | None = None) -> None:
        self.policy.reset(seed)

    def act(self, observation: np.ndarray) -> np.ndarray:
        action = self.policy.act(observation)
        self.after(self.policy, observation)
        return action


def outcome(res: Any) -> dict[str, Any]:
    """Success count, contacts, episode length and the lateness of every reached waypoint of
    one `mrenv.EpisodeResult`."""
    return {"success": sum(r.success for r in res.robots),
            "robot_collisions": res.robot_collisions, "static_collisions": res.static_collisions,
            "late": [x for r in res.robots for x in r.lateness if np.isfinite(x)],
            "steps": res.steps}
