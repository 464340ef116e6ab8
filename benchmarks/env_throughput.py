"""Environment throughput: agent-steps per second on one core, against MPE2 and the physics limit.

    .venv/bin/python benchmarks/env_throughput.py [--steps 1000] [--repeats 5]
        [--scale-steps 300] [--clock process|wall] [--vector]

Side by side, in every repeat, alternating in 10 blocks and in this order: mrenv's intersection
(8 robots, 64-ray lidar every step, default peer link, random actions through the parallel API),
the same env on its numpy code (`MRENV_COMPILED=0`: no numba), MPE2 `simple_spread` (N = 8,
parallel API, random actions) and the **physics only** stepping of the same world (pymunk's
`World.step` and `World.read_state` under the accelerations the robots' dynamics command for the
random actions; the dynamics themselves untimed): the limit. The numpy code and MPE2 take a
fifth of the steps (they are slower). Episodes never end (`max_cycles` 10**9), so every
agent steps every step. Rates are medians of the repeats; ratios are taken within each repeat
and their median reported.

Then the scaling with robots (8, 16, 32, 64 at 64 rays; arms lengthened so that the team fits)
and with rays (32, 64, 180, 360 at 8 robots), each beside its physics-only figure, and one
lidar scan of the whole team: the compiled kernel (`mrenv.raycast`) against the numpy reference
(`mrenv.sensors.cast_rays`). `--vector` adds the vector env at K = 1, 4, 16, 64
(`benchmarks/vector_throughput.py`, same clock).

Timed by this process's CPU time by default (`--clock wall`: elapsed time): on a shared machine
other processes' load then counts less. The first call compiles the numba kernels, or loads them
from their cache; that is done before any timing and reported.
"""

from __future__ import annotations

import argparse
import importlib
import os
import statistics
import sys
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from common import add_results_args, save_results  # noqa: E402

import mrenv  # noqa: E402
from mrenv.raycast import scan_one_world  # noqa: E402
from mrenv.sensors import cast_rays  # noqa: E402

CLOCKS = {"process": time.process_time, "wall": time.perf_counter}
_clock: list[Callable[[], float]] = [time.process_time]

ENV_MODULE = importlib.import_module("mrenv.env")  # `mrenv.env` itself is the AEC factory
ROBOTS = (8, 16, 32, 64)
RAYS = (32, 64, 180, 360)


def clock() -> float:
    return _clock[0]()


def arm_length(n: int) -> float:
    """Intersection arms long enough for n robots' starts and goals."""
    return 5.0 if n <= 16 else 9.0 if n <= 32 else 17.0


def make(n: int = 8, rays: int = 64, compiled: bool = True) -> mrenv.MultiRobotEnv:
    """The benchmark's env: intersection, n robots, `rays` lidar rays every step; `compiled`
    False builds it on the numpy code (as `MRENV_COMPILED=0` does)."""
    saved = ENV_MODULE.COMPILED
    ENV_MODULE.COMPILED = compiled
    try:
        env = mrenv.parallel_env("intersection", num_robots=n, max_cycles=10**9,
                                 arm_length=arm_length(n), lidar={"num_rays": rays})
    finally:
        ENV_MODULE.COMPILED = saved
    env.reset(seed=0)
    return env


def ours(env: mrenv.MultiRobotEnv, acts: np.ndarray) -> tuple[int, float]:
    """(agent-steps, seconds) of `env.step` with the action dicts of `acts` (steps, n, 2)."""
    agent_steps = 0
    index = env.agent_index
    t0 = clock()
    for a in acts:
        agent_steps += len(env.agents)
        env.step({ag: a[index[ag]] for ag in env.agents})
    return agent_steps, clock() - t0


def physics(env: mrenv.MultiRobotEnv, acts: np.ndarray) -> tuple[int, float]:
    """(agent-steps, seconds) of pymunk alone on `env`'s world: `World.step` and `read_state`
    under the accelerations the dynamics command for `acts` (computed untimed)."""
    world, dyn, cfg = env.world, env.dynamics, env.config
    state = world.read_state()
    spent = 0.0
    for a in acts:
        cmd = dyn.commands(np.clip(a.astype(np.float64), -1.0, 1.0))
        accel, dd_vel, dd_omega = dyn.plan_step(state, cmd, cfg.dt, cfg.substeps)
        t0 = clock()
        world.step(accel, dd_vel, dd_omega)
        state = world.read_state()
        spent += clock() - t0
    return len(acts) * env.n, spent


def mpe2_env(n: int = 8) -> tuple[Any, str]:
    """MPE2 `simple_spread` (v3, or v4 where the installed mpe2 has that instead), parallel
    API, n agents, and its module name."""
    for name in ("simple_spread_v3", "simple_spread_v4"):
        try:
            mod = importlib.import_module(f"mpe2.{name}")
        except ImportError:
            continue
        env = mod.parallel_env(N=n, max_cycles=10**9)
        env.reset(seed=0)
        return env, name
    raise SystemExit("mpe2 is not installed: pip install -e '.[dev]'")


def mpe2_rate(env: Any, acts: np.ndarray) -> tuple[int, float]:
    """(agent-steps, seconds) of MPE2 with random discrete actions (`acts` (steps, n) ints)."""
    agents = list(env.agents)
    agent_steps = 0
    t0 = clock()
    for a in acts:
        agent_steps += len(env.agents)
        env.step(dict(zip(agents, a.tolist())))
    return agent_steps, clock() - t0


BLOCKS = 10
"""Each repeat alternates the four runs in this many blocks, so that a change of the machine's
load during a repeat falls on all of them alike."""


def side_by_side(steps: int, repeats: int, n: int = 8) -> dict[str, Any]:
    """Medians of `repeats` of ours (compiled, numpy), MPE2 and physics only, interleaved in
    `BLOCKS` blocks per repeat; MPE2 and the numpy code step `steps // 5` times per repeat (they
    are slower), the others `steps`."""
    env, env_np, phys = make(n), make(n, compiled=False), make(n)
    mpe, mpe_name = mpe2_env(n)
    rng = np.random.default_rng(0)
    n_actions = int(mpe.action_space(mpe.agents[0]).n)
    rates: dict[str, list[float]] = {"ours": [], "numpy": [], "mpe2": [], "physics": []}
    ratio, ratio_np, share = [], [], []
    b_fast, b_slow = max(1, steps // BLOCKS), max(1, steps // (5 * BLOCKS))
    for _ in range(repeats):
        runs = {k: [0, 0.0] for k in rates}
        for _ in range(BLOCKS):
            acts = rng.uniform(-1, 1, (b_fast, n, 2)).astype(np.float32)
            for key, (count, spent) in (
                    ("ours", ours(env, acts)), ("numpy", ours(env_np, acts[:b_slow])),
                    ("mpe2", mpe2_rate(mpe, rng.integers(0, n_actions, (b_slow, n)))),
                    ("physics", physics(phys, acts))):
                runs[key][0] += count
                runs[key][1] += spent
        r = {k: c / t for k, (c, t) in runs.items()}
        for k, v in r.items():
            rates[k].append(v)
        ratio.append(r["ours"] / r["mpe2"])
        ratio_np.append(r["numpy"] / r["mpe2"])
        share.append(r["ours"] / r["physics"])
    med = {k: statistics.median(v) for k, v in rates.items()}
    return {**med, "ratio": statistics.median(ratio), "ratio_numpy": statistics.median(ratio_np),
            "ratio_range": (min(ratio), max(ratio)), "share": statistics.median(share),
            "mpe2_name": mpe_name}


def scaling(steps: int, repeats: int, configs: list[tuple[int, int]]) -> list[dict[str, Any]]:
    """Ours and physics only for each (robots, rays), medians of `repeats`."""
    rows = []
    for n, rays in configs:
        env, phys = make(n, rays), make(n, rays)
        rng = np.random.default_rng(1)
        o, p, s = [], [], []
        for _ in range(repeats):
            acts = rng.uniform(-1, 1, (steps, n, 2)).astype(np.float32)
            c_o, t_o = ours(env, acts)
            c_p, t_p = physics(phys, acts)
            o.append(c_o / t_o)
            p.append(c_p / t_p)
            s.append(o[-1] / p[-1])
        rate = statistics.median(o)
        rows.append({"robots": n, "rays": rays, "ours": rate, "us": 1e6 * n / rate,
                     "physics": statistics.median(p), "share": statistics.median(s)})
    return rows


def _time_call(fn: Callable[[], Any], budget: float = 0.15, repeats: int = 3) -> float:
    """Median over `repeats` of the mean microseconds of `fn` over about `budget` seconds."""
    fn()
    per = []
    for _ in range(repeats):
        k, t0 = 0, clock()
        while True:
            fn()
            k += 1
            spent = clock() - t0
            if spent >= budget:
                break
        per.append(1e6 * spent / k)
    return statistics.median(per)


def lidar_table() -> list[dict[str, Any]]:
    """One scan of the whole team, us: compiled kernel and numpy reference (same ranges)."""
    rows = []
    for n in ROBOTS:
        for rays in RAYS:
            env = make(n, rays)
            segs, so, circles, co = env.scene_primitives()
            lid = env.lidar
            theta = env.heading[:, None] + lid.angles[None, :]
            dirs = np.stack((np.cos(theta), np.sin(theta)), axis=1)
            pos = np.ascontiguousarray(env.pos)
            rng_m = float(env.config.lidar.range)
            a = scan_one_world(pos, dirs, None, rng_m, segs, so, circles, co)
            b = cast_rays(pos, theta, rng_m, segs, circles, so, co, dirs=dirs)
            if not np.array_equal(a, b):
                print(f"  note: {n} robots x {rays} rays: kernel and numpy differ by "
                      f"{np.abs(a - b).max():.1e} m")
            kernel_args = (pos, dirs, None, rng_m, segs, so, circles, co)
            numpy_args = (pos, theta, rng_m, segs, circles, so, co, dirs)
            t_c = _time_call(partial(scan_one_world, *kernel_args))
            t_n = _time_call(partial(cast_rays, *numpy_args))
            rows.append({"robots": n, "rays": rays, "compiled": t_c, "numpy": t_n,
                         "speedup": t_n / t_c})
    return rows


def compile_seconds() -> float:
    """Seconds of the first env step in this process: numba compiles the kernels (fresh
    checkout) or loads them from mrenv/__pycache__."""
    t0 = time.perf_counter()
    env = make(8, 64)
    env.step({a: np.zeros(2) for a in env.agents})
    return time.perf_counter() - t0


def _fmt(x: float) -> str:
    return f"{x:,.0f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1000, help="steps per repeat, side by side")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--scale-steps", type=int, default=300, help="steps per repeat, scaling")
    ap.add_argument("--clock", choices=sorted(CLOCKS), default="process",
                    help="process: CPU time of this process (default); wall: elapsed time")
    ap.add_argument("--vector", action="store_true",
                    help="also the vector env at K = 1, 4, 16, 64 (benchmarks/vector_throughput)")
    add_results_args(ap)
    args = ap.parse_args()
    _clock[0] = CLOCKS[args.clock]

    first = compile_seconds()
    print(f"first env step (kernels compiled or loaded from the cache): {first:.2f} s")

    sb = side_by_side(args.steps, args.repeats)
    print(f"\n8 agents, side by side ({args.clock} time, medians of {args.repeats}):")
    lo, hi = sb["ratio_range"]
    print(f"  mrenv intersection, 64 rays  {_fmt(sb['ours']):>9} agent-steps/s  "
          f"{sb['ratio']:.1f}x MPE2 (repeats {lo:.1f}-{hi:.1f}x), "
          f"{100 * sb['share']:.0f} % of physics only")
    print(f"  same, numpy code (no numba)  {_fmt(sb['numpy']):>9} agent-steps/s  "
          f"{sb['ratio_numpy']:.1f}x MPE2")
    print(f"  MPE2 {sb['mpe2_name']:<23} {_fmt(sb['mpe2']):>9} agent-steps/s")
    print(f"  physics only (the limit)     {_fmt(sb['physics']):>9} agent-steps/s")
    main_rows = [
        ["mrenv intersection (compiled, the default)", _fmt(sb["ours"]),
         f"{8e6 / sb['ours']:.0f}", f"{sb['ratio']:.1f}x ({lo:.1f}-{hi:.1f}x)",
         f"{100 * sb['share']:.0f} %"],
        ["mrenv intersection, numpy code (MRENV_COMPILED=0)", _fmt(sb["numpy"]),
         f"{8e6 / sb['numpy']:.0f}", f"{sb['ratio_numpy']:.1f}x",
         f"{100 * sb['numpy'] / sb['physics']:.0f} %"],
        [f"MPE2 {sb['mpe2_name']}", _fmt(sb["mpe2"]), f"{8e6 / sb['mpe2']:.0f}", "1.0x", ""],
        ["physics only: pymunk World.step + read_state (the limit)", _fmt(sb["physics"]),
         f"{8e6 / sb['physics']:.0f}", f"{sb['physics'] / sb['mpe2']:.1f}x", "100 %"],
    ]

    configs = [(n, 64) for n in ROBOTS] + [(8, r) for r in RAYS if r != 64]
    scale = scaling(args.scale_steps, args.repeats, configs)
    print(f"\n{'robots':>6} {'rays':>5} {'agent-steps/s':>14} {'us/step':>9} "
          f"{'physics only':>13} {'share':>6}")
    scale_rows = []
    for r in scale:
        print(f"{r['robots']:>6} {r['rays']:>5} {_fmt(r['ours']):>14} {r['us']:>9.0f} "
              f"{_fmt(r['physics']):>13} {100 * r['share']:>5.0f} %")
        scale_rows.append([r["robots"], r["rays"], _fmt(r["ours"]), f"{r['us']:.0f}",
                           _fmt(r["physics"]), f"{100 * r['share']:.0f} %"])

    lid = lidar_table()
    print(f"\n{'robots':>6} {'rays':>5} {'compiled us':>12} {'numpy us':>10} {'speed-up':>9}")
    lidar_rows = []
    for r in lid:
        print(f"{r['robots']:>6} {r['rays']:>5} {r['compiled']:>12.1f} {r['numpy']:>10.1f} "
              f"{r['speedup']:>8.1f}x")
        lidar_rows.append([r["robots"], r["rays"], f"{r['compiled']:.1f}", f"{r['numpy']:.1f}",
                           f"{r['speedup']:.1f}x"])

    tables: list[tuple[str, list[str], list[list[Any]]]] = [
        (f"8 agents side by side (medians of {args.repeats} x {args.steps} steps)",
         ["env", "agent-steps/s", "us / env step", "vs MPE2 (range over the repeats)",
          "of physics only"], main_rows),
        (f"Scaling (medians of {args.repeats} x {args.scale_steps} steps)",
         ["robots", "rays", "agent-steps/s", "us / env step", "physics only",
          "of physics only"], scale_rows),
        ("Lidar: one scan of the whole team (us), compiled kernel vs numpy reference",
         ["robots", "rays", "compiled", "numpy", "speed-up"], lidar_rows),
    ]
    aligns: list[list[str] | None] = [["l", "r", "r", "r", "r"], ["r"] * 6, ["r"] * 5]

    # --- the vector env's figures (benchmarks/vector_throughput.py) -------------------------
    if args.vector:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        import vector_throughput as vt

        vt.set_clock(args.clock)
        vrows = vt.measure((1, 4, 16, 64), 8, 64, args.scale_steps, args.repeats)
        print(f"\n{'K':>4} {'vector':>10} {'physics':>10} {'ratio':>6}")
        vec_rows = []
        for r in vrows:
            print(f"{r['K']:>4} {_fmt(r['vector']):>10} {_fmt(r['physics']):>10} "
                  f"{r['ratio']:>6.2f}")
            vec_rows.append([r["K"], _fmt(r["vector"]), f"{r['us_per_step']:.0f}",
                             _fmt(r["physics"]), f"{100 * r['ratio']:.0f} %",
                             f"{r['vector'] / sb['mpe2']:.1f}x"])
        tables.append((f"Vector env, 8 robots per world (medians of {args.repeats} x "
                       f"{args.scale_steps} steps)",
                       ["K", "agent-steps/s", "us / vector step", "physics only",
                        "of physics only", "vs MPE2 above"], vec_rows))
        aligns.append(["r"] * 6)

    save_results(args, "env_throughput", tables,
                 notes=f"Intersection, random actions, lidar every step, default peer link, one "
                       f"process. Clock: {args.clock} time"
                       + (" (CPU time of this process: other processes on a shared machine count "
                          "less)" if args.clock == "process" else "")
                       + f". First env step in a process (numba kernels compiled, or loaded from "
                       f"mrenv/__pycache__): {first:.2f} s. Physics only: pymunk's World.step "
                       "and read_state of the same world under the dynamics' accelerations, the "
                       "limit. Timings depend on the machine and its load: compare within one "
                       "run.",
                 align=aligns)


if __name__ == "__main__":
    main()
