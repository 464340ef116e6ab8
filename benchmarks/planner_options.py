"""Planner options compared: `PlannerConfig.best()` against best() with one option changed.

    .venv/bin/python benchmarks/planner_options.py [--seeds 5] [--robots 4 8] [--workers 2]

Aerial team (`asctec_firefly`) on the default intersection, `--max-cycles` (2000) control
steps, the same seeds for every variant. Each variant is best() with one field set back to the
paper's choice (or, for 'bezier', the piecewise Bezier basis with safety on the control points).
Per variant: success rate, robot-robot and robot-static contacts, mean lateness, mean episode
length, median time per replanning, the share of cycles that used a fallback, and the
between-sample safety of the plans: every accepted plan is evaluated every 10 ms over its
horizon and checked against the polytope of the next sample time (for t in (t_{s-1}, t_s] the
polytope of t_s; with Bezier that is the polytope of t's own segment); reported are the share of
plans that leave it between samples and the deepest excursion (mm).
"""

from __future__ import annotations

import argparse
import math
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from common import Observed, add_results_args, outcome, run_episodes, save_results  # noqa: E402

VARIANTS: dict[str, dict] = {  # name -> PlannerConfig.replace(...) sections
    "best": {},
    "bezier (control points)": {"trajectory": {"basis": "bezier"}},
    "supporting regions": {"regions": {"mode": "supporting"}},
    "supporting regions, bezier": {"regions": {"mode": "supporting"},
                                   "trajectory": {"basis": "bezier"}},
    "no cluster splitting": {"perception": {"split_jump": 1e9, "max_cluster_length": 0.0}},
    "no obstacle hyperplanes": {"regions": {"obstacle_hyperplanes": False}},
    "box limits": {"trajectory": {"limit_norm": "box"}},
    "waypoint equalities": {"waypoints": {"mode": "equality"}},
    "previous plan unchecked": {"fallback": {"check_previous": False}},
    "no right-hand rule": {"deadlock": {"rule": "none"}},
    "right-hand rule, never left": {"deadlock": {"wall_aware": False}},
    "measured acceleration": {"trajectory": {"initial_acceleration": "measured"}},
    "proxsuite backend": {"solver": {"backend": "proxsuite"}},
    "paper's target rule": {"waypoints": {"target": "beyond_horizon"}},
    "wall planes from the robot": {"regions": {"obstacle_normals": "position"}},
    "1 mm overlap margin": {"regions": {"overlap_margin": 1e-3}},
    "no obstacle memory": {"perception": {"memory": 0.0}},
    "no wall ends": {"perception": {"wall_end_memory": 0.0}},
    "right-hand rule of before": {"deadlock": {"time": 1.0, "angle": 0.8,
                                               "waypoints_while_escaping": True}},
    "static buffered cells (no sliding)": {"regions": {"slide": "none"}},
    "sliding planes without right of way": {"regions": {"slide": "predicted"}},
    "no guidance": {"guidance": {"mode": "none"}},
    "guidance to any border cell": {"guidance": {"goal_cone": math.pi}},
}
FINE_STEP = 0.01


def excursion(pol) -> float:
    """Deepest exit (m) of the last plan from its polytopes between samples (0 if none)."""
    plan = pol.last_plan
    A, b = plan.polytopes
    ts = pol.ts
    fine = np.arange(FINE_STEP, ts[-1] + 1e-9, FINE_STEP)
    nxt = np.minimum(np.searchsorted(ts, fine - 1e-9), len(ts) - 1)  # t in (t_{s-1}, t_s] -> s
    pts = pol.basis.evaluate(plan.coeffs, fine)
    with np.errstate(invalid="ignore"):
        over = np.einsum("sfa,sa->sf", A[nxt], pts) - b[nxt]
    over = over[np.isfinite(over)]
    return max(0.0, float(over.max(initial=0.0)))


def episode(task: tuple) -> dict:
    import mrenv
    from planner import PlannerConfig, make_policies

    name, n, seed, max_cycles = task
    env = mrenv.parallel_env("intersection", num_robots=n, robot="asctec_firefly",
                             max_cycles=max_cycles)
    times, fallbacks, exits = [], 0, []

    def after(pol, obs):
        nonlocal fallbacks
        st = pol.last_plan.stats
        times.append(st.total_time_s)
        fallbacks += st.fallback != "none"
        if st.fallback == "none":
            exits.append(excursion(pol))

    cfg = PlannerConfig.best().replace(**VARIANTS[name])
    pols = {a: Observed(p, after) for a, p in make_policies(env, cfg).items()}
    res = mrenv.rollout(env, pols, seed=seed)
    return {"variant": name, "n": n, "seed": seed, **outcome(res), "times": times,
            "fallbacks": fallbacks, "cycles": len(times), "exits": exits}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--robots", type=int, nargs="+", default=[4, 8])
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--max-cycles", type=int, default=2000)
    ap.add_argument("--workers", type=int, default=2)
    add_results_args(ap)
    args = ap.parse_args()
    table = []
    tasks = [(v, n, s, args.max_cycles) for n in sorted(args.robots, reverse=True)
             for v in args.variants for s in range(args.seeds)]
    t0 = time.perf_counter()
    rows = run_episodes(episode, tasks, args.workers)
    setting = (f"intersection, asctec_firefly, seeds 0..{args.seeds - 1}, max_cycles "
               f"{args.max_cycles}; {len(rows)} episodes in {time.perf_counter() - t0:.0f} s")
    print(f"\n{setting}")
    head = ["variant", "N", "success", "robot-robot", "robot-static", "lateness mean (s)",
            "steps mean", "replanning median (ms)", "fallback %",
            "plans leaving between samples", "deepest (mm)"]
    print("| " + " | ".join(head) + " |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for n in sorted(args.robots):
        for v in args.variants:
            rs = [r for r in rows if r["variant"] == v and r["n"] == n]
            late = [x for r in rs for x in r["late"]]
            tt = 1e3 * np.array([x for r in rs for x in r["times"]])
            ex = np.array([x for r in rs for x in r["exits"]])
            cycles = sum(r["cycles"] for r in rs)
            row = [v, str(n), f"{sum(r['success'] for r in rs) / (n * len(rs)):.1%}",
                   str(sum(r['robot_collisions'] for r in rs)),
                   str(sum(r['static_collisions'] for r in rs)),
                   f"{np.mean(late) if late else float('nan'):.1f}",
                   f"{np.mean([r['steps'] for r in rs]):.0f}", f"{np.median(tt):.2f}",
                   f"{100 * sum(r['fallbacks'] for r in rs) / max(cycles, 1):.1f}",
                   f"{np.mean(ex > 1e-6) if ex.size else float('nan'):.1%}",
                   f"{1e3 * ex.max(initial=0.0):.1f}"]
            table.append(row)
            print("| " + " | ".join(row) + " |", flush=True)
    save_results(args, "planner_options", [("", head, table)],
                 notes=f"{setting}. Each variant is best() with one option changed "
                       "(benchmarks/planner_options.py: VARIANTS). The last two columns check "
                       "every accepted plan every 10 ms against the polytope of its next "
                       "sample time.",
                 align=[["l"] + ["r"] * 10])


if __name__ == "__main__":
    main()
