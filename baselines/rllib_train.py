"""Parameter-shared PPO with RLlib on one machine or an existing Ray cluster.

    python -m baselines.rllib_train --scenario intersection --robots 4 --iterations 50
    python -m baselines.rllib_train --address auto --num-env-runners 32 --iterations 200

Every robot maps to one RLModule ("shared"), so one policy drives teams of any size. Sampling
runs in `--num-env-runners` Ray actors (0: in the driver), each with `--envs-per-runner` envs;
on a cluster (`--address auto` or `--address HOST:PORT`) the runners spread over its nodes,
which need this project installed in the same Python environment as the driver. Learning runs
in the driver. Writes to `--out`: the RLlib checkpoint (`checkpoint/`, restore it with
`ray.rllib.algorithms.algorithm.Algorithm.from_checkpoint`), `train_log.json` (one row per
iteration: env steps, episodes, mean episode return summed over the robots and wall time) and
the exact command in `command.txt`.
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

SHARED_MODULE = "shared"
"""The one RLModule id every robot maps to."""


def shared_policy(agent_id: Any, episode: Any = None, **kwargs: Any) -> str:
    """RLlib's policy mapping: every robot to `SHARED_MODULE` (module level, so it pickles to
    remote env runners)."""
    return SHARED_MODULE


@dataclass
class TrainArgs:
    """The trainer's options (the command-line flags, `parse_args`)."""

    scenario: str = "intersection"
    robots: int = 4
    max_cycles: int = 500
    address: str | None = None
    num_cpus: int | None = None
    num_env_runners: int = 0
    envs_per_runner: int = 1
    iterations: int = 20
    train_batch_size: int = 4000
    minibatch_size: int = 500
    num_epochs: int = 4
    lr: float = 3e-4
    hidden: list[int] = field(default_factory=lambda: [128, 128])
    seed: int = 0
    out: str = "out/rllib_ppo"
    collision_terminates: bool = False


def env_config(args: TrainArgs) -> dict[str, Any]:
    """The RLlib env config (`mrenv.integrations.rllib.env_creator`) of a run."""
    return {"scenario": args.scenario, "num_robots": args.robots, "max_cycles": args.max_cycles,
            "collision_terminates": args.collision_terminates}


def make_config(args: TrainArgs) -> Any:
    """An RLlib `PPOConfig` for parameter-shared PPO on `args`' scenario and team size."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    from mrenv.integrations.rllib import MrenvMultiAgentEnv, TimeoutsTruncated

    return (
        PPOConfig()
        # the class itself (not a registered name): remote runners only need mrenv importable
        .environment(MrenvMultiAgentEnv, env_config=env_config(args))
        .multi_agent(policies={SHARED_MODULE}, policy_mapping_fn=shared_policy)
        .rl_module(model_config=DefaultModelConfig(fcnet_hiddens=list(args.hidden),
                                                   vf_share_layers=False))
        .env_runners(num_env_runners=args.num_env_runners,
                     num_envs_per_env_runner=args.envs_per_runner)
        .learners(num_learners=0)
        .training(train_batch_size_per_learner=args.train_batch_size,
                  minibatch_size=args.minibatch_size, num_epochs=args.num_epochs, lr=args.lr)
        .callbacks(TimeoutsTruncated)
        .debugging(seed=args.seed)
        .reporting(metrics_num_episodes_for_smoothing=20)
    )


def _metric(result: dict[str, Any], *keys: str) -> float:
    node: Any = result
    for k in keys:
        if not isinstance(node, dict) or k not in node:
            return math.nan
        node = node[k]
    try:
        return float(node)
    except (TypeError, ValueError):
        return math.nan


def init_ray(address: str | None, num_cpus: int | None = None, **kwargs: Any) -> None:
    """`ray.init` on a cluster (`address`: "auto" or "HOST:PORT") or locally (None; `num_cpus`
    caps the local CPUs); does nothing when Ray is already initialised."""
    import ray

    if ray.is_initialized():
        return
    if address:
        ray.init(address=address, **kwargs)
    else:
        ray.init(num_cpus=num_cpus, **kwargs)


def train(args: TrainArgs, command: str | None = None) -> dict[str, Any]:
    """Train, save the checkpoint and the log under `args.out`; returns the last log row
    with `checkpoint` (its path)."""
    import mrenv

    if args.scenario not in mrenv.scenario_names():
        raise ValueError(f"scenario = {args.scenario!r}; allowed: {mrenv.scenario_names()}")
    for name in ("robots", "iterations", "train_batch_size", "minibatch_size", "num_epochs",
                 "envs_per_runner", "max_cycles"):
        if getattr(args, name) < 1:
            raise ValueError(f"{name} = {getattr(args, name)!r}; allowed: >= 1")
    if args.num_env_runners < 0:
        raise ValueError(f"num_env_runners = {args.num_env_runners!r}; allowed: >= 0")
    init_ray(args.address, args.num_cpus, include_dashboard=False)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    algo = make_config(args).build_algo()
    log: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    try:
        for it in range(1, args.iterations + 1):
            result = algo.train()
            row = {
                "iteration": it,
                "env_steps": _metric(result, "env_runners", "num_env_steps_sampled_lifetime"),
                "episodes": _metric(result, "env_runners", "num_episodes_lifetime"),
                "episode_return_mean": _metric(result, "env_runners", "episode_return_mean"),
                "episode_len_mean": _metric(result, "env_runners", "episode_len_mean"),
                "wall_s": round(time.perf_counter() - t0, 2),
            }
            log.append(row)
            print(json.dumps(row), flush=True)
        checkpoint = algo.save_to_path(str((out / "checkpoint").resolve()))
    finally:
        algo.stop()
    (out / "train_log.json").write_text(json.dumps(
        {"args": asdict(args), "log": log}, indent=2, allow_nan=True))
    (out / "command.txt").write_text((command or "") + "\n")
    return {**log[-1], "checkpoint": str(checkpoint)}


def parse_args(argv: Sequence[str] | None = None) -> TrainArgs:
    """The command line as `TrainArgs`."""
    import mrenv

    d = TrainArgs()
    ap = argparse.ArgumentParser(prog="python -m baselines.rllib_train",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=d.scenario, choices=mrenv.scenario_names())
    ap.add_argument("--robots", type=int, default=d.robots, help="team size")
    ap.add_argument("--max-cycles", type=int, default=d.max_cycles,
                    help="episode limit in control steps")
    ap.add_argument("--address", default=d.address,
                    help="Ray cluster to join: 'auto' or HOST:PORT (default: a local Ray)")
    ap.add_argument("--num-cpus", type=int, default=d.num_cpus,
                    help="CPUs of the local Ray (ignored with --address)")
    ap.add_argument("--num-env-runners", type=int, default=d.num_env_runners,
                    help="sampling actors (0: sample in the driver)")
    ap.add_argument("--envs-per-runner", type=int, default=d.envs_per_runner)
    ap.add_argument("--iterations", type=int, default=d.iterations)
    ap.add_argument("--train-batch-size", type=int, default=d.train_batch_size,
                    help="env steps per iteration")
    ap.add_argument("--minibatch-size", type=int, default=d.minibatch_size)
    ap.add_argument("--num-epochs", type=int, default=d.num_epochs)
    ap.add_argument("--lr", type=float, default=d.lr)
    ap.add_argument("--hidden", type=int, nargs="+", default=d.hidden,
                    help="hidden layer sizes of the policy and value networks")
    ap.add_argument("--seed", type=int, default=d.seed)
    ap.add_argument("--out", default=d.out)
    ap.add_argument("--collision-terminates", action="store_true")
    return TrainArgs(**vars(ap.parse_args(argv)))


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parse_args(argv)
    last = train(args, command=shlex.join(["python", "-m", "baselines.rllib_train", *argv]))
    print(f"wrote {args.out}/: checkpoint/, train_log.json, command.txt")
    return last


if __name__ == "__main__":
    main()
