"""Frames, overlays, videos and recordings."""

from __future__ import annotations

import numpy as np
import pytest

import mrenv
from mrenv.render import Overlay, Renderer, snapshot, write_video
from mrenv.rollout import EpisodeResult, render_recording
from tests.mrenv.policies import seekers

BACKGROUND = np.array([250, 250, 250], dtype=np.uint8)


@pytest.fixture
def env():
    e = mrenv.parallel_env("obstacle_field", num_robots=3, max_cycles=30, render_mode="rgb_array",
                           lidar={"num_rays": 16})
    e.reset(seed=1)
    yield e
    e.close()


def changed(a, b):
    return int(np.any(a != b, axis=2).sum())


@pytest.mark.parametrize("scenario", mrenv.scenario_names())
def test_frame_shape_and_content(scenario):
    env = mrenv.parallel_env(scenario, num_robots=3, max_cycles=20, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (600, 600, 3) and frame.dtype == np.uint8
    drawn = np.any(frame != BACKGROUND, axis=2)
    assert 0.005 < drawn.mean() < 0.9  # walls, robots, rays: something, not everything
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 5  # several colours
    for _ in range(5):
        env.step({a: np.array([1.0, 1.0]) for a in env.agents})
    assert changed(env.render(), frame) > 50
    env.close()


def test_robot_colour_appears_where_the_robot_is(env):
    frame = env.render()
    # robot_0 is drawn in the first palette colour around its position
    from mrenv.render import PALETTE

    to_px, _ = Renderer()._transform(env.scenario_spec.bounds)
    x, y = np.round(to_px(env.pos[0] + [0.15, 0.15])).astype(int)
    assert tuple(frame[y, x]) == PALETTE[0]


def test_overlays_draw_something(env):
    base = env.render()
    p = env.pos[0]
    parts = {
        "trajectory": Overlay(trajectory=p + np.column_stack((np.linspace(0, 3, 20),
                                                              np.linspace(0, 2, 20)))),
        "polygon": Overlay(polygons=[p + np.array([[-1.5, -1.5], [1.5, -1.5], [1.5, 1.5],
                                                    [-1.5, 1.5]])]),
        "circles": Overlay(circles=np.array([[p[0] + 1.0, p[1] - 1.0, 0.5],
                                             [p[0] - 1.0, p[1] + 1.0, 0.3]])),
    }
    frames = {}
    for name, ov in parts.items():
        env.set_overlays({"robot_0": ov})
        frames[name] = env.render()
        assert changed(frames[name], base) > 30, name
    assert changed(frames["trajectory"], frames["polygon"]) > 30
    env.set_overlays({"robot_0": Overlay(label="nothing to draw")})
    assert changed(env.render(), base) == 0
    env.set_overlays({})
    np.testing.assert_array_equal(env.render(), base)


def test_write_video_gif(env, tmp_path):
    import imageio.v3 as iio

    frames = [env.render()]
    for _ in range(4):
        env.step({a: np.array([1.0, 0.0]) for a in env.agents})
        frames.append(env.render())
    path = write_video(frames, tmp_path / "sub" / "clip.gif", fps=10)
    back = iio.imread(path)
    assert back.shape[0] == 5 and back.shape[1:3] == (600, 600)
    # GIF palettes quantise colours; the frames still differ where robots moved
    assert changed(back[0][..., :3], back[-1][..., :3]) > 50
    with pytest.raises(ValueError, match="no frames"):
        write_video([], tmp_path / "empty.gif")


def test_rollout_record_save_load_render(tmp_path):
    env = mrenv.parallel_env("circle_swap", num_robots=2, max_cycles=25, render_mode="rgb_array",
                             lidar={"num_rays": 16})
    result = mrenv.rollout(env, seekers(env, detour=0.8), seed=0, record=True)
    assert len(result.frames) == result.steps + 1 == 26
    path = result.save(tmp_path / "ep.npz")
    loaded = EpisodeResult.load(path)
    assert loaded.steps == result.steps and len(loaded.frames) == len(result.frames)
    assert loaded.summary() == pytest.approx(result.summary(), nan_ok=True)
    frames = render_recording(loaded, tmp_path / "ep.gif", every=5)
    assert len(frames) == 6 and frames[0].shape == (600, 600, 3)
    # the first recorded frame is the scene at reset, as the env itself draws it
    env.reset(seed=0)
    np.testing.assert_array_equal(frames[0], env.render())
    # and the last one is the final scene
    np.testing.assert_array_equal(render_recording(path)[-1],
                                  Renderer().draw(loaded.frames[-1]))
    assert changed(frames[0], frames[-1]) > 50
    import imageio.v3 as iio

    assert iio.imread(tmp_path / "ep.gif").shape[0] == 6
    with pytest.raises(ValueError, match="record=True"):
        render_recording(mrenv.rollout(env, seekers(env), seed=0, max_steps=2))


def test_snapshot_is_plain_data(env):
    import pickle

    snap = pickle.loads(pickle.dumps(snapshot(env)))
    assert snap.positions.shape == (3, 2) and snap.lidar.shape == (3, 16)
    np.testing.assert_array_equal(Renderer().draw(snap), env.render())


def test_render_without_mode_warns_and_returns_none():
    env = mrenv.parallel_env("circle_swap", num_robots=2)
    env.reset(seed=0)
    assert env.render() is None


def test_human_mode_headless():
    env = mrenv.parallel_env("circle_swap", num_robots=2, max_cycles=3, render_mode="human")
    env.reset(seed=0)
    assert env.step({a: np.zeros(2) for a in env.agents})[0]
    assert env.render() is None
    env.close()
