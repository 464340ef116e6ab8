"""MAPPO (BenchMARL) with a centralised critic, on a mix of scenarios and team sizes.

    python -m baselines.mappo.train --out baselines/mappo/checkpoints/mixed --max-minutes 45

`config.yml` (beside this file, or `--config`) holds the scenario / team-size mix, the training
env settings, the feature and warm-start settings and BenchMARL's algorithm and experiment
options. One BenchMARL experiment trains on `MixedTeamEnv` (an episode's scenario and team size
are drawn at its reset; `max_robots` agent slots, absent ones masked) wrapped by
`mrenv.integrations.torchrl.wrap`:

- the actor is one parameter-shared MLP on each robot's `EgoFeatures` (the SB3 PPO's features,
  whose size does not depend on the team size), warm-started from `init_from` (an `actor.npz`);
- the critic is centralised: one MLP per agent slot on `MixedTeamEnv.state()` (every robot's
  position, velocity, heading, current waypoint and time left, active flag; the scenario);
  the first `critic_warmup_iters` iterations train the critic only.

Written to `--out`: `actor.npz` (the actor as plain arrays, read with `allow_pickle=False`),
`config.yml` (the resolved config, the exact command, versions, frames, wall time),
`training_log.csv` (one row per iteration: frames, robot episodes ended, arrival and contact
rates, mean step reward), `learning_curve.png` and `checksums.json` (sha256 of `actor.npz`).
`--snapshot-every K` also writes `snapshots/actor_<iter>.npz` every K iterations; `--select N`
then keeps the snapshot with the best mean success on N validation episodes per entry of
`--select-on` (seeds 10000, ...; never the comparison's seeds) as `actor.npz` (the snapshots
are removed afterwards; the scores are in `config.yml`). `actor_lr` / `critic_lr` in the config
override BenchMARL's single `lr` per optimizer.
"""

from __future__ import annotations

import argparse
import copy
import csv
import json
import shlex
import shutil
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import yaml

CONFIG = Path(__file__).with_name("config.yml")
VALIDATION_SEED = 10_000
LOG_FIELDS = ("iter", "frames", "wall_s", "robot_episodes", "arrived", "collided", "timeout",
              "contacts_per_robot_episode", "mean_step_reward", "active_share")


@dataclass
class TrainArgs:
    """Command-line arguments (`--name value` for each field)."""

    config: str = str(CONFIG)
    out: str = "baselines/mappo/checkpoints/mixed"
    seed: int = 0
    max_minutes: float = 45.0  # stop after this much wall time (0: no limit)
    frames: int = 0  # 0: experiment.max_n_frames from the config
    snapshot_every: int = 0  # iterations between actor snapshots (0: none)
    select: int = 0  # validation episodes per select-on entry (0: keep the last actor)
    select_on: str = "intersection:8,intersection:4,circle_swap:4,doorway:4,obstacle_field:4"
    threads: int = 1


def parse_args(argv: list[str] | None = None) -> TrainArgs:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for f in fields(TrainArgs):
        parser.add_argument(f"--{f.name.replace('_', '-')}", dest=f.name, type=type(f.default),
                            default=f.default, help=f"(default: {f.default!r})")
    return TrainArgs(**vars(parser.parse_args(argv)))


def load_config(path: str | Path = CONFIG) -> dict[str, Any]:
    """The training config (YAML, safe-loaded)."""
    with open(path) as fh:
        cfg = yaml.safe_load(fh)
    missing = {"mix", "env", "actor", "critic", "algorithm", "experiment"} - set(cfg)
    if missing:
        raise KeyError(f"{path}: missing sections {sorted(missing)}")
    return cfg


def _mixed_task_class() -> type:
    from baselines.mappo.mixed_env import MixedTeamEnv
    from mrenv.integrations.benchmarl import MrenvClass
    from mrenv.integrations.torchrl import wrap

    class MixedTask(MrenvClass):
        """A `MrenvClass` whose env is a wrapped `MixedTeamEnv` (config: mix, max_robots,
        env, features)."""

        def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: int | None,
                        device: Any):
            c = copy.deepcopy(self.config)
            return lambda: wrap(MixedTeamEnv(c["mix"], c["max_robots"], c["env"],
                                             c.get("features"), seed=seed),
                                return_state=True, seed=seed, device=device)

        def max_steps(self, env: Any) -> int:
            return int(self.config["env"].get("max_cycles", 1000))

    MixedTask.__qualname__ = "MixedTask"
    globals()["MixedTask"] = MixedTask  # BenchMARL pickles the task into its run folder
    return MixedTask


def make_task(cfg: dict[str, Any]) -> Any:
    """The BenchMARL task of the mix (a `MrenvClass` whose env is a wrapped `MixedTeamEnv`)."""
    cls = globals().get("MixedTask") or _mixed_task_class()
    return cls(name="MIXED", config={k: cfg[k] for k in ("mix", "max_robots", "env", "features")})


def _mlp_config(spec: dict[str, Any]) -> Any:
    import torch
    from benchmarl.models import MlpConfig

    m = MlpConfig.get_from_yaml()
    m.num_cells = list(spec["num_cells"])
    m.activation_class = getattr(torch.nn, spec.get("activation", "Tanh"))
    return m


def actor_linears(experiment: Any, group: str = "robot") -> list[Any]:
    """The actor's weight and bias tensors [(w0, b0), (w1, b1), ...] (parameter-shared)."""
    params = dict(experiment.group_policies[group].named_parameters())
    names = sorted({n.rsplit(".", 1)[0] for n in params if n.endswith(".weight")},
                   key=lambda n: int(n.rsplit(".", 1)[1]))
    return [(params[n + ".weight"], params[n + ".bias"]) for n in names]


def export_actor(experiment: Any, path: str | Path, activation: str = "Tanh") -> Path:
    """Write the actor's mean as `actor.npz` (w<k>, b<k>, act<k>: plain arrays; the last layer
    keeps the action mean rows only, the scale rows are dropped)."""
    lin = actor_linears(experiment)
    arrays: dict[str, np.ndarray] = {}
    for k, (w, b) in enumerate(lin):
        w, b = w.detach().double().numpy(), b.detach().double().numpy()
        last = k == len(lin) - 1
        if last:  # NormalParamExtractor: the first half is loc, the second the scale
            half = w.shape[0] // 2
            w, b = w[:half], b[:half]
        arrays[f"w{k}"], arrays[f"b{k}"] = w, b
        arrays[f"act{k}"] = np.array("Identity" if last else activation)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, **arrays)
    return path


def warm_start(experiment: Any, npz: str | Path, init_std: float) -> None:
    """Copy an `actor.npz` (e.g. the SB3 PPO's) into the actor's mean; scale rows: weights 0,
    bias giving `init_std` through BenchMARL's biased softplus (bias 1.0)."""
    import torch

    from baselines.mappo.policy import read_actor

    layers = read_actor(npz)
    lin = actor_linears(experiment)
    if len(layers) != len(lin):
        raise ValueError(f"{npz}: {len(layers)} layers, the actor has {len(lin)}")
    with torch.no_grad():
        for k, ((w_np, b_np, _), (w, b)) in enumerate(zip(layers, lin)):
            if k < len(lin) - 1:
                w.copy_(torch.as_tensor(w_np))
                b.copy_(torch.as_tensor(b_np))
            else:
                half = w.shape[0] // 2
                w[:half] = torch.as_tensor(w_np)
                b[:half] = torch.as_tensor(b_np)
                w[half:] = 0.0
                # biased_softplus_1.0: scale = softplus(x + log(e - 1)); want scale = init_std
                b[half:] = float(np.log(np.expm1(init_std)) - np.log(np.expm1(1.0)))


def batch_stats(batch: Any, group: str = "robot") -> dict[str, float]:
    """Per-robot episode outcomes and rewards in one collected batch."""
    from mrenv.env import OUTCOME_CODES

    mask = batch.get((group, "mask"))  # acting at this step
    done = batch.get(("next", group, "done")).squeeze(-1)
    info = batch.get(("next", group, "info"))
    ended = mask & done
    outcome = info.get("outcome")[ended]
    n = int(ended.sum())
    rew = batch.get(("next", group, "reward")).squeeze(-1)[mask]
    contacts = float(info.get("contacts")[mask].sum())

    def share(code: str) -> float:
        return float((outcome == OUTCOME_CODES[code]).float().mean()) if n else float("nan")

    return {"robot_episodes": n, "arrived": share("arrived"), "collided": share("collided"),
            "timeout": share("timeout"),
            "contacts_per_robot_episode": contacts / n if n else float("nan"),
            "mean_step_reward": float(rew.mean()) if rew.numel() else float("nan"),
            "active_share": float(mask.float().mean())}


class _Stop(Exception):
    """Raised from the callback to end training at the wall-clock limit."""


def make_callback(log: list[dict[str, Any]], t0: float, max_s: float, warmup: int, lr: float,
                  critic_lr: float, snapshot_every: int, out: Path, activation: str) -> Any:
    from benchmarl.experiment.callback import Callback

    class TrainCallback(Callback):
        def on_batch_collected(self, batch: Any) -> None:
            exp = self.experiment
            it = exp.n_iters_performed
            for g in exp.optimizers["robot"]["loss_objective"].param_groups:
                g["lr"] = 0.0 if it < warmup else lr
            for g in exp.optimizers["robot"]["loss_critic"].param_groups:
                g["lr"] = critic_lr
            row = {"iter": it, "frames": int(exp.total_frames),
                   "wall_s": round(time.perf_counter() - t0, 1), **batch_stats(batch)}
            log.append(row)
            print(json.dumps(row), flush=True)
            if snapshot_every and it and it % snapshot_every == 0:
                export_actor(exp, out / "snapshots" / f"actor_{it:04d}.npz", activation)
            if max_s > 0 and time.perf_counter() - t0 > max_s:
                raise _Stop

    return TrainCallback()


def plot_log(log: list[dict[str, Any]], png: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    frames = [r["frames"] for r in log]
    fig, ax = plt.subplots(figsize=(7, 4), dpi=100)
    ax.plot(frames, [r["arrived"] for r in log], color="tab:green", label="arrived")
    ax.plot(frames, [r["collided"] for r in log], color="tab:red", label="collided")
    ax.set_ylim(0, 1)
    ax.set_xlabel("env steps (BenchMARL frames)")
    ax.set_ylabel("share of robot episodes")
    ax2 = ax.twinx()
    ax2.plot(frames, [r["mean_step_reward"] for r in log], color="tab:blue", alpha=0.6)
    ax2.set_ylabel("mean reward per robot-step (blue)")
    ax.legend(loc="upper left")
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(png)
    plt.close(fig)
    return png


def validate(npz: Path, features_cfg: dict, entries: list[tuple[str, int]], episodes: int
             ) -> dict[str, float]:
    """Success rate of an actor on the default task of each (scenario, robots), validation
    seeds VALIDATION_SEED + k."""
    import mrenv
    from baselines.mappo.policy import MappoActor, MappoPolicy

    actor = MappoActor.from_file(npz, {"features": features_cfg})
    out = {}
    for scen, n in entries:
        env = mrenv.parallel_env(scen, num_robots=n)
        rates = []
        for k in range(episodes):
            pols = {a: MappoPolicy(a, actor, env.layout) for a in env.possible_agents}
            rates.append(mrenv.rollout(env, pols, seed=VALIDATION_SEED + k).success_rate)
        out[f"{scen}_{n}"] = float(np.mean(rates))
    return out


def train(args: TrainArgs, command: str = "") -> Path:
    import benchmarl
    import torch
    import torchrl
    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig

    import mrenv

    torch.set_num_threads(max(1, args.threads))
    cfg = load_config(args.config)
    cfg.setdefault("max_robots", 12)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "checksums.json").unlink(missing_ok=True)  # stale until the new actor is written
    task = make_task(cfg)
    exp_cfg = ExperimentConfig.get_from_yaml()
    for k, v in cfg["experiment"].items():
        setattr(exp_cfg, k, v)
    if args.frames:
        exp_cfg.max_n_frames = args.frames
    exp_cfg.loggers = []
    exp_cfg.render = False
    exp_cfg.evaluation = False
    exp_cfg.create_json = False
    exp_cfg.checkpoint_at_end = False
    exp_cfg.checkpoint_interval = 0
    run_dir = tempfile.mkdtemp(prefix="mappo_benchmarl_")  # BenchMARL's own run files
    exp_cfg.save_folder = run_dir
    algo = MappoConfig.get_from_yaml()
    for k, v in cfg["algorithm"].items():
        setattr(algo, k, v)
    log: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    activation = cfg["actor"].get("activation", "Tanh")
    actor_lr = float(cfg.get("actor_lr", exp_cfg.lr))
    critic_lr = float(cfg.get("critic_lr", exp_cfg.lr))
    callback = make_callback(log, t0, 60 * args.max_minutes,
                             int(cfg.get("critic_warmup_iters", 0)), actor_lr, critic_lr,
                             args.snapshot_every, out, activation)
    experiment = Experiment(task=task, algorithm_config=algo,
                            model_config=_mlp_config(cfg["actor"]),
                            critic_model_config=_mlp_config(cfg["critic"]), seed=args.seed,
                            config=exp_cfg)
    # attached after construction: BenchMARL pickles its callbacks into its run folder
    callback.experiment = experiment
    experiment.callbacks.append(callback)
    if cfg.get("init_from"):
        warm_start(experiment, cfg["init_from"], float(cfg.get("init_std", 0.3)))
    stopped = "frames"
    try:
        experiment.run()
    except _Stop:
        stopped = "wall clock"
        experiment.close()
    wall = time.perf_counter() - t0
    shutil.rmtree(run_dir, ignore_errors=True)
    export_actor(experiment, out / "actor.npz", activation)
    resolved: dict[str, Any] = {
        "command": command, "args": _portable(asdict(args)), "config": cfg,
        "stopped_by": stopped, "frames": int(experiment.total_frames),
        "iterations": int(experiment.n_iters_performed), "wall_time_s": round(wall, 1),
        "versions": {"mrenv": mrenv.__version__, "benchmarl": benchmarl.__version__
                     if hasattr(benchmarl, "__version__") else "1.5.2",
                     "torchrl": str(torchrl.__version__), "torch": str(torch.__version__)},
    }
    if args.select > 0 and (out / "snapshots").exists():
        entries = [(s, int(n)) for s, n in (e.split(":") for e in args.select_on.split(","))]
        candidates = sorted((out / "snapshots").glob("actor_*.npz")) + [out / "actor.npz"]
        scores = []
        for c in candidates:
            v = validate(c, cfg.get("features", {}), entries, args.select)
            scores.append({"actor": c.name, "mean": float(np.mean(list(v.values()))), **v})
            print(json.dumps(scores[-1]), flush=True)
        best = max(scores, key=lambda r: r["mean"])
        if best["actor"] != "actor.npz":
            (out / "actor.npz").write_bytes((out / "snapshots" / best["actor"]).read_bytes())
        resolved["selection"] = {"seeds": f"{VALIDATION_SEED}..{VALIDATION_SEED + args.select - 1}",
                                 "kept": best, "history": scores}
    shutil.rmtree(out / "snapshots", ignore_errors=True)
    with open(out / "training_log.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(LOG_FIELDS))
        w.writeheader()
        w.writerows(log)
    if log:
        plot_log(log, out / "learning_curve.png", "MAPPO (BenchMARL), mixed scenarios")
    with open(out / "config.yml", "w") as fh:
        yaml.safe_dump(resolved, fh, sort_keys=False)
    write_manifest_npz(out)
    return out / "actor.npz"


def _portable(args: dict[str, Any]) -> dict[str, Any]:
    """The arguments with paths inside the working directory made relative to it."""
    out = dict(args)
    for key in ("config", "out"):
        p = Path(out[key])
        if p.is_absolute():
            try:
                out[key] = str(p.relative_to(Path.cwd()))
            except ValueError:
                pass
    return out


def write_manifest_npz(folder: Path) -> Path:
    """`checksums.json` with the sha256 of `actor.npz` and `config.yml`."""
    import hashlib

    sums = {name: hashlib.sha256((folder / name).read_bytes()).hexdigest()
            for name in ("actor.npz", "config.yml") if (folder / name).exists()}
    path = folder / "checksums.json"
    path.write_text(json.dumps({"sha256": sums}, indent=2) + "\n")
    return path


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    args = parse_args(argv)
    path = train(args, "python -m baselines.mappo.train " + " ".join(shlex.quote(a) for a in argv))
    print(f"saved {path}")


if __name__ == "__main__":
    main()
