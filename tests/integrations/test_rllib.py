"""The RLlib adapter against the real library: `__all__`, robots leaving, rewards, PPO."""

from __future__ import annotations

import inspect
from typing import Any

import numpy as np
import pytest

pytest.importorskip("ray.rllib")

import mrenv  # noqa: E402
from baselines import make_policy_factory  # noqa: E402
from mrenv.integrations import rllib  # noqa: E402

SCENARIO = {"scenario": "intersection", "num_robots": 3}
SEED = 0


def _scripted(max_cycles: int = 1000) -> tuple[list[dict[str, np.ndarray]], dict[str, int]]:
    """Goal-seeking actions of one raw episode (seed `SEED`) and each robot's last step."""
    env = mrenv.parallel_env(SCENARIO["scenario"], num_robots=SCENARIO["num_robots"],
                             max_cycles=max_cycles)
    pols = make_policy_factory("goal_seeking", env)
    obs, _ = env.reset(seed=SEED)
    actions, ends = [], {}
    while env.agents:
        act = {a: np.asarray(pols[a].act(obs[a]), dtype=np.float32) for a in env.agents}
        actions.append(act)
        obs, _, term, trunc, _ = env.step(act)
        ends.update({a: env.cycle for a in term if term[a] or trunc[a]})
    return actions, ends


@pytest.fixture(scope="module")
def mixed() -> dict[str, Any]:
    """A scripted episode that ends on a mixed step: the first robot arrives and leaves early,
    the second arrives on the very step `max_cycles` truncates the third."""
    actions, ends = _scripted()
    (first, t1), (second, t2), (third, t3) = sorted(ends.items(), key=lambda kv: kv[1])
    assert t1 < t2 < t3, f"the probe episode needs distinct arrival steps, got {ends}"
    return {"actions": actions[:t2], "max_cycles": t2, "first": first, "t1": t1,
            "second": second, "third": third}


def _env(mixed: dict[str, Any], **extra: Any) -> rllib.MrenvMultiAgentEnv:
    return rllib.env_creator({**SCENARIO, "max_cycles": mixed["max_cycles"], **extra})


def test_spaces_agents_and_defaults():
    from ray.rllib.env.multi_agent_env import MultiAgentEnv

    env = rllib.env_creator(SCENARIO)
    assert isinstance(env, MultiAgentEnv)
    assert env.possible_agents == ["robot_0", "robot_1", "robot_2"] and env.agents == []
    assert set(env.observation_spaces) == set(env.action_spaces) == set(env.possible_agents)
    assert env.get_observation_space("robot_1") == env.par_env.observation_space("robot_1")
    assert env.par_env.config.info_format == "flat"
    assert env.par_env.config.inactive_actions == "ignore"
    obs, infos = env.reset(seed=SEED)
    assert env.agents == env.possible_agents
    assert all(env.observation_spaces[a].contains(o) for a, o in obs.items())
    assert set(infos["robot_0"]) == set(mrenv.FLAT_INFO_KEYS)
    assert env.state_space.contains(env.state())


def test_config_errors_name_the_bad_key_or_value():
    with pytest.raises(mrenv.ConfigError, match="'num_robot'"):
        rllib.env_creator({"scenario": "intersection", "num_robot": 3})
    with pytest.raises(mrenv.ConfigError, match="'nowhere'.*allowed"):
        rllib.env_creator({"scenario": "nowhere"})
    with pytest.raises(mrenv.ConfigError, match="render_mode = 'ascii'"):
        rllib.env_creator({"render_mode": "ascii"})
    with pytest.raises(mrenv.ConfigError, match="max_cycles"):
        rllib.env_creator({"max_cycles": 0})
    with pytest.raises(mrenv.ConfigError, match="must be a dict"):
        rllib.env_creator(["intersection"])  # type: ignore[arg-type]
    # the scenario's own options pass through, and the default scenario is intersection
    env = rllib.env_creator({"arm_width": 5.0, "num_robots": 2})
    assert env.scenario == "intersection" and env.par_env.scenario.options.arm_width == 5.0


def test_robot_leaves_then_mixed_step_sets_all_in_truncateds(mixed):
    env = _env(mixed)
    obs, _ = env.reset(seed=SEED)
    first, second, third = mixed["first"], mixed["second"], mixed["third"]
    steps = mixed["actions"]
    for t, act in enumerate(steps, start=1):
        # RLlib sends actions only for robots that got an observation
        obs, rew, term, trunc, infos = env.step({a: act[a] for a in obs if a in act})
        assert set(obs) == set(rew) == set(infos) == set(term) - {"__all__"}
        if t < len(steps):
            assert term["__all__"] is False and trunc["__all__"] is False
        if t == mixed["t1"]:
            assert term[first] and not trunc[first] and first in obs  # last observation
            assert first not in env.agents
        if t > mixed["t1"]:
            assert first not in obs and first not in env.agents  # never stepped again
    # the mixed step: one robot arrived as the other was cut by max_cycles
    assert term[second] is True and trunc[second] is False
    assert term[third] is False and trunc[third] is True
    assert trunc["__all__"] is True and term["__all__"] is False
    assert env.agents == []
    assert infos[second]["outcome"] == mrenv.OUTCOME_CODES["arrived"]
    assert infos[third]["outcome"] == mrenv.OUTCOME_CODES["timeout"]


def test_actions_for_finished_robots_are_ignored(mixed):
    plain, extra = _env(mixed), _env(mixed)
    plain.reset(seed=SEED)
    extra.reset(seed=SEED)
    first, t1 = mixed["first"], mixed["t1"]
    for t, act in enumerate(mixed["actions"][: t1 + 3], start=1):
        act = {a: act[a] for a in plain.agents}
        obs, rew, *_ = plain.step(act)
        late = {first: np.ones(2, dtype=np.float32)} if t > t1 else {}
        obs_x, rew_x, *_ = extra.step(act | late)  # dropped, not an ActionError
        assert rew_x == rew and obs_x.keys() == obs.keys()
    assert first not in obs_x


def test_rllib_vector_env_and_episode_handle_the_mixed_step(mixed):
    """RLlib's own vector env autoresets after the mixed step (ParallelPettingZooEnv's neither
    `__all__` made it step the finished env), and its episode bootstraps only the truncated
    robot."""
    from ray.rllib.env.multi_agent_episode import MultiAgentEpisode
    from ray.rllib.env.vector.sync_vector_multi_agent_env import SyncVectorMultiAgentEnv

    vec = SyncVectorMultiAgentEnv([lambda: _env(mixed)])
    (obs,), (infos,) = vec.reset(seed=SEED)
    episode = MultiAgentEpisode(observation_space=vec.single_observation_space,
                                action_space=vec.single_action_space)
    episode.add_env_reset(observations=obs, infos=infos)
    term: dict[str, bool] = {}
    for act in mixed["actions"]:
        act = {a: act[a] for a in obs if not term.get(a)}  # as RLlib: the robots not done
        out = vec.step([act])
        obs, rew, term, trunc, infos = (x[0] for x in out)
        episode.add_env_step(observations=obs, actions=act, rewards=rew, infos=infos,
                             terminateds=term, truncateds=trunc)
    assert episode.is_done and episode.is_truncated
    sa = episode.agent_episodes
    assert sa[mixed["first"]].is_terminated and sa[mixed["second"]].is_terminated
    assert sa[mixed["third"]].is_truncated
    # RLlib marks the timed-out robot terminated as well (every agent done, one terminated);
    # the callback gives it back its own flag, so its last value is bootstrapped
    assert sa[mixed["third"]].is_terminated
    rllib.TimeoutsTruncated().on_episode_end(episode=episode, env_index=0)
    assert sa[mixed["third"]].is_truncated and not sa[mixed["third"]].is_terminated
    assert sa[mixed["first"]].is_terminated and sa[mixed["second"]].is_terminated
    assert len(sa[mixed["first"]]) == mixed["t1"]
    assert len(sa[mixed["third"]]) == mixed["max_cycles"]
    # the next step is the autoreset: every robot is back
    (obs,), *_ = vec.step([{}])
    assert set(obs) == set(rllib.env_creator(SCENARIO).possible_agents)
    vec.close()


def test_rewards_and_observations_equal_the_raw_envs(mixed):
    raw = mrenv.parallel_env(SCENARIO["scenario"], num_robots=SCENARIO["num_robots"],
                             max_cycles=mixed["max_cycles"])
    env = _env(mixed)
    raw_obs, _ = raw.reset(seed=SEED)
    obs, _ = env.reset(seed=SEED)
    total_raw = total = 0.0
    for act in mixed["actions"]:
        for a in raw_obs:
            np.testing.assert_array_equal(raw_obs[a], obs[a])
        act = {a: act[a] for a in raw.agents}
        raw_obs, raw_rew, raw_term, raw_trunc, raw_info = raw.step(act)
        obs, rew, term, trunc, infos = env.step(act)
        assert rew == raw_rew
        assert {k: v for k, v in term.items() if k != "__all__"} == raw_term
        assert {k: v for k, v in trunc.items() if k != "__all__"} == raw_trunc
        for a in raw_info:  # the flat infos hold the same reward terms
            for k, v in raw_info[a]["reward_terms"].items():
                assert infos[a][f"reward_{k}"] == v
        total_raw += sum(raw_rew.values())
        total += sum(rew.values())
    assert total == total_raw and not raw.agents and not env.agents


def test_render_signature_and_frame():
    env = rllib.env_creator({**SCENARIO, "render_mode": "rgb_array"})
    assert list(inspect.signature(env.render).parameters) == []
    env.reset(seed=SEED)
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.ndim == 3 and frame.shape[2] == 3
    env.close()
    with pytest.warns(UserWarning, match="render_mode"):  # no render mode: no frame
        assert rllib.env_creator(SCENARIO).render() is None


def test_register_puts_the_creator_in_tunes_registry():
    from ray.tune.registry import ENV_CREATOR, _global_registry

    assert rllib.register("mrenv_test_register") == "mrenv_test_register"
    creator = _global_registry.get(ENV_CREATOR, "mrenv_test_register")
    env = creator({"scenario": "circle_swap", "num_robots": 2})
    assert isinstance(env, rllib.MrenvMultiAgentEnv) and env.scenario == "circle_swap"
    with pytest.raises(mrenv.ConfigError, match="non-empty string"):
        rllib.register("")


@pytest.fixture
def local_ray():
    """A local Ray of one CPU and a small object store, shut down afterwards."""
    import ray

    ray.init(num_cpus=1, object_store_memory=100 * 2**20, include_dashboard=False,
             log_to_driver=False)
    try:
        yield ray
    finally:
        ray.shutdown()


def _shared(agent_id: Any, episode: Any = None, **kwargs: Any) -> str:
    return "shared"


@pytest.mark.slow
def test_one_ppo_train_on_a_tiny_batch(local_ray):
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    name = rllib.register()
    config = (
        PPOConfig()
        .environment(name, env_config={"scenario": "intersection", "num_robots": 3,
                                       "max_cycles": 40})
        .multi_agent(policies={"shared"}, policy_mapping_fn=_shared)
        .rl_module(model_config=DefaultModelConfig(fcnet_hiddens=[16]))
        .env_runners(num_env_runners=0)
        .learners(num_learners=0)
        .training(train_batch_size_per_learner=128, minibatch_size=64, num_epochs=1)
        .callbacks(rllib.TimeoutsTruncated)
        .debugging(seed=0)
    )
    algo = config.build_algo()
    try:
        result = algo.train()
    finally:
        algo.stop()
    runners = result["env_runners"]
    assert runners["num_env_steps_sampled_lifetime"] >= 128
    assert runners["num_episodes_lifetime"] >= 1
    assert np.isfinite(runners["episode_return_mean"])
    assert "shared" in result["learners"]


def test_parallel_pettingzoo_env_steps_the_finished_env_where_the_adapter_resets(mixed):
    """The failure this adapter exists for: RLlib's PettingZoo wrapper sets neither `__all__`
    on the mixed step, so RLlib's vector env steps the finished episode."""
    from ray.rllib.env.vector.sync_vector_multi_agent_env import SyncVectorMultiAgentEnv
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    def run(make: Any) -> dict[str, np.ndarray]:
        vec = SyncVectorMultiAgentEnv([make])
        (obs,), _ = vec.reset(seed=SEED)
        term: dict[str, bool] = {}
        for act in [*mixed["actions"], {}]:
            act = {a: act[a] for a in obs if not term.get(a) and a in act}
            (obs,), _, (term,), _, _ = vec.step([act])
        return obs

    raw = {"num_robots": SCENARIO["num_robots"], "max_cycles": mixed["max_cycles"]}
    with pytest.raises(mrenv.ActionError, match="finished episode"):
        run(lambda: ParallelPettingZooEnv(mrenv.parallel_env(SCENARIO["scenario"], **raw)))
    assert set(run(lambda: _env(mixed))) == set(mixed["actions"][0])  # autoreset: all back
