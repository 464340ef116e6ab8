"""Score every policy the same way: policies x scenarios x robot counts x seeds through `rollout`.

    python -m baselines.compare --policies qp ppo orca goal_seeking --robots 4 8 --seeds 6
    mrenv-compare --scenarios intersection circle_swap --robots 4 --seeds 3 --backend ray
    mrenv-compare --backend ray --address auto --seeds 40    # on an existing Ray cluster

Each episode runs in a worker process (or a Ray task with `--backend ray`), is scored by
`mrenv.rollout`, and the per-episode summaries are aggregated per (policy, scenario, robots).
With `--backend ray --address auto` (or HOST:PORT) the episodes spread over the nodes of a running
Ray cluster (every node needs this project installed); without `--address`, a local Ray.
Writes `results.csv` (one row per episode), `summary.json`, `table.md`, plots (success,
collisions and on-time rate vs robot count, one episode's trajectories per policy) and a GIF per
policy to `--out`, and prints the markdown table.

Punctuality: `on_time_rate` is the fraction of all waypoints (every robot's whole route, goal
included) reached no later than stamp + `--on-time-tolerance` (default
`mrenv.rollout.ON_TIME_TOLERANCE`, 0.5 s; never reached: not on time); `mean_abs_lateness` is the
mean |arrival - stamp| over the reached waypoints (early counts as |early|).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import time
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from baselines import POLICY_NAMES
from mrenv.rollout import ON_TIME_TOLERANCE

METRICS = (
    "success_rate", "robot_collisions", "static_collisions", "timeout_rate", "on_time_rate",
    "mean_abs_lateness", "mean_lateness", "p95_lateness", "path_ratio", "rms_jerk",
    "min_separation", "decision_time_ms",
)
"""The per-episode summary keys (`EpisodeResult.summary`) that `aggregate` averages per cell."""
PERCENT = ("success_rate", "timeout_rate", "on_time_rate")
"""Rates the table shows in per cent."""
LABELS = {
    "qp": "QP planner (best)", "qp_paper": "QP planner (paper)", "ppo": "PPO (SB3)",
    "mappo": "MAPPO (BenchMARL)", "mappo_shield": "MAPPO + ORCA shield",
    "orca": "ORCA (RVO2)", "goal_seeking": "goal seeking", "random": "random",
}


@dataclass(frozen=True)
class Job:
    """One episode to run."""

    policy: str
    scenario: str
    robots: int
    seed: int
    env_options: dict[str, Any] = field(default_factory=dict)
    record: bool = False
    on_time_tolerance: float = ON_TIME_TOLERANCE


QP_PRESETS = {"qp": "best", "qp_paper": "paper"}  # policy name -> PlannerConfig preset


def _policies(name: str, env: Any) -> dict[str, Any]:
    from baselines import make_policy_factory

    if name in QP_PRESETS:
        from planner import PlannerConfig

        return make_policy_factory("qp", env, config=getattr(PlannerConfig, QP_PRESETS[name])())
    return make_policy_factory(name, env)


def run_job(job: Job) -> dict[str, Any]:
    """Run one episode; returns its summary row (and its frames when `job.record`)."""
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    import mrenv

    env = mrenv.parallel_env(job.scenario, num_robots=job.robots, **job.env_options)
    result = mrenv.rollout(env, _policies(job.policy, env), seed=job.seed, record=job.record,
                           on_time_tolerance=job.on_time_tolerance)
    row: dict[str, Any] = {"policy": job.policy, "scenario": job.scenario,
                           "robots": job.robots, "seed": job.seed}
    row.update(result.summary())
    row["robot_collision_rate"] = result.robot_collisions / job.robots
    row["static_collision_rate"] = result.static_collisions / job.robots
    row["wall_time_s"] = result.wall_time_s
    if job.record:
        row["frames"] = result.frames
    return row


def run_jobs(jobs: Sequence[Job], workers: int = 2, backend: str = "process",
             progress: bool = True, address: str | None = None) -> list[dict[str, Any]]:
    """Run the episodes in parallel worker processes ('process') or Ray tasks ('ray').

    With 'ray', an uninitialised Ray joins the cluster at `address` ("auto" or "HOST:PORT";
    every episode is one task, spread over the cluster's CPUs) or, without `address`, starts a
    local Ray of `workers` CPUs; an initialised Ray is used as it is."""
    if address is not None and backend != "ray":
        raise ValueError(f"address = {address!r} needs backend 'ray', got {backend!r}")
    from tqdm import tqdm

    bar = tqdm(total=len(jobs), desc="episodes", disable=not progress, unit="ep")
    rows: list[dict[str, Any]] = []
    if backend == "ray":
        try:
            import ray
        except ImportError as exc:
            raise ImportError("--backend ray needs Ray: pip install 'mrenv[ray]'") from exc
        if not ray.is_initialized():
            if address is not None:
                ray.init(address=address, log_to_driver=False)
            else:
                ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        remote = ray.remote(run_job)
        pending = [remote.remote(j) for j in jobs]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            rows.append(ray.get(done[0]))
            bar.update(1)
    elif backend == "process" and workers > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = [pool.submit(run_job, j) for j in jobs]
            for fut in as_completed(futures):
                rows.append(fut.result())
                bar.update(1)
    elif backend in ("process", "serial"):
        for j in jobs:
            rows.append(run_job(j))
            bar.update(1)
    else:
        raise ValueError(f"unknown backend {backend!r}; allowed: 'process', 'serial', 'ray'")
    bar.close()
    key = {(j.policy, j.scenario, j.robots, j.seed): k for k, j in enumerate(jobs)}
    rows.sort(key=lambda r: key[(r["policy"], r["scenario"], r["robots"], r["seed"])])
    return rows


def aggregate(rows: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (policy, scenario, robots): the mean over episodes of every metric (nan episodes left
    out; rates such as `on_time_rate` weigh each episode equally), except `min_separation` (the
    smallest) and `p95_lateness` (the largest episode p95, a conservative stand-in for the
    pooled p95)."""
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["policy"], r["scenario"], r["robots"]), []).append(r)
    out = []
    for (pol, scen, n), rs in groups.items():
        agg: dict[str, Any] = {"policy": pol, "scenario": scen, "robots": n, "episodes": len(rs)}
        for m in (*METRICS, "robot_collision_rate", "static_collision_rate"):
            vals = np.array([r[m] for r in rs], dtype=float)
            vals = vals[np.isfinite(vals)]
            if m == "min_separation":
                agg[m] = float(vals.min()) if len(vals) else math.nan
            elif m == "p95_lateness":
                agg[m] = float(np.max(vals)) if len(vals) else math.nan
            else:
                agg[m] = float(vals.mean()) if len(vals) else math.nan
        out.append(agg)
    return out


TABLE_COLUMNS = (
    ("policy", "policy"), ("scenario", "scenario"), ("robots", "N"), ("episodes", "eps"),
    ("success_rate", "success"), ("robot_collision_rate", "robot coll./robot"),
    ("static_collision_rate", "static coll./robot"), ("timeout_rate", "timeout"),
    ("on_time_rate", "on time"), ("mean_abs_lateness", "abs. lateness mean s"),
    ("mean_lateness", "lateness mean s"), ("p95_lateness", "lateness p95 s"),
    ("path_ratio", "path / straight"), ("rms_jerk", "RMS jerk"), ("min_separation", "min gap m"),
    ("decision_time_ms", "ms/decision"),
)
"""(summary key, header) of each column of `markdown_table`."""


def markdown_table(summary: Sequence[dict[str, Any]]) -> str:
    """One row per aggregated cell; rates in per cent, '-' where a value is nan."""
    cols = TABLE_COLUMNS
    lines = ["| " + " | ".join(h for _, h in cols) + " |",
             "|" + "|".join("---" for _ in cols) + "|"]
    for s in summary:
        cells = []
        for key, _ in cols:
            v = s[key]
            if key == "policy":
                cells.append(LABELS.get(v, v))
            elif isinstance(v, float):
                cells.append("-" if not math.isfinite(v) else
                             f"{100 * v:.0f} %" if key in PERCENT
                             else f"{v:.2f}")
            else:
                cells.append(str(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


SUMMARY_PANELS = (
    ("success_rate", 100.0, "success rate (%)"),
    ("robot_collision_rate", 1.0, "robot-robot contacts per robot"),
    ("static_collision_rate", 1.0, "robot-static contacts per robot"),
    ("on_time_rate", 100.0, "waypoints on time (%)"),
)
"""(summary key, scale, title) of each panel of `summary_figure`, left to right."""


def summary_figure(summary: Sequence[dict[str, Any]]) -> Any:
    """The matplotlib Figure of `plot_summary`: one panel per `SUMMARY_PANELS` entry (success
    rate, contacts per robot, on-time rate of the waypoints) vs robot count, one line per
    policy (and scenario, when there are several). The caller closes it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(SUMMARY_PANELS), figsize=(4.3 * len(SUMMARY_PANELS), 3.8))
    for scen in sorted({s["scenario"] for s in summary}):
        for pol in dict.fromkeys(s["policy"] for s in summary):
            pts = sorted((s["robots"], s) for s in summary
                         if s["policy"] == pol and s["scenario"] == scen)
            if not pts:
                continue
            x = [n for n, _ in pts]
            label = LABELS.get(pol, pol) + ("" if len({s["scenario"] for s in summary}) == 1
                                             else f" / {scen}")
            for ax, (key, scale, _) in zip(axes, SUMMARY_PANELS):
                ax.plot(x, [scale * s[key] for _, s in pts], "o-", label=label)
    for ax, (_, scale, title) in zip(axes, SUMMARY_PANELS):
        ax.set_title(title)
        ax.set_xlabel("robots")
        ax.grid(alpha=0.3)
        if scale == 100.0:
            ax.set_ylim(-5, 105)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_summary(summary: Sequence[dict[str, Any]], path: Path) -> Path:
    """Write `summary_figure(summary)` (success, contacts, on-time rate vs robot count) to path."""
    import matplotlib.pyplot as plt

    fig = summary_figure(summary)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_trajectories(recorded: Sequence[dict[str, Any]], path: Path) -> Path:
    """One recorded episode per policy: every robot's path over the scene."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    k = len(recorded)
    fig, axes = plt.subplots(1, k, figsize=(4.2 * k, 4.2), squeeze=False)
    for ax, row in zip(axes[0], recorded):
        frames = row["frames"]
        first = frames[0]
        for seg in first.walls:
            ax.plot(seg[[0, 2]], seg[[1, 3]], "k-", lw=2)
        for c in first.circles:
            ax.add_patch(plt.Circle(c[:2], c[2], color="0.5"))
        for poly in first.polygons:
            ax.fill(poly[:, 0], poly[:, 1], color="0.5")
        pos = np.array([f.positions for f in frames])  # (T, N, 2)
        act = np.array([f.active for f in frames])
        for i in range(pos.shape[1]):
            p = pos[act[:, i], i]
            line, = ax.plot(p[:, 0], p[:, 1], lw=1.5)
            ax.plot(*first.positions[i], "o", color=line.get_color())
            ax.plot(*first.waypoints[i][-1, :2], "x", color=line.get_color())
        ax.set_aspect("equal")
        ax.set_title(f"{LABELS.get(row['policy'], row['policy'])}\n{row['robots']} robots, "
                     f"seed {row['seed']}: success {100 * row['success_rate']:.0f} %", fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_gif(row: dict[str, Any], path: Path, every: int = 3) -> Path:
    from mrenv.render import Renderer, write_video

    renderer = Renderer(mode="rgb_array", size=400, show_lidar=False)
    frames = [renderer.draw(s) for s in row["frames"][::every]]
    return Path(write_video(frames, path, fps=max(1, 25 // every)))


def compare(policies: Sequence[str], scenarios: Sequence[str], robots: Sequence[int],
            seeds: int, out: Path, workers: int = 2, backend: str = "process",
            env_options: dict[str, Any] | None = None, gifs: bool = True,
            plots: bool = True, progress: bool = True,
            on_time_tolerance: float = ON_TIME_TOLERANCE,
            address: str | None = None) -> list[dict[str, Any]]:
    """Run the sweep, write every output file, return the aggregated summary rows.

    `address` (with `backend="ray"`): the Ray cluster to run the episodes on (`run_jobs`).

    `on_time_tolerance` (s) is the slack after a waypoint's stamp within which reaching it counts
    as on time (recorded in summary.json's meta)."""
    allowed = (*POLICY_NAMES, "qp_paper")
    bad = [p for p in policies if p not in allowed]
    if bad:
        raise ValueError(f"unknown policies {bad}; allowed: {list(allowed)}")
    env_options = dict(env_options or {})
    rec_n = max(robots)
    jobs = [Job(p, s, n, seed, env_options, record=(gifs or plots) and seed == 0 and n == rec_n
                and s == scenarios[0], on_time_tolerance=on_time_tolerance)
            for p in policies for s in scenarios for n in robots for seed in range(seeds)]
    t0 = time.perf_counter()
    rows = run_jobs(jobs, workers=workers, backend=backend, progress=progress, address=address)
    out.mkdir(parents=True, exist_ok=True)
    recorded = [r for r in rows if "frames" in r]
    flat = [{k: v for k, v in r.items() if k != "frames"} for r in rows]
    with open(out / "results.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(flat[0]))
        writer.writeheader()
        writer.writerows(flat)
    summary = aggregate(flat)
    meta = {"policies": list(policies), "scenarios": list(scenarios), "robots": list(robots),
            "seeds": seeds, "env_options": env_options, "backend": backend, "address": address,
            "on_time_tolerance": on_time_tolerance, "wall_time_s": time.perf_counter() - t0}
    (out / "summary.json").write_text(json.dumps({"meta": meta, "summary": summary}, indent=2))
    table = markdown_table(summary)
    (out / "table.md").write_text(table + "\n")
    if plots:
        plot_summary(summary, out / "success_collisions.png")
        if recorded:
            plot_trajectories(recorded, out / "trajectories.png")
    if gifs:
        for r in recorded:
            write_gif(r, out / f"{r['policy']}_{r['scenario']}_{r['robots']}.gif")
    return summary


@dataclass
class CompareArgs:
    policies: list[str]
    scenarios: list[str]
    robots: list[int]
    seeds: int
    workers: int
    backend: str
    out: str
    max_cycles: int
    no_gifs: bool
    no_plots: bool
    on_time_tolerance: float = ON_TIME_TOLERANCE
    address: str | None = None


def parse_args(argv: Sequence[str] | None = None) -> CompareArgs:
    import mrenv

    ap = argparse.ArgumentParser(prog="mrenv-compare", description=__doc__.splitlines()[0])
    ap.add_argument("--policies", nargs="+", default=["qp", "ppo", "orca", "goal_seeking"],
                    help=f"any of {[*POLICY_NAMES, 'qp_paper']}")
    ap.add_argument("--scenarios", nargs="+", default=["intersection"],
                    choices=mrenv.scenario_names())
    ap.add_argument("--robots", nargs="+", type=int, default=[4, 8])
    ap.add_argument("--seeds", type=int, default=6)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--backend", default="process", choices=["process", "serial", "ray"])
    ap.add_argument("--address", default=None,
                    help="with --backend ray: the Ray cluster to join ('auto' or HOST:PORT; "
                         "default: start a local Ray of --workers CPUs)")
    ap.add_argument("--out", default="out/compare")
    ap.add_argument("--max-cycles", type=int, default=1500,
                    help="episode limit in control steps (60 s at 25 Hz)")
    ap.add_argument("--no-gifs", action="store_true")
    ap.add_argument("--no-plots", action="store_true")
    ap.add_argument("--on-time-tolerance", type=float, default=ON_TIME_TOLERANCE,
                    help="slack (s) after a waypoint's stamp within which reaching it counts as "
                         "on time")
    return CompareArgs(**vars(ap.parse_args(argv)))


def main(argv: Sequence[str] | None = None) -> None:
    args = parse_args(argv)
    summary = compare(args.policies, args.scenarios, args.robots, args.seeds, Path(args.out),
                      workers=args.workers, backend=args.backend,
                      env_options={"max_cycles": args.max_cycles}, gifs=not args.no_gifs,
                      plots=not args.no_plots, on_time_tolerance=args.on_time_tolerance,
                      address=args.address)
    print(markdown_table(summary))
    print(f"\nwrote {args.out}/: results.csv, summary.json, table.md"
          + ("" if args.no_plots else ", success_collisions.png, trajectories.png")
          + ("" if args.no_gifs else ", one GIF per policy"))
    print(json.dumps(asdict(args)))


if __name__ == "__main__":
    main()
