"""The lidar (compiled kernel and numpy reference) against pymunk's own ray queries, against
each other, across batches of worlds and against closed-form answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mrenv
from mrenv.raycast import cast_rays_batch, cast_rays_world, ray_dirs
from mrenv.scenarios.base import box_walls
from mrenv.sensors import cast_rays, ray_angles

SCENARIOS = mrenv.scenario_names()


def pymunk_scan(env) -> np.ndarray:
    """Reference scan from `World.segment_query_first`, one query per ray (NaN for inactive)."""
    rng = env.config.lidar.range
    out = np.full(env.scan.shape, np.nan)
    rel = np.asarray(env.layout.ray_angles)
    for i in np.flatnonzero(env.active):
        for k, th in enumerate(env.heading[i] + rel):
            start = env.pos[i]
            end = start + rng * np.array([math.cos(th), math.sin(th)])
            hit = env.world.segment_query_first(int(i), start, end)
            out[i, k] = rng if hit is None else hit.alpha * rng
    return out


def assert_matches_pymunk(env) -> int:
    """The env's scan (the compiled kernel) within 1e-9 m of pymunk's, and bit for bit the
    numpy reference's; returns the number of hits."""
    ref = pymunk_scan(env)
    act = env.active
    assert np.abs(env.scan[act] - ref[act]).max() < 1e-9
    if env.config.lidar.noise_std == 0.0 and env.config.lidar.dropout == 0.0 and act.any():
        segs, so, circles, co = env.scene_primitives()
        idx = np.flatnonzero(act)
        theta = env.heading[idx, None] + env.lidar.angles[None, :]
        remap = np.full(env.n + 1, -1)
        remap[idx] = np.arange(len(idx))
        numpy_scan = cast_rays(env.pos[idx], theta, env.config.lidar.range, segs, circles,
                               np.where(so >= 0, remap[so], -1), np.where(co >= 0, remap[co], -1))
        assert env.scan[idx].tobytes() == numpy_scan.tobytes()
    return int((ref[act] < env.config.lidar.range).sum())


TEAMS = {
    "firefly": {"robot": "asctec_firefly"},
    "burger": {"robot": "turtlebot3_burger"},
    "mixed": {"team": ("turtlebot3_burger", "asctec_firefly", "turtlebot3_waffle",
                       "asctec_neo")},
}


@pytest.mark.parametrize("team", sorted(TEAMS))
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_lidar_matches_pymunk(scenario, team):
    options = {"num_obstacles": 10} if scenario == "obstacle_field" else {}
    env = mrenv.parallel_env(scenario, num_robots=4, max_cycles=40,
                             lidar={"num_rays": 48, "range": 8.0}, **TEAMS[team], **options)
    env.reset(seed=5)
    if scenario == "obstacle_field":
        spec = env.scenario_spec
        assert len(spec.polygons) > 0 and len(spec.circles) > 0
    rng = np.random.default_rng(3)
    hits = assert_matches_pymunk(env)
    for k in range(24):
        env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
        if k % 6 == 5:
            hits += assert_matches_pymunk(env)
    assert hits > 0.5 * 5 * 4 * 48  # a closed scene: most rays hit something


def test_rays_hit_other_robots_boxes_and_skip_their_own():
    """Pymunk and numpy agree on rays that hit robot bodies (not only walls)."""
    env = mrenv.parallel_env("circle_swap", num_robots=8, radius=1.0, spacing=0.05,
                             team=("turtlebot3_waffle", "asctec_firefly") * 4,
                             lidar={"num_rays": 90})
    env.reset(seed=0)
    ref = pymunk_scan(env)
    np.testing.assert_allclose(env.scan, ref, rtol=0, atol=1e-9)
    assert_matches_pymunk(env)
    # every robot sees a peer closer than the arena wall in some direction
    h = 1.0 + env.specs[0].bounding_radius + 1.0
    assert (env.scan.min(axis=1) < h - 1.0 - 0.05).all()
    assert (env.scan > 0).all()  # nobody sees its own footprint (the ray starts inside it)


def test_removed_robots_vanish_from_scans():
    env = mrenv.parallel_env("circle_swap", num_robots=3, max_cycles=100,
                             collision_terminates=True, lidar={"num_rays": 64})
    env.reset(seed=0)
    while {"robot_0", "robot_1"} & set(env.agents):
        d = env.pos[1] - env.pos[0]
        d /= np.linalg.norm(d)
        env.step({"robot_0": d, "robot_1": -d, "robot_2": np.zeros(2)})
    assert env.agents == ["robot_2"] and env.outcome[:2] == ["collided", "collided"]
    env.step({"robot_2": np.zeros(2)})
    assert_matches_pymunk(env)
    # robot_2 now sees only the walls
    i = 2
    theta = env.heading[i] + np.asarray(env.layout.ray_angles)[None]
    walls_only = cast_rays(env.pos[i:i + 1], theta, env.config.lidar.range,
                           env.scenario_spec.walls, np.zeros((0, 3)))
    np.testing.assert_allclose(env.scan[i], walls_only[0], atol=1e-12)


def test_cast_rays_square_room_closed_form():
    half = 2.5
    walls = box_walls(-half, half, -half, half)
    angles = np.array([[0.0, math.pi / 2, math.pi, 1.5 * math.pi, math.pi / 4, -3 * math.pi / 4]])
    origin = np.zeros((1, 2))
    d = cast_rays(origin, angles, 10.0, walls, np.zeros((0, 3)))
    np.testing.assert_allclose(d[0], [half] * 4 + [half * math.sqrt(2)] * 2, atol=1e-12)
    # off-centre origin: distances to the walls it faces
    d = cast_rays(np.array([[1.0, -0.5]]), angles[:, :4], 10.0, walls, np.zeros((0, 3)))
    np.testing.assert_allclose(d[0], [1.5, 3.0, 3.5, 2.0], atol=1e-12)
    # a range shorter than the room: nothing hit returns the range exactly
    d = cast_rays(origin, angles, 2.0, walls, np.zeros((0, 3)))
    assert (d == 2.0).all()


def test_cast_rays_circles_and_owners():
    walls = box_walls(-5, 5, -5, 5)
    circles = np.array([[0.0, 0.0, 0.3],   # robot 0's own body
                        [1.5, 0.0, 0.3],   # robot 1, straight ahead of robot 0
                        [0.0, 3.0, 0.5]])  # a static post
    owner = np.array([0, 1, -1])
    origins = np.array([[0.0, 0.0], [1.5, 0.0]])
    angles = np.array([[0.0, math.pi / 2, math.pi], [math.pi, 0.0, math.pi / 2]])
    d = cast_rays(origins, angles, 8.0, walls, circles, np.zeros(4, dtype=int) - 1, owner)
    # robot 0: peer surface at centre distance - radius; post at 3 - 0.5; wall behind at 5
    np.testing.assert_allclose(d[0], [1.2, 2.5, 5.0], atol=1e-12)
    # robot 1: robot 0's surface behind it; wall ahead at 5 - 1.5; nothing but the wall above
    np.testing.assert_allclose(d[1], [1.2, 3.5, 5.0], atol=1e-12)
    # without owners every ray starts inside its own circle and returns 0 (pymunk's convention)
    d = cast_rays(origins, angles, 8.0, walls, circles)
    assert (d == 0.0).all()


def test_env_scan_closed_form_circles():
    """circle_swap with 2 fireflies: robot_0 at (2, 0) facing robot_1 at (-2, 0)."""
    env = mrenv.parallel_env("circle_swap", num_robots=2, lidar={"num_rays": 16, "range": 6.0})
    obs, _ = env.reset(seed=0)
    r = env.specs[0].radius
    half = 2.0 + r + 1.0  # circle radius + robot radius + margin
    np.testing.assert_allclose(env.pos, [[2, 0], [-2, 0]], atol=1e-12)
    scan = env.layout.unpack(obs["robot_0"])["lidar"]
    assert scan[0] == pytest.approx(4.0 - r, abs=1e-5)  # ray 0 (heading): the other robot
    assert scan[8] == pytest.approx(half - 2.0, abs=1e-5)  # ray at pi: the wall behind
    assert scan[4] == pytest.approx(half, abs=1e-5)  # ray at pi/2 (world -y): the wall
    assert scan[2] == pytest.approx(half * math.sqrt(2), abs=1e-5)  # 5pi/4: the wall y = -half
    assert_matches_pymunk(env)


def test_env_scan_closed_form_boxes():
    """Box robots: the ray along robot_1's heading axis meets its face at half its length."""
    env = mrenv.parallel_env("circle_swap", num_robots=2, robot="turtlebot3_burger",
                             lidar={"num_rays": 16, "range": 6.0})
    env.reset(seed=0)
    spec = env.specs[0]
    half = 2.0 + spec.bounding_radius + 1.0
    assert env.scan[0, 0] == pytest.approx(4.0 - 0.5 * spec.length, abs=1e-9)
    assert env.scan[1, 0] == pytest.approx(4.0 - 0.5 * spec.length, abs=1e-9)
    assert env.scan[0, 8] == pytest.approx(half - 2.0, abs=1e-9)
    assert_matches_pymunk(env)


def test_ray_angles_full_circle_and_partial_fov():
    full = ray_angles(mrenv.LidarConfig(num_rays=4))
    np.testing.assert_allclose(full, [0, math.pi / 2, math.pi, 1.5 * math.pi])
    part = ray_angles(mrenv.LidarConfig(num_rays=4, fov=math.pi))
    np.testing.assert_allclose(part, np.array([-3, -1, 1, 3]) * math.pi / 8)
    env = mrenv.parallel_env("circle_swap", num_robots=2, lidar={"num_rays": 4, "fov": math.pi})
    np.testing.assert_allclose(env.layout.ray_angles, part)


def test_lidar_rate_holds_scan_between_updates():
    env = mrenv.parallel_env("circle_swap", num_robots=2, dt=0.04, max_cycles=40,
                             lidar={"rate_hz": 5, "num_rays": 32})
    obs, _ = env.reset(seed=0)
    lay = env.layout
    scans, ages = [lay.unpack(obs["robot_0"])["lidar"].copy()], [lay.unpack(obs["robot_0"])[
        "lidar_age"][0]]
    for _ in range(16):
        obs, *_ = env.step({"robot_0": np.array([-1.0, 0.3]), "robot_1": np.array([1.0, 0.5])})
        f = lay.unpack(obs["robot_0"])
        scans.append(f["lidar"].copy())
        ages.append(f["lidar_age"][0])
    for k in range(17):
        assert ages[k] == pytest.approx((k % 5) * 0.04, abs=1e-6), k
        if k % 5:
            np.testing.assert_array_equal(scans[k], scans[k - 1])  # held
        elif k:
            assert not np.array_equal(scans[k], scans[k - 1])  # a fresh scan from a new pose


def test_noise_moves_hits_but_never_no_return_rays():
    kw = {"num_robots": 4, "lidar": {"num_rays": 64, "range": 2.0}}
    clean = mrenv.parallel_env("intersection", **kw)
    noisy = mrenv.parallel_env("intersection", **{**kw, "lidar": {**kw["lidar"],
                                                                  "noise_std": 0.05}})
    clean.reset(seed=2)
    noisy.reset(seed=2)
    np.testing.assert_array_equal(clean.pos, noisy.pos)
    c, n = clean.scan, noisy.scan
    no_return = c == 2.0
    assert no_return.sum() > 20 and (~no_return).sum() > 20
    assert (n[no_return] == 2.0).all()
    diff = n[~no_return] - c[~no_return]
    assert (diff != 0).mean() > 0.9
    assert np.abs(diff).max() < 6 * 0.05
    assert 0.02 < diff.std() < 0.08
    assert n.min() >= 0.0 and n.max() <= 2.0


def _random_world(rng: np.random.Generator, n_seg: int, n_circ: int, n_robots: int):
    segs = rng.uniform(-4, 4, (n_seg, 4))
    circles = np.column_stack((rng.uniform(-4, 4, (n_circ, 2)), rng.uniform(0.1, 0.6, n_circ)))
    # the robots' own circles sit at their origins; the rest are static
    origins = circles[:n_robots, :2] if n_circ >= n_robots else rng.uniform(-3, 3, (n_robots, 2))
    circ_owner = np.full(n_circ, -1)
    circ_owner[: min(n_circ, n_robots)] = np.arange(min(n_circ, n_robots))
    seg_owner = np.full(n_seg, -1)
    angles = rng.uniform(-math.pi, math.pi, (n_robots, 1)) + np.linspace(0, 2 * math.pi, 17)[None]
    return origins, angles, segs, seg_owner, circles, circ_owner


def test_compiled_and_numpy_casts_agree_bit_for_bit():
    rng = np.random.default_rng(0)
    for n_seg, n_circ, n_robots in ((12, 8, 8), (1, 1, 1), (0, 5, 3), (7, 0, 2), (30, 40, 16)):
        origins, angles, segs, so, circles, co = _random_world(rng, n_seg, n_circ, n_robots)
        ref = cast_rays(origins, angles, 5.0, segs, circles, so, co)
        got = cast_rays_world(origins, ray_dirs(angles), 5.0, segs, circles, so, co)
        assert np.abs(got - ref).max() < 1e-12
        if n_seg > 1 and n_circ > 1:  # numpy's `@` runs on a BLAS kernel: the same fused sums
            assert got.tobytes() == ref.tobytes()


def test_a_batch_of_worlds_equals_each_world_alone():
    """One call over worlds of different sizes (one without circles, one without segments)."""
    rng = np.random.default_rng(1)
    worlds = [_random_world(rng, s, c, m) for s, c, m in ((12, 8, 8), (5, 0, 3), (0, 6, 4),
                                                         (20, 12, 1))]
    alone = [cast_rays_world(o, ray_dirs(a), 6.0, s, c, so, co)
             for o, a, s, so, c, co in worlds]
    seg_off = np.cumsum([0] + [len(w[2]) for w in worlds])
    circ_off = np.cumsum([0] + [len(w[4]) for w in worlds])
    out = np.full((sum(len(w[0]) for w in worlds), 17), np.nan)
    got = cast_rays_batch(
        np.vstack([w[0] for w in worlds]), ray_dirs(np.vstack([w[1] for w in worlds])),
        np.concatenate([np.full(len(w[0]), k) for k, w in enumerate(worlds)]),
        np.concatenate([np.arange(len(w[0])) for w in worlds]), 6.0,
        np.vstack([w[2].reshape(-1, 4) for w in worlds]), seg_off,
        np.concatenate([w[3] for w in worlds]),
        np.vstack([w[4].reshape(-1, 3) for w in worlds]), circ_off,
        np.concatenate([w[5] for w in worlds]), out=out)
    assert got is out
    assert got.tobytes() == np.vstack(alone).tobytes()
    # self_id -1: a robot that owns nothing sees its own circle too (it starts inside it: 0)
    o, a, s, so, c, co = worlds[0]
    blind = cast_rays_world(o, ray_dirs(a), 6.0, s, c, so, co, self_id=np.full(len(o), -1))
    assert (blind == 0.0).all()


def test_compiled_cast_checks_its_shapes():
    with pytest.raises(ValueError, match="dirs"):
        cast_rays_batch(np.zeros((2, 2)), np.zeros((3, 2, 4)), np.zeros(2), np.arange(2), 1.0,
                        np.zeros((0, 4)), [0, 0], [], np.zeros((0, 3)), [0, 0], [])
    with pytest.raises(ValueError, match="out"):
        cast_rays_world(np.zeros((1, 2)), np.zeros((1, 2, 4)), 1.0, np.zeros((0, 4)),
                        np.zeros((0, 3)), out=np.zeros((1, 4), dtype=np.float32))
