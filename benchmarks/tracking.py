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
import os
import time
from multiprocessing import get_context

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

TRACKERS = ("mpc", "offset")
GROUND = {"arm_width": 2.0, "arm_length": 2.5}


def episode(task: tuple) -> dict:
    import mrenv
    from planner import PlannerConfig, make_policies

    tracker, preset, robot, n, seed, max_cycles, lag = task
    env = mrenv.parallel_env("intersection", num_robots=n, robot=robot, max_cycles=max_cycles,
                             **GROUND)
    cfg = getattr(PlannerConfig, preset)().replace(dd_tracker=tracker)
    pols = make_policies(env, cfg)
    errors, times, speeds, fallbacks, cycles = [], [], [], 0, 0

    class Recorder:  # a Policy that records its planner's stats after each act
        def __init__(self, pol):
            self.pol = pol
            self.plans: dict[int, tuple[float, np.ndarray]] = {}  # cycle -> (t0, coeffs)
            self.cycle = 0

        def reset(self, seed=None):
            self.pol.reset(seed)
            self.plans, self.cycle = {}, 0

        def act(self, o):
            nonlocal fallbacks, cycles
            action = self.pol.act(o)
            plan = self.pol.last_plan
            st = plan.stats
            o = env.layout.unpack(o)
            old = self.plans.pop(self.cycle - lag_cycles, None)
            if old is not None:
                expected = self.pol.basis.evaluate(old[1], [plan.t0 - old[0]])[0]
                errors.append(float(np.hypot(*(expected - o["position"]))))
            self.plans[self.cycle] = (plan.t0, plan.coeffs.copy())
            self.cycle += 1
            speeds.append(float(np.hypot(*o["velocity"])))
            times.append(st.tracker_time_s)
            cycles += 1
            fallbacks += tracker == "mpc" and st.tracker == "offset"
            return action

    lag_cycles = int(round(lag / env.config.dt))
    res = mrenv.rollout(env, {a: Recorder(p) for a, p in pols.items()}, seed=seed)
    late = [x for r in res.robots for x in r.lateness if np.isfinite(x)]
    return {"tracker": tracker, "seed": seed, "n": n,
            "success": sum(r.success for r in res.robots),
            "robot_collisions": res.robot_collisions, "static_collisions": res.static_collisions,
            "late": late, "steps": res.steps, "errors": errors, "times": times, "speeds": speeds,
            "fallbacks": fallbacks, "cycles": cycles}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--robots", type=int, default=4)
    ap.add_argument("--preset", default="best", choices=["paper", "best"])
    ap.add_argument("--robot", default="turtlebot3_burger")
    ap.add_argument("--max-cycles", type=int, default=2500)
    ap.add_argument("--lag", type=float, default=0.4, help="s, for the plan-following error")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    tasks = [(t, args.preset, args.robot, args.robots, s, args.max_cycles, args.lag)
             for t in TRACKERS for s in range(args.seeds)]
    t0 = time.perf_counter()
    with get_context("fork").Pool(args.workers) as pool:
        rows = list(tqdm(pool.imap_unordered(episode, tasks), total=len(tasks), unit="ep"))
    print(f"\nintersection {GROUND}, {args.robots} x {args.robot}, preset {args.preset}, "
          f"seeds 0..{args.seeds - 1}, max_cycles {args.max_cycles}; "
          f"{time.perf_counter() - t0:.0f} s")
    print("| tracker | success | robot-robot | robot-static | lateness mean (s) | steps mean | "
          f"mean speed (m/s) | plan-following error after {args.lag:g} s, mean / p95 (cm) | "
          "tracker time median / p95 (ms) | MPC fallbacks |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for t in TRACKERS:
        rs = [r for r in rows if r["tracker"] == t]
        err = 100 * np.array([e for r in rs for e in r["errors"]])
        tt = 1e3 * np.array([x for r in rs for x in r["times"]])
        late = [x for r in rs for x in r["late"]]
        print(f"| {t} | {sum(r['success'] for r in rs) / sum(r['n'] for r in rs):.1%} | "
              f"{sum(r['robot_collisions'] for r in rs)} | "
              f"{sum(r['static_collisions'] for r in rs)} | "
              f"{np.mean(late) if late else float('nan'):.2f} | "
              f"{np.mean([r['steps'] for r in rs]):.0f} | "
              f"{np.mean([x for r in rs for x in r['speeds']]):.3f} | "
              f"{np.mean(err):.2f} / {np.percentile(err, 95):.2f} | "
              f"{np.median(tt):.3f} / {np.percentile(tt, 95):.3f} | "
              f"{sum(r['fallbacks'] for r in rs) / sum(r['cycles'] for r in rs):.2%} |")


if __name__ == "__main__":
    main()
