"""Differential-drive tracking: the paper's unicycle MPC against the offset-point law.

    .venv/bin/python benchmarks/tracking.py [--seeds 10] [--robots 4] [--preset best]
        [--robot turtlebot3_burger] [--workers 2]

Closed loop on the ground intersection (arm_width 2, arm_length 2.5, as in
`benchmarks/planner_success.py`), the same seeds for both trackers, every other planner setting
from the preset. Per tracker: success rate, robot-robot and robot-static contacts, mean lateness,
mean episode length, mean speed, plan-following error (distance between the robot and where the
plan made `--lag` s earlier said it would be now, mean and p95: the plan is re-made every cycle
from the measured state, so the error after one cycle says little), time per tracking call
(median and p95), and the share of cycles where the MPC's QP failed and the offset-point law
stood in.
"""

from __future__ import annotations

import argparse
import itertools
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from common import (  # noqa: E402
    GROUND_GEOMETRY,
    Observed,
    add_results_args,
    outcome,
    run_episodes,
    save_results,
)

TRACKERS = ("mpc", "offset")


def episode(task: tuple) -> dict:
    import mrenv
    from planner import PlannerConfig, make_policies

    tracker, preset, robot, n, seed, max_cycles, lag = task
    env = mrenv.parallel_env("intersection", num_robots=n, robot=robot, max_cycles=max_cycles,
                             **GROUND_GEOMETRY)
    cfg = PlannerConfig.preset(preset).replace(tracking={"diff_drive": tracker})
    lag_cycles = int(round(lag / env.config.dt))
    errors, times, speeds, fallbacks = [], [], [], 0

    def recorder():  # one per robot: its plans by cycle, to compare with lag_cycles later
        plans: dict[int, tuple[float, np.ndarray]] = {}
        cycles = itertools.count()

        def after(pol, obs):
            nonlocal fallbacks
            plan, cycle = pol.last_plan, next(cycles)
            o = env.layout.unpack(obs)
            old = plans.pop(cycle - lag_cycles, None)
            if old is not None:
                expected = pol.basis.evaluate(old[1], [plan.t0 - old[0]])[0]
                errors.append(float(np.hypot(*(expected - o["position"]))))
            plans[cycle] = (plan.t0, plan.coeffs.copy())
            speeds.append(float(np.hypot(*o["velocity"])))
            times.append(plan.stats.tracker_time_s)
            fallbacks += tracker == "mpc" and plan.stats.tracker == "offset"

        return after

    pols = {a: Observed(p, recorder()) for a, p in make_policies(env, cfg).items()}
    res = mrenv.rollout(env, pols, seed=seed)
    return {"tracker": tracker, "seed": seed, "n": n, **outcome(res), "errors": errors,
            "times": times, "speeds": speeds, "fallbacks": fallbacks, "cycles": len(times)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--robots", type=int, default=4)
    ap.add_argument("--preset", default="best", choices=["paper", "best"])
    ap.add_argument("--robot", default="turtlebot3_burger")
    ap.add_argument("--max-cycles", type=int, default=2500)
    ap.add_argument("--lag", type=float, default=0.4, help="s, for the plan-following error")
    ap.add_argument("--workers", type=int, default=2)
    add_results_args(ap)
    args = ap.parse_args()
    table = []
    tasks = [(t, args.preset, args.robot, args.robots, s, args.max_cycles, args.lag)
             for t in TRACKERS for s in range(args.seeds)]
    t0 = time.perf_counter()
    rows = run_episodes(episode, tasks, args.workers, maxtasksperchild=None)
    setting = (f"intersection {GROUND_GEOMETRY}, {args.robots} x {args.robot}, preset "
               f"{args.preset}, seeds 0..{args.seeds - 1}, max_cycles {args.max_cycles}; "
               f"{time.perf_counter() - t0:.0f} s")
    print(f"\n{setting}")
    head = ["tracker", "success", "robot-robot", "robot-static", "lateness mean (s)",
            "steps mean", "mean speed (m/s)",
            f"plan-following error after {args.lag:g} s, mean / p95 (cm)",
            "tracker time median / p95 (ms)", "MPC fallbacks"]
    print("| " + " | ".join(head) + " |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for t in TRACKERS:
        rs = [r for r in rows if r["tracker"] == t]
        err = 100 * np.array([e for r in rs for e in r["errors"]])
        tt = 1e3 * np.array([x for r in rs for x in r["times"]])
        late = [x for r in rs for x in r["late"]]
        row = [t, f"{sum(r['success'] for r in rs) / sum(r['n'] for r in rs):.1%}",
               str(sum(r['robot_collisions'] for r in rs)),
               str(sum(r['static_collisions'] for r in rs)),
               f"{np.mean(late) if late else float('nan'):.2f}",
               f"{np.mean([r['steps'] for r in rs]):.0f}",
               f"{np.mean([x for r in rs for x in r['speeds']]):.3f}",
               f"{np.mean(err):.2f} / {np.percentile(err, 95):.2f}",
               f"{np.median(tt):.3f} / {np.percentile(tt, 95):.3f}",
               f"{sum(r['fallbacks'] for r in rs) / sum(r['cycles'] for r in rs):.2%}"]
        table.append(row)
        print("| " + " | ".join(row) + " |")
    save_results(args, "tracking", [("", head, table)],
                 notes=f"{setting}. Plan-following error: distance between the robot and where "
                       f"the plan made {args.lag:g} s earlier said it would be now.",
                 align=[["l"] + ["r"] * 9])


if __name__ == "__main__":
    main()
