"""Recordings are data-only: an exact round trip through one .npz, versioned, and files that are
not recordings (pickles above all: nothing in them may run) refused with a clear error."""

from __future__ import annotations

import builtins
import json
import math
import pickle
import zipfile
from dataclasses import fields

import numpy as np
import pytest

import mrenv
from mrenv.render import Renderer, Snapshot
from mrenv.rollout import (
    RECORDING_VERSION,
    EpisodeResult,
    LegacyRecordingError,
    RecordingError,
    RobotMetrics,
    convert_legacy_recording,
    load_recording,
    render_recording,
)
from tests.mrenv.policies import seekers


def assert_same(a, b, where="result"):
    """Exactly equal: same types, bit-identical arrays (dtype and shape too), nan equal to nan."""
    assert type(a) is type(b), f"{where}: {type(a).__name__} != {type(b).__name__}"
    if isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape, where
        assert a.tobytes() == b.tobytes(), where
    elif isinstance(a, (EpisodeResult, RobotMetrics, Snapshot)):
        for f in fields(a):
            assert_same(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{where}[{i}]")
    elif isinstance(a, dict):
        assert list(a) == list(b), where
        for k in a:
            assert_same(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, float) and math.isnan(a):
        assert math.isnan(b), where
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


@pytest.fixture(scope="module")
def recorded():
    """A short recorded rollout: two robots swap places (both arrive), lidar in every frame."""
    env = mrenv.parallel_env("circle_swap", num_robots=2, max_cycles=200, lidar={"num_rays": 16})
    result = mrenv.rollout(env, seekers(env, detour=0.8), seed=3, record=True,
                           on_time_tolerance=0.25)
    assert result.success_rate == 1.0 and len(result.frames) == result.steps + 1
    return result


@pytest.fixture(scope="module")
def saved(recorded, tmp_path_factory):
    return recorded.save(tmp_path_factory.mktemp("rec") / "ep.npz")


def test_round_trip_is_exact_with_frames(recorded, saved):
    loaded = EpisodeResult.load(saved)
    assert_same(loaded, recorded)
    assert loaded.on_time_tolerance == 0.25
    assert_same(loaded.summary(), recorded.summary())
    assert_same(loaded.summary(0.5), recorded.summary(0.5))
    assert_same(loaded.to_dict(), recorded.to_dict())
    # the trajectories (every robot's position in every frame) and the re-rendered last frame
    traj = np.array([f.positions for f in loaded.frames])
    np.testing.assert_array_equal(traj, np.array([f.positions for f in recorded.frames]))
    assert traj.shape == (recorded.steps + 1, 2, 2)
    np.testing.assert_array_equal(render_recording(saved, every=1000)[0],
                                  Renderer().draw(recorded.frames[0]))


def test_file_is_one_npz_of_plain_arrays(saved):
    with zipfile.ZipFile(saved) as zf:
        assert all(n.endswith(".npy") for n in zf.namelist()) and "meta.npy" in zf.namelist()
    with np.load(saved, allow_pickle=False) as data:  # readable without unpickling anything
        meta = json.loads(data["meta"].tobytes())
        assert all(not data[k].dtype.hasobject for k in data.files)
    assert meta["format"] == "mrenv-recording" and meta["version"] == RECORDING_VERSION == 1
    assert meta["result"]["on_time_tolerance"] == 0.25 and len(meta["robots"]) == 2
    # what never changes over the episode (walls, ray angles) is stored once
    assert "const" in meta["frames"]["columns"]["walls"]


def test_other_contents_round_trip(tmp_path):
    # no frames, numpy scalars, a seed of None, nan and -0.0, and frames of plain data
    env = mrenv.parallel_env("intersection", num_robots=3, max_cycles=4)
    result = mrenv.rollout(env, mrenv.RandomPolicy(), seed=None)
    result.robots[0].min_separation = np.float32(0.5)
    result.robots[1].path_length = -0.0
    assert_same(EpisodeResult.load(result.save(tmp_path / "a.npz")), result)
    result.frames = [{"step": 0, "xy": np.arange(4.0).reshape(2, 2)}, (1, None, "x"), [math.inf]]
    assert_same(EpisodeResult.load(result.save(tmp_path / "b.npz")), result)


def test_save_refuses_what_is_not_plain_data(tmp_path):
    env = mrenv.parallel_env("circle_swap", num_robots=2, max_cycles=3)
    result = mrenv.rollout(env, seekers(env), seed=0)
    result.frames = [object()]
    with pytest.raises(RecordingError, match=r"frames\[0\] is a builtins.object"):
        result.save(tmp_path / "x.npz")
    result.frames = [np.array([None], dtype=object)]
    with pytest.raises(RecordingError, match="object array"):
        result.save(tmp_path / "x.npz")
    assert not list(tmp_path.iterdir())  # nothing half-written left behind


class _Payload:
    """Unpickling this sets a global and creates a marker file: what a hostile pickle could do."""

    def __init__(self, marker) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        code = f"import builtins; builtins._mrenv_payload_ran = True; open({self.marker!r}, 'w')"
        return (exec, (code,))


@pytest.mark.parametrize("protocol", [0, 2, pickle.HIGHEST_PROTOCOL])
@pytest.mark.parametrize("suffix", [".pkl", ".npz"])
def test_pickle_is_refused_and_nothing_runs(tmp_path, protocol, suffix):
    marker = tmp_path / "ran"
    live = tmp_path / "live"
    pickle.loads(pickle.dumps(_Payload(live)))  # the payload is live: unpickling runs it
    assert live.exists() and builtins._mrenv_payload_ran
    del builtins._mrenv_payload_ran
    path = tmp_path / f"evil{suffix}"
    path.write_bytes(pickle.dumps(_Payload(marker), protocol=protocol))
    with pytest.raises(RecordingError) as err:
        EpisodeResult.load(path)
    assert not marker.exists() and not hasattr(builtins, "_mrenv_payload_ran")  # nothing ran
    msg = str(err.value)
    assert str(path) in msg
    if protocol >= 2 or suffix == ".pkl":  # a pickle header, or the name says so
        assert isinstance(err.value, LegacyRecordingError)
        assert "data-only" in msg and "convert_legacy_recording(path, trusted=True)" in msg
    else:
        assert "not an mrenv recording" in msg


def test_pickled_object_arrays_inside_an_npz_are_refused(tmp_path):
    marker = tmp_path / "ran"
    path = tmp_path / "evil.npz"
    np.savez(path, meta=np.array([_Payload(marker)], dtype=object))
    with pytest.raises(LegacyRecordingError, match="data-only"):
        load_recording(path)
    assert not marker.exists()


def _rewrite_meta(src, dst, **changes):
    with np.load(src, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(arrays["meta"].tobytes())
    meta.update(changes)
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    np.savez(dst, **arrays)


def test_unknown_version_and_format_raise(saved, tmp_path):
    _rewrite_meta(saved, tmp_path / "v99.npz", version=99)
    with pytest.raises(RecordingError, match="version 99, newer than this mrenv; this mrenv "
                                             "reads version 1; upgrade mrenv"):
        load_recording(tmp_path / "v99.npz")
    _rewrite_meta(saved, tmp_path / "v0.npz", version="0.9")
    with pytest.raises(RecordingError, match="version '0.9', unknown"):
        load_recording(tmp_path / "v0.npz")
    _rewrite_meta(saved, tmp_path / "other.npz", format="something-else")
    with pytest.raises(RecordingError, match="format 'something-else'"):
        load_recording(tmp_path / "other.npz")
    np.savez(tmp_path / "plain.npz", x=np.zeros(3))
    with pytest.raises(RecordingError, match="no 'meta' entry"):
        load_recording(tmp_path / "plain.npz")


def test_truncated_and_garbage_files_raise(saved, tmp_path):
    raw = saved.read_bytes()
    cases = {
        "truncated.npz": raw[: len(raw) // 2],
        "header_only.npz": raw[:10],
        "garbage.npz": np.random.default_rng(0).bytes(4096),
        "empty.npz": b"",
        "text.npz": b"hello, not a recording\n",
    }
    # one flipped byte in the middle of the compressed data (CRC or zlib error)
    flipped = bytearray(raw)
    flipped[len(raw) // 3] ^= 0xFF
    cases["flipped.npz"] = bytes(flipped)
    for name, data in cases.items():
        path = tmp_path / name
        path.write_bytes(data)
        with pytest.raises(RecordingError) as err:
            load_recording(path)
        msg = str(err.value)
        assert str(path) in msg and ("not an mrenv recording" in msg
                                     or "damaged or truncated" in msg), (name, msg)
    with pytest.raises(FileNotFoundError):
        load_recording(tmp_path / "missing.npz")


def test_legacy_pickle_converts_only_when_trusted(recorded, tmp_path):
    old = tmp_path / "old.pkl"
    old.write_bytes(pickle.dumps(recorded))
    with pytest.raises(ValueError, match="trusted=True"):
        convert_legacy_recording(old)
    out = convert_legacy_recording(old, trusted=True)
    assert out == tmp_path / "old.npz"
    assert_same(EpisodeResult.load(out), recorded)
    with pytest.raises(RecordingError, match="not an EpisodeResult"):
        (tmp_path / "list.pkl").write_bytes(pickle.dumps([1, 2]))
        convert_legacy_recording(tmp_path / "list.pkl", trusted=True)
