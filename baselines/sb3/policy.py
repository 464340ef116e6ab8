"""SB3Policy: a trained SB3 checkpoint as a `mrenv.rollout.Policy` (one robot, deterministic).

    from baselines.sb3.policy import SB3Policy, checkpoint_path
    pol = SB3Policy("robot_0", checkpoint_path("intersection", 4), env.layout)

The checkpoint folder holds `model.zip` and `config.yml` (the feature settings used in training).
A checkpoint is loaded once per process (cached). For PPO the actor's MLP runs in numpy: from
`actor.npz` (written by the training script, checked against the zip's sha256) loading needs
neither SB3 nor torch; without it the zip is loaded with SB3 and the actor copied out. Other
algorithms run through `model.predict`.
"""

from __future__ import annotations

import functools
import hashlib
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
    """A checkpoint: its training config, (for PPO) the actor as numpy layers, and the SB3 model
    (loaded on first use only: with `actor.npz` present, acting needs neither SB3 nor torch)."""

    path: Path
    config: dict
    layers: list[tuple[np.ndarray, np.ndarray, str]] | None
    _model: Any = None

    @property
    def sb3_loaded(self) -> bool:
        """Whether the SB3 model has been loaded (acting from `layers` never loads it)."""
        return self._model is not None

    @property
    def model(self) -> Any:
        if self._model is None:
            self._model = _sb3_load(self.path, self.config)
        return self._model

    @property
    def obs_dim(self) -> int:
        if self.layers is not None:
            return int(self.layers[0][0].shape[1])
        return int(np.prod(self.model.observation_space.shape))

    def action(self, features: np.ndarray) -> np.ndarray:
        """Deterministic action for one feature vector (clipped to [-1, 1])."""
        if self.layers is None:
            act, _ = self.model.predict(features, deterministic=True)
            return np.clip(np.asarray(act, dtype=np.float64), -1.0, 1.0)
        x = features.astype(np.float64)
        for w, b, fn in self.layers:
            x = _ACT[fn](w @ x + b)
        return np.clip(x, -1.0, 1.0)


def _numpy_actor(model: Any) -> list[tuple[np.ndarray, np.ndarray, str]] | None:
    """The PPO/A2C actor (policy_net + action_net) as numpy layers; None when not that shape."""
    import torch.nn as nn

    policy = model.policy
    if not hasattr(policy, "mlp_extractor") or not hasattr(policy, "action_net"):
        return None
    if type(policy.features_extractor).__name__ != "FlattenExtractor":
        return None
    if getattr(policy, "squash_output", False):
        return None
    layers: list[tuple[np.ndarray, np.ndarray, str]] = []
    mods = [*policy.mlp_extractor.policy_net, policy.action_net]
    for m in mods:
        if isinstance(m, nn.Linear):
            layers.append((m.weight.detach().double().numpy(), m.bias.detach().double().numpy(),
                           "Identity"))
        elif type(m).__name__ in _ACT and layers:
            w, b, _ = layers[-1]
            layers[-1] = (w, b, type(m).__name__)
        else:
            return None
    return layers


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _sb3_load(path: Path, config: dict) -> Any:
    from stable_baselines3 import PPO, SAC, TD3

    cls = {"ppo": PPO, "sac": SAC, "td3": TD3}[config.get("algo", "ppo")]
    # schedules are pickled closures; inference needs none of them
    custom = {"learning_rate": 0.0, "lr_schedule": lambda _: 0.0, "clip_range": lambda _: 0.0}
    return cls.load(path, device="cpu", custom_objects=custom)


def export_actor(model_path: str | Path) -> Path | None:
    """Write `actor.npz` next to `model.zip`: the numpy actor, tagged with the zip's sha256 (a
    stale file is ignored). None when the model's actor is not a plain MLP."""
    p = Path(model_path)
    ckpt = Checkpoint(path=p, config=_read_config(p), layers=None)
    layers = _numpy_actor(ckpt.model)
    if layers is None:
        return None
    arrays: dict[str, Any] = {"sha256": np.array(_sha256(p))}
    for k, (w, b, fn) in enumerate(layers):
        arrays[f"w{k}"], arrays[f"b{k}"], arrays[f"act{k}"] = w, b, np.array(fn)
    out = p.with_name("actor.npz")
    np.savez(out, **arrays)
    return out


def _read_config(p: Path) -> dict:
    cfg_file = p.with_name("config.yml")
    return (yaml.safe_load(cfg_file.read_text()) if cfg_file.exists() else None) or {}


@functools.lru_cache(maxsize=16)
def _load(path: str) -> Checkpoint:
    p = Path(path)
    config = _read_config(p)
    npz = p.with_name("actor.npz")
    if npz.exists():
        with np.load(npz) as data:
            if str(data["sha256"]) == _sha256(p):
                n = sum(1 for k in data.files if k.startswith("w"))
                layers = [(data[f"w{k}"], data[f"b{k}"], str(data[f"act{k}"])) for k in range(n)]
                return Checkpoint(path=p, config=config, layers=layers)
    ckpt = Checkpoint(path=p, config=config, layers=None)
    ckpt.layers = _numpy_actor(ckpt.model)
    return ckpt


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
