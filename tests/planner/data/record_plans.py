"""Record planner runs for the pipeline's regression test (`test_recorded_plans.py`).

`python tests/planner/data/record_plans.py` runs each case closed loop and stores, per step and
robot, the observation the planner saw and what it returned (plan coefficients, action, status).
The test replays the observations into fresh planners and asserts the same plans. Re-record only
when a change is meant to alter the plans, and say so in the commit.

Runs on daqp are bitwise reproducible. proxsuite's are not: the same QP solved by two solver
objects can differ in the last bits (its vectorised sums depend on where its buffers lie in
memory; measured 2e-13), which can move an iterate that stops at the solver's tolerance by up to
~1e-6, and warm starts carry that on; the test allows for it.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

import mrenv
from planner import PlannerConfig, make_policies

HERE = Path(__file__).resolve().parent
OUT = HERE / "recorded_plans.npz"
STEPS = 80



def before() -> PlannerConfig:
    """`best` as it was when the runs were recorded (options added since then turned off)."""
    return PlannerConfig.best().replace(
        trajectory={"initial_acceleration": "plan"},
        waypoints={"target": "beyond_horizon", "keep_right": False},
        regions={"obstacle_normals": "position", "overlap_margin": 1e-3, "slide": "none"},
        perception={"memory": 0.0, "bridge_rays": 0, "lost_peers": False,
                    "wall_end_memory": 0.0, "piece_shape": "circle"},
        deadlock={"time": 1.0, "angle": 0.8, "waypoints_while_escaping": True,
                  "waiting_speed": 0.0, "give_way": 0.0},
        guidance={"mode": "none"})


# name -> (planner config, env kwargs, seed); each one exercises a different set of components
CASES = {
    "paper_holonomic": (lambda: PlannerConfig.paper(), {"num_robots": 4}, 3),
    "paper_holonomic_daqp": (lambda: PlannerConfig.paper().replace(solver={"backend": "daqp"}),
                             {"num_robots": 4}, 3),
    "best_holonomic": (lambda: before(), {"num_robots": 6}, 1),
    "best_bezier_supporting": (
        lambda: before().replace(trajectory={"basis": "bezier"},
                                             regions={"mode": "supporting"}),
        {"num_robots": 4}, 2),
    "best_bezier_buffered_proxsuite": (
        lambda: before().replace(
            trajectory={"basis": "bezier"},
            solver={"backend": "proxsuite", "row_selection": False}),
        {"num_robots": 4}, 4),
    "best_turtlebot_mpc": (
        lambda: before(),
        {"num_robots": 4, "robot": "turtlebot3_burger", "arm_width": 2.0, "arm_length": 2.5}, 8),
    "paper_turtlebot_offset_free": (
        lambda: PlannerConfig.paper().replace(
            tracking={"diff_drive": "offset"},
            trajectory={"initial_acceleration": "free", "diff_drive_initial_acceleration": "free"}),
        {"num_robots": 4, "robot": "turtlebot3_burger", "arm_width": 2.0, "arm_length": 2.5}, 5),
    "best_deadlock_swap": (
        lambda: before().replace(deadlock={"time": 0.4}), {"num_robots": 6}, 0),
}
SCENARIO = {"best_deadlock_swap": "circle_swap"}


def config(name: str) -> PlannerConfig:
    """Case `name`'s config without a decision deadline: the runs were recorded before it
    existed, and with `budget=inf` the plans do not depend on the clock."""
    return CASES[name][0]().replace(deadline={"budget": math.inf})

LONGER = {"best_deadlock_swap": 150}  # the right-hand rule triggers after ~2 s


def record(name: str) -> dict[str, np.ndarray]:
    _, env_kwargs, seed = CASES[name]
    env = mrenv.parallel_env(SCENARIO.get(name, "intersection"), **env_kwargs)
    pols = make_policies(env, config(name))
    obs, _ = env.reset(seed=seed)
    for p in pols.values():
        p.reset(seed)
    agents = env.possible_agents
    n, D = len(agents), env.layout.size
    steps = LONGER.get(name, STEPS)
    O = np.full((steps, n, D), np.nan, np.float32)
    C = np.full((steps, n, pols[agents[0]].nv), np.nan)
    A = np.full((steps, n, 2), np.nan, np.float32)
    S = np.zeros((steps, n), dtype="U40")
    for t in range(steps):
        actions = {}
        for i, a in enumerate(agents):
            if a not in obs:
                continue
            O[t, i] = obs[a]
            actions[a] = pols[a].act(obs[a])
            plan = pols[a].last_plan
            C[t, i], A[t, i] = plan.coeffs, actions[a]
            st = plan.stats
            S[t, i] = f"{st.status}|{st.fallback}|{st.tracker}"
        obs, *_ = env.step(actions)
        if not obs:
            break
    return {f"{name}/obs": O, f"{name}/coeffs": C, f"{name}/actions": A, f"{name}/stats": S}


def replay(name: str, data: np.lib.npyio.NpzFile) -> dict[str, np.ndarray]:
    """Feed the recorded observations of case `name` to fresh planners (open loop)."""
    _, env_kwargs, seed = CASES[name]
    env = mrenv.parallel_env(SCENARIO.get(name, "intersection"), **env_kwargs)
    pols = make_policies(env, config(name))
    for p in pols.values():
        p.reset(seed)
    O = data[f"{name}/obs"]
    C, A = np.full(data[f"{name}/coeffs"].shape, np.nan), np.full(O.shape[:2] + (2,), np.nan,
                                                                    np.float32)
    S = np.zeros(O.shape[:2], dtype="U40")
    for t in range(O.shape[0]):
        for i, a in enumerate(env.possible_agents):
            if np.isnan(O[t, i, 0]):
                continue
            A[t, i] = pols[a].act(O[t, i])
            plan = pols[a].last_plan
            C[t, i] = plan.coeffs
            st = plan.stats
            S[t, i] = f"{st.status}|{st.fallback}|{st.tracker}"
    return {f"{name}/coeffs": C, f"{name}/actions": A, f"{name}/stats": S}


if __name__ == "__main__":
    names = sys.argv[1:] or list(CASES)
    data: dict[str, np.ndarray] = {}
    for name in names:
        data.update(record(name))
        st = data[f"{name}/stats"]
        print(name, {s: int((st == s).sum()) for s in np.unique(st) if s})
    np.savez_compressed(OUT, **data)
    print("wrote", OUT, OUT.stat().st_size // 1024, "KiB")
