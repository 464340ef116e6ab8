"""The tail of the planner's decision time: max and p99.9 of `QPPlanner.act` over long runs.

    .venv/bin/python benchmarks/decision_time.py [--steps 1500] [--seeds 2] [--robots 8 16]

Intersection, both presets, closed loop at 25 Hz, env and planners in this one process (one
core). Every `act` is timed from outside (`time.perf_counter` around the call), so the figure
includes everything the planner does. Each preset runs with its per-decision budget
(`PlannerConfig.deadline.budget`, default 20 ms) and, as the reference in the same run, with
the budget off (`budget=inf`). Reported per cell: median, p99, p99.9 and max (ms), the share of
decisions over the budget and over the 40 ms control period, and which fallback rungs the
deadline forced. The first decision of each robot (solver set-up) is included.

Single-threaded BLAS; timings on a shared machine are noisy (compare within one run only).
"""

from __future__ import annotations

import argparse
import math
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from common import add_results_args, save_results  # noqa: E402
from tqdm import tqdm  # noqa: E402

import mrenv  # noqa: E402
from planner import PlannerConfig, make_policies  # noqa: E402

PERIOD_S = 0.04


def decision_times(cfg: PlannerConfig, n: int, steps: int, seed: int
                   ) -> tuple[list[float], dict[str, int]]:
    """Wall seconds of every `act` in one episode, and how often each deadline event fired."""
    env = mrenv.parallel_env("intersection", num_robots=n, max_cycles=steps)
    pols = make_policies(env, cfg)
    obs, _ = env.reset(seed=seed)
    for i, a in enumerate(env.possible_agents):
        pols[a].reset(seed + i)
    times: list[float] = []
    events: dict[str, int] = {}
    while env.agents:
        actions = {}
        for a in env.agents:
            t0 = time.perf_counter()
            actions[a] = pols[a].act(obs[a])
            times.append(time.perf_counter() - t0)
            ev = pols[a].last_plan.stats.deadline
            if ev != "none":
                events[ev] = events.get(ev, 0) + 1
        obs, *_ = env.step(actions)
    return times, events


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1500, help="control steps per episode")
    ap.add_argument("--seeds", type=int, default=2, help="episodes per cell")
    ap.add_argument("--robots", type=int, nargs="+", default=[8, 16])
    add_results_args(ap)
    args = ap.parse_args()
    header = ["preset (backend)", "budget", "robots", "decisions", "median ms", "p99 ms",
              "p99.9 ms", "max ms", "over budget %", "over 40 ms %", "deadline events"]
    rows = []
    cells = [(p, b, n) for p in ("paper", "best") for n in args.robots for b in ("default", "off")]
    print("| " + " | ".join(header) + " |")
    for preset, budget, n in tqdm(cells, unit="cell"):
        cfg = PlannerConfig.preset(preset)
        if budget == "off":
            cfg = cfg.replace(deadline={"budget": math.inf})
        limit = cfg.deadline.budget
        times: list[float] = []
        events: dict[str, int] = {}
        for seed in range(args.seeds):
            t, ev = decision_times(cfg, n, args.steps, seed)
            times += t
            for k, v in ev.items():
                events[k] = events.get(k, 0) + v
        ms = 1e3 * np.array(times)
        over = 100.0 * float(np.mean(ms > 1e3 * limit)) if math.isfinite(limit) else math.nan
        row = [f"{preset} ({cfg.solver.backend})",
               f"{1e3 * limit:.0f} ms" if math.isfinite(limit) else "off", n, len(ms),
               f"{np.median(ms):.2f}", f"{np.percentile(ms, 99):.2f}",
               f"{np.percentile(ms, 99.9):.2f}", f"{ms.max():.2f}",
               "-" if math.isnan(over) else f"{over:.3f}",
               f"{100.0 * float(np.mean(ms > 1e3 * PERIOD_S)):.3f}",
               ", ".join(f"{k} {v}" for k, v in sorted(events.items())) or "none"]
        rows.append(row)
        tqdm.write("| " + " | ".join(str(x) for x in row) + " |")
    save_results(args, "decision_time", [
        (f"Decision time of QPPlanner.act, intersection, {args.steps} steps x {args.seeds} "
         "seed(s), one core", header, rows)],
        notes="Each `act` timed from outside. 'off' is the same preset with budget=inf, "
              "measured in the same run. Deadline events: 'relaxed_skipped' (the relaxed re-solve "
              "did not fit), 'solver_limit' (a backend call stopped at its time or iteration "
              "cap), 'tracker' (the MPC tracker skipped for the offset law), 'late' (the budget "
              "was already spent when the action was returned). Single-threaded BLAS; compare "
              "within one run.",
        align=[["l", "l"] + ["r"] * 8 + ["l"]])


if __name__ == "__main__":
    main()
