"""The public team state, `base_env` through PettingZoo wrappers, and the layout's dt."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from pettingzoo.utils.conversions import aec_to_parallel_wrapper, parallel_to_aec
from pettingzoo.utils.wrappers import (
    BaseParallelWrapper,
    ClipRewardParallelV1,
    MultiEpisodeParallelEnv,
)

import mrenv
from mrenv.observation import ObservationLayout
from mrenv.render import snapshot
from mrenv.rollout import RandomPolicy
from mrenv.team import TeamState, base_env
from tests.mrenv.policies import seekers

MIXED = ("asctec_firefly", "turtlebot3_waffle", "asctec_neo", "turtlebot3_burger")


def array_fields(team: TeamState) -> dict[str, np.ndarray]:
    return {f.name: getattr(team, f.name) for f in dataclasses.fields(team)
            if isinstance(getattr(team, f.name), np.ndarray)}


def test_team_state_matches_the_env():
    env = mrenv.parallel_env("intersection", num_robots=4, team=MIXED, max_cycles=50)
    env.reset(seed=2)
    rng = np.random.default_rng(0)
    for _ in range(10):
        _, _, _, _, infos = env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
    team = env.team_state()
    assert team.time == env.time == pytest.approx(0.4) and team.cycle == 10
    assert team.possible_agents == tuple(env.possible_agents) and team.num_robots == 4
    states = env.robot_states()
    for i, agent in enumerate(env.possible_agents):
        s, spec = states[agent], env.specs[i]
        np.testing.assert_array_equal(team.positions[i], s.position)
        np.testing.assert_array_equal(team.velocities[i], s.velocity)
        np.testing.assert_array_equal(team.accelerations[i], s.acceleration)
        assert team.headings[i] == s.heading and team.omegas[i] == s.omega
        assert team.radius[i] == spec.bounding_radius == s.radius
        assert tuple(team.extent[i]) == spec.extent == (s.length, s.width)
        assert team.is_box[i] == (spec.shape == "box")
        assert team.active[i] == s.active
        np.testing.assert_array_equal(team.route(agent), env.waypoints(agent))
        np.testing.assert_array_equal(team.route(i), env.waypoints(agent))
        assert team.waypoint_count[i] == len(env.waypoints(agent))
        assert team.waypoint_index[i] == infos[agent]["waypoint_index"]
        assert team.outcomes[i] == infos[agent]["outcome"]
    assert team.is_box.tolist() == [False, True, False, True]
    assert team.is_box.dtype == bool
    assert team.waypoints.shape == (4, int(team.waypoint_count.max()), 3)
    np.testing.assert_array_equal(team.robot_contacts, env.robot_contacts)
    np.testing.assert_array_equal(team.static_contacts, env.static_contacts)


def test_arrays_are_read_only_and_keep_their_values():
    env = mrenv.parallel_env("circle_swap", num_robots=2, max_cycles=200)
    drive = seekers(env, detour=0.8)
    obs, _ = env.reset(seed=0)
    before = env.team_state()
    kept = {k: v.copy() for k, v in array_fields(before).items()}
    while env.agents:
        obs, *_ = env.step({a: drive[a].act(obs[a]) for a in env.agents})
    after = env.team_state()
    for team in (before, after):
        for name, arr in {**array_fields(team), "arrived": team.arrived,
                          "route": team.route(0), "route_lateness": team.route_lateness(1)}.items():
            assert not arr.flags.writeable, name
            with pytest.raises(ValueError):
                arr[...] = 0
    with pytest.raises(dataclasses.FrozenInstanceError):
        before.time = 1.0  # type: ignore[misc]
    # the state taken at reset did not follow the episode
    for name, arr in array_fields(before).items():
        np.testing.assert_array_equal(arr, kept[name], err_msg=name)
    assert before.outcomes == ("running", "running") and before.arrived.tolist() == [False] * 2
    assert np.isnan(before.arrival).all() and np.isnan(before.lateness).all()
    # after: both arrived, with arrival times and lateness = arrival - stamp
    assert after.outcomes == ("arrived", "arrived") and after.arrived.all()
    assert not after.active.any() and (after.waypoint_index == after.waypoint_count).all()
    goal_t = after.arrival[np.arange(2), after.waypoint_count - 1]
    assert (goal_t > 0).all() and (goal_t <= after.time).all()
    np.testing.assert_array_equal(after.lateness, after.arrival - after.waypoints[..., 2])
    # the env's own arrays stay writeable: the read-only flag is only on what it hands out
    assert env.pos.flags.writeable and env.tasks.index.flags.writeable


def test_contacts_and_collided_outcomes():
    env = mrenv.parallel_env("circle_swap", num_robots=2, max_cycles=60,
                             collision_terminates=True)
    env.reset(seed=0)
    push = {"robot_0": np.array([-1.0, 0.0]), "robot_1": np.array([1.0, 0.0])}
    while env.agents:
        env.step({a: push[a] for a in env.agents})
    team = env.team_state()
    assert team.outcomes == ("collided", "collided") and not team.arrived.any()
    assert team.robot_contacts.tolist() == [1, 1] and team.static_contacts.tolist() == [0, 0]
    assert not team.active.any() and team.cycle < 60


def test_team_state_before_reset_raises():
    env = mrenv.parallel_env("circle_swap", num_robots=2)
    with pytest.raises(mrenv.MrenvError, match="reset"):
        env.team_state()


class PassThrough(BaseParallelWrapper):
    """A user's own wrapper: counts the steps it forwards."""

    def __init__(self, env):
        super().__init__(env)
        self.forwarded = 0

    def step(self, actions):
        self.forwarded += 1
        return super().step(actions)


WRAPPERS = {
    "base_parallel_wrapper": PassThrough,
    "clip_reward_over_multi_episode": lambda e: ClipRewardParallelV1(
        MultiEpisodeParallelEnv(e, num_episodes=1), min_reward=-1.0, max_reward=1.0),
    "aec_round_trip": lambda e: aec_to_parallel_wrapper(parallel_to_aec(e)),
}


def comparable(result: mrenv.EpisodeResult) -> tuple[str, list[dict]]:
    """Metrics (as repr: exact floats, nan equal to nan) and frames, without the timings."""
    d = result.to_dict()
    for key in ("decision_time_s", "wall_time_s"):
        d.pop(key)
    d["summary"].pop("decision_time_ms")
    frames = [{k: (v.tobytes() if isinstance(v, np.ndarray) else
                   tuple(x.tobytes() for x in v) if k == "waypoints" else v)
               for k, v in vars(f).items() if k not in ("walls", "circles", "polygons")}
              for f in result.frames]
    return repr(d), frames


@pytest.mark.parametrize("wrap", list(WRAPPERS), ids=list(WRAPPERS))
@pytest.mark.parametrize("scenario, policies", [
    ("circle_swap", "seekers"),  # both arrive: terminated agents leave mid-episode
    ("obstacle_field", "random"),  # contacts and timeouts
])
def test_rollout_through_a_wrapper_matches_the_bare_env(wrap, scenario, policies):
    def make():
        return mrenv.parallel_env(scenario, num_robots=3, max_cycles=120, lidar={"num_rays": 16},
                                  render_mode="rgb_array")

    def pols(env):
        return seekers(env, detour=0.6) if policies == "seekers" else (lambda a: RandomPolicy())

    bare = make()
    wrapped = WRAPPERS[wrap](make())
    assert base_env(wrapped) is not wrapped and isinstance(base_env(wrapped), mrenv.MultiRobotEnv)
    r_bare = mrenv.rollout(bare, pols(bare), seed=5, record=True)
    r_wrapped = mrenv.rollout(wrapped, pols(base_env(wrapped)), seed=5, record=True)
    assert r_bare.steps > 10 and len(r_bare.frames) == r_bare.steps + 1
    assert comparable(r_wrapped) == comparable(r_bare)
    if policies == "seekers":
        assert r_bare.success_rate == 1.0
    if isinstance(wrapped, PassThrough):
        assert wrapped.forwarded == r_wrapped.steps  # the episode really went through it
    # snapshots and frames of the wrapped env are those of its base env
    assert comparable(dataclasses.replace(r_bare, frames=[snapshot(bare)]))[1] == \
        comparable(dataclasses.replace(r_bare, frames=[snapshot(wrapped)]))[1]
    np.testing.assert_array_equal(wrapped.render(), bare.render())
    bare.close()
    wrapped.close()


def test_base_env():
    env = mrenv.parallel_env("circle_swap", num_robots=2)
    assert base_env(env) is env
    assert base_env(PassThrough(PassThrough(env))) is env
    assert base_env(mrenv.env("circle_swap", num_robots=2)).n == 2  # the AEC form too
    with pytest.raises(TypeError, match="MultiRobotEnv"):
        base_env(object())


def test_layout_carries_the_control_period():
    assert mrenv.parallel_env("circle_swap", num_robots=2).layout.dt == 0.04
    env = mrenv.parallel_env("circle_swap", num_robots=2, dt=0.05, substeps=5)
    assert env.layout.dt == env.config.dt == 0.05
    standalone = ObservationLayout(num_waypoints=3, num_rays=8, max_peers=2,
                                   ray_angles=(0.0,) * 8, lidar_range=6.0)
    assert standalone.dt == 0.04
    # dt is not part of the vector: same fields and size for any period
    assert dataclasses.replace(standalone, dt=0.1).slices == standalone.slices
    assert dataclasses.replace(standalone, dt=0.1).size == standalone.size
    for bad in (0.0, -0.04, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="dt"):
            ObservationLayout(num_waypoints=3, num_rays=8, max_peers=2, ray_angles=(0.0,) * 8,
                              lidar_range=6.0, dt=bad)


def test_scene_primitives_hold_the_robots():
    env = mrenv.parallel_env("circle_swap", num_robots=2, team=("asctec_firefly",
                                                                 "turtlebot3_waffle"))
    env.reset(seed=0)
    segs, seg_owner, circles, circ_owner = env.scene_primitives()
    assert segs.shape[1] == 4 and circles.shape[1] == 3
    assert len(segs) == len(seg_owner) and len(circles) == len(circ_owner)
    assert (seg_owner == 1).sum() == 4  # the box robot's four sides
    assert circ_owner.tolist().count(0) == 1  # the circle robot
    np.testing.assert_array_equal(circles[circ_owner == 0, :2], env.pos[:1])
