"""Training and the comparison on Ray: a local Ray, and a two-node cluster joined by address."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")
pytest.importorskip("ray.rllib")

from baselines import rllib_train  # noqa: E402
from baselines.compare import Job, compare, parse_args, run_jobs  # noqa: E402

SMALL_STORE = 100 * 2**20
TINY_PPO = ["--robots", "2", "--max-cycles", "30", "--iterations", "1", "--train-batch-size",
            "120", "--minibatch-size", "60", "--num-epochs", "1", "--hidden", "16"]


@pytest.fixture
def local_ray():
    """A local Ray of one CPU and a small object store, shut down afterwards."""
    ray.init(num_cpus=1, object_store_memory=SMALL_STORE, include_dashboard=False,
             log_to_driver=False)
    try:
        yield
    finally:
        ray.shutdown()


@pytest.fixture(scope="module")
def cluster():
    """A two-node Ray cluster on this machine (one CPU each), like `ray start --head` plus
    `ray start --address` on a second machine; the driver is not connected to it."""
    from ray.cluster_utils import Cluster

    c = Cluster(initialize_head=True, head_node_args={
        "num_cpus": 1, "object_store_memory": SMALL_STORE, "include_dashboard": False})
    c.add_node(num_cpus=1, object_store_memory=SMALL_STORE)
    try:
        yield c
    finally:
        if ray.is_initialized():
            ray.shutdown()
        c.shutdown()


def _check_run(out: Path, last: dict) -> None:
    log = json.loads((out / "train_log.json").read_text())
    (row,) = log["log"]
    assert row["env_steps"] >= 120 and row["episodes"] >= 1
    assert last["checkpoint"] == str((out / "checkpoint").resolve())
    assert (out / "checkpoint" / "rllib_checkpoint.json").is_file()
    assert "baselines.rllib_train" in (out / "command.txt").read_text()
    # the shared module loads from the checkpoint on its own and acts for any robot
    import numpy as np
    import torch
    from ray.rllib.core.rl_module.rl_module import RLModule

    import mrenv

    module = RLModule.from_checkpoint(out / "checkpoint" / "learner_group" / "learner"
                                      / "rl_module" / rllib_train.SHARED_MODULE)
    env = mrenv.parallel_env("intersection", num_robots=2)
    obs, _ = env.reset(seed=0)
    batch = {"obs": torch.as_tensor(np.stack(list(obs.values())))}
    logits = module.forward_inference(batch)["action_dist_inputs"]
    assert logits.shape == (2, 4) and torch.isfinite(logits).all()  # mean and log std of 2


@pytest.mark.slow
def test_trainer_tiny_run_on_a_local_ray(local_ray, tmp_path):
    out = tmp_path / "local"
    last = rllib_train.main([*TINY_PPO, "--num-cpus", "1", "--out", str(out)])
    _check_run(out, last)
    assert json.loads((out / "train_log.json").read_text())["args"]["address"] is None


def test_trainer_and_compare_arguments():
    args = rllib_train.parse_args(["--address", "auto", "--num-env-runners", "8",
                                   "--scenario", "doorway", "--robots", "6"])
    assert (args.address, args.num_env_runners, args.scenario, args.robots) == (
        "auto", 8, "doorway", 6)
    assert rllib_train.parse_args([]).address is None
    assert rllib_train.shared_policy("robot_7") == rllib_train.SHARED_MODULE
    with pytest.raises(ValueError, match="num_env_runners = -1"):
        rllib_train.train(rllib_train.TrainArgs(num_env_runners=-1))
    assert parse_args(["--backend", "ray", "--address", "auto"]).address == "auto"
    assert parse_args([]).address is None
    with pytest.raises(ValueError, match="needs backend 'ray'"):
        run_jobs([Job("random", "circle_swap", 2, 0)], backend="process", address="auto")


@pytest.mark.slow
def test_compare_and_trainer_on_a_cluster_by_address(cluster, tmp_path):
    jobs_opts = {"max_cycles": 120}
    summary = compare(["goal_seeking"], ["circle_swap"], [2], seeds=2, out=tmp_path / "cmp",
                      backend="ray", address=cluster.address, env_options=jobs_opts,
                      gifs=False, plots=False, progress=False)
    assert ray.is_initialized() and len(ray.nodes()) == 2  # joined, not started
    meta = json.loads((tmp_path / "cmp" / "summary.json").read_text())["meta"]
    assert meta["address"] == cluster.address and meta["backend"] == "ray"
    by_proc = run_jobs([Job("goal_seeking", "circle_swap", 2, s, jobs_opts) for s in range(2)],
                       workers=1, backend="serial", progress=False)
    (cell,) = summary
    assert cell["episodes"] == 2
    assert cell["success_rate"] == sum(r["success_rate"] for r in by_proc) / 2
    # training on the same cluster: one env runner actor samples on a cluster node
    out = tmp_path / "ppo"
    last = rllib_train.main([*TINY_PPO, "--address", cluster.address, "--num-env-runners", "1",
                             "--out", str(out)])
    _check_run(out, last)
