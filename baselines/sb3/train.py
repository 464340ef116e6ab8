"""Parameter-shared SB3 training on an mrenv scenario: every robot is one slot of the VecEnv.

    python -m baselines.sb3.train --scenario intersection --robots 4 --timesteps 1500000 \\
        --out baselines/sb3/checkpoints/intersection_4

Hyperparameters and the training env's settings (reward weights, `collision_terminates`,
`max_cycles`) come from `hyperparams.yml`, keyed by scenario and robot count. Written to `--out`:
`model.zip` (the checkpoint), `config.yml` (arguments, resolved hyperparameters, env and feature
settings, versions, wall time, the command), `monitor.csv` (one row per robot episode) and
`learning_curve.png` (episode return and success rate over training steps), `actor.npz` (the
actor in numpy, for torch-free loading), `checksums.json` (sha256 of `model.zip` and
`actor.npz`, checked by `baselines.sb3.policy` on every load); with
`--eval-episodes N` also `eval.json` (success rate on the default task, seeds 0..N-1).

`--init-from` reads only the zip's weights (SB3 `set_parameters` skips the cloudpickled `data`
entry and reads the `.pth` files with torch's weights-only loader), so it needs no trust flag.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import shlex
import sys
import time
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import yaml

HYPERPARAMS = Path(__file__).with_name("hyperparams.yml")


@dataclass
class TrainArgs:
    """Command-line arguments of the training script (`--name value` for each field)."""

    scenario: str = "intersection"
    robots: int = 4
    timesteps: int = 1_000_000
    out: str = "baselines/sb3/checkpoints/intersection_4"
    seed: int = 0
    init_from: str = ""  # a model.zip to start from (e.g. the 4-robot checkpoint); weights only
    hyperparams: str = str(HYPERPARAMS)
    copies: int = 0  # 0: from the YAML
    threads: int = 1  # torch threads
    max_minutes: float = 0.0  # stop early after this much wall time (0: no limit)
    eval_episodes: int = 0  # evaluate on the default task after training (seeds 0..N-1)
    save_every: int = 0  # also save out/snapshots/model_<steps>.zip every this many steps
    select_every: int = 0  # validate every this many steps, keep the best as model.zip
    select_seeds: int = 20  # validation episodes (seeds 10000, 10001, ...; never test seeds)
    verbose: int = 0


def parse_args(argv: list[str] | None = None) -> TrainArgs:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for f in fields(TrainArgs):
        default = f.default
        parser.add_argument(f"--{f.name.replace('_', '-')}", dest=f.name, type=type(default),
                            default=default, help=f"(default: {default!r})")
    return TrainArgs(**vars(parser.parse_args(argv)))


def _merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def load_hyperparams(scenario: str, robots: int, path: str | Path = HYPERPARAMS) -> dict:
    """The YAML entry for (scenario, robots), merged over the scenario's `default`."""
    with open(path) as fh:
        table = yaml.safe_load(fh)
    if scenario not in table:
        raise KeyError(f"no hyperparameters for scenario {scenario!r} in {path}; "
                       f"have {sorted(table)}")
    entry = table[scenario]
    return _merge(entry.get("default", {}), entry.get(robots, entry.get(str(robots), {})))


def linear_schedule(start: float):
    """SB3 schedule decaying linearly from `start` to 0 over training."""

    def schedule(progress_remaining: float) -> float:
        return progress_remaining * start

    return schedule


def algo_kwargs(hp_algo: dict) -> dict:
    """The algorithm's YAML kwargs, with `lin_<value>` strings turned into linear schedules
    (the rl-baselines3-zoo convention)."""
    out = copy.deepcopy(hp_algo)
    for key in ("learning_rate", "clip_range"):
        v = out.get(key)
        if isinstance(v, str) and v.startswith("lin_"):
            out[key] = linear_schedule(float(v[4:]))
    return out


def _algo_class(name: str):
    from stable_baselines3 import PPO, SAC, TD3

    algos = {"ppo": PPO, "sac": SAC, "td3": TD3}
    if name not in algos:
        raise ValueError(f"algo = {name!r}; allowed: {sorted(algos)}")
    return algos[name]


def make_vec_env(scenario: str, robots: int, env_cfg: dict, copies: int,
                 features_cfg: dict | None = None, monitor_file: str | Path | None = None):
    """The training VecEnv: `copies` envs of `robots` robots with EgoFeatures."""
    import mrenv
    from baselines.features import EgoFeatures
    from baselines.sb3.vec_env import MultiRobotVecEnv

    def make():
        return mrenv.parallel_env(scenario, num_robots=robots, **env_cfg)

    probe = make()
    feats = EgoFeatures(probe.layout, **(features_cfg or {}))
    return MultiRobotVecEnv(make, copies=copies, features=feats, monitor_file=monitor_file)


class _WallClock:
    """SB3 callback stopping training after `max_s` seconds (created lazily: imports SB3)."""

    @staticmethod
    def make(max_s: float):
        from stable_baselines3.common.callbacks import BaseCallback

        class WallClock(BaseCallback):
            def _on_training_start(self) -> None:
                self.t0 = time.perf_counter()

            def _on_step(self) -> bool:
                return max_s <= 0 or time.perf_counter() - self.t0 < max_s

        return WallClock()


def read_monitor(monitor_csv: str | Path) -> dict[str, np.ndarray]:
    """Columns r, l, t, is_success of a monitor CSV (first line: a JSON header; `.gz` ok)."""
    import csv
    import gzip

    opener = gzip.open if str(monitor_csv).endswith(".gz") else open
    with opener(monitor_csv, "rt") as fh:
        fh.readline()
        rows = list(csv.DictReader(fh))
    return {k: np.array([float(r[k]) for r in rows]) for k in ("r", "l", "t", "is_success")}


def _rolling(x: np.ndarray, w: int) -> np.ndarray:
    c = np.cumsum(np.insert(x, 0, 0.0))
    idx = np.arange(1, len(x) + 1)
    lo = np.maximum(0, idx - w)
    return (c[idx] - c[lo]) / (idx - lo)


VALIDATION_SEED = 10_000


class _Selector:
    """SB3 callback: every `every` steps, the success rate of the current policy on the default
    task (deterministic, seeds VALIDATION_SEED + k); the best one is saved to `path`."""

    @staticmethod
    def make(every: int, scenario: str, robots: int, seeds: int, features_cfg: dict,
             path: Path, log: list):
        from stable_baselines3.common.callbacks import BaseCallback

        import mrenv
        from baselines.sb3.policy import Checkpoint, SB3Policy, _numpy_actor

        class Selector(BaseCallback):
            def _on_training_start(self) -> None:
                self.best = -1.0
                self.next = every
                self.env = mrenv.parallel_env(scenario, num_robots=robots)

            def _validate(self) -> None:
                ckpt = Checkpoint(path=path, config={"features": features_cfg},
                                  layers=_numpy_actor(self.model), _model=self.model)
                rates = []
                for k in range(seeds):
                    pols = {a: SB3Policy(a, ckpt, self.env.layout)
                            for a in self.env.possible_agents}
                    rates.append(mrenv.rollout(self.env, pols, seed=VALIDATION_SEED + k)
                                 .success_rate)
                rate = float(np.mean(rates))
                log.append({"timesteps": int(self.num_timesteps), "success_rate": rate})
                if self.verbose:
                    print(f"validation at {self.num_timesteps}: success {rate:.3f}")
                if rate > self.best:
                    self.best = rate
                    self.model.save(path)

            def _on_step(self) -> bool:
                if self.num_timesteps >= self.next:
                    self.next += every
                    self._validate()
                return True

            def _on_training_end(self) -> None:
                self._validate()

        return Selector(verbose=1)


def plot_learning_curve(monitor_csv: str | Path, png: str | Path, title: str = "",
                        window: int = 200) -> Path:
    """Episode return and success rate (rolling mean over `window` robot episodes) against
    the robot-steps of training, from a monitor CSV written by `MultiRobotVecEnv`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = read_monitor(monitor_csv)
    png = Path(png)
    fig, ax = plt.subplots(figsize=(7, 4), dpi=100)
    if len(rows["r"]):
        steps = np.cumsum(rows["l"])
        w = max(1, min(window, len(steps) // 5 or 1))
        ax.plot(steps, _rolling(rows["r"], w), color="tab:blue")
        ax2 = ax.twinx()
        ax2.plot(steps, _rolling(rows["is_success"], w), color="tab:green")
        ax2.set_ylabel("success rate (green)")
        ax2.set_ylim(0, 1)
    ax.set_xlabel("robot-steps")
    ax.set_ylabel(f"episode return, mean of {window} (blue)")
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(png)
    plt.close(fig)
    return png


def evaluate(model_path: str | Path, scenario: str, robots: int, seeds: list[int],
             trusted: bool = False) -> dict:
    """Success rate of the checkpoint on the default task of `scenario` with `robots` robots
    (`trusted`: see `baselines.sb3.policy.load_checkpoint`)."""
    import mrenv
    from baselines.sb3.policy import SB3Policy

    env = mrenv.parallel_env(scenario, num_robots=robots)
    rates = []
    for s in seeds:
        pol = {a: SB3Policy(a, model_path, env.layout, trusted=trusted)
               for a in env.possible_agents}
        rates.append(mrenv.rollout(env, pol, seed=s).success_rate)
    return {"seeds": seeds, "success_rate": float(np.mean(rates)),
            "per_seed": [float(r) for r in rates]}


def _write_yaml(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w") as fh:
        yaml.safe_dump(data, fh, sort_keys=False)


def train(args: TrainArgs, command: str | None = None) -> Path:
    import stable_baselines3
    import torch

    import mrenv

    torch.set_num_threads(max(1, args.threads))
    hp = load_hyperparams(args.scenario, args.robots, args.hyperparams)
    algo = hp.get("algo", "ppo")
    copies = args.copies or int(hp.get("copies", 1))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    from baselines.sb3.policy import MANIFEST

    (out / MANIFEST).unlink(missing_ok=True)  # stale until the new files are written
    monitor = out / "monitor.csv"
    venv = make_vec_env(args.scenario, args.robots, hp.get("env", {}), copies,
                        hp.get("features", {}), monitor_file=monitor)
    cls = _algo_class(algo)
    model = cls("MlpPolicy", venv, seed=args.seed, device="cpu", verbose=args.verbose,
                **algo_kwargs(hp.get(algo, {})))
    if args.init_from:
        model.set_parameters(args.init_from, exact_match=True, device="cpu")
    config: dict[str, Any] = {
        "command": command or "",
        "args": dataclasses.asdict(args),
        "algo": algo,
        "copies": copies,
        "num_envs": copies * args.robots,
        "hyperparams": hp,
        "features": venv.features.config(),
        "env": {"scenario": args.scenario, "num_robots": args.robots,
                **copy.deepcopy(hp.get("env", {}))},
        "versions": {"mrenv": mrenv.__version__,
                     "stable_baselines3": str(stable_baselines3.__version__),
                     "torch": str(torch.__version__)},
    }
    # written before training too, so that snapshots can be loaded while it runs
    _write_yaml(out / "config.yml", config)
    callbacks = [_WallClock.make(60 * args.max_minutes)]
    if args.save_every > 0:
        from stable_baselines3.common.callbacks import CheckpointCallback

        _write_yaml(out / "snapshots" / "config.yml", config)
        callbacks.append(CheckpointCallback(max(1, args.save_every // venv.num_envs),
                                            str(out / "snapshots"), name_prefix="model"))
    model_path = out / "model.zip"
    selection: list[dict] = []
    if args.select_every > 0:
        callbacks.append(_Selector.make(args.select_every, args.scenario, args.robots,
                                        args.select_seeds, venv.features.config(), model_path,
                                        selection))
    t0 = time.perf_counter()
    model.learn(total_timesteps=args.timesteps, callback=callbacks, progress_bar=False)
    wall = time.perf_counter() - t0
    if args.select_every <= 0:
        model.save(model_path)
    venv.close()
    config["timesteps_done"] = int(model.num_timesteps)
    config["wall_time_s"] = round(wall, 1)
    if selection:
        best = dict(max(selection, key=lambda r: r["success_rate"]))
        last = VALIDATION_SEED + args.select_seeds - 1
        config["selection"] = {"seeds": f"{VALIDATION_SEED}..{last}", "kept": best,
                               "history": selection}
    _write_yaml(out / "config.yml", config)
    from baselines.sb3.policy import _load, export_actor, write_manifest

    export_actor(model_path, trusted=True)  # the zip this run just wrote
    write_manifest(out)
    _load.cache_clear()
    plot_learning_curve(monitor, out / "learning_curve.png",
                        title=f"{algo.upper()} {args.scenario}, {args.robots} robots")
    if args.eval_episodes > 0:
        result = evaluate(model_path, args.scenario, args.robots, list(range(args.eval_episodes)),
                          trusted=True)
        (out / "eval.json").write_text(json.dumps(result, indent=2))
        config["eval"] = {"success_rate": result["success_rate"], "seeds": result["seeds"]}
        _write_yaml(out / "config.yml", config)
    return model_path


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    args = parse_args(argv)
    path = train(args, "python -m baselines.sb3.train " + " ".join(shlex.quote(a) for a in argv))
    print(f"saved {path}")


if __name__ == "__main__":
    main()
