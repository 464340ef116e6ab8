"""Named reward terms. Each term is a signed per-robot value; the reward is sum(weight * term).

| term        | value each step                                                         |
|-------------|-------------------------------------------------------------------------|
| `progress`  | decrease of the distance to the current waypoint (m)                    |
| `arrival`   | number of waypoints reached this step (the goal counts double)          |
| `collision` | minus the number of contacts that began this step (robots and statics)  |
| `lateness`  | minus dt while the current waypoint's timestamp has passed (s)          |
| `effort`    | minus the squared norm of the normalised action                         |

Weights come from `RewardConfig`; the terms are reported in `infos[agent]["reward_terms"]`.
"""

from __future__ import annotations

import numpy as np

from mrenv.config import RewardConfig

TERMS = ("progress", "arrival", "collision", "lateness", "effort")


def reward_terms(
    prev_dist: np.ndarray,
    dist: np.ndarray,
    reached: np.ndarray,
    reached_goal: np.ndarray,
    contacts: np.ndarray,
    late: np.ndarray,
    actions: np.ndarray,
    dt: float,
) -> dict[str, np.ndarray]:
    """Per-robot values (N,) of every term; see the module table."""
    return {
        "progress": prev_dist - dist,
        "arrival": reached.astype(np.float64) + reached_goal.astype(np.float64),
        "collision": -contacts.astype(np.float64),
        "lateness": -dt * late.astype(np.float64),
        "effort": -np.einsum("ij,ij->i", actions, actions),
    }


def total_reward(terms: dict[str, np.ndarray], weights: RewardConfig) -> np.ndarray:
    return sum(getattr(weights, name) * terms[name] for name in TERMS)
