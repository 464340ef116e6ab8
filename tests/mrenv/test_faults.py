"""Injected faults with known answers: lidar ray dropout and robots whose link falls silent."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mrenv
from mrenv.config import LidarConfig
from mrenv.errors import ConfigError
from mrenv.scenarios.base import box_walls
from mrenv.sensors import Lidar

NOISY = {"lidar": {"num_rays": 24, "noise_std": 0.03, "rate_hz": 12.5},
         "link": {"latency_s": 0.08, "dropout": 0.3, "noise_std": 0.05, "comm_range": 6.0}}


def room_scan(dropout: float, seed: int, rays: int = 1000) -> np.ndarray:
    """One robot at the centre of a 4 m x 4 m room: every ray hits a wall within 2*sqrt(2) m."""
    lidar = Lidar(LidarConfig(num_rays=rays, range=6.0, dropout=dropout), dt=0.04)
    walls = box_walls(-2.0, 2.0, -2.0, 2.0)
    return lidar.scan(np.zeros((1, 2)), np.zeros(1), walls, np.zeros((0, 3)),
                      np.full(4, -1), np.zeros(0, dtype=int), np.random.default_rng(seed))[0]


def test_ray_dropout_drops_about_half_the_rays():
    clean = room_scan(0.0, seed=0)
    assert clean.max() <= 2.0 * math.sqrt(2.0) + 1e-9  # every ray hits without dropout
    scan = room_scan(0.5, seed=0)
    dropped = scan == 6.0
    # a dropped ray reads the max range, a kept one its exact clean range
    np.testing.assert_array_equal(scan[~dropped], clean[~dropped])
    # Binomial(1000, 0.5): mean 500, sd 15.8; 5 sd either side
    assert abs(int(dropped.sum()) - 500) < 80
    np.testing.assert_array_equal(room_scan(0.5, seed=0), scan)  # same seed, same scan
    assert not np.array_equal(room_scan(0.5, seed=1), scan)


def test_ray_dropout_in_the_env_is_seeded_and_keeps_the_hits():
    kw = {"num_robots": 4, "max_cycles": 20}
    clean = mrenv.parallel_env("maze", **kw, lidar={"num_rays": 256})
    clean.reset(seed=3)
    hits = clean.scan < clean.config.lidar.range
    assert hits.sum() > 200
    scans = []
    for _ in range(2):
        env = mrenv.parallel_env("maze", **kw, lidar={"num_rays": 256, "dropout": 0.5})
        env.reset(seed=3)
        np.testing.assert_array_equal(env.pos, clean.pos)
        scans.append(env.scan.copy())
    np.testing.assert_array_equal(scans[0], scans[1])
    scan = scans[0]
    kept = scan < env.config.lidar.range
    assert not (kept & ~hits).any()  # dropout never adds a hit
    np.testing.assert_array_equal(scan[kept], clean.scan[kept])
    n, frac = int(hits.sum()), (hits & ~kept).sum() / hits.sum()
    assert abs(frac - 0.5) < 5 * 0.5 / math.sqrt(n)


def trace(env, seed=2, steps=40):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    rng = np.random.default_rng(0)
    for _ in range(steps):
        if not env.agents:
            break
        obs, *_ = env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
        out.append(obs)
    return out


@pytest.mark.parametrize("base", [{}, NOISY], ids=["ideal", "noisy"])
@pytest.mark.parametrize("fault", [
    {"lidar": {"dropout": 0.0}},
    {"link": {"silent": ()}},
    {"link": {"silent": (1,), "silent_after": 1e6}},  # never falls silent within the episode
], ids=["dropout0", "silent_none", "silent_later"])
def test_inactive_faults_change_nothing(base, fault):
    merged = {k: {**base.get(k, {}), **fault.get(k, {})} for k in ("lidar", "link")}
    ref = trace(mrenv.parallel_env("intersection", num_robots=4, max_cycles=60, **base))
    got = trace(mrenv.parallel_env("intersection", num_robots=4, max_cycles=60, **merged))
    assert len(ref) == len(got)
    for o1, o2 in zip(ref, got, strict=True):
        assert o1.keys() == o2.keys()
        for a in o1:
            assert o1[a].tobytes() == o2[a].tobytes()


@pytest.mark.parametrize("link", [{}, {"latency_s": 0.08}], ids=["ideal", "latency"])
def test_silent_robot_vanishes_after_silent_after(link):
    env = mrenv.parallel_env("intersection", num_robots=4, max_cycles=60,
                             link={**link, "silent": (1,), "silent_after": 1.0})
    obs, _ = env.reset(seed=0)
    zero = {a: np.zeros(2) for a in env.agents}  # nobody moves: robot 1 stays where it is
    p1 = env.pos[1].astype(np.float32)
    lag = link.get("latency_s", 0.0)
    for _ in range(50):
        t = env.time
        for i, a in enumerate(env.possible_agents):
            p = env.layout.peers(obs[a])
            present = p["present"] > 0
            at_p1 = present & (p["px"] == p1[0]) & (p["py"] == p1[1])
            if i == 1:  # its own observation is unaffected: it hears all three peers
                assert present.sum() == (3 if t >= lag - 1e-9 else 0), t
            elif t < lag - 1e-9:
                assert present.sum() == 0, t
            elif t < 1.0 - 1e-9:
                assert present.sum() == 3 and at_p1.sum() == 1, (t, a)
            else:
                assert present.sum() == 2 and not at_p1.any(), (t, a)
        obs, *_ = env.step(zero)
    assert env.time > 1.5


@pytest.mark.parametrize("kwargs, pattern", [
    ({"lidar": {"dropout": 1.0}}, r"LidarConfig\.dropout = 1\.0"),
    ({"lidar": {"dropout": -0.1}}, r"LidarConfig\.dropout = -0\.1"),
    ({"lidar": {"dropout": "0.2"}}, r"LidarConfig\.dropout = '0\.2'"),
    ({"link": {"silent": (-1,)}}, r"LinkConfig\.silent = \(-1,\)"),
    ({"link": {"silent": (1.0,)}}, r"LinkConfig\.silent = \(1\.0,\)"),
    ({"link": {"silent": 1}}, r"LinkConfig\.silent = 1 "),
    ({"link": {"silent": (True,)}}, r"LinkConfig\.silent = \(True,\)"),
    ({"link": {"silent": (4,)}}, r"link\.silent = \(4,\).*num_robots \(4\)"),
    ({"link": {"silent_after": -1.0}}, r"silent_after = -1\.0"),
    ({"link": {"silent_after": float("nan")}}, r"silent_after = nan"),
    ({"link": {"silent_after": float("inf")}}, r"silent_after = inf"),
])
def test_bad_fault_config_raises(kwargs, pattern):
    with pytest.raises(ConfigError, match=pattern):
        mrenv.parallel_env("intersection", num_robots=4, **kwargs)


def test_silent_from_a_list_becomes_a_tuple():
    env = mrenv.parallel_env("intersection", num_robots=4, link={"silent": [0, 2]})
    assert env.config.link.silent == (0, 2)
