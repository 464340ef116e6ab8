"""SB3Policy: a trained SB3 checkpoint as a `mrenv.rollout.Policy` (one robot, deterministic).

    from baselines.sb3.policy import SB3Policy, checkpoint_path
    pol = SB3Policy("robot_0", checkpoint_path("intersection", 4), env.layout)

The checkpoint folder holds `model.zip` and `config.yml` (the feature settings used in training).
A checkpoint is loaded once per process (cached); for PPO the actor's MLP is copied into numpy,
so `act` costs a few microseconds and no torch call. Other algorithms run through `predict`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from baselines.features import EgoFeatures
from mrenv.observation import ObservationLayout

CHECKPOINTS = Path(__file__).with_name("checkpoints")


def checkpoint_path(scenario: str, robots: int) -> Path:
    """`model.zip` of the committed checkpoint for (scenario, robots); errors if missing."""
    path = CHECKPOINTS / f"{scenario}_{robots}" / "model.zip"
    if not path.exists():
        have = [f"{s}/{n}" for s, n in available_checkpoints()]
        raise FileNotFoundError(f"no SB3 checkpoint for scenario {scenario!r} with {robots} "
                                f"robots ({path}); available: {have}")
    return path


def available_checkpoints() -> list[tuple[str, int]]:
    """(scenario, robots) of every committed checkpoint."""
    out = []
    for d in sorted(CHECKPOINTS.glob("*_*")):
        scen, _, n = d.name.rpartition("_")
        if (d / "model.zip").exists() and n.isdigit():
            out.append((scen, int(n)))
    return out


_ACT = {"Tanh": np.tanh, "ReLU": lambda x: np.maximum(x, 0.0), "Identity": lambda x: x}


@dataclass
class Checkpoint:
    """A loaded model, its training config and (for PPO) the actor as numpy layers."""

    path: Path
    model: Any
    config: dict
    layers: list[tuple[np.ndarray, np.ndarray, Any]] | None

    @property
    def obs_dim(self) -> int:
        return int(np.prod(self.model.observation_space.shape))

    def action(self, features: np.ndarray) -> np.ndarray:
        """Deterministic action for one feature vector (clipped to [-1, 1])."""
        if self.layers is None:
            act, _ = self.model.predict(features, deterministic=True)
            return np.clip(np.asarray(act, dtype=np.float64), -1.0, 1.0)
        x = features.astype(np.float64)
        for w, b, fn in self.layers:
            x = fn(w @ x + b)
        return np.clip(x, -1.0, 1.0)


def _numpy_actor(model: Any) -> list[tuple[np.ndarray, np.ndarray, Any]] | None:
    """The PPO/A2C actor (policy_net + action_net) as numpy layers; None when not that shape."""
    import torch.nn as nn

    policy = model.policy
    if not hasattr(policy, "mlp_extractor") or not hasattr(policy, "action_net"):
        return None
    if type(policy.features_extractor).__name__ != "FlattenExtractor":
        return None
    if getattr(policy, "squash_output", False):
        return None
    layers: list[tuple[np.ndarray, np.ndarray, Any]] = []
    mods = [*policy.mlp_extractor.policy_net, policy.action_net]
    for m in mods:
        if isinstance(m, nn.Linear):
            layers.append((m.weight.detach().double().numpy(), m.bias.detach().double().numpy(),
                           _ACT["Identity"]))
        elif type(m).__name__ in _ACT and layers:
            w, b, _ = layers[-1]
            layers[-1] = (w, b, _ACT[type(m).__name__])
        else:
            return None
    return layers


@functools.lru_cache(maxsize=16)
def _load(path: str) -> Checkpoint:
    from stable_baselines3 import PPO, SAC, TD3

    p = Path(path)
    cfg_file = p.with_name("config.yml")
    config = (yaml.safe_load(cfg_file.read_text()) if cfg_file.exists() else None) or {}
    cls = {"ppo": PPO, "sac": SAC, "td3": TD3}[config.get("algo", "ppo")]
    # schedules are pickled closures; inference needs none of them
    custom = {"learning_rate": 0.0, "lr_schedule": lambda _: 0.0, "clip_range": lambda _: 0.0}
    model = cls.load(p, device="cpu", custom_objects=custom)
    return Checkpoint(path=p, model=model, config=config, layers=_numpy_actor(model))


def load_checkpoint(scenario_or_path: str | Path, robots: int | None = None) -> Checkpoint:
    """A committed checkpoint by name (`load_checkpoint('intersection', 4)`) or a model path."""
    if robots is not None:
        path = checkpoint_path(str(scenario_or_path), robots)
    else:
        path = Path(scenario_or_path)
        if not path.exists():
            raise FileNotFoundError(f"no checkpoint at {path}")
    return _load(str(path.resolve()))


class SB3Policy:
    """A trained SB3 model driving one robot from its own observation (deterministic)."""

    def __init__(self, agent: str, model_path: str | Path | Checkpoint,
                 layout: ObservationLayout) -> None:
        self.agent = agent
        self.checkpoint = (model_path if isinstance(model_path, Checkpoint)
                           else load_checkpoint(model_path))
        self.features = EgoFeatures(layout, **self.checkpoint.config.get("features", {}))
        if self.features.size != self.checkpoint.obs_dim:
            raise ValueError(
                f"checkpoint {self.checkpoint.path} expects {self.checkpoint.obs_dim} features, "
                f"this env's layout gives {self.features.size} (num_rays={layout.num_rays}, "
                f"max_peers={layout.max_peers}, num_waypoints={layout.num_waypoints}); use the "
                "lidar / link / waypoint settings the checkpoint was trained with"
            )

    def reset(self, seed: int | None = None) -> None:
        """Stateless (deterministic); nothing to reset."""

    def act(self, observation: np.ndarray) -> np.ndarray:
        obs = np.asarray(observation, dtype=np.float32)
        a = self.checkpoint.action(self.features(obs))
        return self.features.to_env_action(obs, a)


def make_sb3_policies(env: Any, model_path: str | Path | None = None) -> dict[str, SB3Policy]:
    """One SB3Policy per agent of `env`; by default the committed checkpoint for its scenario
    and robot count."""
    ckpt = (load_checkpoint(env.scenario_name, env.n) if model_path is None
            else load_checkpoint(model_path))
    return {a: SB3Policy(a, ckpt, env.layout) for a in env.possible_agents}
