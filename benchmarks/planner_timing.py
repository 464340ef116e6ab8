"""Planner timing: time per replanning by neighbour count, backend and preset; real-time factor.

    .venv/bin/python benchmarks/planner_timing.py [--steps 150] [--repeats 1] [--rtf-steps 500]

1. Per replanning (one `QPPlanner.act`): `last_plan.stats.total_time_s` (decode, prediction,
   regions, lidar circles, QP build, solve, fallbacks, tracking) and `solve_time_s` (the
   backend's solve calls alone), median and p95 over every robot and step. circle_swap with
   N = neighbours + 1 robots (every robot hears all the others: link max_peers = 15, so the QP
   has the same size in every row of the table and only the number of live peer faces changes),
   closed loop for `--steps` control steps per repeat (seed = repeat index). The first planning
   call of each robot (solver set-up) is left out. For 'proxsuite' and 'daqp', with the
   `paper()` and `best()` presets (each with its backend replaced), and `best()` without row
   selection (every enabled row passed to the solver) as the reference for it.
2. Closed-loop real-time factor: simulated seconds / wall seconds of `mrenv.rollout` on
   intersection with 8 and 16 robots at 25 Hz, env and all planners in this one process
   (one core), `--rtf-steps` control steps, both presets with their own backends: the median
   of `--repeats` runs of the same episode after a short warm-up, and its ratio to the paper
   preset's in the same run.

Single-threaded BLAS; timings on a shared machine are noisy (compare within one run only).
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from common import add_results_args, save_results  # noqa: E402

import mrenv  # noqa: E402
from planner import PlannerConfig, make_policies  # noqa: E402

NEIGHBOURS = (1, 3, 7, 15)
PRESETS = {
    "paper": PlannerConfig.paper,
    "best": PlannerConfig.best,
    # the reference for row selection (planner.row_selection), measured in the same run
    "best, all rows": lambda: PlannerConfig.best().replace(solver={"row_selection": False}),
}
BACKENDS = ("proxsuite", "daqp")


def replanning_times(cfg: PlannerConfig, neighbours: int, steps: int, repeats: int
                     ) -> dict[str, float]:
    """Median / p95 of total and solve time (ms) per replanning, fallback share, peers seen."""
    n = neighbours + 1
    env = mrenv.parallel_env("circle_swap", num_robots=n, max_cycles=10**6,
                             link={"max_peers": 15})
    total, solve, peers, fallbacks = [], [], [], 0
    for rep in range(repeats):
        pols = make_policies(env, cfg)
        obs, _ = env.reset(seed=rep)
        for i, a in enumerate(env.possible_agents):
            pols[a].reset(rep + i)
        for k in range(steps):
            if not env.agents:
                break
            actions = {}
            for a in env.agents:
                actions[a] = pols[a].act(obs[a])
                if k == 0:
                    continue  # solver set-up
                st = pols[a].last_plan.stats
                total.append(st.total_time_s)
                solve.append(st.solve_time_s)
                peers.append(st.num_peers)
                fallbacks += st.fallback != "none"
            obs, *_ = env.step(actions)
    t, s = 1e3 * np.array(total), 1e3 * np.array(solve)
    return {
        "total_med": float(np.median(t)), "total_p95": float(np.percentile(t, 95)),
        "solve_med": float(np.median(s)), "solve_p95": float(np.percentile(s, 95)),
        "fallback_pct": 100.0 * fallbacks / max(len(total), 1),
        "peers": float(np.median(peers)), "samples": len(total),
    }


def real_time_factor(cfg: PlannerConfig, n: int, steps: int, seed: int = 0) -> dict[str, float]:
    env = mrenv.parallel_env("intersection", num_robots=n, max_cycles=10**6)
    t0 = time.perf_counter()
    res = mrenv.rollout(env, make_policies(env, cfg), seed=seed, max_steps=steps)
    wall = time.perf_counter() - t0
    # robots that arrived leave the env and cost nothing afterwards: report how many drove
    driving = sum(r.time_to_goal if r.arrived else res.duration for r in res.robots)
    return {"rtf": res.duration / wall, "wall_s": wall, "sim_s": res.duration,
            "ms_per_step": 1e3 * wall / max(res.steps, 1),
            "plan_ms": 1e3 * res.decision_time_s,
            "mean_active": driving / max(res.duration, 1e-9)}


def median_real_time_factor(cfg: PlannerConfig, n: int, steps: int, repeats: int
                            ) -> dict[str, float]:
    """The run of median RTF among `repeats` runs of the same episode, after a short warm-up
    (the first episode in a process also pays for imports and compiled-code loading)."""
    real_time_factor(cfg, n, min(steps, 25))
    runs = sorted((real_time_factor(cfg, n, steps) for _ in range(max(repeats, 1))),
                  key=lambda r: r["rtf"])
    return runs[len(runs) // 2]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=150, help="control steps per timing episode")
    ap.add_argument("--repeats", type=int, default=1, help="timing episodes (seeds) per cell")
    ap.add_argument("--rtf-steps", type=int, default=500, help="control steps per RTF episode")
    ap.add_argument("--neighbours", type=int, nargs="+", default=list(NEIGHBOURS))
    add_results_args(ap)
    args = ap.parse_args()
    timing_rows, rtf_rows = [], []

    print(f"Time per replanning (ms), circle_swap, {args.steps} steps x {args.repeats} repeat(s),"
          " link max_peers 15")
    print("| preset | backend | neighbours | total median | total p95 | solve median | "
          "solve p95 | fallback % |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for preset, make in PRESETS.items():
        for backend in BACKENDS:
            cfg = make().replace(solver={"backend": backend})
            for k in args.neighbours:
                r = replanning_times(cfg, k, args.steps, args.repeats)
                print(f"| {preset} | {backend} | {k} ({r['peers']:.0f} heard) | "
                      f"{r['total_med']:.2f} | {r['total_p95']:.2f} | {r['solve_med']:.2f} | "
                      f"{r['solve_p95']:.2f} | {r['fallback_pct']:.1f} |", flush=True)
                timing_rows.append([preset, backend, f"{k} ({r['peers']:.0f} heard)"] + [
                    f"{r[x]:.2f}" for x in ("total_med", "total_p95", "solve_med", "solve_p95")
                ] + [f"{r['fallback_pct']:.1f}"])

    print()
    print(f"Closed-loop real-time factor, intersection, 25 Hz, {args.rtf_steps} steps, one core")
    print("| preset (backend) | robots | RTF (sim s / wall s) | x paper's | ms per env step | "
          "planner ms per robot | mean robots active |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    paper_rtf: dict[int, float] = {}  # the reference: paper runs first
    for preset in ("paper", "best"):
        cfg = PRESETS[preset]()
        for n in (8, 16):
            r = median_real_time_factor(cfg, n, args.rtf_steps, args.repeats)
            paper_rtf.setdefault(n, r["rtf"])
            row = [f"{preset} ({cfg.solver.backend})", n, f"{r['rtf']:.2f}",
                   f"{r['rtf'] / paper_rtf[n]:.2f}", f"{r['ms_per_step']:.1f}",
                   f"{r['plan_ms']:.2f}", f"{r['mean_active']:.1f}"]
            print("| " + " | ".join(map(str, row)) + " |", flush=True)
            rtf_rows.append(row)
    save_results(args, "planner_timing", [
        (f"Time per replanning (ms), circle_swap, {args.steps} steps x {args.repeats} "
         "repeat(s), link max_peers 15",
         ["preset", "backend", "neighbours", "total median", "total p95", "solve median",
          "solve p95", "fallback %"], timing_rows),
        (f"Closed-loop real-time factor, intersection, 25 Hz, {args.rtf_steps} steps, one core",
         ["preset (backend)", "robots", "RTF (sim s / wall s)", "x paper's",
          "ms per env step", "planner ms per robot", "mean robots active"], rtf_rows)],
        notes="Single-threaded BLAS. Timings depend on the machine and its load: compare "
              "within one run.",
        align=[["l", "l"] + ["r"] * 6, ["l"] + ["r"] * 6])


if __name__ == "__main__":
    main()
