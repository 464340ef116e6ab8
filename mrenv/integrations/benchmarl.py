"""BenchMARL tasks for mrenv: one `MrenvTask` member per scenario, built on the TorchRL adapter.

    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models import MlpConfig
    from mrenv.integrations.benchmarl import MrenvTask

    task = MrenvTask.INTERSECTION.get_task({"num_robots": 8, "max_cycles": 500})
    mlp = MlpConfig.get_from_yaml()
    Experiment(task=task, algorithm_config=MappoConfig.get_from_yaml(), model_config=mlp,
               critic_model_config=mlp, seed=0, config=ExperimentConfig.get_from_yaml()).run()

A task's config is a dict of `mrenv.parallel_env` keyword arguments (`EnvConfig` fields and the
scenario's options); `get_task()` without one uses the env's defaults (there is no YAML under
BenchMARL's own `conf/task`). Each env is `mrenv.integrations.torchrl.make_env(scenario,
return_state=True, **config)`:

- one group, `"robot"`, with every robot; continuous actions only;
- `observation_spec`: `("robot", "observation")`, the flat mrenv observation;
- `state_spec`: `"state"`, `env.state()` (the team's ground truth), so MAPPO's critic (and
  QMIX's or VDN's mixers) are centralised on it;
- `info_spec`: the flat infos (`mrenv.FLAT_INFO_KEYS`);
- robots that finish stay in the group with `done=True`, zero reward and a zero observation
  (BenchMARL does not read TorchRL's agent mask); the episode ends when every robot is done,
  or at `max_cycles` (`max_steps`).

`has_render` is False: BenchMARL's video logging needs torchvision, which this project does not
require; keep `ExperimentConfig.render = False` (it is skipped anyway with this task).
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

try:
    from benchmarl.environments.common import Task, TaskClass
except ImportError as exc:  # pragma: no cover - depends on the install
    raise ImportError(
        "mrenv.integrations.benchmarl needs BenchMARL: pip install 'mrenv[marl]' "
        f"(import failed: {exc})"
    ) from exc
from tensordict import TensorDictBase
from torchrl.data import Composite
from torchrl.envs import EnvBase

from mrenv.config import EnvConfig
from mrenv.integrations.torchrl import GROUP, make_env


def _keep(spec: Composite, group_key: str) -> Composite:
    """The spec with only `group_key` left in each group (and no root entries)."""
    out = Composite({}, shape=spec.shape, device=spec.device)
    for group, sub in spec.items():
        if isinstance(sub, Composite) and group_key in sub.keys():
            out[group] = Composite({group_key: sub[group_key].clone()}, shape=sub.shape,
                                   device=sub.device)
    return out


class MrenvClass(TaskClass):
    """How BenchMARL builds and reads an mrenv task (the scenario is the member's name)."""

    @property
    def scenario(self) -> str:
        """The mrenv scenario name of this task (its enum name, lower case)."""
        return self.name.lower()

    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: int | None,
                    device: Any) -> Callable[[], EnvBase]:
        if not continuous_actions:
            raise ValueError("mrenv tasks have continuous actions only; use an algorithm with "
                             "continuous actions (MAPPO, IPPO, MASAC, ...) or "
                             "prefer_continuous_actions=True")
        config = copy.deepcopy(self.config)
        scenario = self.scenario
        return lambda: make_env(scenario, return_state=True, seed=seed, device=device,
                                **config)

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def has_render(self, env: EnvBase) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        return int(self.config.get("max_cycles", EnvConfig().max_cycles))

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return dict(env.group_map)

    def observation_spec(self, env: EnvBase) -> Composite:
        return _keep(env.observation_spec, "observation")

    def info_spec(self, env: EnvBase) -> Composite | None:
        spec = _keep(env.observation_spec, "info")
        return None if spec.is_empty() else spec

    def state_spec(self, env: EnvBase) -> Composite | None:
        if "state" not in env.observation_spec.keys():
            return None
        return Composite({"state": env.observation_spec["state"].clone()})

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        return None

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec

    @staticmethod
    def log_info(batch: TensorDictBase) -> dict[str, float]:
        """Share of robot episodes that ended by arriving, and contacts per robot-step, in the
        collected batch."""
        from mrenv.env import OUTCOME_CODES

        key = ("next", GROUP, "info")
        if key not in batch.keys(True):
            return {}
        info = batch.get(key)
        active = batch.get((GROUP, "mask"), None)
        if active is None:
            return {}
        ended = batch.get(("next", GROUP, "done")).squeeze(-1) & active
        out: dict[str, float] = {}
        if ended.any() and "outcome" in info.keys():
            arrived = info.get("outcome")[ended] == OUTCOME_CODES["arrived"]
            out["mrenv/arrived"] = float(arrived.float().mean())
        if active.any() and {"contacts_robot", "contacts_static"} <= set(info.keys()):
            contacts = info.get("contacts_robot") + info.get("contacts_static")
            out["mrenv/contacts_per_step"] = float(contacts[active].float().mean())
        return out

    @staticmethod
    def env_name() -> str:
        return "mrenv"


class MrenvTask(Task):
    """One BenchMARL task per mrenv scenario (`mrenv.scenario_names()`)."""

    CIRCLE_SWAP = None
    DOORWAY = None
    FOREST_SWAP = None
    INTERSECTION = None
    MAZE = None
    OBSTACLE_FIELD = None

    @staticmethod
    def associated_class() -> type[MrenvClass]:
        return MrenvClass

    def get_task(self, config: dict[str, Any] | None = None) -> MrenvClass:
        """The task with `config` (`mrenv.parallel_env` keyword arguments; None: the env's
        defaults). Unknown keys raise `mrenv.ConfigError` when the env is built."""
        return MrenvClass(name=self.name, config=dict(config or {}))


__all__ = ["MrenvClass", "MrenvTask"]
