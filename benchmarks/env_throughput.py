"""Environment throughput: agent-steps per second on one core, random actions.

    .venv/bin/python benchmarks/env_throughput.py [--steps 2000] [--repeats 5]

Intersection with 8, 16 and 32 robots (arms lengthened so 32 fit), 64-ray lidar computed every
step, default peer link. Prints the median of the repeats and, as a reference measured in the
same process, the cost of the lidar alone and of pymunk's own ray queries for the same scans.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from common import add_results_args, save_results  # noqa: E402

import mrenv  # noqa: E402
import mrenv.sensors  # noqa: E402


def make(n: int) -> mrenv.MultiRobotEnv:
    return mrenv.parallel_env("intersection", num_robots=n, max_cycles=10**9,
                              arm_length=5.0 if n <= 16 else 9.0, lidar={"num_rays": 64})


def throughput(n: int, steps: int, repeats: int, seed: int = 0) -> tuple[float, float]:
    env = make(n)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    space = env.action_space(env.possible_agents[0])
    rates = []
    for _ in range(repeats):
        actions = rng.uniform(-1, 1, size=(steps, n, 2)).astype(np.float32)
        agent_steps = 0
        t0 = time.perf_counter()
        for k in range(steps):
            if not env.agents:
                env.reset()
            agent_steps += len(env.agents)
            env.step({a: actions[k, env.agent_index[a]] for a in env.agents})
        rates.append(agent_steps / (time.perf_counter() - t0))
    assert space.contains(actions[0, 0])
    return statistics.median(rates), 1e6 * n / statistics.median(rates)


def lidar_reference(n: int, repeats: int = 200) -> tuple[float, float]:
    """Microseconds per full team scan: batched numpy vs pymunk segment_query_first per ray."""
    env = make(n)
    env.reset(seed=0)
    segs, so, circles, co = env.scene_primitives()
    theta = env.heading[:, None] + env.lidar.angles[None, :]
    t0 = time.perf_counter()
    for _ in range(repeats):
        mrenv.sensors.cast_rays(env.pos, theta, env.config.lidar.range, segs, circles, so, co)
    numpy_us = 1e6 * (time.perf_counter() - t0) / repeats
    rng_ = env.config.lidar.range
    reps = max(1, repeats // 20)
    t0 = time.perf_counter()
    for _ in range(reps):
        for i in range(n):
            for th in theta[i]:
                end = env.pos[i] + rng_ * np.array([np.cos(th), np.sin(th)])
                env.world.segment_query_first(i, env.pos[i], end)
    pymunk_us = 1e6 * (time.perf_counter() - t0) / reps
    return numpy_us, pymunk_us


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=5)
    add_results_args(ap)
    args = ap.parse_args()
    rates, lidar = [], []
    print(f"{'robots':>6} {'agent-steps/s':>14} {'us/env-step':>14}")
    for n in (8, 16, 32):
        rate, us = throughput(n, args.steps, args.repeats)
        print(f"{n:>6} {rate:>14,.0f} {us:>14.1f}")
        rates.append([n, f"{rate:,.0f}", f"{us:.1f}"])
    print("\nlidar, one scan of the whole team (64 rays each), mean of repeats:")
    for n in (8, 32):
        np_us, pm_us = lidar_reference(n)
        print(f"  {n:>2} robots: numpy {np_us:8.1f} us   pymunk per-ray {pm_us:9.1f} us   "
              f"ratio {pm_us / np_us:5.1f}x")
        lidar.append([n, f"{np_us:.1f}", f"{pm_us:.1f}", f"{pm_us / np_us:.1f}x"])
    save_results(args, "env_throughput", [
        (f"Agent-steps per second, median of {args.repeats} x {args.steps} steps",
         ["robots", "agent-steps/s", "us/env-step"], rates),
        ("Lidar, one scan of the whole team (64 rays each), mean of repeats",
         ["robots", "numpy (us)", "pymunk per-ray (us)", "ratio"], lidar)],
        notes="Intersection, random actions, 64-ray lidar every step, one process. Timings "
              "depend on the machine and its load: compare within one run.",
        align=[["r", "r", "r"], ["r", "r", "r", "r"]])


if __name__ == "__main__":
    main()
