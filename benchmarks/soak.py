"""Soak: >= 1 M env steps and >= 200 planner episodes back to back, memory measured.

    .venv/bin/python benchmarks/soak.py [--steps 1000000] [--planner-episodes 200]

Two phases in one process, each a user's loop that makes a new env (and new planners) every
episode and never calls `gc.collect()`:

1. env: episodes of every scenario in turn (its default team, `--max-cycles` steps, uniform
   random actions) until `--steps` env steps (calls of `env.step`) are done;
2. planner: `--planner-episodes` episodes of `mrenv.rollout(env, planner.make_policies(env))` on
   the intersection (`--robots` Fireflies, `--planner-cycles` steps at most).

The resident set size (RSS, /proc/self/status) is read after every episode. Each phase's
growth is its last RSS against its RSS after warm-up (the first `--warmup` of its episodes:
caches, compiled kernels and allocator arenas fill there); the target is < 5 %. The objects
that the cyclic collector had to free during each phase (gc callbacks) show whether anything
lives in reference cycles after warm-up (0 when envs and planners are freed by reference
counting alone).
"""

from __future__ import annotations

import argparse
import gc
import os
import resource
import time
from collections.abc import Callable
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from common import add_results_args, save_results  # noqa: E402
from tqdm import tqdm  # noqa: E402

SAMPLES = 10
"""RSS rows per phase in the table (besides the one after warm-up)."""


def rss_mb() -> float:
    """Resident set size of this process now (MB); the peak where /proc is missing."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


class CycleCounter:
    """Objects freed and collections run by the cyclic collector since `reset` (gc callback)."""

    def __init__(self) -> None:
        self.collected = 0
        self.collections = 0
        gc.callbacks.append(self._callback)

    def _callback(self, phase: str, info: dict) -> None:
        if phase == "stop":
            self.collected += info.get("collected", 0)
            self.collections += 1

    def reset(self) -> None:
        self.collected = self.collections = 0


def env_episode(k: int, scenarios: list[str], max_cycles: int) -> int:
    """One env episode (scenario k mod len, seed k, random actions); its env steps."""
    import mrenv

    env = mrenv.parallel_env(scenarios[k % len(scenarios)], max_cycles=max_cycles)
    rng = np.random.default_rng(k)
    env.reset(seed=k)
    steps = 0
    while env.agents:
        env.step({a: rng.uniform(-1.0, 1.0, 2) for a in env.agents})
        steps += 1
    env.close()
    return steps


def planner_episode(k: int, robots: int, max_cycles: int) -> int:
    """One planner episode on the intersection (new env and planners, seed k); its env steps."""
    import mrenv
    from planner import make_policies

    env = mrenv.parallel_env("intersection", num_robots=robots, max_cycles=max_cycles)
    res = mrenv.rollout(env, make_policies(env), seed=k)
    env.close()
    return int(res.steps)


def phase(name: str, run: Callable[[int], int], *, episodes: int | None, steps: int | None,
          warmup: float, counter: CycleCounter) -> dict:
    """Episodes `run(k)` until `episodes` episodes or `steps` env steps; RSS after each."""
    total = episodes if episodes is not None else steps
    bar = tqdm(total=total, unit="ep" if episodes is not None else "step", desc=name)
    rss, done_steps, freed, k = [], [], [], 0
    counter.reset()
    t0 = time.perf_counter()
    while (k < episodes) if episodes is not None else (sum(done_steps) < steps):
        n = run(k)
        done_steps.append(n)
        rss.append(rss_mb())
        freed.append((counter.collected, counter.collections))
        bar.update(1 if episodes is not None else n)
        k += 1
    bar.close()
    w = max(1, int(round(warmup * k)))
    base, last = rss[w - 1], rss[-1]
    picks = sorted({w - 1, *np.linspace(w - 1, k - 1, SAMPLES + 1).round().astype(int)})
    cum = np.cumsum(done_steps)
    return {"name": name, "episodes": k, "steps": int(cum[-1]), "seconds":
            time.perf_counter() - t0, "warmup": w, "base": base, "last": last,
            "peak": max(rss[w - 1:]), "growth": (last - base) / base,
            "first": rss[0], "collected": freed[-1][0] - freed[w - 1][0],
            "collections": freed[-1][1] - freed[w - 1][1],
            "rows": [(int(i) + 1, int(cum[i]), rss[i]) for i in picks]}


def main() -> None:
    import mrenv

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1_000_000, help="env steps of the env phase")
    ap.add_argument("--max-cycles", type=int, default=250, help="steps per env episode")
    ap.add_argument("--planner-episodes", type=int, default=200)
    ap.add_argument("--robots", type=int, default=4, help="team of the planner episodes")
    ap.add_argument("--planner-cycles", type=int, default=400)
    ap.add_argument("--warmup", type=float, default=0.05,
                    help="share of each phase's episodes before its baseline RSS")
    add_results_args(ap)
    args = ap.parse_args()
    scenarios = mrenv.scenario_names()
    counter = CycleCounter()
    start = rss_mb()
    phases = [
        phase("env", lambda k: env_episode(k, scenarios, args.max_cycles), episodes=None,
              steps=args.steps, warmup=args.warmup, counter=counter),
        phase("planner", lambda k: planner_episode(k, args.robots, args.planner_cycles),
              episodes=args.planner_episodes, steps=None, warmup=args.warmup, counter=counter),
    ]
    summary = [[p["name"], f"{p['episodes']:,}", f"{p['steps']:,}", f"{p['seconds']:.0f}",
                str(p["warmup"]), f"{p['first']:.1f}", f"{p['base']:.1f}", f"{p['last']:.1f}",
                f"{p['peak']:.1f}", f"{p['growth']:+.2%}", f"{p['collected']:,}",
                str(p["collections"])] for p in phases]
    head = ["phase", "episodes", "env steps", "s", "warm-up episodes", "RSS after 1st (MB)",
            "RSS after warm-up (MB)", "RSS at end (MB)", "peak after warm-up (MB)", "growth",
            "objects freed by the cyclic gc after warm-up", "automatic collections after warm-up"]
    samples = [[p["name"], f"{i:,}", f"{s:,}", f"{r:.1f}"] for p in phases
               for i, s, r in p["rows"]]
    for row in summary:
        print("| " + " | ".join(row) + " |")
    notes = (f"RSS {start:.1f} MB at start. Env phase: every scenario in turn "
             f"({', '.join(scenarios)}), its default team, {args.max_cycles} steps per "
             "episode, uniform random actions, a new env every episode. Planner phase: "
             "`mrenv.rollout(env, planner.make_policies(env))` on the intersection, "
             f"{args.robots} Fireflies, at "
             f"most {args.planner_cycles} steps, a new env and new planners every episode. "
             "No `gc.collect()` anywhere; growth: RSS at the end against RSS after warm-up "
             f"(the first {args.warmup:.0%} of the phase's episodes); target < 5 %. Objects "
             "freed by the cyclic gc: what Python's automatic collections found unreachable in "
             "reference cycles after the phase's warm-up (gc callbacks); the warm-up's first "
             "episodes import and compile (numba kernels, planner modules), which leaves "
             "cycles once.")
    save_results(args, "soak", [("", head, summary),
                                ("RSS during the run", ["phase", "episode", "env steps so far",
                                                        "RSS (MB)"], samples)],
                 notes=notes, align=[["l"] + ["r"] * (len(head) - 1), ["l", "r", "r", "r"]])


if __name__ == "__main__":
    main()
