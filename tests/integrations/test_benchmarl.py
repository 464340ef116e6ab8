"""The BenchMARL tasks against the real library: one per scenario, a short MAPPO run."""

from __future__ import annotations

import time

import pytest

pytest.importorskip("benchmarl")
torch = pytest.importorskip("torch")

import mrenv  # noqa: E402
from mrenv.integrations.benchmarl import MrenvClass, MrenvTask  # noqa: E402
from mrenv.integrations.torchrl import GROUP  # noqa: E402


def test_one_task_per_scenario():
    assert {t.name.lower() for t in MrenvTask} == set(mrenv.scenario_names())
    task = MrenvTask.DOORWAY.get_task()
    assert isinstance(task, MrenvClass) and task.config == {} and task.scenario == "doorway"
    assert task.max_steps(None) == mrenv.EnvConfig().max_cycles


@pytest.mark.parametrize("member", list(MrenvTask))
def test_task_specs(member):
    task = member.get_task({"max_cycles": 20})
    env = task.get_env_fun(1, True, 0, "cpu")()
    n = mrenv.base_env(env._env).n
    assert task.group_map(env) == {GROUP: [f"robot_{i}" for i in range(n)]}
    assert set(task.observation_spec(env)[GROUP].keys()) == {"observation"}
    assert set(task.info_spec(env)[GROUP, "info"].keys()) == set(mrenv.FLAT_INFO_KEYS)
    assert task.state_spec(env)["state"].shape == (1 + 10 * n,)
    assert task.action_spec(env)[GROUP, "action"].shape == (n, 2)
    assert task.action_mask_spec(env) is None and not task.has_render(env)
    assert task.max_steps(env) == 20
    with pytest.raises(ValueError, match="continuous"):
        task.get_env_fun(1, False, 0, "cpu")


@pytest.mark.slow
def test_mappo_experiment_runs(tmp_path):
    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models import MlpConfig

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    task = MrenvTask.INTERSECTION.get_task({"num_robots": 4, "max_cycles": 60,
                                            "collision_terminates": True})
    cfg = ExperimentConfig.get_from_yaml()
    cfg.loggers = []
    cfg.render = False
    cfg.create_json = False
    cfg.checkpoint_at_end = False
    cfg.evaluation = True
    cfg.evaluation_interval = 200
    cfg.evaluation_episodes = 1
    cfg.max_n_frames = 400
    cfg.on_policy_collected_frames_per_batch = 200
    cfg.on_policy_n_envs_per_worker = 2
    cfg.on_policy_minibatch_size = 100
    cfg.on_policy_n_minibatch_iters = 2
    cfg.save_folder = str(tmp_path)
    model = MlpConfig.get_from_yaml()
    model.num_cells = [32, 32]
    algo = MappoConfig.get_from_yaml()
    exp = Experiment(task=task, algorithm_config=algo, model_config=model,
                     critic_model_config=model, seed=0, config=cfg)
    # the critic is centralised on the env's state()
    assert exp.algorithm.state_spec["state"].shape == (41,)
    exp.run()
    assert exp.total_frames == 400 and exp.n_iters_performed == 2
    assert time.perf_counter() - t0 < 60
