"""planner.tracking: the holonomic PD + feed-forward law, the offset-point diff-drive law, brake."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.tracking import brake_action, diff_drive_action, holonomic_action


def test_holonomic_zero_error_is_pure_feed_forward() -> None:
    p = np.array([1.0, -2.0])
    v = np.array([0.5, 0.25])
    a_ref = np.array([0.9, -1.2])
    out = holonomic_action(p, v, p.copy(), v.copy(), a_ref, max_accel=3.0, kp=6.0, kd=4.0)
    assert out.dtype == np.float32 and out.shape == (2,)
    np.testing.assert_allclose(out, a_ref / 3.0, rtol=1e-6)


def test_holonomic_pd_terms() -> None:
    z = np.zeros(2)
    out = holonomic_action(z, z, np.array([0.1, 0.0]), np.array([0.0, 0.05]), z,
                           max_accel=2.0, kp=6.0, kd=4.0)
    np.testing.assert_allclose(out, [6.0 * 0.1 / 2.0, 4.0 * 0.05 / 2.0], rtol=1e-6)


@pytest.mark.parametrize("seed", range(20))
def test_holonomic_norm_at_most_one(seed: int) -> None:
    rng = np.random.default_rng(seed)
    p, v, p_ref, v_ref, a_ref = (rng.normal(scale=5.0, size=2) for _ in range(5))
    out = holonomic_action(p, v, p_ref, v_ref, a_ref, max_accel=3.0, kp=6.0, kd=4.0)
    assert np.hypot(*out) <= 1.0 + 1e-6
    raw = a_ref + 6.0 * (p_ref - p) + 4.0 * (v_ref - v)
    # saturated along the commanded direction
    np.testing.assert_allclose(out / np.hypot(*out), raw / np.hypot(*raw), atol=1e-6)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # division by zero on purpose
def test_holonomic_finite_for_zero_max_accel() -> None:
    z = np.zeros(2)
    out = holonomic_action(z, z, np.ones(2), z, z, max_accel=0.0, kp=6.0, kd=4.0)
    assert np.isfinite(out).all() and np.hypot(*out) <= 1.0


@pytest.mark.parametrize("heading", [0.0, 0.7, -2.5, math.pi])
def test_diff_drive_on_reference_moving_along_heading(heading: float) -> None:
    p = np.array([0.3, -1.0])
    speed = 0.15
    v_ref = speed * np.array([math.cos(heading), math.sin(heading)])
    out = diff_drive_action(p, heading, p.copy(), v_ref, max_speed=0.22, max_omega=2.84,
                            lookahead=0.1, kp=2.0)
    np.testing.assert_allclose(out, [speed / 0.22, 0.0], atol=1e-6)


@pytest.mark.parametrize("heading", [0.0, 1.0, -2.0])
def test_diff_drive_reference_to_the_left_turns_left(heading: float) -> None:
    p = np.zeros(2)
    left = np.array([-math.sin(heading), math.cos(heading)])
    out = diff_drive_action(p, heading, 0.2 * left, np.zeros(2), max_speed=0.22,
                            max_omega=2.84, lookahead=0.1, kp=2.0)
    assert out[1] > 0.0
    assert abs(out[0]) < 1e-6  # purely sideways: no forward command
    right = diff_drive_action(p, heading, -0.2 * left, np.zeros(2), max_speed=0.22,
                              max_omega=2.84, lookahead=0.1, kp=2.0)
    assert right[1] < 0.0


def test_diff_drive_reference_behind_reverses() -> None:
    out = diff_drive_action(np.zeros(2), 0.0, np.array([-0.1, 0.0]), np.zeros(2),
                            max_speed=0.22, max_omega=2.84, lookahead=0.1, kp=2.0)
    assert out[0] < 0.0 and out[1] == 0.0


@pytest.mark.parametrize("seed", range(20))
def test_diff_drive_outputs_within_unit_box(seed: int) -> None:
    rng = np.random.default_rng(seed)
    out = diff_drive_action(rng.normal(size=2), float(rng.uniform(-4, 4)),
                            rng.normal(scale=10.0, size=2), rng.normal(scale=10.0, size=2),
                            max_speed=0.22, max_omega=2.84, lookahead=0.1, kp=2.0)
    assert out.dtype == np.float32
    assert np.all(np.abs(out) <= 1.0)


def test_brake_decelerates_along_velocity() -> None:
    v = np.array([1.0, -2.0])
    out = brake_action(v, max_accel=3.0, dt=0.04, is_diff_drive=False)
    assert float(out @ v) < 0.0
    np.testing.assert_allclose(out, -v / np.hypot(*v), rtol=1e-6)  # saturated: norm 1
    slow = np.array([0.01, 0.0])
    np.testing.assert_allclose(brake_action(slow, 3.0, 0.04, False), [-0.25 / 3.0, 0.0],
                               rtol=1e-6)  # stops within one step, unsaturated
    np.testing.assert_array_equal(brake_action(np.zeros(2), 3.0, 0.04, False), [0.0, 0.0])
    np.testing.assert_array_equal(brake_action(v, 3.0, 0.04, True), [0.0, 0.0])
    assert np.isfinite(brake_action(v, 0.0, 0.04, False)).all()
