"""Fuzzing, the long run: random configs, teams, sensors, link faults, actions and seeds.

    .venv/bin/python benchmarks/fuzz.py [--episodes 10000] [--workers 1] [--seed 0]

Each episode is `mrenv.testing.sample_case` drawn from `numpy.random.default_rng([seed, k])`
(episode k is reproducible alone, whatever the worker count) and run by `mrenv.testing.run_case`,
the sampler and checks of the property tests (tests/mrenv/test_fuzz.py): every observation
finite and inside `observation_space`, `state()` inside `state_space`, no robot's centre across
a wall or inside an obstacle, invalid actions (NaN, inf, wrong shapes, unknown or finished
agents) refused with `ActionError` and without effect, and, in `--planner-rate` of the episodes,
`planner.make_policies(env)` choosing the actions, each finite and inside the action space.
A team that the scenario cannot hold (`ScenarioError` at reset) is counted as refused; any other
exception is unexpected. Exits 1 when a check failed or an exception was unexpected.
"""

from __future__ import annotations

import argparse
import os
import time
import traceback
from collections import Counter

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from common import add_results_args, run_episodes, save_results  # noqa: E402

FAILURE_KINDS = {"crossed a wall": "wall", "inside an obstacle": "wall",
                 "observation": "space", "state()": "space", "planner": "planner"}
"""Substrings of a `FuzzFailure` message -> the column it is counted in ('check' otherwise)."""


def episode(task: tuple[int, int, float, int]) -> dict:
    """Run fuzz episode `k` of seed `seed`; a row of what it did and what failed."""
    from mrenv.testing import FuzzFailure, RngChooser, run_case, sample_case
    from planner import make_policies

    seed, k, planner_rate, max_steps = task
    case = sample_case(RngChooser(np.random.default_rng([seed, k])), planner_rate=planner_rate,
                       max_steps=max_steps)
    row: dict = {"k": k, "scenario": case.scenario, "planner": case.planner, "failure": None}
    try:
        rep = run_case(case, make_policies)
    except FuzzFailure as exc:
        msg = str(exc)
        kind = next((v for s, v in FAILURE_KINDS.items() if s in msg.split(";")[0]), "check")
        return {**row, "failure": kind, "message": msg}
    except Exception as exc:  # noqa: BLE001 - what the fuzzer is for
        return {**row, "failure": "unexpected",
                "message": f"{type(exc).__name__}: {exc}; reproduce: {case.reproducer()}",
                "traceback": traceback.format_exc(limit=-4)}
    return {**row, "refused": rep.refused, "steps": rep.steps, "robot_steps": rep.robot_steps,
            "bad": rep.bad_actions, "planner_actions": rep.planner_actions, "ended": rep.ended,
            "clearance": rep.min_wall_clearance}


def summarise(rows: list[dict], label: str) -> list[str]:
    """One table row over `rows`."""
    ok = [r for r in rows if r["failure"] is None]
    fails = Counter(r["failure"] for r in rows if r["failure"] is not None)
    clear = min((r["clearance"] for r in ok if np.isfinite(r["clearance"])), default=np.inf)
    return [label, str(len(rows)), str(sum(r["refused"] for r in ok)),
            str(sum(r["ended"] for r in ok)), f"{sum(r['steps'] for r in ok):,}",
            f"{sum(r['robot_steps'] for r in ok):,}", f"{sum(r['bad'] for r in ok):,}",
            str(sum(r["planner"] for r in rows)), f"{sum(r['planner_actions'] for r in ok):,}",
            str(fails["unexpected"]), str(fails["space"]), str(fails["wall"]),
            str(fails["planner"]), str(fails["check"]), f"{clear:.2f}"]


HEAD = ["scenario", "episodes", "refused", "ended", "steps", "robot steps",
        "bad actions refused", "planner episodes", "planner actions", "unexpected exceptions",
        "outside space / not finite", "through a wall", "planner action invalid", "other check",
        "min wall clearance"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=10_000)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--planner-rate", type=float, default=0.1,
                    help="share of the episodes whose actions the planner chooses")
    ap.add_argument("--max-steps", type=int, default=40, help="steps per episode at most")
    add_results_args(ap)
    args = ap.parse_args()
    tasks = [(args.seed, k, args.planner_rate, args.max_steps) for k in range(args.episodes)]
    t0 = time.perf_counter()
    rows = sorted(run_episodes(episode, tasks, args.workers, maxtasksperchild=200),
                  key=lambda r: r["k"])
    wall_s = time.perf_counter() - t0
    scenarios = sorted({r["scenario"] for r in rows})
    table = [summarise([r for r in rows if r["scenario"] == s], s) for s in scenarios]
    table.append(summarise(rows, "**all**"))
    failures = [r for r in rows if r["failure"] is not None]
    setting = (f"{len(rows):,} episodes (seed {args.seed}, planner in {args.planner_rate:.0%}, "
               f"<= {args.max_steps} steps) in {wall_s:.0f} s on {args.workers} worker(s); "
               f"{len(failures)} failed")
    print(f"\n{setting}")
    for r in failures[:20]:
        print(f"episode {r['k']} [{r['failure']}]: {r['message']}\n{r.get('traceback', '')}")
    tables = [("", HEAD, table)]
    if failures:
        tables.append(("Failures (first 20)", ["episode", "kind", "message"],
                       [[str(r["k"]), r["failure"], r["message"][:2000]]
                        for r in failures[:20]]))
    for row in table:
        print("| " + " | ".join(row) + " |")
    save_results(args, "fuzz", tables, align=[["l"] + ["r"] * (len(HEAD) - 1), None][:len(tables)],
                 notes=f"{setting}. Each episode: `mrenv.testing.sample_case` from "
                       "`default_rng([seed, k])`, checked by `mrenv.testing.run_case` (the "
                       "property tests' sampler and checks). Refused: a team the scenario cannot "
                       "hold (ScenarioError at reset, expected). Ended: every robot terminated or "
                       "truncated within the episode's steps. Bad actions refused: NaN, inf, "
                       "wrong shapes, text, None, unknown agents, non-dicts and actions for "
                       "finished robots (with inactive_actions='raise'), each raising "
                       "ActionError and leaving state() unchanged. Through a wall: a robot's "
                       "centre crossed a wall or polygon edge between two steps, or lay inside "
                       "an obstacle. Min wall clearance: the smallest distance from a robot's "
                       "centre to a wall or edge over its bounding radius (below 1 the "
                       "footprint touches or presses into it; pymunk's contacts are soft).")
    raise SystemExit(1 if failures else 0)


if __name__ == "__main__":
    main()
