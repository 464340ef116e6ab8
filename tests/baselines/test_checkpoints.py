"""The committed PPO checkpoints load, act (shape, finite, deterministic) and match SB3."""

from __future__ import annotations

import time

import numpy as np
import pytest

import mrenv
from baselines import make_policy_factory
from baselines.sb3.policy import (
    SB3Policy,
    available_checkpoints,
    checkpoint_path,
    load_checkpoint,
)


@pytest.mark.parametrize("robots", [4, 8])
def test_checkpoint_loads_and_acts(robots):
    assert ("intersection", robots) in available_checkpoints()
    path = checkpoint_path("intersection", robots)
    assert path.stat().st_size < 1_000_000
    t0 = time.perf_counter()
    ckpt = load_checkpoint("intersection", robots)
    assert time.perf_counter() - t0 < 10.0
    assert ckpt.layers is not None and not ckpt.sb3_loaded  # numpy actor, no SB3 load
    env = mrenv.parallel_env("intersection", num_robots=robots)
    pols = make_policy_factory("ppo", env)
    assert all(isinstance(p, SB3Policy) for p in pols.values())
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        acts = {}
        for a in env.agents:
            pols[a].reset(0)
            x = pols[a].act(obs[a])
            assert x.shape == (2,) and x.dtype == np.float32 and np.isfinite(x).all()
            assert np.all(np.abs(x) <= 1.0)
            np.testing.assert_array_equal(x, pols[a].act(obs[a]))  # deterministic
            acts[a] = x
        obs, *_ = env.step(acts)


def test_numpy_actor_matches_sb3_predict():
    ckpt = load_checkpoint("intersection", 4)
    env = mrenv.parallel_env("intersection", num_robots=4)
    pol = SB3Policy("robot_0", ckpt, env.layout)
    obs, _ = env.reset(seed=1)
    feats = pol.features(obs["robot_0"])
    ref, _ = ckpt.model.predict(feats, deterministic=True)
    np.testing.assert_allclose(ckpt.action(feats), np.clip(ref, -1, 1), atol=1e-5)


def test_incompatible_layout_and_missing_checkpoint_raise():
    env = mrenv.parallel_env("intersection", num_robots=4, lidar={"num_rays": 16})
    with pytest.raises(ValueError, match="expects"):
        SB3Policy("robot_0", checkpoint_path("intersection", 4), env.layout)
    with pytest.raises(FileNotFoundError, match="available"):
        checkpoint_path("intersection", 3)


def test_stale_actor_npz_is_ignored(tmp_path):
    import shutil

    src = checkpoint_path("intersection", 4).parent
    for name in ("model.zip", "config.yml"):
        shutil.copy(src / name, tmp_path / name)
    np.savez(tmp_path / "actor.npz", sha256=np.array("stale"), w0=np.zeros((2, 2)),
             b0=np.zeros(2), act0=np.array("Identity"))
    ckpt = load_checkpoint(tmp_path / "model.zip")
    ref = load_checkpoint("intersection", 4)
    assert ckpt.obs_dim == ref.obs_dim
    x = np.linspace(-1, 1, ref.obs_dim).astype(np.float32)
    np.testing.assert_allclose(ckpt.action(x), ref.action(x), atol=1e-9)
