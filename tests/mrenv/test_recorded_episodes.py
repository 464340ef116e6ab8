"""Episodes replay bit-identically against the digests in data/recorded_episodes.npz.

The file holds one digest per step of each output (observations, rewards, terminations,
truncations, infos, state) of the episodes in `data/record_episodes.py`; speed work on the env
must leave all of them unchanged. Re-record (run that script) only for an intended change.
"""

from __future__ import annotations

import importlib
import importlib.util
from pathlib import Path

import numpy as np
import pytest

_PATH = Path(__file__).resolve().parent / "data" / "record_episodes.py"
_spec = importlib.util.spec_from_file_location("record_episodes", _PATH)
assert _spec is not None and _spec.loader is not None
rec = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(rec)


@pytest.fixture(scope="module")
def recorded() -> dict[str, np.ndarray]:
    with np.load(rec.DATA) as f:
        return {k: f[k] for k in f.files}


def test_every_recorded_episode_is_still_defined(recorded):
    assert sorted(recorded) == sorted(rec.EPISODES)


@pytest.mark.parametrize("name", sorted(rec.EPISODES))
def test_episode_replays_bit_identically(name, recorded):
    want = recorded[name]
    got = rec.run(name)
    steps = min(len(got), len(want))
    bad = np.flatnonzero((got[:steps] != want[:steps]).any(axis=1))
    if len(bad):
        k = int(bad[0])
        which = [o for o, g, w in zip(rec.OUTPUTS, got[k], want[k]) if g != w]
        pytest.fail(f"{name}: step {k} differs first, in {which}")
    assert len(got) == len(want), f"{name}: {len(got)} steps, recorded {len(want)}"


@pytest.mark.parametrize("name", ["intersection_8", "circle_swap_mixed", "link_faults",
                                  "flat_collide"])
def test_numpy_code_replays_the_same(name, recorded, monkeypatch):
    """`MRENV_COMPILED=0` (no numba kernels) gives the same episodes."""
    monkeypatch.setattr(importlib.import_module("mrenv.env"), "COMPILED", False)
    got = rec.run(name)
    assert got.tobytes() == recorded[name].tobytes()
