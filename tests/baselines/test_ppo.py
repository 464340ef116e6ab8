"""A short parameter-shared PPO run through MultiRobotVecEnv, and the training script."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from baselines.sb3 import train as train_mod
from baselines.sb3.policy import checkpoint_path


@pytest.mark.slow
def test_ppo_smoke_run_2000_steps(tmp_path):
    from stable_baselines3 import PPO

    venv = train_mod.make_vec_env("intersection", 2, {"max_cycles": 60,
                                                      "collision_terminates": True},
                                  copies=2, monitor_file=tmp_path / "monitor.csv")
    model = PPO("MlpPolicy", venv, n_steps=128, batch_size=128, n_epochs=2, seed=0,
                device="cpu", policy_kwargs={"net_arch": [32, 32]})
    model.learn(2000)
    assert model.num_timesteps >= 2000
    act, _ = model.predict(venv.reset(), deterministic=True)
    assert act.shape == (4, 2) and np.isfinite(act).all()
    assert len(train_mod.read_monitor(tmp_path / "monitor.csv")["r"]) > 0


@pytest.mark.slow
def test_train_script_writes_checkpoint_config_and_curve(tmp_path, tiny_hyperparams):
    hp = tiny_hyperparams
    out = tmp_path / "ckpt"
    train_mod.main(["--robots", "2", "--timesteps", "256", "--out", str(out),
                    "--hyperparams", str(hp), "--eval-episodes", "1"])
    for name in ("model.zip", "config.yml", "monitor.csv", "learning_curve.png", "eval.json"):
        assert (out / name).exists(), name
    cfg = yaml.safe_load((out / "config.yml").read_text())
    assert cfg["env"]["num_robots"] == 2 and cfg["hyperparams"]["copies"] == 1
    assert cfg["features"]["clip"] == 5.0
    # warm start from the saved weights
    train_mod.main(["--robots", "2", "--timesteps", "128", "--out", str(tmp_path / "b"),
                    "--hyperparams", str(hp), "--init-from", str(out / "model.zip")])
    assert (tmp_path / "b" / "model.zip").exists()


def test_committed_checkpoints_were_trained_with_the_committed_hyperparameters():
    """Each checkpoint's config.yml records the settings it was trained with: they must be the
    ones hyperparams.yml gives today (else the checkpoint is stale and must be retrained)."""
    for n in (4, 8):
        recorded = yaml.safe_load(checkpoint_path("intersection", n).parent.joinpath(
            "config.yml").read_text())["hyperparams"]
        assert train_mod.load_hyperparams("intersection", n) == recorded
    with pytest.raises(KeyError, match="nowhere"):
        train_mod.load_hyperparams("nowhere", 4)
