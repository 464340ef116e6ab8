"""Robot models against known answers: holonomic acceleration control, diff-drive rate limits."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mrenv

H = 0.01  # substep: dt 0.04 / 4 substeps



def cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """z of the 2-D cross product (np.cross on 2-vectors is deprecated in NumPy 2)."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]

def open_space(robot, max_cycles=200, **extra):
    """One robot at (2, 0) facing -x in circle_swap with 10 m of margin: nothing in reach."""
    env = mrenv.parallel_env("circle_swap", num_robots=1, margin=10.0, robot=robot,
                             max_cycles=max_cycles, **extra)
    env.reset(seed=0)
    np.testing.assert_allclose(env.pos[0], [2.0, 0.0], atol=1e-12)
    return env


def test_holonomic_constant_action_closed_form():
    env = open_space("asctec_firefly")
    spec = env.specs[0]
    a, vmax = spec.max_accel, spec.max_speed  # 3 m/s^2, 2 m/s
    p0 = env.pos[0].copy()
    limit_step = math.ceil(vmax / (a * 0.04))  # 17: the first step that would overshoot
    for k in range(1, 31):
        env.step({"robot_0": np.array([1.0, 0.0], dtype=np.float32)})
        v, p = env.vel[0], env.pos[0] - p0
        assert v[1] == 0.0 and p[1] == 0.0
        if k < limit_step:
            assert v[0] == pytest.approx(a * 0.04 * k, rel=1e-12)
            # Chipmunk moves positions before it updates velocities in each substep
            # (p <- p + v h, then v <- v + a h), so after K substeps from rest
            # p = a h^2 K (K - 1) / 2: the last substep's velocity change is not yet travelled.
            K = 4 * k
            assert p[0] == pytest.approx(a * H * H * K * (K - 1) / 2, rel=1e-10)
            np.testing.assert_allclose(env.acc[0], [a, 0.0], rtol=1e-10, atol=1e-12)
        else:
            assert v[0] == pytest.approx(vmax, rel=1e-12)  # clipped exactly at max_speed
        if k == limit_step:  # just the acceleration that lands on max_speed
            v_prev = a * 0.04 * (k - 1)
            assert env.acc[0][0] == pytest.approx((vmax - v_prev) / 0.04, rel=1e-9)
        assert np.hypot(*v) <= vmax + 1e-12
    assert math.cos(env.heading[0]) == pytest.approx(-1.0)  # a multirotor does not yaw
    before = env.pos[0].copy()
    env.step({"robot_0": np.array([1.0, 0.0])})
    assert env.pos[0][0] - before[0] == pytest.approx(vmax * 0.04, rel=1e-12)
    np.testing.assert_allclose(env.acc[0], 0.0, atol=1e-9)


def test_holonomic_trajectory_matches_reference_integrator():
    """Any action sequence: positions follow Chipmunk's integrator driven by the reported
    accelerations (constant over each control step), and acc = dv/dt."""
    env = open_space("asctec_firefly")
    rng = np.random.default_rng(0)
    p, v = env.pos[0].copy(), np.zeros(2)
    vmax = env.specs[0].max_speed
    for _ in range(60):
        env.step({"robot_0": rng.uniform(-1.5, 1.5, 2)})
        np.testing.assert_allclose(env.acc[0], (env.vel[0] - v) / 0.04, rtol=1e-9, atol=1e-9)
        assert np.hypot(*env.acc[0]) <= env.specs[0].max_accel + 1e-9
        for _ in range(4):
            p = p + v * H
            v = v + env.acc[0] * H
        np.testing.assert_allclose(env.pos[0], p, rtol=0, atol=1e-9)
        np.testing.assert_allclose(env.vel[0], v, rtol=0, atol=1e-9)
        assert np.hypot(*env.vel[0]) <= vmax + 1e-9


def test_holonomic_acceleration_norm_is_clipped():
    env = open_space("asctec_firefly")
    env.step({"robot_0": np.array([1.0, 1.0])})
    a = env.specs[0].max_accel
    np.testing.assert_allclose(env.vel[0], a * 0.04 / math.sqrt(2) * np.ones(2), rtol=1e-12)
    np.testing.assert_allclose(np.hypot(*env.acc[0]), a, rtol=1e-12)


DIFF = mrenv.RobotSpec(name="dd", model="diff_drive", shape="circle", radius=0.2, mass=1.0,
                       max_speed=1.0, max_accel=2.0, max_omega=2.0, max_alpha=4.0)


@pytest.mark.parametrize("robot, action", [(DIFF, (1.0, 1.0)), (DIFF, (0.5, -0.75)),
                                           ("turtlebot3_burger", (1.0, 0.5))])
def test_diff_drive_ramps_then_drives_a_circle(robot, action):
    env = open_space(robot)
    spec = env.specs[0]
    v_cmd, w_cmd = action[0] * spec.max_speed, action[1] * spec.max_omega
    dt = 0.04
    pos, vel = [], [np.zeros(2)]
    for k in range(1, 200):
        env.step({"robot_0": np.array(action)})
        t = k * dt
        speed = np.hypot(*env.vel[0])
        # rate limits: forward speed and yaw rate move at max_accel, max_alpha until the command
        assert speed == pytest.approx(min(spec.max_accel * t, abs(v_cmd)), abs=2e-3)
        assert abs(env.omega[0]) == pytest.approx(min(spec.max_alpha * t, abs(w_cmd)), abs=1e-9)
        assert speed <= spec.max_speed + 1e-12
        assert abs(env.omega[0]) <= spec.max_omega + 1e-12
        # the body moves along its heading (no sideways slip): within one substep's turn
        if speed > 1e-6:
            h = np.array([math.cos(env.heading[0]), math.sin(env.heading[0])])
            assert abs(cross2(h, env.vel[0] / speed)) <= abs(w_cmd) * H + 1e-9
            assert np.dot(h, env.vel[0]) * np.sign(v_cmd) > 0
        # reported acceleration is the finite difference of velocity
        np.testing.assert_allclose(env.acc[0], (env.vel[0] - vel[-1]) / dt, atol=1e-9)
        vel.append(env.vel[0].copy())
        pos.append(env.pos[0].copy())
    ramp = max(abs(v_cmd) / spec.max_accel, abs(w_cmd) / spec.max_alpha)
    assert speed == pytest.approx(abs(v_cmd), rel=1e-9)
    steady = np.array(pos[int(ramp / dt) + 2:])
    # at least one full turn, and every steady point on one circle of radius v / omega
    assert (len(steady) - 1) * dt * abs(w_cmd) > 2 * math.pi
    A = np.column_stack((2 * steady, np.ones(len(steady))))
    cx, cy, c = np.linalg.lstsq(A, (steady**2).sum(axis=1), rcond=None)[0]
    radius = math.sqrt(c + cx**2 + cy**2)
    assert radius == pytest.approx(abs(v_cmd / w_cmd), rel=1e-4)
    np.testing.assert_allclose(np.hypot(steady[:, 0] - cx, steady[:, 1] - cy), radius, atol=1e-6)
    # the turn is to the left for omega > 0 (counter-clockwise) and to the right otherwise
    rel = steady - [cx, cy]
    turn = cross2(rel[:-1], rel[1:])
    assert (np.sign(turn) == np.sign(w_cmd * np.sign(v_cmd))).all()


def test_diff_drive_speed_and_yaw_limits_under_random_commands():
    env = open_space("turtlebot3_waffle")
    spec = env.specs[0]
    rng = np.random.default_rng(1)
    v_prev, w_prev = 0.0, 0.0
    for _ in range(60):
        env.step({"robot_0": rng.uniform(-3, 3, 2)})
        h = np.array([math.cos(env.heading[0]), math.sin(env.heading[0])])
        v = float(np.dot(env.vel[0], h))
        assert abs(v) <= spec.max_speed + 1e-12
        assert abs(env.omega[0]) <= spec.max_omega + 1e-12
        assert abs(v - v_prev) <= spec.max_accel * 0.04 + 1e-3
        assert abs(env.omega[0] - w_prev) <= spec.max_alpha * 0.04 + 1e-9
        v_prev, w_prev = v, env.omega[0]


def test_holonomic_heading_is_fixed_and_diff_drive_heading_integrates_omega():
    env = mrenv.parallel_env("circle_swap", num_robots=2, margin=10.0,
                             team=("asctec_firefly", DIFF), max_cycles=50)
    env.reset(seed=0)
    h0 = env.heading.copy()
    for _ in range(10):
        env.step({"robot_0": np.array([0.3, 0.7]), "robot_1": np.array([0.0, 1.0])})
    assert env.heading[0] == h0[0]
    # yaw rate ramps 0.16 rad/s per step to 2 rad/s; heading = h h0 + sum over substeps of w h
    w = np.minimum(np.arange(1, 41) * 4.0 * H, 2.0)
    assert env.heading[1] == pytest.approx(h0[1] + w.sum() * H, abs=1e-9)
