"""rollout() and its metrics on episodes with known outcomes."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

import mrenv
from mrenv.rollout import (
    ON_TIME_TOLERANCE,
    EpisodeResult,
    LegacyRecordingError,
    Policy,
    RandomPolicy,
    RobotMetrics,
    convert_legacy_recording,
    punctuality,
)
from tests.mrenv.policies import GoalSeeker, drive, seekers

SUMMARY_KEYS = {"success_rate", "robot_collisions", "static_collisions", "timeout_rate",
                "on_time_rate", "mean_abs_lateness", "mean_lateness", "p95_lateness",
                "path_ratio", "rms_jerk", "min_separation", "decision_time_ms", "steps"}
PUNCTUALITY_KEYS = {"on_time_rate", "mean_abs_lateness", "mean_lateness", "p95_lateness"}


def test_goal_seekers_succeed_with_sane_metrics():
    env = mrenv.parallel_env("circle_swap", num_robots=2, max_cycles=200)
    result = mrenv.rollout(env, seekers(env, detour=0.8), seed=3)
    assert result.success_rate == 1.0 and result.scenario == "circle_swap"
    assert result.num_robots == 2 and result.seed == 3
    assert 50 < result.steps < 200 and result.duration == pytest.approx(result.steps * 0.04)
    for r in result.robots:
        assert r.success and r.arrived and r.outcome == "arrived" and not r.timeout
        assert r.robot_collisions == 0 and r.static_collisions == 0
        assert r.straight_line == pytest.approx(4.0)
        # the detour is longer than the straight line, but not absurdly so
        assert r.straight_line <= r.path_length < 1.5 * r.straight_line
        assert math.isfinite(r.time_to_goal) and 0 < r.time_to_goal <= result.duration
        assert len(r.lateness) == 1 and math.isfinite(r.lateness[0])
        assert r.lateness[0] == pytest.approx(r.time_to_goal - 4.0)
        assert r.mean_lateness == r.lateness[0] and r.mean_abs_lateness == abs(r.lateness[0])
        assert r.on_time_rate == float(r.lateness[0] <= ON_TIME_TOLERANCE)
        # they passed each other with room to spare (detour 0.8 m each side)
        assert 0.1 < r.min_separation < 2.0
        assert r.rms_jerk > 0
    s = result.summary()
    assert set(s) == SUMMARY_KEYS
    assert s["success_rate"] == 1.0 and s["timeout_rate"] == 0.0
    assert s["robot_collisions"] == 0.0 and s["steps"] == result.steps
    assert 1.0 <= s["path_ratio"] < 1.5
    assert s["mean_lateness"] == pytest.approx(np.mean([r.lateness[0] for r in result.robots]))
    assert s["mean_abs_lateness"] == pytest.approx(
        np.mean([abs(r.lateness[0]) for r in result.robots]))
    assert s["on_time_rate"] == np.mean([r.on_time_rate for r in result.robots])
    assert s["decision_time_ms"] > 0
    d = result.to_dict()
    assert d["summary"] == s and "frames" not in d and len(d["robots"]) == 2
    assert d["on_time_tolerance"] == ON_TIME_TOLERANCE
    assert {"on_time_rate", "mean_abs_lateness", "mean_lateness"} <= set(d["robots"][0])


def test_metrics_agree_with_a_hand_driven_episode():
    env = mrenv.parallel_env("circle_swap", num_robots=2, max_cycles=200)
    result = mrenv.rollout(env, seekers(env, detour=0.8), seed=3)
    twin = mrenv.parallel_env("circle_swap", num_robots=2, max_cycles=200)
    trace = drive(twin, seekers(twin, detour=0.8), seed=3)
    assert len(trace) == result.steps
    for i, a in enumerate(twin.possible_agents):
        k = next(k for k, s in enumerate(trace) if s[2].get(a))
        assert result.robots[i].time_to_goal == pytest.approx(0.04 * (k + 1))


def test_random_policy_times_out():
    env = mrenv.parallel_env("intersection", num_robots=3, max_cycles=20)
    result = mrenv.rollout(env, RandomPolicy(), seed=0)
    assert result.steps == 20
    assert all(r.timeout and not r.success and r.outcome == "timeout" for r in result.robots)
    assert all(math.isnan(r.time_to_goal) for r in result.robots)
    s = result.summary()
    assert set(s) == SUMMARY_KEYS
    assert s["timeout_rate"] == 1.0 and s["success_rate"] == 0.0
    assert math.isnan(s["mean_lateness"]) and math.isnan(s["path_ratio"])
    # no waypoint reached: none on time (a rate of 0, not nan), no lateness to average
    assert s["on_time_rate"] == 0.0 and math.isnan(s["mean_abs_lateness"])
    assert all(r.on_time_rate == 0.0 and math.isnan(r.mean_abs_lateness) for r in result.robots)
    # max_steps stops before max_cycles: robots still running count as timeouts
    short = mrenv.rollout(env, RandomPolicy(), seed=0, max_steps=5)
    assert short.steps == 5 and all(r.timeout and r.outcome == "running" for r in short.robots)


def test_random_policy_is_seeded():
    env = mrenv.parallel_env("obstacle_field", num_robots=2, max_cycles=15)
    a = mrenv.rollout(env, lambda agent: RandomPolicy(), seed=4)
    b = mrenv.rollout(env, lambda agent: RandomPolicy(), seed=4)
    c = mrenv.rollout(env, lambda agent: RandomPolicy(), seed=5)
    assert [r.path_length for r in a.robots] == [r.path_length for r in b.robots]
    assert [r.path_length for r in a.robots] != [r.path_length for r in c.robots]


def test_collisions_are_counted_once_per_contact():
    class Ram:
        def __init__(self, direction):
            self.direction = np.asarray(direction, dtype=np.float32)

        def reset(self, seed=None):
            pass

        def act(self, observation):
            return self.direction

    env = mrenv.parallel_env("circle_swap", num_robots=2, max_cycles=50)
    result = mrenv.rollout(env, {"robot_0": Ram([-1, 0]), "robot_1": Ram([1, 0])}, seed=0)
    assert result.robot_collisions == 1  # one contact between two robots
    assert all(r.robot_collisions == 1 and not r.success for r in result.robots)
    assert result.min_separation < 0.01


def test_policy_protocol_and_missing_policies():
    env = mrenv.parallel_env("circle_swap", num_robots=2, max_cycles=5)
    assert isinstance(RandomPolicy(), Policy)
    assert isinstance(GoalSeeker(env.layout), Policy)
    with pytest.raises(ValueError, match="robot_1"):
        mrenv.rollout(env, {"robot_0": RandomPolicy()}, seed=0)


def test_overlay_of_a_policy_is_handed_to_the_env():
    from mrenv.render import Overlay

    class Drawn(GoalSeeker):
        def overlay(self):
            return Overlay(trajectory=np.array([[0.0, 0.0], [1.0, 1.0]]))

    env = mrenv.parallel_env("circle_swap", num_robots=2, max_cycles=3, render_mode="rgb_array")
    mrenv.rollout(env, {a: Drawn(env.layout) for a in env.possible_agents}, seed=0)
    assert set(env.overlays) == {"robot_0", "robot_1"}
    assert isinstance(env.overlays["robot_0"], Overlay)
    # without a renderer the overlays are not computed at all (they cost time every step)
    env = mrenv.parallel_env("circle_swap", num_robots=2, max_cycles=3)
    mrenv.rollout(env, {a: Drawn(env.layout) for a in env.possible_agents}, seed=0)
    assert env.overlays == {}


# --- punctuality: on-time rate and lateness statistics with known answers ---------------------


def test_punctuality_known_answer():
    arrival = np.array([1.0, 2.6, np.nan])
    stamp = np.array([1.2, 2.0, 3.0])
    p = punctuality(arrival - stamp)
    assert set(p) == PUNCTUALITY_KEYS
    assert p["on_time_rate"] == pytest.approx(1 / 3)  # early: on time; 0.6 s late: not; nan: not
    assert p["mean_abs_lateness"] == pytest.approx((0.2 + 0.6) / 2)  # early counts as |early|
    assert p["mean_lateness"] == pytest.approx((-0.2 + 0.6) / 2)
    assert p["p95_lateness"] == pytest.approx(-0.2 + 0.95 * 0.8)  # linear interpolation
    # the tolerance is a parameter: at 0.7 s the 0.6 s late waypoint is on time
    assert punctuality(arrival - stamp, on_time_tolerance=0.7)["on_time_rate"] == (
        pytest.approx(2 / 3))
    assert ON_TIME_TOLERANCE == 0.5


def test_punctuality_boundary_and_empty():
    # exactly stamp + tolerance is on time, also through float noise; 10 ms more is not
    assert punctuality([0.5])["on_time_rate"] == 1.0
    assert punctuality([2.52 - 2.02])["on_time_rate"] == 1.0  # 0.5000000000000002
    assert punctuality([0.51])["on_time_rate"] == 0.0
    never = punctuality([np.nan, np.nan])
    assert never["on_time_rate"] == 0.0
    assert all(math.isnan(never[k]) for k in PUNCTUALITY_KEYS - {"on_time_rate"})
    assert all(math.isnan(v) for v in punctuality([]).values())


def _robot(agent: str, lateness: list[float]) -> RobotMetrics:
    """A RobotMetrics with the given lateness (the other fields don't matter here)."""
    arrived = bool(np.isfinite(lateness[-1]))
    return RobotMetrics(agent=agent, success=arrived, arrived=arrived, outcome="arrived",
                        robot_collisions=0, static_collisions=0, min_separation=1.0,
                        time_to_goal=1.0, lateness=lateness, path_length=1.0,
                        straight_line=1.0, rms_jerk=0.0, timeout=not arrived,
                        **{k: punctuality(lateness)[k] for k in RobotMetrics.PUNCTUALITY_FIELDS})


def _episode(*robots: RobotMetrics) -> EpisodeResult:
    return EpisodeResult(scenario="test", seed=0, num_robots=len(robots), steps=10,
                         duration=0.4, robots=list(robots), decision_time_s=1e-3,
                         wall_time_s=0.1)


def test_summary_pools_every_waypoint_of_every_robot():
    # robot a: arrivals [1.0, 2.6, never] for stamps [1.2, 2.0, 3.0]; robot b: one goal 0.5 s late
    a, b = _robot("robot_0", [-0.2, 0.6, math.nan]), _robot("robot_1", [0.5])
    assert a.on_time_rate == pytest.approx(1 / 3) and b.on_time_rate == 1.0
    assert a.mean_abs_lateness == pytest.approx(0.4) and a.mean_lateness == pytest.approx(0.2)
    s = _episode(a, b).summary()
    assert set(s) == SUMMARY_KEYS
    # 2 of the 4 waypoints on time (not the mean of the robots' rates, 2/3)
    assert s["on_time_rate"] == pytest.approx(2 / 4)
    assert s["mean_abs_lateness"] == pytest.approx((0.2 + 0.6 + 0.5) / 3)
    assert s["mean_lateness"] == pytest.approx((-0.2 + 0.6 + 0.5) / 3)
    assert s["p95_lateness"] == pytest.approx(np.percentile([-0.2, 0.6, 0.5], 95))
    assert _episode(a, b).summary(on_time_tolerance=0.7)["on_time_rate"] == pytest.approx(3 / 4)
    assert a.punctuality_at(0.7)["on_time_rate"] == pytest.approx(2 / 3)
    assert a.punctuality_at()["p95_lateness"] == pytest.approx(0.56)


class Cruise:
    """Holonomic: accelerate at the limit to `speed`, then hold it, straight at the next waypoint
    (never slowing down, so the arrival times follow from the geometry)."""

    def __init__(self, layout, speed: float) -> None:
        self.layout, self.speed = layout, speed

    def reset(self, seed=None) -> None:
        pass

    def act(self, observation):
        f = self.layout.unpack(np.asarray(observation, dtype=np.float64))
        pos, vel = f["position"], f["velocity"]
        _, _, amax, _ = f["limits"]
        wps = f["waypoints"]
        target = wps[np.argmax(wps[:, 3] > 0.5), :2]
        err = target - pos
        v_des = err / max(np.hypot(*err), 1e-9) * self.speed
        a = (v_des - vel) / (0.04 * amax)  # reach v_des in one step when the limit allows
        norm = np.hypot(*a)
        return (a / norm if norm > 1.0 else a).astype(np.float32)


def test_cruising_robot_arrives_when_the_geometry_says():
    speed = 0.9
    env = mrenv.parallel_env("intersection", num_robots=1, robot="asctec_firefly",
                             max_cycles=1000)
    env.reset(seed=0)
    base, team = env.unwrapped, env.unwrapped.team_state()
    route, start = team.route(0), team.positions[0]
    dist = np.hypot(*(route[:, :2] - start).T)
    # precondition: the route is one straight line out from the start (so no turn slows it)
    unit = (route[-1, :2] - start) / dist[-1]
    assert np.allclose(start + dist[:, None] * unit, route[:, :2], atol=1e-9)
    assert len(route) >= 2 and np.all(np.diff(dist) > 0)
    # known answer: ramp up at the limit, then cruise; a waypoint counts once within tolerance,
    # at the end of the step when that happens
    cfg, amax = base.config, mrenv.ROBOT_PRESETS["asctec_firefly"].max_accel
    tol = np.full(len(route), cfg.waypoint_tolerance)
    tol[-1] = cfg.goal_tolerance
    arrival = np.ceil(((dist - tol) / speed + speed / (2 * amax)) / cfg.dt) * cfg.dt
    lateness = arrival - route[:, 2]
    # precondition: no waypoint within two steps of the on-time boundary
    assert np.all(np.abs(lateness - ON_TIME_TOLERANCE) > 2 * cfg.dt)
    expected = punctuality(lateness)

    result = mrenv.rollout(env, {"robot_0": Cruise(env.layout, speed)}, seed=0)
    (r,) = result.robots
    assert r.arrived
    np.testing.assert_allclose(r.lateness, lateness, atol=cfg.dt + 1e-9)
    s = result.summary()
    assert s["on_time_rate"] == pytest.approx(expected["on_time_rate"])
    assert 0 < s["on_time_rate"] < 1  # early, a little late and too late all occur at 0.9 m/s
    for k in ("mean_abs_lateness", "mean_lateness", "p95_lateness"):
        assert s[k] == pytest.approx(expected[k], abs=cfg.dt + 1e-9), k
    for k in RobotMetrics.PUNCTUALITY_FIELDS:  # one robot: its numbers are the episode's
        assert getattr(r, k) == s[k], k
    # the tolerance travels from rollout to the robots and to the summary's default
    lax = mrenv.rollout(env, {"robot_0": Cruise(env.layout, speed)}, seed=0,
                        on_time_tolerance=60.0)
    assert lax.on_time_tolerance == 60.0 and lax.robots[0].on_time_rate == 1.0
    assert lax.summary()["on_time_rate"] == 1.0
    assert lax.summary(on_time_tolerance=ON_TIME_TOLERANCE)["on_time_rate"] == s["on_time_rate"]
    with pytest.raises(ValueError, match="on_time_tolerance"):
        mrenv.rollout(env, {"robot_0": Cruise(env.layout, speed)}, on_time_tolerance=math.nan)


def test_saved_result_round_trips_with_punctuality(tmp_path):
    env = mrenv.parallel_env("circle_swap", num_robots=2, max_cycles=200)
    result = mrenv.rollout(env, seekers(env, detour=0.8), seed=3, on_time_tolerance=0.25)
    loaded = EpisodeResult.load(result.save(tmp_path / "ep.npz"))
    assert loaded.on_time_tolerance == 0.25
    assert loaded.summary() == pytest.approx(result.summary(), nan_ok=True)
    assert loaded.robots == result.robots
    # a recording pickled before the punctuality fields existed: refused by load (pickles are
    # never read), converted when trusted, with the fields filled from lateness
    old = pickle.loads(pickle.dumps(result))
    del old.__dict__["on_time_tolerance"]
    for r in old.robots:
        for k in RobotMetrics.PUNCTUALITY_FIELDS:
            del r.__dict__[k]
    (tmp_path / "old.pkl").write_bytes(pickle.dumps(old))
    with pytest.raises(LegacyRecordingError, match="convert_legacy_recording"):
        EpisodeResult.load(tmp_path / "old.pkl")
    again = EpisodeResult.load(convert_legacy_recording(tmp_path / "old.pkl", trusted=True))
    assert again.on_time_tolerance == ON_TIME_TOLERANCE
    for r, ref in zip(again.robots, result.robots):
        for k, v in punctuality(ref.lateness, ON_TIME_TOLERANCE).items():
            if k in RobotMetrics.PUNCTUALITY_FIELDS:
                assert getattr(r, k) == v, k
    assert again.summary() == pytest.approx(result.summary(ON_TIME_TOLERANCE), nan_ok=True)
