"""The MAPPO baseline: the committed actor loads data-only and acts on every scenario and team
size; the mixed training env; the BenchMARL training script end to end on a tiny run."""

from __future__ import annotations

import json
import shutil
import sys

import numpy as np
import pytest

import mrenv
from baselines import make_policy_factory
from baselines.mappo.mixed_env import MixedTeamEnv, parse_mix
from baselines.mappo.policy import (
    CHECKPOINT,
    ChecksumError,
    MappoPolicy,
    load_checkpoint,
    read_actor,
)

SIZES = [("intersection", 2), ("intersection", 8), ("intersection", 12), ("circle_swap", 4),
         ("doorway", 4), ("obstacle_field", 4)]


def test_committed_checkpoint_is_small_data_only_and_described():
    for name in ("actor.npz", "config.yml", "checksums.json", "training_log.csv",
                 "learning_curve.png"):
        assert (CHECKPOINT / name).exists(), name
    assert (CHECKPOINT / "actor.npz").stat().st_size < 200_000
    with np.load(CHECKPOINT / "actor.npz", allow_pickle=False) as data:
        assert all(data[k].dtype != object for k in data.files)
    import yaml

    cfg = yaml.safe_load((CHECKPOINT / "config.yml").read_text())
    assert cfg["command"].startswith("python -m baselines.mappo.train")
    assert {m["scenario"] for m in cfg["config"]["mix"]} >= {
        "intersection", "circle_swap", "doorway", "obstacle_field"}
    sums = json.loads((CHECKPOINT / "checksums.json").read_text())["sha256"]
    assert set(sums) == {"actor.npz", "config.yml"}


@pytest.mark.parametrize("scenario,robots", SIZES)
def test_checkpoint_loads_and_acts(scenario, robots):
    env = mrenv.parallel_env(scenario, num_robots=robots)
    pols = make_policy_factory("mappo", env)
    assert all(isinstance(p, MappoPolicy) for p in pols.values())
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        acts = {}
        for a in env.agents:
            x = pols[a].act(obs[a])
            assert x.shape == (2,) and x.dtype == np.float32 and np.isfinite(x).all()
            assert np.all(np.abs(x) <= 1.0)
            np.testing.assert_array_equal(x, pols[a].act(obs[a]))  # deterministic
            acts[a] = x
        obs, *_ = env.step(acts)


def test_loading_imports_no_torch():
    code = ("import sys, mrenv; from baselines.mappo.policy import make_mappo_policies; "
            "env = mrenv.parallel_env('doorway'); make_mappo_policies(env); "
            "assert 'torch' not in sys.modules and 'benchmarl' not in sys.modules")
    import subprocess

    subprocess.run([sys.executable, "-c", code], check=True)


def test_tampered_or_unlisted_files_raise(tmp_path):
    folder = tmp_path / "ckpt"
    shutil.copytree(CHECKPOINT, folder)
    load_checkpoint(folder)
    with np.load(folder / "actor.npz", allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["b0"] = arrays["b0"] + 1.0
    np.savez(folder / "actor.npz", **arrays)
    with pytest.raises(ChecksumError, match="actor.npz"):
        load_checkpoint(folder)
    (folder / "checksums.json").unlink()
    with pytest.raises(ChecksumError, match="checksums.json"):
        load_checkpoint(folder)
    with pytest.raises(FileNotFoundError, match="no MAPPO checkpoint"):
        load_checkpoint(tmp_path / "nothing")


def test_object_arrays_are_refused(tmp_path):
    np.savez(tmp_path / "actor.npz", w0=np.array([{"x": 1}], dtype=object), b0=np.zeros(1),
             act0=np.array("Tanh"))
    with pytest.raises(ValueError, match="not a readable actor.npz"):
        read_actor(tmp_path / "actor.npz")


def test_incompatible_layout_is_named():
    env = mrenv.parallel_env("intersection", num_robots=2, lidar={"num_rays": 16})
    with pytest.raises(ValueError, match="expects"):
        make_policy_factory("mappo", env)


def test_mixed_env_draws_scenarios_and_sizes_and_pads():
    mix = [("intersection", 2, 1.0), ("circle_swap", 3, 1.0)]
    env = MixedTeamEnv(mix, max_robots=4, env_config={"max_cycles": 5},
                       features={"action_mode": "velocity"}, seed=0)
    seen = set()
    for _ in range(8):
        obs, infos = env.reset()
        seen.add(env.current)
        n = env.current[1]
        assert set(obs) == set(infos) == set(env.possible_agents)
        assert env.agents == env.possible_agents[:n]
        assert all(not obs[a].any() for a in env.possible_agents[n:])
        s = env.state()
        assert s.shape == env.state_space.shape and np.isfinite(s).all()
        while env.agents:
            obs, rew, term, trunc, info = env.step(
                {a: np.zeros(2, np.float32) for a in env.possible_agents})
            assert set(obs) <= set(env.possible_agents[:n])
            assert all(set(i) == {"outcome", "contacts"} for i in info.values())
    assert seen == {("intersection", 2), ("circle_swap", 3)}
    with pytest.raises(ValueError, match="unknown scenario"):
        parse_mix([("nowhere", 2, 1.0)])
    with pytest.raises(ValueError, match="max_robots"):
        MixedTeamEnv([("intersection", 6, 1.0)], max_robots=4)


@pytest.mark.slow
def test_training_script_tiny_run(tmp_path):
    pytest.importorskip("benchmarl")
    import yaml

    from baselines.mappo import train

    cfg = yaml.safe_load(train.CONFIG.read_text())
    cfg["mix"] = [{"scenario": "intersection", "robots": 2, "weight": 1.0},
                  {"scenario": "doorway", "robots": 3, "weight": 1.0}]
    cfg["max_robots"] = 3
    cfg["env"]["max_cycles"] = 40
    cfg["actor"] = {"num_cells": [16, 16], "activation": "Tanh"}
    cfg["critic"] = {"num_cells": [16, 16], "activation": "Tanh"}
    cfg["init_from"] = ""
    cfg["critic_warmup_iters"] = 1
    cfg["experiment"].update(on_policy_collected_frames_per_batch=100,
                             on_policy_n_envs_per_worker=2, on_policy_n_minibatch_iters=1,
                             on_policy_minibatch_size=50)
    path = tmp_path / "config.yml"
    path.write_text(yaml.safe_dump(cfg))
    out = tmp_path / "ckpt"
    train.main(["--config", str(path), "--out", str(out), "--frames", "300",
                "--max-minutes", "0", "--snapshot-every", "1", "--select", "1",
                "--select-on", "intersection:2"])
    actor = load_checkpoint(out)
    assert actor.obs_dim == 141
    saved = yaml.safe_load((out / "config.yml").read_text())
    assert saved["frames"] == 300 and saved["iterations"] == 3
    assert len(saved["selection"]["history"]) == 3  # snapshots 1, 2 and the last actor
    assert not (out / "snapshots").exists()
    lines = (out / "training_log.csv").read_text().strip().splitlines()
    assert len(lines) == 4
    env = mrenv.parallel_env("intersection", num_robots=2)
    pols = {a: MappoPolicy(a, actor, env.layout) for a in env.possible_agents}
    result = mrenv.rollout(env, pols, seed=0)
    assert 0.0 <= result.success_rate <= 1.0


def test_compare_runs_mappo():
    from baselines.compare import LABELS, Job, run_job

    assert "mappo" in LABELS
    row = run_job(Job("mappo", "intersection", 2, 0, {"max_cycles": 40}))
    assert row["policy"] == "mappo" and 0.0 <= row["success_rate"] <= 1.0
    assert row["decision_time_ms"] > 0.0


def test_command_velocity_is_the_actions_world_velocity():
    """Holonomic: the action in the heading frame times max_speed (norm at most 1); a
    differential-drive robot: its forward speed along its heading."""
    from baselines.features import EgoFeatures
    from mrenv.observation import LIMIT_COLS

    env = mrenv.parallel_env("intersection", num_robots=2)
    obs, _ = env.reset(seed=0)
    feats = EgoFeatures(env.layout, action_mode="velocity")
    o = obs["robot_0"]
    f = env.layout.unpack(o)
    c, s = f["heading"]
    vmax = f["limits"][LIMIT_COLS["max_speed"]]
    np.testing.assert_allclose(feats.command_velocity(o, [0.5, 0.0]),
                               np.array([c, s]) * 0.5 * vmax, rtol=1e-6)
    np.testing.assert_allclose(feats.command_velocity(o, [0.0, 2.0]),
                               np.array([-s, c]) * vmax, rtol=1e-6)  # clipped to norm 1
    with pytest.raises(ValueError, match="action_mode"):
        EgoFeatures(env.layout).command_velocity(o, [0.5, 0.0])
    ground = mrenv.parallel_env("intersection", num_robots=2, robot="turtlebot3_burger")
    g, _ = ground.reset(seed=0)
    fg = ground.layout.unpack(g["robot_0"])
    vg = fg["limits"][LIMIT_COLS["max_speed"]]
    np.testing.assert_allclose(
        EgoFeatures(ground.layout, action_mode="velocity").command_velocity(g["robot_0"],
                                                                            [1.0, 0.3]),
        np.asarray(fg["heading"]) * vg, rtol=1e-6)


def test_the_shield_passes_a_free_command_and_keeps_robots_apart():
    """Alone, the shielded robot steers for the actor's command (ORCA with nothing to avoid
    keeps the preferred velocity, turned by its small bias); in a crowd, MAPPO + ORCA on the
    intersection with 8 robots has no robot-robot contact in 400 steps."""
    env = mrenv.parallel_env("intersection", num_robots=1)
    obs, _ = env.reset(seed=0)
    raw, = make_policy_factory("mappo", env).values()
    shielded, = make_policy_factory("mappo_shield", env).values()
    o = obs["robot_0"]
    command = raw.features.command_velocity(o, raw.actor.action(raw.features(o)))
    v, _ = shielded.shield.new_velocity(o, command)
    b = shielded.shield.offset
    turned = np.array([np.cos(b) * command[0] + np.sin(b) * command[1],
                       -np.sin(b) * command[0] + np.cos(b) * command[1]])
    np.testing.assert_allclose(v, turned, atol=1e-4)
    x = shielded.act(o)
    assert x.shape == (2,) and x.dtype == np.float32 and np.all(np.abs(x) <= 1.0)

    crowd = mrenv.parallel_env("intersection", num_robots=8, max_cycles=400)
    result = mrenv.rollout(crowd, make_policy_factory("mappo_shield", crowd), seed=1)
    assert result.robot_collisions == 0
