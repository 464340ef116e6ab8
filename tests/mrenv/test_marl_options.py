"""Options for MARL libraries: flat infos, ignored actions of finished robots, finite observation
bounds, and the team state (`state()`, `state_space`) on the parallel and the AEC env."""

from __future__ import annotations

import pickle
import warnings

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, state_test

import mrenv
from mrenv import ActionError, ConfigError, EnvConfig, MrenvError
from mrenv.env import FLAT_INFO_KEYS, OUTCOME_CODES
from mrenv.observation import STATE_ROBOT_COLS, STATE_ROBOT_FIELDS
from tests.mrenv.policies import GoalSeeker

SCENARIOS = mrenv.scenario_names()
SMALL = {"num_robots": 3, "max_cycles": 30, "lidar": {"num_rays": 16}}
# fields whose bounds are margins around what physics allows: never reached (nothing clipped)
STRICT = ("position", "velocity", "acceleration", "omega")


def episode(env, seed, mode, rng, on_step=None):
    """Run one episode: `mode` 'random' (full-scale random actions) or 'seek' (goal seekers with
    noise, so that robots arrive and leave); `on_step(obs, infos)` sees every reset / step."""
    obs, infos = env.reset(seed=seed)
    policies = {a: GoalSeeker(env.layout) for a in env.possible_agents}
    if on_step:
        on_step(obs, infos)
    while env.agents:
        if mode == "seek":
            actions = {a: policies[a].act(obs[a]) + rng.normal(0.0, 0.2, 2) for a in env.agents}
        else:
            actions = {a: rng.choice([-1.0, 1.0], 2) * rng.uniform(0.5, 3.0) for a in env.agents}
        obs, _, _, _, infos = env.step(actions)
        if on_step:
            on_step(obs, infos)
    return env


# --- defaults and validation -------------------------------------------------------------------
def test_defaults_unchanged():
    cfg = EnvConfig()
    assert cfg.info_format == "nested" and cfg.inactive_actions == "raise"
    env = mrenv.parallel_env("circle_swap", **SMALL)
    _, infos = env.reset(seed=0)
    assert set(infos["robot_0"]) == {"time", "outcome", "waypoint_index", "contacts",
                                     "reward_terms"}
    assert infos["robot_0"]["outcome"] == "running"


@pytest.mark.parametrize("key, value, pattern", [
    ("info_format", "xml", r"info_format = 'xml' is invalid; allowed: 'nested' .* or 'flat'"),
    ("info_format", None, r"info_format = None is invalid; allowed: 'nested'"),
    ("inactive_actions", "skip",
     r"inactive_actions = 'skip' is invalid; allowed: 'raise' .* or 'ignore'"),
    ("inactive_actions", True, r"inactive_actions = True is invalid"),
])
def test_bad_options_name_the_value_and_what_is_allowed(key, value, pattern):
    with pytest.raises(ConfigError, match=pattern):
        mrenv.parallel_env("circle_swap", **{key: value})
    with pytest.raises(ConfigError, match=pattern):
        EnvConfig(**{key: value})
    with pytest.raises(ConfigError, match=pattern):
        mrenv.env("circle_swap", **{key: value})


# --- flat infos ----------------------------------------------------------------------------------
def check_flat(infos):
    for info in infos.values():
        assert tuple(info) == FLAT_INFO_KEYS  # the same keys, in the same order
        for key, value in info.items():
            assert type(value) in (int, float), (key, value)
        assert isinstance(info["time"], float)
        assert all(isinstance(info[k], int) for k in
                   ("outcome", "waypoint_index", "contacts_robot", "contacts_static"))
        assert all(isinstance(info[k], float) for k in FLAT_INFO_KEYS if k.startswith("reward_"))


def test_outcome_codes_are_documented_and_fixed():
    assert OUTCOME_CODES == {"running": 0, "arrived": 1, "collided": 2, "timeout": 3}
    assert mrenv.OUTCOME_CODES is OUTCOME_CODES and mrenv.FLAT_INFO_KEYS is FLAT_INFO_KEYS


@pytest.mark.parametrize("scenario, mode, extra", [
    ("intersection", "seek", {}),                                  # arrivals
    ("doorway", "random", {"collision_terminates": True}),         # collisions
    ("circle_swap", "random", {"max_cycles": 40}),                 # timeouts
])
def test_flat_infos_match_the_nested_ones(scenario, mode, extra):
    cfg = {"num_robots": 4, "max_cycles": 600, "lidar": {"num_rays": 16}, **extra}
    flat_env = mrenv.parallel_env(scenario, info_format="flat", **cfg)
    nested_env = mrenv.parallel_env(scenario, **cfg)
    flat_trace, nested_trace = [], []
    episode(flat_env, 3, mode, np.random.default_rng(0),
            lambda obs, infos: flat_trace.append((obs, infos)))
    episode(nested_env, 3, mode, np.random.default_rng(0),
            lambda obs, infos: nested_trace.append((obs, infos)))
    assert len(flat_trace) == len(nested_trace) > 1
    seen = set()
    for (fo, fi), (no, ni) in zip(flat_trace, nested_trace, strict=True):
        assert fo.keys() == no.keys() == fi.keys()
        for a in fo:  # the option changes the infos only
            assert fo[a].tobytes() == no[a].tobytes()
        check_flat(fi)
        for a, info in fi.items():
            ref = ni[a]
            assert info["time"] == ref["time"]
            assert info["outcome"] == OUTCOME_CODES[ref["outcome"]]
            assert info["waypoint_index"] == ref["waypoint_index"]
            assert info["contacts_robot"] == ref["contacts"]["robot"]
            assert info["contacts_static"] == ref["contacts"]["static"]
            for term in mrenv.rewards.TERMS:
                assert info[f"reward_{term}"] == ref["reward_terms"].get(term, 0.0)
            seen.add(info["outcome"])
    want = {"seek": OUTCOME_CODES["arrived"], "random": OUTCOME_CODES["collided"]}[mode]
    if "max_cycles" in extra:
        want = OUTCOME_CODES["timeout"]
    assert want in seen


def test_flat_infos_through_the_aec_env():
    env = mrenv.env("circle_swap", info_format="flat", **SMALL)
    env.reset(seed=0)
    check_flat({a: env.infos[a] for a in env.agents})
    for agent in env.agent_iter(3 * 5):
        env.step(env.action_space(agent).sample() if not any(env.last()[2:4]) else None)
        check_flat({a: env.infos[a] for a in env.agents})


# --- actions of finished robots ------------------------------------------------------------------
def finished_one(**cfg):
    """An env in which robot_0 has collided and left while the others run on."""
    env = mrenv.parallel_env("circle_swap", num_robots=3, max_cycles=200, radius=2.0,
                             collision_terminates=True, lidar={"num_rays": 8}, **cfg)
    env.reset(seed=0)
    for _ in range(200):  # robot_0 drives into the wall, the others wait
        env.step({a: ([1.0, 0.0] if a == "robot_0" else [0.0, 0.0]) for a in env.agents})
        if "robot_0" not in env.agents:
            return env
    raise AssertionError("robot_0 never left")


def test_default_raises_for_a_finished_robot():
    env = finished_one()
    with pytest.raises(ActionError, match="'robot_0' is no longer active"):
        env.step({a: [0.0, 0.0] for a in env.possible_agents})


def test_ignore_drops_actions_of_finished_robots():
    env, ref = finished_one(inactive_actions="ignore"), finished_one()
    rng = np.random.default_rng(0)
    for _ in range(20):
        acts = {a: rng.uniform(-1, 1, 2) for a in env.possible_agents}
        acts["robot_0"] = np.array([np.nan, np.inf])  # garbage for a finished robot: dropped
        out = env.step(acts)
        out_ref = ref.step({a: acts[a] for a in ref.agents})
        assert out[0].keys() == out_ref[0].keys()
        for a in out[0]:
            assert out[0][a].tobytes() == out_ref[0][a].tobytes()
        assert out[1:] == out_ref[1:]
    with pytest.raises(ActionError, match="unknown agent 'robot_9'"):
        env.step({"robot_9": [0.0, 0.0]})
    with pytest.raises(ActionError, match="NaN or inf"):  # active robots are still checked
        env.step({"robot_1": [np.nan, 0.0]})


# --- observation bounds ------------------------------------------------------------------------
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_observation_space_is_finite_and_holds_zero(scenario):
    env = mrenv.parallel_env(scenario, **SMALL)
    space = env.observation_space("robot_0")
    assert np.isfinite(space.low).all() and np.isfinite(space.high).all()
    assert (space.low < space.high).all()
    assert space.contains(np.zeros(space.shape, dtype=np.float32))  # padding of finished agents


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("mode", ["random", "seek"])
def test_every_observation_and_state_in_its_space(scenario, mode):
    cfg = {"num_robots": 4, "max_cycles": 500, "lidar": {"num_rays": 16}}
    if mode == "random":  # contacts at full speed, robots leaving at their first contact
        cfg |= {"collision_terminates": True, "link": {"noise_std": 0.05, "latency_s": 0.08}}
    env = mrenv.parallel_env(scenario, **cfg)
    space, lay = env.observation_space("robot_0"), env.layout
    low, high = space.low, space.high
    counts = {"obs": 0}

    def check(obs, infos):
        for o in obs.values():
            assert o.dtype == np.float32 and space.contains(o), env.cycle
            for name in STRICT:  # strictly inside: the bounds are real, not clipped to
                sl = lay.slices[name]
                assert ((low[sl] < o[sl]) & (o[sl] < high[sl])).all(), (name, o[sl])
            counts["obs"] += 1
        state = env.state()
        assert env.state_space.contains(state), env.cycle
        rows = env.state_layout.unpack(state)["robots"]
        for i, agent in enumerate(env.possible_agents):
            assert (rows[i, STATE_ROBOT_COLS["active"]] == 1.0) == (agent in env.agents)

    episode(env, 5, mode, np.random.default_rng(2), check)
    assert counts["obs"] > 40
    left = [o for o in env.outcome if o in ("arrived", "collided")]
    if mode == "random" or scenario in ("intersection", "doorway", "maze"):
        assert left, env.outcome  # robots left the episode before it ended


def test_mixed_team_with_diff_drive_robots_stays_in_bounds():
    team = ("turtlebot3_burger", "asctec_neo", "turtlebot3_waffle", "asctec_firefly")
    env = mrenv.parallel_env("doorway", team=team, num_robots=4, max_cycles=400,
                             lidar={"num_rays": 16})
    space, lay = env.observation_space("robot_0"), env.layout
    omega = lay.slices["omega"]
    turned = []

    def check(obs, infos):
        for o in obs.values():
            assert space.contains(o)
            assert abs(o[omega][0]) < space.high[omega][0]
            turned.append(abs(o[omega][0]))
        assert env.state_space.contains(env.state())

    episode(env, 1, "random", np.random.default_rng(3), check)
    assert max(turned) > 1.0  # the diff-drive robots did turn


def test_bounds_follow_the_robots_limits_and_the_episode_length():
    env = mrenv.parallel_env("intersection", max_cycles=250, dt=0.05, substeps=5)
    f = env.layout.unpack(env.observation_space("robot_0").high)
    np.testing.assert_allclose(f["time"], [12.5])
    np.testing.assert_allclose(f["lidar"], 6.0)
    np.testing.assert_allclose(f["velocity"], 4.0)  # twice the Firefly's 2 m/s
    e = 0.5 * 4.0 + 5.0  # the arms' ends
    assert (f["position"] >= e + 0.5).all()  # the scenario's bounds (and a margin)
    assert (f["waypoints"][:, 2] >= 12.5).all()  # time left


def test_api_test_no_longer_warns_about_unbounded_spaces():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        api_test(mrenv.env("intersection", **SMALL), num_cycles=20)
        parallel_api_test(mrenv.parallel_env("maze", **SMALL), num_cycles=20)
    messages = [str(w.message) for w in caught]
    assert not [m for m in messages if "infinity" in m or "equal" in m], messages


# --- state -------------------------------------------------------------------------------------
def test_state_layout_and_masking():
    env = finished_one()
    n = env.n
    assert env.state_space.shape == (1 + n * len(STATE_ROBOT_FIELDS),)
    assert env.state_space.dtype == np.float32
    assert np.isfinite(env.state_space.low).all() and np.isfinite(env.state_space.high).all()
    assert (env.state_space.low < env.state_space.high).all()
    state = env.state()
    assert state.dtype == np.float32 and env.state_space.contains(state)
    parts = env.state_layout.unpack(state)
    assert parts["time"] == np.float32(env.time)
    rows, team = parts["robots"], env.team_state()
    c = STATE_ROBOT_COLS
    assert not team.active[0] and (rows[0] == 0.0).all()  # robot_0 left: a zero row
    for i in (1, 2):
        assert rows[i, c["active"]] == 1.0
        np.testing.assert_allclose(rows[i, [c["px"], c["py"]]], team.positions[i], atol=1e-5)
        np.testing.assert_allclose(rows[i, [c["vx"], c["vy"]]], team.velocities[i], atol=1e-5)
        np.testing.assert_allclose(rows[i, c["cos"]], np.cos(team.headings[i]), atol=1e-6)
        np.testing.assert_allclose(rows[i, c["sin"]], np.sin(team.headings[i]), atol=1e-6)
        wp = team.waypoints[i, team.waypoint_index[i]]
        np.testing.assert_allclose(rows[i, [c["wx"], c["wy"]]], wp[:2], atol=1e-5)
        np.testing.assert_allclose(rows[i, c["time_left"]], wp[2] - team.time, atol=1e-5)


def test_state_before_reset_raises():
    with pytest.raises(MrenvError, match=r"state\(\) called before reset"):
        mrenv.parallel_env("circle_swap", **SMALL).state()


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_pettingzoo_state_test(scenario):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        state_test(mrenv.env(scenario, **SMALL), mrenv.parallel_env(scenario, **SMALL),
                   num_cycles=20)
    assert not [str(w.message) for w in caught if "tate" in str(w.message)]


def test_state_reachable_through_the_aec_env():
    aec = mrenv.env("doorway", **SMALL)
    par = mrenv.parallel_env("doorway", **SMALL)
    assert aec.state_space == par.state_space
    aec.reset(seed=4)
    par.reset(seed=4)
    assert aec.state().tobytes() == par.state().tobytes()
    assert mrenv.base_env(aec).state_space is aec.state_space


def test_state_survives_pickling():
    env = mrenv.parallel_env("maze", num_robots=2, max_cycles=20, info_format="flat",
                             inactive_actions="ignore", lidar={"num_rays": 8})
    env.reset(seed=1)
    env.step({a: [0.5, 0.0] for a in env.agents})
    copy = pickle.loads(pickle.dumps(env))
    assert copy.state().tobytes() == env.state().tobytes()
    assert copy.state_space == env.state_space
    acts = {a: [0.0, 0.5] for a in env.possible_agents}
    a, b = env.step(acts), copy.step(acts)
    assert a[1:] == b[1:]
