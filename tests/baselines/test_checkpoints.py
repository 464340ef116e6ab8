"""The committed PPO checkpoints load, act (shape, finite, deterministic) and match SB3; the
trust boundary: sha256 manifests, data-only actors, SB3 zips only when vouched for or trusted."""

from __future__ import annotations

import base64
import hashlib
import json
import pickle
import shutil
import time
import zipfile

import numpy as np
import pytest

import mrenv
from baselines import make_policy_factory
from baselines.sb3 import policy as policy_mod
from baselines.sb3.policy import (
    MANIFEST,
    ChecksumError,
    SB3Policy,
    UntrustedModelError,
    available_checkpoints,
    checkpoint_path,
    export_actor,
    is_committed,
    load_checkpoint,
    make_sb3_policies,
    write_manifest,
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


COMMITTED = policy_mod.CHECKPOINTS  # (one test points CHECKPOINTS at a stand-in)


def _sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _copy(dst, names=("model.zip", "config.yml", "actor.npz", MANIFEST), robots=4):
    """A copy of a committed checkpoint folder (or of some of its files) at `dst`."""
    src = COMMITTED / f"intersection_{robots}"
    dst.mkdir(parents=True, exist_ok=True)
    for name in names:
        shutil.copy(src / name, dst / name)
    return dst / "model.zip"


def _probe(ckpt) -> np.ndarray:
    return np.linspace(-1, 1, ckpt.obs_dim).astype(np.float32)


class _Marker:
    """Unpickling this creates the file `path` (what a malicious pickle could do, harmlessly)."""

    def __init__(self, path) -> None:
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


def _evil_zip(path, marker) -> None:
    """The committed 4-robot model.zip with one more cloudpickled entry in its `data`: loading
    it with SB3 (`PPO.load`) creates `marker`."""
    src = COMMITTED / "intersection_4" / "model.zip"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(path, "w") as zout:
        for item in zin.infolist():
            raw = zin.read(item.filename)
            if item.filename == "data":
                data = json.loads(raw)
                data["zz_marker"] = {":type:": "<class 'object'>", ":serialized:": base64.b64encode(
                    pickle.dumps(_Marker(marker))).decode()}
                raw = json.dumps(data).encode()
            zout.writestr(item, raw)


def test_committed_checkpoints_have_matching_manifests():
    for scen, n in available_checkpoints():
        folder = checkpoint_path(scen, n).parent
        sums = json.loads((folder / MANIFEST).read_text())["sha256"]
        assert set(sums) == {"model.zip", "actor.npz"}, folder
        for name, digest in sums.items():
            assert _sha(folder / name) == digest, folder / name
        with np.load(folder / "actor.npz", allow_pickle=False) as data:  # plain arrays only
            assert str(data["sha256"]) == sums["model.zip"]  # exported from this very zip
        assert is_committed(folder / "model.zip")


def test_tampered_actor_npz_raises_naming_file_and_hashes(tmp_path):
    model = _copy(tmp_path / "ckpt")
    npz = model.with_name("actor.npz")
    expected = _sha(npz)
    with np.load(npz, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["w2"] = arrays["w2"] * 1.01  # a quietly altered output layer
    np.savez(npz, **arrays)
    actual = _sha(npz)
    with pytest.raises(ChecksumError) as err:
        load_checkpoint(model)
    msg = str(err.value)
    assert str(npz) in msg and expected in msg and actual in msg
    # trusted=True vouches for the zip, not for a file its manifest contradicts
    with pytest.raises(ChecksumError, match=actual):
        load_checkpoint(model, trusted=True)


def test_committed_checkpoint_zip_loads_only_when_its_sha256_matches(tmp_path, monkeypatch):
    # a stand-in for the committed folder, so that its files may be tampered with
    root = tmp_path / "checkpoints"
    model = _copy(root / "intersection_4")
    monkeypatch.setattr(policy_mod, "CHECKPOINTS", root)
    assert is_committed(model) and not is_committed(_copy(tmp_path / "other"))
    ckpt = load_checkpoint("intersection", 4)
    assert ckpt.path == model.resolve() and not ckpt.trusted and not ckpt.sb3_loaded
    ckpt.model  # noqa: B018 - vouched for by the manifest: loads without trusted=True
    assert ckpt.sb3_loaded
    # one byte more in the zip: refused, and the error names the file and both hashes
    expected = _sha(model)
    with open(model, "ab") as fh:
        fh.write(b"\0")
    with pytest.raises(ChecksumError) as err:
        load_checkpoint("intersection", 4)
    assert str(model) in str(err.value) and expected in str(err.value)
    assert _sha(model) in str(err.value)
    # a committed checkpoint without its manifest is refused too
    _copy(root / "intersection_4")
    (root / "intersection_4" / MANIFEST).unlink()
    with pytest.raises(ChecksumError, match=MANIFEST):
        load_checkpoint("intersection", 4)


def test_arbitrary_zip_needs_trusted(tmp_path):
    model = _copy(tmp_path, names=("model.zip", "config.yml"))  # no actor.npz: SB3 must load it
    with pytest.raises(UntrustedModelError, match="trusted=True") as err:
        load_checkpoint(model)
    assert "cloudpickle" in str(err.value) and str(model.resolve()) in str(err.value)
    env = mrenv.parallel_env("intersection", num_robots=4)
    for call in (lambda: SB3Policy("robot_0", model, env.layout),
                 lambda: make_sb3_policies(env, model),
                 lambda: make_policy_factory("ppo", env, model_path=model),
                 lambda: export_actor(model)):
        with pytest.raises(UntrustedModelError, match="trusted=True"):
            call()
    ckpt = load_checkpoint(model, trusted=True)
    ref = load_checkpoint("intersection", 4)
    assert ckpt.sb3_loaded and ckpt.layers is not None
    np.testing.assert_allclose(ckpt.action(_probe(ref)), ref.action(_probe(ref)), atol=1e-9)
    pols = make_policy_factory("ppo", env, model_path=model, trusted=True)
    assert pols["robot_0"].checkpoint is ckpt  # the same cached load
    # export_actor (trusted) writes a data-only actor: then the folder loads without trust
    export_actor(model, trusted=True)
    write_manifest(tmp_path)
    plain = load_checkpoint(model)
    assert plain.layers is not None and not plain.sb3_loaded and not plain.trusted
    np.testing.assert_allclose(plain.action(_probe(ref)), ref.action(_probe(ref)), atol=1e-9)
    with pytest.raises(UntrustedModelError, match="trusted=True"):
        plain.model  # noqa: B018 - the zip itself is still not vouched for


def test_malicious_zip_is_not_unpickled_without_trusted(tmp_path):
    model, marker = tmp_path / "model.zip", tmp_path / "ran"
    _evil_zip(model, marker)
    shutil.copy(checkpoint_path("intersection", 4).with_name("config.yml"), tmp_path)
    with pytest.raises(UntrustedModelError, match="trusted=True"):
        load_checkpoint(model)
    assert not marker.exists()  # nothing ran
    # --init-from (SB3 set_parameters) reads the weights only: the payload does not run either
    from baselines.sb3 import train as train_mod

    hp = train_mod.load_hyperparams("intersection", 4)
    venv = train_mod.make_vec_env("intersection", 4, hp["env"], 1, hp["features"])
    from stable_baselines3 import PPO

    ppo = PPO("MlpPolicy", venv, device="cpu", **train_mod.algo_kwargs(hp["ppo"]))
    ppo.set_parameters(str(model), exact_match=True, device="cpu")
    venv.close()
    assert not marker.exists()
    # the known answer for why trusted=True is needed: SB3's own load runs it
    load_checkpoint(model, trusted=True)
    assert marker.exists()


def test_stale_actor_npz_is_ignored(tmp_path):
    _copy(tmp_path, names=("model.zip", "config.yml"))
    np.savez(tmp_path / "actor.npz", sha256=np.array("stale"), w0=np.zeros((2, 2)),
             b0=np.zeros(2), act0=np.array("Identity"))
    # without a usable actor the zip must be loaded with SB3: a path of one's own needs trust
    with pytest.raises(UntrustedModelError, match="trusted=True"):
        load_checkpoint(tmp_path / "model.zip")
    ckpt = load_checkpoint(tmp_path / "model.zip", trusted=True)
    ref = load_checkpoint("intersection", 4)
    assert ckpt.obs_dim == ref.obs_dim
    x = _probe(ref)
    np.testing.assert_allclose(ckpt.action(x), ref.action(x), atol=1e-9)


def test_actor_npz_with_object_arrays_is_refused(tmp_path):
    marker = tmp_path / "ran"
    _copy(tmp_path, names=("model.zip", "config.yml"))
    np.savez(tmp_path / "actor.npz", sha256=np.array("x"),
             w0=np.array([_Marker(marker)], dtype=object), b0=np.zeros(2),
             act0=np.array("Identity"))
    with pytest.raises(ValueError, match="actor.npz"):
        load_checkpoint(tmp_path / "model.zip")
    assert not marker.exists()


@pytest.mark.slow
def test_train_script_writes_a_manifest_its_checkpoint_loads_with(tmp_path, tiny_hyperparams):
    from baselines.sb3 import train as train_mod

    hp = tiny_hyperparams
    out = tmp_path / "ckpt"
    out.mkdir()
    (out / MANIFEST).write_text('{"sha256": {"model.zip": "stale"}}')  # from an older run
    train_mod.main(["--robots", "2", "--timesteps", "128", "--out", str(out),
                    "--hyperparams", str(hp)])
    sums = json.loads((out / MANIFEST).read_text())["sha256"]
    assert sums == {"model.zip": _sha(out / "model.zip"), "actor.npz": _sha(out / "actor.npz")}
    ckpt = load_checkpoint(out / "model.zip")  # the data-only actor: no trust needed
    assert ckpt.layers is not None and not ckpt.sb3_loaded
