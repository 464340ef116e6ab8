"""mrenv.vector_env: K worlds stepped with arrays, bit-identical to K separate parallel_envs."""

from __future__ import annotations

import numpy as np
import pytest

import mrenv
from mrenv.vector import STEP_INFO_KEYS, MultiRobotVectorEnv, ProcessVectorEnv, VectorConfig
from tests.mrenv.policies import GoalSeeker

SEED = 11


class Driver:
    """Actions for K worlds: goal seekers (so robots arrive and leave early) plus noise, from
    the observations of the separate envs; a world's seekers restart with its episode."""

    def __init__(self, layout, k, n, noise=0.3, seed=0):
        self.layout, self.n, self.noise = layout, n, noise
        self.rng = np.random.default_rng(seed)
        self.seekers = [[GoalSeeker(layout, detour=0.5) for _ in range(n)] for _ in range(k)]

    def restart(self, k):
        self.seekers[k] = [GoalSeeker(self.layout, detour=0.5) for _ in range(self.n)]

    def act(self, k, i, obs):
        a = self.seekers[k][i].act(obs)
        return np.clip(a + self.rng.normal(0.0, self.noise, 2), -1.0, 1.0).astype(np.float32)


def compare_episodes(venv, k, steps, seed=SEED, noise=0.3, scenario="intersection", **cfg):
    """Step `venv` (K = k worlds of `cfg`) and k separate parallel_envs (seeds seed + j,
    reset() when their agents run out) with the same actions; assert every output equal.
    Without autoreset, finished worlds are reset with `venv.reset(mask=...)`.
    Returns counts of arrivals, other terminations, truncations and world resets."""
    envs = [mrenv.parallel_env(scenario, **cfg) for _ in range(k)]
    n = envs[0].n
    vobs, vinf = venv.reset(seed=seed)
    obs = [e.reset(seed=seed + j)[0] for j, e in enumerate(envs)]
    for j, e in enumerate(envs):
        np.testing.assert_array_equal(np.stack([obs[j][a] for a in e.possible_agents]), vobs[j])
    assert set(vinf) == set(STEP_INFO_KEYS)
    drv = Driver(envs[0].layout, k, n, noise)
    counts = {"arrived": 0, "terminated": 0, "truncated": 0, "resets": 0}
    for t in range(steps):
        act = np.full((k, n, 2), np.nan, dtype=np.float32)  # rows of finished robots: ignored
        for j, e in enumerate(envs):
            for a in e.agents:
                i = e.agent_index[a]
                act[j, i] = drv.act(j, i, obs[j][a])
        vobs, vrew, vterm, vtrunc, vinf = venv.step(act)
        reset_mask = vinf.get("_final_obs", np.zeros(k, dtype=bool))
        finished = ~venv.active.any(axis=1)
        if not venv.autoreset:
            assert "_final_obs" not in vinf and not reset_mask.any()
            reset_mask = finished  # checked against the separate envs below
        for j, e in enumerate(envs):
            stepping = np.zeros(n, dtype=bool)
            stepping[[e.agent_index[a] for a in e.agents]] = True
            o, r, te, tr, inf = e.step({a: act[j, e.agent_index[a]] for a in e.agents})
            seen = vinf["final_obs"][j] if reset_mask[j] and venv.autoreset else vobs[j]
            for a in o:
                i = e.agent_index[a]
                np.testing.assert_array_equal(o[a], seen[i], err_msg=f"step {t} world {j} {a}")
                assert r[a] == vrew[j, i] and te[a] == vterm[j, i] and tr[a] == vtrunc[j, i]
                assert inf[a] == venv.agent_info(vinf, j, i)
                counts["arrived"] += inf[a]["outcome"] == "arrived"
                counts["terminated"] += te[a]
                counts["truncated"] += tr[a]
            # robots that had finished before the step: zeros and False
            assert not (vterm[j, ~stepping].any() or vtrunc[j, ~stepping].any())
            assert (vrew[j, ~stepping] == 0.0).all() and (seen[~stepping] == 0.0).all()
            assert reset_mask[j] == (not e.agents)
            obs[j] = o
            if not e.agents:
                counts["resets"] += 1
                obs[j], _ = e.reset()
                drv.restart(j)
                if not venv.autoreset:
                    continue  # reset below, with a mask
                np.testing.assert_array_equal(
                    np.stack([obs[j][a] for a in e.possible_agents]), vobs[j])
            np.testing.assert_array_equal(e.active, venv.active[j])
            if isinstance(venv, MultiRobotVectorEnv):
                a_s, b_s = e.team_state(), venv.team_state(j)
                for name in ("positions", "velocities", "waypoint_index", "arrival",
                             "robot_contacts", "static_contacts", "active"):
                    np.testing.assert_array_equal(getattr(a_s, name), getattr(b_s, name))
                assert a_s.outcomes == b_s.outcomes and a_s.time == b_s.time
        if not venv.autoreset and finished.any():
            vobs, vinf = venv.reset(mask=finished)  # continues those worlds' generators
            for j in np.flatnonzero(finished):
                np.testing.assert_array_equal(
                    np.stack([obs[j][a] for a in envs[j].possible_agents]), vobs[j])
                assert venv.active[j].all() and vinf["time"][j] == 0.0
    return counts


CONFIGS = {
    "fireflies": dict(num_robots=4, max_cycles=150),
    "collisions": dict(num_robots=6, max_cycles=120, collision_terminates=True),
    "turtlebots": dict(num_robots=3, max_cycles=200, robot="turtlebot3_burger", arm_width=2.0,
                       arm_length=2.5),
    "mixed_team": dict(num_robots=3, max_cycles=120, arm_width=2.0, arm_length=2.5,
                       team=("asctec_firefly", "turtlebot3_waffle", "asctec_firefly")),
    "faults": dict(num_robots=4, max_cycles=100,
                   lidar={"noise_std": 0.05, "dropout": 0.1, "rate_hz": 5.0},
                   link={"latency_s": 0.08, "dropout": 0.2, "noise_std": 0.02}),
    "few_peers_silent": dict(num_robots=6, max_cycles=100,
                             link={"max_peers": 2, "silent": (1, 4), "silent_after": 1.0}),
    "flat_infos": dict(num_robots=3, max_cycles=90, info_format="flat"),
}


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_bit_identical_to_separate_parallel_envs(name):
    cfg = CONFIGS[name]
    k = 3
    venv = mrenv.vector_env("intersection", num_envs=k, **cfg)
    counts = compare_episodes(venv, k, steps=2 * cfg["max_cycles"] + 20, **cfg)
    assert counts["resets"] >= k  # every world went through an automatic reset
    assert counts["truncated"] > 0
    if name in ("fireflies", "collisions", "few_peers_silent"):
        assert counts["arrived"] > 0  # robots left their worlds early


@pytest.mark.parametrize("scenario", ["maze", "obstacle_field"])
def test_bit_identical_on_scenarios_whose_episodes_differ_in_size(scenario):
    """Episodes with different numbers of walls, obstacles and waypoints in the worlds (the
    stacked scene and routes are padded and grown as worlds reset)."""
    cfg = dict(max_cycles=60, collision_terminates=True)
    venv = mrenv.vector_env(scenario, num_envs=3, **cfg)
    counts = compare_episodes(venv, 3, steps=150, scenario=scenario, **cfg)
    assert counts["resets"] >= 3


def test_two_workers_bit_identical():
    cfg = dict(num_robots=4, max_cycles=80, collision_terminates=True)
    venv = mrenv.vector_env("intersection", num_envs=3, workers=2, **cfg)
    assert isinstance(venv, ProcessVectorEnv)
    try:
        counts = compare_episodes(venv, 3, steps=200, **cfg)
        assert counts["resets"] >= 3
        ts = venv.team_state(2)
        assert ts.num_robots == 4
    finally:
        venv.close()


@pytest.mark.parametrize("workers", [1, 2])
def test_without_autoreset_finished_worlds_wait_for_a_masked_reset(workers):
    cfg = dict(num_robots=4, max_cycles=60, collision_terminates=True)
    venv = mrenv.vector_env("intersection", num_envs=3, workers=workers, autoreset=False, **cfg)
    try:
        counts = compare_episodes(venv, 3, steps=150, **cfg)
        assert counts["resets"] >= 3
        # a finished world stands still: zeros, no ends, until reset
        venv.reset(seed=0)
        for _ in range(60):
            obs, rew, term, trunc, infos = venv.step(np.zeros((3, 4, 2)))
        assert trunc.all() and not venv.active.any()
        obs, rew, term, trunc, infos = venv.step(np.zeros((3, 4, 2)))
        assert not obs.any() and not rew.any() and not (term | trunc).any()
        with pytest.raises(mrenv.ConfigError, match="one bool per world"):
            venv.reset(mask=[True, False])
    finally:
        venv.close()


def test_shapes_spaces_and_active_mask():
    venv = mrenv.vector_env("intersection", num_envs=2, num_robots=3, max_cycles=5)
    d = venv.layout.size
    obs, infos = venv.reset(seed=0)
    assert obs.shape == (2, 3, d) and obs.dtype == np.float32
    assert venv.observation_space.shape == (2, 3, d) and venv.observation_space.contains(obs)
    assert venv.action_space.shape == (2, 3, 2)
    single = mrenv.parallel_env(num_robots=3, max_cycles=5).observation_space("robot_0")
    assert venv.single_observation_space == single
    assert venv.active.all() and venv.active.shape == (2, 3)
    for key in ("outcome", "waypoint_index", "contacts_robot", "reward_progress"):
        assert infos[key].shape == (2, 3)
    for t in range(5):
        obs, rew, term, trunc, infos = venv.step(np.zeros((2, 3, 2)))
        assert rew.shape == term.shape == trunc.shape == (2, 3)
        assert rew.dtype == np.float64 and term.dtype == bool and trunc.dtype == bool
        assert infos["time"].shape == (2,) and infos["cycle"].tolist() == [t + 1] * 2
    # max_cycles reached: every robot truncated, both worlds reset in the same step
    assert trunc.all() and not term.any()
    assert infos["_final_obs"].tolist() == [True, True]
    assert infos["final_obs"].shape == (2, 3, d)
    assert (infos["outcome"] == mrenv.OUTCOME_CODES["timeout"]).all()
    assert venv.active.all()  # the new episodes
    assert (obs[..., venv.layout.slices["time"]] == 0.0).all()
    assert (infos["final_obs"][..., venv.layout.slices["time"]] > 0.0).all()


def test_finished_robot_gets_zeros_and_its_action_is_ignored():
    """Robot 0 of world 0 drives home and leaves; from then on its row is zeros and False,
    whatever its action holds (NaN included), until its world resets."""
    venv = mrenv.vector_env("intersection", num_envs=2, num_robots=2, max_cycles=400)
    obs, _ = venv.reset(seed=3)
    seeker = GoalSeeker(venv.layout)
    left = None
    for t in range(399):
        act = np.zeros((2, 2, 2), dtype=np.float32)
        act[0, 0] = seeker.act(obs[0, 0]) if left is None else np.nan
        obs, rew, term, trunc, infos = venv.step(act)
        if left is None and term[0, 0]:
            left = t
            assert infos["outcome"][0, 0] == mrenv.OUTCOME_CODES["arrived"]
            assert obs[0, 0].any()  # its final observation
            assert not venv.active[0, 0] and venv.active[0, 1]
        elif left is not None:
            assert not term[0, 0] and not trunc[0, 0] and rew[0, 0] == 0.0
            assert not obs[0, 0].any()
            assert infos["reward_progress"][0, 0] == 0.0
    assert left is not None
    assert "_final_obs" not in infos


def test_seeds():
    kw = dict(num_robots=3, max_cycles=50)
    venv = mrenv.vector_env("intersection", num_envs=3, **kw)
    obs, _ = venv.reset(seed=7)
    for k in range(3):
        env = mrenv.parallel_env("intersection", **kw)
        o, _ = env.reset(seed=7 + k)
        np.testing.assert_array_equal(np.stack(list(o.values())), obs[k])
    obs2, _ = venv.reset(seed=[9, None, 7])
    np.testing.assert_array_equal(obs2[2], obs[0])
    np.testing.assert_array_equal(obs2[0], venv.reset(seed=[9, 9, 9])[0][1])
    a, _ = venv.reset(seed=1)
    b, _ = venv.reset()  # continues every world's generator
    assert not np.array_equal(a, b)
    with pytest.raises(mrenv.ConfigError, match="2 seeds for 3 worlds"):
        venv.reset(seed=[1, 2])
    with pytest.raises(mrenv.ConfigError, match="seed"):
        venv.reset(seed="x")


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "4"])
def test_bad_num_envs(bad):
    with pytest.raises(mrenv.ConfigError, match="num_envs"):
        mrenv.vector_env("intersection", num_envs=bad)


def test_bad_workers_and_config():
    with pytest.raises(mrenv.ConfigError, match="workers"):
        mrenv.vector_env("intersection", num_envs=2, workers=3)
    with pytest.raises(mrenv.ConfigError, match="start_method"):
        VectorConfig(2, 2, start_method="teleport")
    with pytest.raises(mrenv.ConfigError, match="unknown config key"):
        mrenv.vector_env("intersection", num_envs=2, nonsense=1)
    a = mrenv.parallel_env("intersection", num_robots=2)
    b = mrenv.parallel_env("intersection", num_robots=3)
    with pytest.raises(mrenv.ConfigError, match="same scenario"):
        MultiRobotVectorEnv.from_envs([a, b])
    with pytest.raises(mrenv.ConfigError, match="distinct"):
        MultiRobotVectorEnv.from_envs([a, a])
    with pytest.raises(mrenv.ConfigError, match="MultiRobotEnv"):
        MultiRobotVectorEnv.from_envs([mrenv.env("intersection")])


def test_bad_actions():
    venv = mrenv.vector_env("intersection", num_envs=2, num_robots=3)
    with pytest.raises(mrenv.MrenvError, match="before reset"):
        venv.step(np.zeros((2, 3, 2)))
    venv.reset(seed=0)
    for shape in [(2, 3), (3, 2, 2), (6, 2), (2, 3, 3)]:
        with pytest.raises(mrenv.ActionError, match=r"expected \(num_envs, num_robots, 2\)"):
            venv.step(np.zeros(shape))
    with pytest.raises(mrenv.ActionError, match="not numeric"):
        venv.step([[["a", "b"]] * 3] * 2)
    act = np.zeros((2, 3, 2))
    act[1, 2, 0] = np.nan
    with pytest.raises(mrenv.ActionError, match="world 1, 'robot_2' contains NaN"):
        venv.step(act)
    act[1, 2, 0] = np.inf
    with pytest.raises(mrenv.ActionError, match="NaN or inf"):
        venv.step(act)
    # out-of-range values are clipped, as in MultiRobotEnv
    venv.reset(seed=0)
    a = venv.step(np.full((2, 3, 2), 5.0))[0]
    venv.reset(seed=0)
    b = venv.step(np.full((2, 3, 2), 1.0))[0]
    np.testing.assert_array_equal(a, b)


def test_workers_report_errors_and_close():
    venv = mrenv.vector_env("intersection", num_envs=2, workers=2, num_robots=2)
    try:
        venv.reset(seed=0)
        act = np.zeros((2, 2, 2))
        act[1, 0, 1] = np.nan
        with pytest.raises(mrenv.ActionError, match="NaN"):
            venv.step(act)
        with pytest.raises(mrenv.ActionError, match="expected"):
            venv.step(np.zeros((2, 2)))
        obs, *_ = venv.step(np.zeros((2, 2, 2)))  # still usable
        assert obs.shape == (2, 2, venv.layout.size)
    finally:
        venv.close()
    venv.close()  # idempotent
