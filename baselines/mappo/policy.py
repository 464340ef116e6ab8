"""The committed MAPPO actor as a `mrenv.rollout.Policy`: numpy only, loaded data-only.

    from baselines.mappo.policy import make_mappo_policies
    policies = make_mappo_policies(env)          # the committed checkpoint, any team size

A checkpoint folder holds `actor.npz` (the actor's mean: plain float arrays and activation
names, read with `np.load(..., allow_pickle=False)`), `config.yml` (the training config,
safe-loaded YAML: the `EgoFeatures` settings under `config.features`) and `checksums.json` (the
sha256 of both, checked on every load; a mismatch raises `ChecksumError`). Nothing is unpickled
and neither torch nor BenchMARL is imported. The actor runs on every scenario and team size:
its input, the `EgoFeatures` of a robot's own observation, has one size for all (the link's
`max_peers` peer rows).
"""

from __future__ import annotations

import functools
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from baselines.features import EgoFeatures
from baselines.sb3.policy import _ACT, read_actor
from mrenv.observation import ObservationLayout

if TYPE_CHECKING:
    from baselines.orca import ORCAPolicy

CHECKPOINT = Path(__file__).with_name("checkpoints") / "mixed"
"""The committed checkpoint folder."""


class ChecksumError(ValueError):
    """A checkpoint file whose sha256 differs from its `checksums.json` (or no manifest)."""


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def verify_folder(folder: str | Path) -> dict[str, str]:
    """Check `actor.npz` and `config.yml` against the folder's `checksums.json`."""
    folder = Path(folder)
    manifest = folder / "checksums.json"
    if not manifest.exists():
        raise ChecksumError(f"{folder}: no checksums.json (written by baselines.mappo.train)")
    try:
        sums = json.loads(manifest.read_text())["sha256"]
    except (ValueError, KeyError, TypeError) as exc:
        raise ChecksumError(f"{manifest}: not a checksum manifest ({exc})") from exc
    for name in ("actor.npz", "config.yml"):
        if name not in sums:
            raise ChecksumError(f"{manifest}: no sha256 for {name}")
        actual = _sha256(folder / name)
        if actual != sums[name]:
            raise ChecksumError(f"{folder / name}: sha256 {actual} does not match {sums[name]} "
                                f"in {manifest}; the file was changed or damaged")
    return sums


@dataclass(frozen=True)
class MappoActor:
    """The actor's layers and its training config (for the feature settings)."""

    path: Path
    layers: tuple[tuple[np.ndarray, np.ndarray, str], ...]
    config: dict

    @classmethod
    def from_file(cls, npz: str | Path, config: dict | None = None) -> MappoActor:
        """An actor from an `actor.npz` alone (no manifest check; `config`: its `features`)."""
        return cls(Path(npz), tuple(read_actor(npz)), dict(config or {}))

    @property
    def features_config(self) -> dict:
        cfg = self.config.get("config", self.config)
        return dict(cfg.get("features", {}) or {})

    @property
    def obs_dim(self) -> int:
        return int(self.layers[0][0].shape[1])

    def action(self, features: np.ndarray) -> np.ndarray:
        """Deterministic action (the Gaussian mean, clipped to [-1, 1]) for one feature vector
        or a batch (B, size)."""
        x = np.asarray(features, dtype=np.float64)
        for w, b, fn in self.layers:
            x = _ACT[fn](x @ w.T + b)
        return np.clip(x, -1.0, 1.0)


@functools.lru_cache(maxsize=8)
def _load(folder: str, stamp: tuple) -> MappoActor:
    f = Path(folder)
    verify_folder(f)
    config = yaml.safe_load((f / "config.yml").read_text()) or {}
    return MappoActor(f / "actor.npz", tuple(read_actor(f / "actor.npz")), config)


def load_checkpoint(folder: str | Path = CHECKPOINT) -> MappoActor:
    """The actor of a checkpoint folder, after checking its sha256 manifest (cached)."""
    f = Path(folder).resolve()
    if not (f / "actor.npz").exists():
        raise FileNotFoundError(f"no MAPPO checkpoint at {f} (actor.npz missing); train one "
                                "with python -m baselines.mappo.train")
    stamp = tuple((p.stat().st_mtime_ns, p.stat().st_size) if p.exists() else None
                  for p in (f / "actor.npz", f / "config.yml", f / "checksums.json"))
    return _load(str(f), stamp)


class MappoPolicy:
    """The MAPPO actor driving one robot from its own observation (deterministic).

    `shield=True` (policy `mappo_shield`): the actor's velocity command becomes ORCA's
    preferred velocity (`baselines.orca.ORCAPolicy`, the same peers and lidar circles), and
    the robot steers toward ORCA's velocity instead: a run-time safety layer the actor was
    not trained with, reported beside the raw actor, not in its place."""

    def __init__(self, agent: str, actor: MappoActor | str | Path,
                 layout: ObservationLayout, shield: bool = False, dt: float = 0.04) -> None:
        self.agent = agent
        self.actor = actor if isinstance(actor, MappoActor) else load_checkpoint(actor)
        self.features = EgoFeatures(layout, **self.actor.features_config)
        if self.features.size != self.actor.obs_dim:
            raise ValueError(
                f"MAPPO actor {self.actor.path} expects {self.actor.obs_dim} features, this "
                f"env's layout gives {self.features.size} (num_rays={layout.num_rays}, "
                f"max_peers={layout.max_peers}, num_waypoints={layout.num_waypoints}); use the "
                "default lidar / link / waypoint settings it was trained with")
        self.shield: ORCAPolicy | None = None
        if shield:
            from baselines.orca import ORCAPolicy  # pyrvo, only when shielded

            self.shield = ORCAPolicy(layout, dt=dt)

    def reset(self, seed: int | None = None) -> None:
        """The actor is stateless (deterministic); the shield draws its per-episode bias."""
        if self.shield is not None:
            self.shield.reset(seed)

    def act(self, observation: np.ndarray) -> np.ndarray:
        obs = np.asarray(observation, dtype=np.float32)
        action = self.actor.action(self.features(obs))
        if self.shield is None:
            return self.features.to_env_action(obs, action)
        return self.shield.act(obs, self.features.command_velocity(obs, action))


def make_mappo_policies(env: Any, checkpoint: str | Path | None = None,
                        shield: bool = False) -> dict[str, MappoPolicy]:
    """One MappoPolicy per agent of `env`, all sharing the actor of `checkpoint` (default: the
    committed one); `shield=True`: each behind an ORCA safety layer."""
    actor = load_checkpoint(CHECKPOINT if checkpoint is None else checkpoint)
    return {a: MappoPolicy(a, actor, env.layout, shield=shield, dt=env.config.dt)
            for a in env.possible_agents}
