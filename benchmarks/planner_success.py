"""Planner success on the intersection: paper() vs best(), by team and team size, over K seeds.

    .venv/bin/python benchmarks/planner_success.py [--seeds 50] [--workers 2]
        [--teams aerial ground mixed] [--sizes 2 4 6 8 10] [--mixed-sizes 8]

Teams (intersection scenario, `PlannerConfig.paper()` and `.best()` on the same seeds 0..K-1):

- aerial: `asctec_firefly` on the default intersection (arm_width 4, arm_length 5),
  `--max-cycles` control steps (default 2000 = 80 s; the env's default 1000 is too short for
  8 Fireflies, who wait their turn in the junction);
- ground: `turtlebot3_burger` (0.22 m/s) on a smaller intersection (arm_width 2, arm_length
  2.5, at most 12 robots), `--ground-max-cycles` (default 2500 = 100 s);
- mixed: the paper's team, 6 Firefly + 2 Neo at N = 8 (`team=`); at other N one robot in four
  is a Neo. Default intersection and `--max-cycles`.

Per cell: success rate (robots that arrived without any contact / robots), robot-robot contacts
(each counted once) and robot-static contacts summed over the episodes, lateness of every reached
waypoint (arrival minus its time stamp, s; negative = early) mean and p95, and timeouts (robots
not arrived at the end). Episodes run in `--workers` processes. Writes
`out/planner_success_episodes.csv` (one row per episode) and `out/planner_success.json` (the
cells), and prints a markdown table.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import time
from multiprocessing import get_context
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from common import (  # noqa: E402
    GROUND_GEOMETRY,
    add_results_args,
    markdown_table,
    outcome,
    save_results,
)
from tqdm import tqdm  # noqa: E402

PRESETS = ("paper", "best")


def env_kwargs(team: str, n: int, max_cycles: int, ground_max_cycles: int) -> dict:
    if team == "aerial":
        return {"robot": "asctec_firefly", "max_cycles": max_cycles}
    if team == "ground":
        return {"robot": "turtlebot3_burger", "max_cycles": ground_max_cycles, **GROUND_GEOMETRY}
    if team == "mixed":
        neo = 2 if n == 8 else n // 4
        return {"team": ["asctec_firefly"] * (n - neo) + ["asctec_neo"] * neo,
                "max_cycles": max_cycles}
    raise ValueError(f"unknown team {team!r}")


def episode(task: tuple) -> dict:
    """One rollout; returns plain numbers (picklable)."""
    import mrenv
    from planner import PlannerConfig, make_policies

    team, n, preset, seed, max_cycles, ground_max_cycles = task
    env = mrenv.parallel_env("intersection", num_robots=n,
                             **env_kwargs(team, n, max_cycles, ground_max_cycles))
    t0 = time.perf_counter()
    res = mrenv.rollout(env, make_policies(env, getattr(PlannerConfig, preset)()), seed=seed)
    return {
        "team": team, "n": n, "preset": preset, "seed": seed, **outcome(res),
        "arrived": sum(r.arrived for r in res.robots),
        "timeouts": sum(r.timeout for r in res.robots),
        "duration_s": res.duration,
        "min_separation": res.min_separation,
        "wall_s": time.perf_counter() - t0,
    }


def aggregate(rows: list[dict]) -> dict:
    robots = sum(r["n"] for r in rows)
    late = np.array([x for r in rows for x in r["late"]])
    return {
        "episodes": len(rows),
        "robots": robots,
        "success_rate": sum(r["success"] for r in rows) / robots,
        "robot_collisions": sum(r["robot_collisions"] for r in rows),
        "static_collisions": sum(r["static_collisions"] for r in rows),
        "mean_lateness": float(late.mean()) if late.size else float("nan"),
        "p95_lateness": float(np.percentile(late, 95)) if late.size else float("nan"),
        "timeouts": sum(r["timeouts"] for r in rows),
        "all_success_episodes": sum(r["success"] == r["n"] for r in rows),
        "mean_steps": float(np.mean([r["steps"] for r in rows])),
    }


def table(cells: dict, presets: tuple[str, ...]) -> str:
    head, rows = table_rows(cells, presets)
    return markdown_table(head, rows, ["l", "l"] + ["r"] * (len(head) - 2))


def table_rows(cells: dict, presets: tuple[str, ...]) -> tuple[list[str], list[list[str]]]:
    p = presets
    head = ["team", "N"]
    for name in ("success", "robot-robot", "robot-static", "lateness mean / p95 (s)",
                 "timeouts"):
        head += [f"{name} {x}" for x in p]
    rows = []
    for (team, n) in sorted({(t, k) for t, k, _ in cells}, key=lambda x: (x[0], x[1])):
        c = [cells.get((team, n, x)) for x in p]
        row = [team, str(n)]
        row += [f"{x['success_rate']:.1%}" if x else "-" for x in c]
        row += [str(x["robot_collisions"]) if x else "-" for x in c]
        row += [str(x["static_collisions"]) if x else "-" for x in c]
        row += [f"{x['mean_lateness']:.2f} / {x['p95_lateness']:.2f}" if x else "-" for x in c]
        row += [f"{x['timeouts']}/{x['robots']}" if x else "-" for x in c]
        rows.append(row)
    return head, rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=50, help="episodes per cell (seeds 0..K-1)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--teams", nargs="+", default=["aerial", "ground", "mixed"],
                    choices=["aerial", "ground", "mixed"])
    ap.add_argument("--sizes", type=int, nargs="+", default=[2, 4, 6, 8, 10],
                    help="team sizes of the aerial and ground teams")
    ap.add_argument("--mixed-sizes", type=int, nargs="+", default=[8])
    ap.add_argument("--presets", nargs="+", default=list(PRESETS), choices=list(PRESETS))
    ap.add_argument("--max-cycles", type=int, default=2000, help="aerial and mixed teams")
    ap.add_argument("--ground-max-cycles", type=int, default=2500)
    ap.add_argument("--out", type=Path, default=Path("out"))
    add_results_args(ap)
    args = ap.parse_args()

    tasks = []
    for team in args.teams:
        sizes = args.mixed_sizes if team == "mixed" else args.sizes
        for n in sizes:
            for preset in args.presets:
                for seed in range(args.seeds):
                    tasks.append((team, n, preset, seed, args.max_cycles,
                                  args.ground_max_cycles))
    tasks.sort(key=lambda t: -t[1])  # big teams first: better load balance
    t0 = time.perf_counter()
    with get_context("fork").Pool(args.workers, maxtasksperchild=20) as pool:
        rows = list(tqdm(pool.imap_unordered(episode, tasks), total=len(tasks),
                         desc="episodes", unit="ep"))
    wall = time.perf_counter() - t0
    rows.sort(key=lambda r: (r["team"], r["n"], r["preset"], r["seed"]))

    cells = {}
    for key in sorted({(r["team"], r["n"], r["preset"]) for r in rows}):
        cells[key] = aggregate([r for r in rows if (r["team"], r["n"], r["preset"]) == key])

    args.out.mkdir(parents=True, exist_ok=True)
    csv_path = args.out / "planner_success_episodes.csv"
    with open(csv_path, "w", newline="") as fh:
        fields = [k for k in rows[0] if k != "late"] + ["mean_lateness", "max_lateness"]
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        for r in rows:
            late = r["late"]
            w.writerow({**{k: v for k, v in r.items() if k != "late"},
                        "mean_lateness": float(np.mean(late)) if late else "",
                        "max_lateness": float(np.max(late)) if late else ""})
    json_path = args.out / "planner_success.json"
    json_path.write_text(json.dumps({
        "args": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()},
        "ground_geometry": GROUND_GEOMETRY,
        "wall_s": wall,
        "cells": [{"team": t, "n": n, "preset": p, **c} for (t, n, p), c in cells.items()],
    }, indent=2))
    print()
    print(f"intersection, seeds 0..{args.seeds - 1}, aerial/mixed max_cycles {args.max_cycles}, "
          f"ground max_cycles {args.ground_max_cycles} (arm_width 2, arm_length 2.5); "
          f"{len(rows)} episodes in {wall:.0f} s on {args.workers} workers")
    print(table(cells, tuple(args.presets)))
    print(f"\nwrote {csv_path} and {json_path}")
    save_results(args, "planner_success", [("", *table_rows(cells, tuple(args.presets)))],
                 notes=f"intersection, seeds 0..{args.seeds - 1}, aerial/mixed max_cycles "
                       f"{args.max_cycles}, ground max_cycles {args.ground_max_cycles} (arm_width "
                       f"2, arm_length 2.5); {len(rows)} episodes in {wall:.0f} s on "
                       f"{args.workers} workers. Success = the robot reached its goal without "
                       "any contact.",
                 align=[["l", "l"] + ["r"] * 5 * len(args.presets)])


if __name__ == "__main__":
    main()
