"""Fixtures shared by the baseline tests."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml


@pytest.fixture
def tiny_hyperparams(tmp_path: Path) -> Path:
    """A hyperparameter YAML for a seconds-long PPO run of the training script."""
    hp = tmp_path / "hp.yml"
    hp.write_text(yaml.safe_dump({"intersection": {"default": {
        "copies": 1, "env": {"max_cycles": 40, "collision_terminates": True},
        "ppo": {"n_steps": 64, "batch_size": 64, "n_epochs": 1,
                "policy_kwargs": {"net_arch": [16, 16]}}}}}))
    return hp
