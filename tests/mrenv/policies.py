"""Scripted policies for the tests: they read only their own observation, like any Policy."""

from __future__ import annotations

import numpy as np

from mrenv.observation import ObservationLayout


class GoalSeeker:
    """P-controller on velocity toward the next valid waypoint (holonomic robots).

    `detour` > 0 first heads for a point that far to the right of the midpoint between the start
    and the first waypoint: two robots swapping places then pass each other instead of colliding.
    """

    def __init__(self, layout: ObservationLayout, cruise: float = 0.75, gain: float = 2.0,
                 tau: float = 0.15, detour: float = 0.0) -> None:
        self.layout = layout
        self.cruise, self.gain, self.tau, self.detour = cruise, gain, tau, detour
        self.via: np.ndarray | None = None
        self.started = False

    def reset(self, seed: int | None = None) -> None:
        self.via, self.started = None, False

    def act(self, observation: np.ndarray) -> np.ndarray:
        f = self.layout.unpack(np.asarray(observation, dtype=np.float64))
        pos, vel = f["position"], f["velocity"]
        _, vmax, amax, _ = f["limits"]
        wps = f["waypoints"]
        valid = wps[:, 3] > 0.5
        target = wps[np.argmax(valid), :2] if valid.any() else pos
        if not self.started:
            self.started = True
            if self.detour > 0:
                d = target - pos
                right = np.array([d[1], -d[0]]) / max(np.hypot(*d), 1e-9)
                self.via = 0.5 * (pos + target) + self.detour * right
        if self.via is not None:
            if np.hypot(*(self.via - pos)) < 0.3:
                self.via = None
            else:
                target = self.via
        err = target - pos
        dist = np.hypot(*err)
        speed = min(self.cruise * vmax, self.gain * dist)
        v_des = err / max(dist, 1e-9) * speed
        a = (v_des - vel) / (self.tau * amax)
        norm = np.hypot(*a)
        if norm > 1.0:
            a = a / norm
        return a.astype(np.float32)


def seekers(env, **kw) -> dict[str, GoalSeeker]:
    return {a: GoalSeeker(env.layout, **kw) for a in env.possible_agents}


def drive(env, policies, seed=0, max_steps=1000):
    """Run an episode by hand; returns the per-step (obs, rewards, terms, truncs, infos)."""
    obs, _ = env.reset(seed=seed)
    for p in policies.values():
        p.reset(seed)
    trace = []
    while env.agents and len(trace) < max_steps:
        out = env.step({a: policies[a].act(obs[a]) for a in env.agents})
        trace.append(out)
        obs = out[0]
    return trace
