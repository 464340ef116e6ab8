"""SB3Policy: a trained SB3 checkpoint as a `mrenv.rollout.Policy` (one robot, deterministic).

    from baselines.sb3.policy import SB3Policy, checkpoint_path
    pol = SB3Policy("robot_0", checkpoint_path("intersection", 4), env.layout)

The checkpoint folder holds `model.zip` and `config.yml` (the feature settings used in training).
A checkpoint is loaded once per process (cached). For PPO the actor's MLP runs in numpy from
`actor.npz` (written by the training script, tagged with the zip's sha256), read with
`allow_pickle=False`: plain arrays, no code, and neither SB3 nor torch. Other algorithms run
through `model.predict`.

Trust boundary: SB3 deserialises part of `model.zip` with cloudpickle, which can run arbitrary
code, so the zip is only loaded (`Checkpoint.model`, or a folder without a usable `actor.npz`)
when it is vouched for: a committed checkpoint (under `CHECKPOINTS`) whose `checksums.json`
gives its sha256, or any other path with an explicit `trusted=True`. `checksums.json` (sha256
of `model.zip` and `actor.npz`, written by the training script) is checked wherever there is
one, and a mismatch raises `ChecksumError`; a committed checkpoint must have one.
"""

from __future__ import annotations

import functools
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from baselines.features import EgoFeatures
from mrenv.observation import ObservationLayout

CHECKPOINTS = Path(__file__).with_name("checkpoints")
MANIFEST = "checksums.json"
"""Name of the sha256 manifest in a checkpoint folder (`write_manifest`)."""
MANIFEST_FILES = ("model.zip", "actor.npz")


class ChecksumError(ValueError):
    """A checkpoint file whose sha256 is not the one its folder's `checksums.json` gives (or a
    committed checkpoint without a usable manifest)."""


class UntrustedModelError(ValueError):
    """Loading this `model.zip` with SB3 would unpickle it, and nothing vouches for it."""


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
    trusted: bool = False  # whether `model` may load the zip (see `load_checkpoint`)

    @property
    def sb3_loaded(self) -> bool:
        """Whether the SB3 model has been loaded (acting from `layers` never loads it)."""
        return self._model is not None

    @property
    def model(self) -> Any:
        """The SB3 model, loaded on first use: only when the zip is vouched for (a committed
        checkpoint with a matching manifest) or the checkpoint was loaded with `trusted=True`;
        else `UntrustedModelError`."""
        if self._model is None:
            _check_may_unpickle(self.path, self.trusted)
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


def is_committed(model_path: str | Path) -> bool:
    """Whether `model_path` is the `model.zip` of a committed checkpoint (a folder of
    `CHECKPOINTS`), the only zips a manifest can vouch for."""
    p = Path(model_path).resolve()
    return p.name == "model.zip" and p.parent.parent == Path(CHECKPOINTS).resolve()


def write_manifest(folder: str | Path) -> Path:
    """Write `checksums.json` in a checkpoint folder: the sha256 of its `model.zip` and
    `actor.npz` (those present). The training script calls it after writing them."""
    folder = Path(folder)
    sums = {name: _sha256(folder / name) for name in MANIFEST_FILES if (folder / name).exists()}
    out = folder / MANIFEST
    out.write_text(json.dumps({"sha256": sums}, indent=2) + "\n")
    return out


def read_manifest(folder: str | Path) -> dict[str, str] | None:
    """The file name -> sha256 of a folder's `checksums.json`; None when it has none."""
    path = Path(folder) / MANIFEST
    if not path.exists():
        return None
    try:
        sums = json.loads(path.read_text())["sha256"]
    except (ValueError, KeyError, TypeError) as exc:
        raise ChecksumError(f"{path}: not a checksum manifest ({exc})") from exc
    if not isinstance(sums, dict) or not all(
            isinstance(k, str) and isinstance(v, str) for k, v in sums.items()):
        raise ChecksumError(f"{path}: 'sha256' must map file names to hex digests")
    return sums


def verify(path: str | Path, manifest: dict[str, str] | None = None) -> str:
    """The sha256 of a checkpoint file, checked against its folder's manifest when that lists
    it; `ChecksumError` naming the file and both hashes when they differ."""
    path = Path(path)
    sums = read_manifest(path.parent) if manifest is None else manifest
    actual = _sha256(path)
    expected = (sums or {}).get(path.name)
    if expected is not None and actual != expected:
        raise ChecksumError(f"{path}: sha256 {actual} does not match {expected} recorded in "
                            f"{path.parent / MANIFEST}; the file was changed or damaged "
                            "(restore it, or retrain and rewrite the manifest)")
    return actual


def _vouched(p: Path) -> bool:
    """Whether the manifest vouches for this zip (committed, listed, hash matches; raises on a
    mismatch)."""
    if not is_committed(p):
        return False
    sums = read_manifest(p.parent)
    if not sums or p.name not in sums:
        raise ChecksumError(f"committed checkpoint {p.parent} has no sha256 for {p.name} in "
                            f"{MANIFEST}; write it with baselines.sb3.policy.write_manifest")
    verify(p, sums)
    return True


def _check_may_unpickle(p: Path, trusted: bool) -> None:
    """Raise unless SB3 may load the zip `p` (it unpickles part of it with cloudpickle)."""
    if trusted:
        verify(p)  # a manifest, where there is one, is still checked
        return
    if _vouched(p):
        return
    raise UntrustedModelError(
        f"{p}: loading an SB3 zip unpickles part of it (cloudpickle), which can run arbitrary "
        "code; only the committed checkpoints are vouched for (by the sha256 in their "
        f"{MANIFEST}). If you trust this file (e.g. you trained it), pass trusted=True "
        "(load_checkpoint / SB3Policy / make_sb3_policies / make_policy_factory('ppo', ...)); "
        "or ship an actor.npz with it (export_actor), which loads without unpickling")


def export_actor(model_path: str | Path, trusted: bool = False) -> Path | None:
    """Write `actor.npz` next to `model.zip`: the numpy actor, tagged with the zip's sha256 (a
    stale file is ignored). None when the model's actor is not a plain MLP. Loads the zip with
    SB3, so it needs `trusted=True` unless the zip is a committed, vouched-for checkpoint."""
    p = Path(model_path)
    ckpt = Checkpoint(path=p, config=_read_config(p), layers=None, trusted=trusted)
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


def _load_actor(npz: str | Path) -> tuple[list[tuple[np.ndarray, np.ndarray, str]], str | None]:
    """The layers of an `actor.npz` and its `sha256` tag (None when it has none), in one read
    without unpickling; ValueError when it is not a chain of matching layers."""
    npz = Path(npz)
    try:
        with np.load(npz, allow_pickle=False) as data:
            n = sum(1 for k in data.files if k.startswith("w"))
            layers = [(np.asarray(data[f"w{k}"], dtype=np.float64),
                       np.asarray(data[f"b{k}"], dtype=np.float64), str(data[f"act{k}"]))
                      for k in range(n)]
            tag = str(data["sha256"]) if "sha256" in data.files else None
    except Exception as exc:  # noqa: BLE001 - a damaged file, object arrays, missing entries
        raise ValueError(f"{npz}: not a readable actor.npz ({type(exc).__name__}: {exc})") from exc
    if not layers:
        raise ValueError(f"{npz}: holds no layers")
    for k, (w, b, fn) in enumerate(layers):
        if fn not in _ACT or w.ndim != 2 or b.shape != (w.shape[0],) or (
                k and w.shape[1] != layers[k - 1][0].shape[0]):
            raise ValueError(f"{npz}: layer {k} is not a {list(_ACT)} layer of matching shape")
    return layers, tag


def read_actor(npz: str | Path) -> list[tuple[np.ndarray, np.ndarray, str]]:
    """The layers (w, b, activation) of an `actor.npz` (`w<k>`, `b<k>`, `act<k>`), read
    without unpickling; ValueError when it is not a chain of matching layers. The PPO and
    MAPPO checkpoints share this format."""
    return _load_actor(npz)[0]


def _read_actor(npz: Path) -> tuple[str, list[tuple[np.ndarray, np.ndarray, str]]]:
    """The zip sha256 an `actor.npz` was exported from, and its layers (no unpickling)."""
    layers, tag = _load_actor(npz)
    if tag is None:
        raise ValueError(f"{npz}: not a readable actor.npz (no sha256 tag)")
    return tag, layers


def _stamp(p: Path) -> tuple:
    """What the cache key sees of the checkpoint's files (a rewritten file is read again)."""
    out = []
    for name in (*MANIFEST_FILES, MANIFEST, "config.yml"):
        f = p.with_name(name)
        st = f.stat() if f.exists() else None
        out.append(None if st is None else (st.st_mtime_ns, st.st_size))
    return tuple(out)


@functools.lru_cache(maxsize=16)
def _load(path: str, trusted: bool = False, stamp: tuple = ()) -> Checkpoint:
    p = Path(path)
    config = _read_config(p)
    committed = is_committed(p)
    sums = read_manifest(p.parent)
    if committed and not sums and not trusted:
        raise ChecksumError(f"committed checkpoint {p.parent} has no {MANIFEST}; write it with "
                            "baselines.sb3.policy.write_manifest")
    for name in sums or {}:
        if name in MANIFEST_FILES:
            f = p.with_name(name)
            if not f.exists():
                raise ChecksumError(f"{f}: listed in {p.parent / MANIFEST} but missing")
            verify(f, sums)
    npz = p.with_name("actor.npz")
    if npz.exists():
        tag, layers = _read_actor(npz)
        zip_sha = (sums or {}).get(p.name) or _sha256(p)
        if tag == zip_sha:
            return Checkpoint(path=p, config=config, layers=layers, trusted=trusted)
        if sums and p.name in sums:
            raise ChecksumError(f"{npz}: exported from a model.zip with sha256 {tag}, but "
                                f"{p.parent / MANIFEST} gives {zip_sha} for {p.name}")
        # else a stale actor.npz (no manifest): ignored, the zip is loaded below
    _check_may_unpickle(p, trusted)
    ckpt = Checkpoint(path=p, config=config, layers=None, trusted=True)
    ckpt.layers = _numpy_actor(ckpt.model)
    return ckpt


def load_checkpoint(scenario_or_path: str | Path, robots: int | None = None,
                    trusted: bool = False) -> Checkpoint:
    """A committed checkpoint by name (`load_checkpoint('intersection', 4)`) or a model path.

    Acting from a valid `actor.npz` never unpickles anything. Where the zip itself must be
    loaded with SB3 (no usable `actor.npz`, or `Checkpoint.model`), a path outside the
    committed checkpoints needs `trusted=True` (`UntrustedModelError` says why); a committed
    one needs its sha256 to match its `checksums.json` (`ChecksumError` otherwise)."""
    if robots is not None:
        path = checkpoint_path(str(scenario_or_path), robots)
    else:
        path = Path(scenario_or_path)
        if not path.exists():
            raise FileNotFoundError(f"no checkpoint at {path}")
    path = path.resolve()
    return _load(str(path), bool(trusted), _stamp(path))


class SB3Policy:
    """A trained SB3 model driving one robot from its own observation (deterministic)."""

    def __init__(self, agent: str, model_path: str | Path | Checkpoint,
                 layout: ObservationLayout, trusted: bool = False) -> None:
        self.agent = agent
        self.checkpoint = (model_path if isinstance(model_path, Checkpoint)
                           else load_checkpoint(model_path, trusted=trusted))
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


def make_sb3_policies(env: Any, model_path: str | Path | None = None,
                      trusted: bool = False) -> dict[str, SB3Policy]:
    """One SB3Policy per agent of `env`; by default the committed checkpoint for its scenario
    and robot count. `trusted=True` lets a `model_path` outside the committed checkpoints be
    loaded with SB3 (see `load_checkpoint`)."""
    ckpt = (load_checkpoint(env.scenario_name, env.n) if model_path is None
            else load_checkpoint(model_path, trusted=trusted))
    return {a: SB3Policy(a, ckpt, env.layout) for a in env.possible_agents}
