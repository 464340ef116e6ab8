"""Recorded episodes: a digest of every output of every step, for bit-identity across changes.

    .venv/bin/python tests/mrenv/data/record_episodes.py   # rewrites recorded_episodes.npz

`EPISODES` runs a few seeded episodes over several scenarios and configs (box and circle robots,
lidar rate / noise / dropout / partial field of view, an imperfect link, silent robots, robots
that leave, flat infos) with seeded actions: random ones, or a noisy steer toward the next
waypoint so that robots arrive and leave. Every step's observations, rewards, terminations,
truncations, infos and `state()` are reduced to one 64-bit digest each (sha256 of their bytes
and `repr`, so value types count too). `tests/mrenv/test_recorded_episodes.py` replays and
compares. Re-record only for an intended change of behaviour, and say so in the commit.

Floating-point results depend on the machine's libraries (BLAS kernels, libm): the file was
recorded with this repository's venv on x86-64 Linux.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
from typing import Any

import numpy as np

import mrenv

DATA = Path(__file__).resolve().parent / "recorded_episodes.npz"
OUTPUTS = ("obs", "rewards", "terminations", "truncations", "infos", "state")

# name -> (scenario, config, episodes, policy); each episode after the first resets without a
# seed, so the env's own generator carries over as it does in training.
EPISODES: dict[str, tuple[str, dict[str, Any], int, str]] = {
    "intersection_8": ("intersection", {"num_robots": 8, "max_cycles": 150,
                                        "lidar": {"num_rays": 64}}, 2, "random"),
    "intersection_8_seek": ("intersection", {"num_robots": 8, "max_cycles": 300,
                                             "lidar": {"num_rays": 64}}, 1, "seek"),
    "intersection_burger": ("intersection", {"num_robots": 6, "max_cycles": 120,
                                             "robot": "turtlebot3_burger", "arm_width": 2.0,
                                             "arm_length": 2.5}, 1, "seek"),
    "circle_swap_mixed": ("circle_swap", {"num_robots": 4, "max_cycles": 200, "jitter": 0.2,
                                          "team": ("turtlebot3_burger", "asctec_firefly",
                                                   "turtlebot3_waffle", "asctec_neo")},
                          1, "seek"),
    "doorway": ("doorway", {"num_robots": 4, "max_cycles": 150}, 1, "seek"),
    "obstacle_field": ("obstacle_field", {"num_robots": 5, "max_cycles": 120,
                                          "num_obstacles": 10}, 1, "random"),
    "lidar_faults": ("intersection", {"num_robots": 5, "max_cycles": 100,
                                      "lidar": {"num_rays": 48, "rate_hz": 5.0,
                                                "noise_std": 0.03, "dropout": 0.1}},
                     1, "random"),
    "lidar_fov": ("obstacle_field", {"num_robots": 4, "max_cycles": 80,
                                     "lidar": {"num_rays": 33, "fov": 3.0, "range": 4.0}},
                  1, "seek"),
    "link_faults": ("circle_swap", {"num_robots": 6, "max_cycles": 120,
                                    "link": {"latency_s": 0.12, "dropout": 0.3, "noise_std": 0.05,
                                             "comm_range": 3.0, "rate_hz": 12.5,
                                             "max_peers": 4, "silent": (1,),
                                             "silent_after": 1.0}}, 1, "seek"),
    "flat_collide": ("intersection", {"num_robots": 8, "max_cycles": 200, "info_format": "flat",
                                      "collision_terminates": True,
                                      "inactive_actions": "ignore"}, 2, "seek"),
}


def _digest(*parts: bytes) -> int:
    h = hashlib.sha256()
    for p in parts:
        h.update(len(p).to_bytes(8, "little"))
        h.update(p)
    return int.from_bytes(h.digest()[:8], "little")


def digests(obs: dict[str, np.ndarray], rest: tuple[Any, ...], state: np.ndarray) -> list[int]:
    """One digest per entry of `OUTPUTS` for one step's outputs (reset: rest = (infos,))."""
    o = [a.encode() + str(v.dtype).encode() + str(v.shape).encode() + v.tobytes()
         for a, v in obs.items()]
    if len(rest) == 1:  # reset: no rewards, terminations or truncations
        rest = ({}, {}, {}, rest[0])
    return [_digest(*o), *(_digest(repr(d).encode()) for d in rest),
            _digest(str(state.dtype).encode(), state.tobytes())]


def _seek(env: Any, obs: dict[str, np.ndarray], rng: np.random.Generator) -> dict[str, Any]:
    """Steer toward the next waypoint (read from the observation), with noise."""
    lay = env.layout
    out = {}
    for agent in env.agents:
        f = lay.unpack(obs[agent])
        d = f["waypoints"][0, 0:2] - f["position"]
        if f["limits"][0] > 0.5:  # diff drive: (v, omega) from the heading error
            c, s = f["heading"]
            err = math.atan2(d[1] * c - d[0] * s, d[0] * c + d[1] * s)
            a = np.array([math.cos(err), 2.0 * err])
        else:
            a = 1.5 * d / max(float(np.hypot(*d)), 0.3) - 0.8 * f["velocity"]
        out[agent] = a + rng.normal(0.0, 0.4, 2)
    return out


def run(name: str) -> np.ndarray:
    """(steps, len(OUTPUTS)) uint64 digests of every episode of `EPISODES[name]`, in order."""
    scenario, config, episodes, policy = EPISODES[name]
    env = mrenv.parallel_env(scenario, **config)
    rng = np.random.default_rng(len(name))
    rows = []
    for ep in range(episodes):
        obs, infos = env.reset(seed=7 + len(name) if ep == 0 else None)
        rows.append(digests(obs, (infos,), env.state()))
        while env.agents:
            if policy == "random":
                acts = {a: rng.uniform(-1.2, 1.2, 2) for a in env.agents}
            else:
                acts = _seek(env, obs, rng)
            obs, *rest = env.step(acts)
            rows.append(digests(obs, tuple(rest), env.state()))
    return np.array(rows, dtype=np.uint64)


def main() -> None:
    out = {name: run(name) for name in EPISODES}
    np.savez_compressed(DATA, **out)
    for name, rows in out.items():
        print(f"{name:>22}: {len(rows)} steps")
    print(f"wrote {DATA}")


if __name__ == "__main__":
    main()
