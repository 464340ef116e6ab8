"""Vector env throughput: K worlds stepped together against the physics-only limit, and PPO.

    .venv/bin/python benchmarks/vector_throughput.py [--ks 1 4 16 64] [--steps 300]
        [--repeats 5] [--workers 2] [--ppo-timesteps 8192] [--sb3-before-rev REV]

Intersection with 8 robots (arms 5 m long), 64-ray lidar every step, default peer link, random
actions, one process (`OMP_NUM_THREADS=1`, torch on one thread), timed by this process's CPU
time (`--clock wall` for elapsed time). For each K, in every repeat and
in this order: `mrenv.vector_env` stepping all K worlds; the **physics-only** stepping of the same
K worlds (for each world pymunk's `World.step` and `World.read_state` under the accelerations the
robots' dynamics command; the dynamics themselves untimed), the limit the vector env is held to;
and K separate `parallel_env`s stepped one by one with action dicts (what the SB3 wrapper did
before the vector env). Rates are medians of the repeats; the ratio is taken within each repeat
and its median reported. A second pass times the vector env's stages (where the time goes).

PPO: `model.learn` with the project's hyperparameters (baselines/sb3/hyperparams.yml,
intersection, 8 robots: 2 copies, 16 slots) through `baselines.sb3.vec_env.MultiRobotVecEnv`;
the wall time splits into the env (`step_wait`: the vector step and the features), PPO's
updates (`train`) and the rest (the policy's forward passes and the rollout buffer).
`--sb3-before-rev REV` also measures, in the same run and on the same env, the
`MultiRobotVecEnv` of baselines/sb3/vec_env.py as it was at git revision REV (`9411a71^`: the
wrapper that stepped each copy's ParallelEnv with dicts, before it ran on the vector env).
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import statistics
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from common import ROOT, add_results_args, save_results  # noqa: E402

import mrenv  # noqa: E402
from mrenv.vector import MultiRobotVectorEnv  # noqa: E402

CLOCKS = {"process": time.process_time, "wall": time.perf_counter}
"""`--clock`: CPU time of this process (the default: on a shared machine other processes' load
does not count) or wall time. Worker processes are always timed by the wall clock."""
_clock = [time.process_time]


def clock() -> float:
    """The benchmark's clock (`set_clock`)."""
    return _clock[0]()


def set_clock(name: str) -> None:
    """Time with `CLOCKS[name]` from now on."""
    _clock[0] = CLOCKS[name]


STAGES = ("_check_actions", "_simulate", "_contacts", "_sense", "_observe")
"""Stages of `MultiRobotVectorEnv.step` timed by `breakdown`; the rest is tasks, rewards,
terminations, infos and resets."""


def env_config(robots: int = 8, rays: int = 64) -> dict[str, Any]:
    """The benchmark's worlds: intersection, 5 m arms, `rays` lidar rays, episodes that never
    time out (so every robot steps every step)."""
    return {"num_robots": robots, "max_cycles": 10**9, "arm_length": 5.0,
            "lidar": {"num_rays": rays}}


def _vector_run(venv: MultiRobotVectorEnv, acts: np.ndarray) -> tuple[int, float]:
    agent_steps = 0
    t0 = clock()
    for a in acts:
        agent_steps += int(venv._active.sum())
        venv.step(a)
    return agent_steps, clock() - t0


def _physics_run(phys: MultiRobotVectorEnv, acts: np.ndarray) -> tuple[int, float]:
    """pymunk's stepping of `phys`'s worlds (World.step + read_state) under the accelerations
    the dynamics command for `acts`; only the world loop is timed."""
    k, n = phys.num_envs, phys.num_robots
    nd = phys._nd
    state = phys._state
    spent = 0.0
    for a in acts:
        cmd = phys._dyn.commands(np.clip(a.reshape(k * n, 2).astype(np.float64), -1.0, 1.0))
        accel, dd_vel, dd_omega = phys._dyn.plan_step(state.reshape(k * n, 6), cmd, phys._dt,
                                                      phys._substeps)
        accel = accel.reshape(k, n, 2)
        t0 = clock()
        for w, env in enumerate(phys.envs):
            env.world.step(accel[w], dd_vel[:, w * nd:(w + 1) * nd],
                           dd_omega[:, w * nd:(w + 1) * nd])
            state[w] = env.world.read_state()
        spent += clock() - t0
    return len(acts) * k * n, spent


def _separate_run(envs: list[Any], acts: np.ndarray) -> tuple[int, float]:
    agent_steps = 0
    t0 = clock()
    for a in acts:
        for w, env in enumerate(envs):
            if not env.agents:
                env.reset()
            agent_steps += len(env.agents)
            env.step({ag: a[w, env.agent_index[ag]] for ag in env.agents})
    return agent_steps, clock() - t0


def measure(ks: tuple[int, ...] = (1, 4, 16, 64), robots: int = 8, rays: int = 64,
            steps: int = 300, repeats: int = 5, seed: int = 0,
            separate_steps: int | None = None) -> list[dict[str, Any]]:
    """One row per K: agent-steps/s of the vector env, of the physics-only stepping of the same
    worlds and of K separate parallel_envs (medians of `repeats`), the vector / physics ratio
    (median of the per-repeat ratios) and the speed-up over the separate envs.
    `separate_steps` (default steps // 4) steps the slow separate envs fewer times."""
    cfg = env_config(robots, rays)
    sep_steps = max(1, steps // 4 if separate_steps is None else separate_steps)
    rows = []
    for k in ks:
        venv = MultiRobotVectorEnv("intersection", k, **cfg)
        phys = MultiRobotVectorEnv("intersection", k, **cfg)
        envs = [mrenv.parallel_env("intersection", **cfg) for _ in range(k)]
        venv.reset(seed=seed)
        phys.reset(seed=seed)
        for j, env in enumerate(envs):
            env.reset(seed=seed + j)
        rng = np.random.default_rng(seed)
        venv.step(rng.uniform(-1, 1, (k, robots, 2)))  # compiles / loads the kernels
        vec, phy, sep, ratio = [], [], [], []
        for _ in range(repeats):
            acts = rng.uniform(-1, 1, (steps, k, robots, 2)).astype(np.float32)
            n_v, t_v = _vector_run(venv, acts)
            n_p, t_p = _physics_run(phys, acts)
            n_s, t_s = _separate_run(envs, acts[:sep_steps])
            vec.append(n_v / t_v)
            phy.append(n_p / t_p)
            sep.append(n_s / t_s)
            ratio.append((n_v / t_v) / (n_p / t_p))
        rv, rp, rs = (statistics.median(x) for x in (vec, phy, sep))
        rows.append({"K": k, "robots": robots, "vector": rv, "physics": rp,
                     "ratio": statistics.median(ratio), "separate": rs, "speedup": rv / rs,
                     "us_per_step": 1e6 * k * robots / rv})
        venv.close()
        phys.close()
    return rows


def breakdown(k: int = 16, robots: int = 8, rays: int = 64, steps: int = 300,
              seed: int = 0) -> dict[str, float]:
    """Microseconds per vector step spent in each of `STAGES` (and `rest`, `total`)."""
    venv = MultiRobotVectorEnv("intersection", k, **env_config(robots, rays))
    venv.reset(seed=seed)
    spent = dict.fromkeys(STAGES, 0.0)

    def timed(name: str) -> Any:
        fn = getattr(venv, name)

        def run(*args: Any) -> Any:
            t0 = clock()
            out = fn(*args)
            spent[name] += clock() - t0
            return out
        return run

    for name in STAGES:
        setattr(venv, name, timed(name))
    rng = np.random.default_rng(seed)
    acts = rng.uniform(-1, 1, (steps + 10, k, robots, 2)).astype(np.float32)
    for a in acts[:10]:
        venv.step(a)
    spent = dict.fromkeys(STAGES, 0.0)
    t0 = clock()
    for a in acts[10:]:
        venv.step(a)
    total = clock() - t0
    out = {name: 1e6 * v / steps for name, v in spent.items()}
    out["rest"] = 1e6 * total / steps - sum(out.values())
    out["total"] = 1e6 * total / steps
    venv.close()
    return out


def measure_workers(k: int = 16, workers: int = 2, robots: int = 8, rays: int = 64,
                    steps: int = 300, repeats: int = 3, seed: int = 0) -> dict[str, float]:
    """Agent-steps/s of `vector_env(..., workers=W)` against workers=1 (medians)."""
    cfg = env_config(robots, rays)
    out: dict[str, float] = {}
    for w in (1, workers):
        venv = mrenv.vector_env("intersection", num_envs=k, workers=w, **cfg)
        try:
            venv.reset(seed=seed)
            rng = np.random.default_rng(seed)
            venv.step(rng.uniform(-1, 1, (k, robots, 2)))
            rates = []
            for _ in range(repeats):
                acts = rng.uniform(-1, 1, (steps, k, robots, 2)).astype(np.float32)
                t0 = time.perf_counter()
                for a in acts:
                    venv.step(a)
                rates.append(steps * k * robots / (time.perf_counter() - t0))
            out[str(w)] = statistics.median(rates)
        finally:
            venv.close()
    return out


def load_vec_env_class(rev: str) -> type:
    """`MultiRobotVecEnv` of baselines/sb3/vec_env.py at git revision `rev` (an earlier version
    of the SB3 wrapper), loaded from `git show` into a temporary module."""
    src = subprocess.run(["git", "show", f"{rev}:baselines/sb3/vec_env.py"], cwd=ROOT,
                         check=True, capture_output=True, text=True).stdout
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "vec_env_before.py"
        path.write_text(src)
        spec = importlib.util.spec_from_file_location("vec_env_before", str(path))
        if spec is None or spec.loader is None:  # pragma: no cover
            raise ImportError(path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    return module.MultiRobotVecEnv


def measure_ppo(vec_env_cls: type | None = None, robots: int = 8, timesteps: int = 8192,
                seed: int = 0, scenario: str = "intersection") -> dict[str, float]:
    """Env steps (robot slots) per second inside `PPO.learn` and the split of its wall time:
    env (`step_wait`), train (PPO's updates) and policy (the rest: forward passes, buffer)."""
    import torch
    from stable_baselines3 import PPO

    from baselines.features import EgoFeatures
    from baselines.sb3 import train as train_mod
    from baselines.sb3.vec_env import MultiRobotVecEnv

    torch.set_num_threads(1)
    cls = vec_env_cls or MultiRobotVecEnv
    hp = train_mod.load_hyperparams(scenario, robots)
    env_cfg = hp.get("env", {})

    def make() -> Any:
        return mrenv.parallel_env(scenario, num_robots=robots, **env_cfg)

    feats = EgoFeatures(make().layout, **hp.get("features", {}))
    venv = cls(make, copies=int(hp.get("copies", 1)), features=feats)
    model = PPO("MlpPolicy", venv, seed=seed, device="cpu", verbose=0,
                **train_mod.algo_kwargs(hp.get("ppo", {})))
    spent = {"env": 0.0, "train": 0.0}
    step_wait, train = venv.step_wait, model.train

    def timed_step_wait() -> Any:
        t0 = clock()
        out = step_wait()
        spent["env"] += clock() - t0
        return out

    def timed_train() -> None:
        t0 = clock()
        train()
        spent["train"] += clock() - t0

    venv.step_wait = timed_step_wait  # type: ignore[method-assign]
    model.train = timed_train  # type: ignore[method-assign]
    t0 = clock()
    model.learn(timesteps)
    wall = clock() - t0
    venv.close()
    n = int(model.num_timesteps)
    return {"num_envs": venv.num_envs, "timesteps": n, "wall_s": wall, "steps_per_s": n / wall,
            "env_s": spent["env"], "train_s": spent["train"],
            "policy_s": wall - spent["env"] - spent["train"],
            "env_steps_per_s": n / spent["env"]}


def _fmt(x: float) -> str:
    return f"{x:,.0f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ks", type=int, nargs="+", default=[1, 4, 16, 64])
    ap.add_argument("--robots", type=int, default=8)
    ap.add_argument("--rays", type=int, default=64)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--workers", type=int, default=2, help="worker processes for the workers row "
                    "(0: skip it)")
    ap.add_argument("--ppo-timesteps", type=int, default=8192, help="0: skip PPO")
    ap.add_argument("--ppo-repeats", type=int, default=3)
    ap.add_argument("--sb3-before-rev", default=None,
                    help="git revision whose baselines/sb3/vec_env.py is measured alongside "
                         "(e.g. 9411a71^)")
    ap.add_argument("--clock", choices=sorted(CLOCKS), default="process",
                    help="process: CPU time of this process (default); wall: elapsed time")
    add_results_args(ap)
    args = ap.parse_args()
    set_clock(args.clock)

    rows = measure(tuple(args.ks), args.robots, args.rays, args.steps, args.repeats)
    print(f"{'K':>4} {'vector':>10} {'physics':>10} {'ratio':>6} {'separate':>10} {'speed-up':>8}")
    table = []
    for r in rows:
        print(f"{r['K']:>4} {_fmt(r['vector']):>10} {_fmt(r['physics']):>10} "
              f"{r['ratio']:>6.2f} {_fmt(r['separate']):>10} {r['speedup']:>7.1f}x")
        table.append([r["K"], r["robots"], _fmt(r["vector"]), f"{r['us_per_step']:.0f}",
                      _fmt(r["physics"]), f"{100 * r['ratio']:.0f} %", _fmt(r["separate"]),
                      f"{r['speedup']:.1f}x"])
    tables: list[tuple[str, list[str], list[list[Any]]]] = [(
        f"Agent-steps per second, one process (medians of {args.repeats} x {args.steps} steps)",
        ["K", "robots", "vector env", "us / vector step", "physics only", "vector / physics",
         "K parallel_envs", "speed-up"], table)]
    aligns: list[list[str] | None] = [["r"] * 8]

    parts = []
    for k in args.ks:
        b = breakdown(k, args.robots, args.rays, args.steps)
        print(f"K={k}: " + ", ".join(f"{s.strip('_')} {v:.0f}" for s, v in b.items()) + " us")
        parts.append([k, *(f"{b[s]:.0f} ({100 * b[s] / b['total']:.0f} %)"
                           for s in (*STAGES, "rest")), f"{b['total']:.0f}"])
    tables.append(("Where the time goes: microseconds per vector step (share of the step)",
                   ["K", "actions", "simulate (dynamics + pymunk)", "contacts", "lidar",
                    "observations", "tasks, rewards, ends, infos, resets", "total"], parts))
    aligns.append(["r"] * 8)

    if args.workers > 1:
        w = measure_workers(16, args.workers, args.robots, args.rays, args.steps)
        print(f"workers (K=16): 1 -> {_fmt(w['1'])}, {args.workers} -> "
              f"{_fmt(w[str(args.workers)])} agent-steps/s")
        tables.append(("Worker processes, K = 16 (medians of 3)",
                       ["workers", "agent-steps/s"],
                       [[1, _fmt(w["1"])], [args.workers, _fmt(w[str(args.workers)])]]))
        aligns.append(["r", "r"])

    if args.ppo_timesteps > 0:
        variants: list[tuple[str, type | None]] = [("vector env (this commit)", None)]
        if args.sb3_before_rev is not None:
            variants.insert(0, (f"dict wrapper of {args.sb3_before_rev}",
                                load_vec_env_class(args.sb3_before_rev)))
        ppo_rows = []
        for label, cls in variants:
            res = [measure_ppo(cls, args.robots, args.ppo_timesteps, seed=s)
                   for s in range(args.ppo_repeats)]
            med = {key: statistics.median(r[key] for r in res) for key in res[0]}
            wall = med["wall_s"]
            print(f"PPO {label}: {med['steps_per_s']:,.0f} steps/s in learn; env "
                  f"{med['env_s']:.2f} s, policy {med['policy_s']:.2f} s, train "
                  f"{med['train_s']:.2f} s of {wall:.2f} s")
            ppo_rows.append([label, int(med["num_envs"]), int(med["timesteps"]),
                             _fmt(med["steps_per_s"]), _fmt(med["env_steps_per_s"]),
                             f"{med['env_s']:.2f} ({100 * med['env_s'] / wall:.0f} %)",
                             f"{med['policy_s']:.2f} ({100 * med['policy_s'] / wall:.0f} %)",
                             f"{med['train_s']:.2f} ({100 * med['train_s'] / wall:.0f} %)",
                             f"{wall:.2f}"])
        tables.append((f"PPO training throughput (medians of {args.ppo_repeats} runs)",
                       ["SB3 VecEnv", "slots", "timesteps", "steps/s in learn",
                        "env steps/s (step_wait only)", "env s", "policy s", "train s",
                        "wall s"], ppo_rows))
        aligns.append(["l"] + ["r"] * 8)

    save_results(args, "vector_throughput", tables,
                 notes="Intersection, 8 robots, 64-ray lidar every step, random actions, one "
                       "process unless stated. Physics only: pymunk's World.step and read_state "
                       "of the same worlds, the limit. Clock: " + args.clock + " time"
                       + (" (CPU time of this process, so that other processes on a shared "
                          "machine do not count)" if args.clock == "process" else "")
                       + "; the workers row uses wall time. K parallel_envs: the same worlds "
                       "as separate envs stepped with dicts (steps / 4 of them). At K = 1 the "
                       "vector env's batching buys nothing and a parallel_env is faster. "
                       "Timings depend on the machine and its load: compare within one run.",
                 align=aligns)


if __name__ == "__main__":
    main()
