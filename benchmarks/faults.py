"""The planner under injected faults: a degraded link, lidar ray dropout, a peer gone silent.

    .venv/bin/python benchmarks/faults.py [--seeds 20] [--robots 8 16] [--workers 2]

Aerial team (`asctec_firefly`) on the default intersection with `PlannerConfig.best()`
(`planner.make_policies(env)`), `--max-cycles` (2000) control steps, the same seeds for every
case. Each case changes one thing against the ideal link and the clean lidar (see CASES).
Per case: success rate, robot-robot and robot-static contacts, and the on-time rate pooled over
every waypoint of every robot of every episode (a waypoint never reached is not on time).
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from common import add_results_args, outcome, run_episodes, save_results  # noqa: E402

SILENT_AFTER = 5.0
CASES: dict[str, dict] = {  # name -> extra env options
    "ideal link": {},
    "latency 0.5 s": {"link": {"latency_s": 0.5}},
    "50 % message loss": {"link": {"dropout": 0.5}},
    "comm range 4 m": {"link": {"comm_range": 4.0}},
    "lidar ray dropout 0.3": {"lidar": {"dropout": 0.3}},
    f"robot_0 silent after {SILENT_AFTER:g} s": {"link": {"silent": (0,),
                                                          "silent_after": SILENT_AFTER}},
}


def episode(task: tuple) -> dict:
    import mrenv
    from mrenv.rollout import punctuality
    from planner import make_policies

    name, n, seed, max_cycles = task
    env = mrenv.parallel_env("intersection", num_robots=n, robot="asctec_firefly",
                             max_cycles=max_cycles, **CASES[name])
    res = mrenv.rollout(env, make_policies(env), seed=seed)
    lateness = [x for r in res.robots for x in r.lateness]  # nan: never reached
    on_time = punctuality(lateness, res.on_time_tolerance)["on_time_rate"]
    return {"case": name, "n": n, "seed": seed, **outcome(res),
            "waypoints": len(lateness), "on_time": on_time * len(lateness) if lateness else 0.0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--robots", type=int, nargs="+", default=[8, 16])
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--max-cycles", type=int, default=2000)
    ap.add_argument("--workers", type=int, default=2)
    add_results_args(ap)
    args = ap.parse_args()
    tasks = [(c, n, s, args.max_cycles) for n in sorted(args.robots, reverse=True)
             for c in args.cases for s in range(args.seeds)]
    t0 = time.perf_counter()
    rows = run_episodes(episode, tasks, args.workers)
    setting = (f"intersection, asctec_firefly, PlannerConfig.best(), seeds 0..{args.seeds - 1}, "
               f"max_cycles {args.max_cycles}; {len(rows)} episodes in "
               f"{time.perf_counter() - t0:.0f} s")
    print(f"\n{setting}")
    head = ["case", "N", "success", "robot-robot", "robot-static", "on time"]
    table = []
    for n in sorted(args.robots):
        for c in args.cases:
            rs = [r for r in rows if r["case"] == c and r["n"] == n]
            wps = sum(r["waypoints"] for r in rs)
            table.append([c, str(n), f"{sum(r['success'] for r in rs) / (n * len(rs)):.1%}",
                          str(sum(r["robot_collisions"] for r in rs)),
                          str(sum(r["static_collisions"] for r in rs)),
                          f"{sum(r['on_time'] for r in rs) / wps:.1%}" if wps else "nan"])
    print("| " + " | ".join(head) + " |")
    print("|---|---:|---:|---:|---:|---:|")
    for row in table:
        print("| " + " | ".join(row) + " |")
    save_results(args, "faults", [("", head, table)],
                 notes=f"{setting}. Cases (benchmarks/faults.py: CASES): the ideal link; "
                       "messages delivered 0.5 s late; each message lost with probability 0.5; "
                       "peers heard within 4 m only; each lidar ray returning no hit with "
                       f"probability 0.3; robot_0's messages stopping at t = {SILENT_AFTER:g} s "
                       "(its peers forget it). On time: share of all waypoints reached no later "
                       "than their stamp plus the rollout's tolerance.",
                 align=[["l"] + ["r"] * 5])


if __name__ == "__main__":
    main()
