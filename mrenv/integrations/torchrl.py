"""mrenv as a TorchRL env: the agent mask, per-robot done and (optionally) the team state.

    from mrenv.integrations.torchrl import make_env
    env = make_env("intersection", num_robots=8, return_state=True)
    td = env.rollout(200, break_when_any_done=False)

`make_env` builds `mrenv.parallel_env(scenario, info_format="flat", inactive_actions="ignore",
**config)` and wraps it in TorchRL's `PettingZooWrapper` with `use_mask=True` and
`done_on_any=False`. What the tensordict holds (group `"robot"`, one row per robot of
`possible_agents`):

- `("robot", "observation")`: the flat mrenv observation (`env.layout`, an
  `ObservationLayout`, names its fields); zeros for a robot that has left.
- `("robot", "action")`: `Box(-1, 1, (2,))` per robot. TorchRL sends an action for every
  robot; those of finished robots are dropped by the env (`inactive_actions="ignore"`).
- `("next", "robot", "reward")`, `("next", "robot", "terminated" / "truncated" / "done")`: per
  robot; `done` stays True for a robot that has left, and its reward is 0 from then on.
- `("robot", "mask")`: True for the robots still in the episode *after* that step. The step on
  which a robot finishes has its reward (the arrival bonus, say) under a False `next` mask, so
  mask transitions with the mask of the step's root (the robot was active when it acted), not
  with the `next` one.
- `("robot", "info", key)`: the flat infos (`mrenv.FLAT_INFO_KEYS`), numbers only.
- root `"done"` / `"terminated"` / `"truncated"`: True once every robot is done (so one robot's
  arrival does not reset the team); a rollout with `break_when_any_done=False` then resets.
- `"state"` (with `return_state=True`): `env.state()`, the team's ground truth for a
  centralised critic (`mrenv.StateLayout` names it).

Seeding: `make_env(..., seed=s)` resets the wrapped env with seed `s` once at construction;
`env.reset(seed=s)` resets with that seed; a plain `env.reset()` continues the env's generator.

The torch objects are created on `device` (default "cpu"); the simulation itself runs in numpy.
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from torchrl.envs import PettingZooWrapper

GROUP = "robot"
"""The TorchRL group holding every robot (TorchRL names it after the agents' prefix)."""

FORCED = {"info_format": "flat", "inactive_actions": "ignore"}
"""Env options `make_env` sets: TorchRL needs numeric infos and sends every robot's action."""


_WRAPPER: Any = None


def _import_wrapper() -> Any:
    """`PettingZooWrapper` with direct `agents` / `possible_agents` properties (TorchRL reads
    `self.agents` for every robot at every step, and its generic attribute forwarding lists the
    module's `dir()` each time: ~0.25 ms a read, a third of a 12-robot step)."""
    global _WRAPPER
    if _WRAPPER is not None:
        return _WRAPPER
    try:
        from torchrl.envs import PettingZooWrapper
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError(
            "mrenv.integrations.torchrl needs TorchRL: pip install 'mrenv[marl]' "
            f"(import failed: {exc})"
        ) from exc

    class MrenvPettingZooWrapper(PettingZooWrapper):
        """TorchRL's `PettingZooWrapper`, with the agent lists read straight from the env."""

        @property
        def agents(self) -> list[str]:
            return self._env.agents

        @property
        def possible_agents(self) -> list[str]:
            return self._env.possible_agents

    _WRAPPER = MrenvPettingZooWrapper
    return _WRAPPER


def wrap(parallel_env: Any, *, return_state: bool = False, device: str = "cpu",
         seed: int | None = None) -> PettingZooWrapper:
    """Any PettingZoo ParallelEnv whose robots may leave (e.g. an `mrenv` env built with
    `inactive_actions="ignore"` and `info_format="flat"`) as a TorchRL env with the agent mask
    and per-robot done (`use_mask=True, done_on_any=False`)."""
    wrapper_cls = _import_wrapper()
    with warnings.catch_warnings():
        # TorchRL warns that it is tested against another PettingZoo version
        warnings.filterwarnings("ignore", message="PettingZoo in TorchRL is tested",
                                category=UserWarning)
        return wrapper_cls(env=parallel_env, return_state=return_state, use_mask=True,
                           done_on_any=False, categorical_actions=True, seed=seed,
                           device=device)


def make_env(scenario: str = "intersection", *, return_state: bool = False,
             device: str = "cpu", seed: int | None = None, **config: Any) -> PettingZooWrapper:
    """A TorchRL `PettingZooWrapper` around `mrenv.parallel_env(scenario, **config)`.

    `config` takes every `EnvConfig` field and the scenario's options, as `mrenv.parallel_env`
    does; `info_format` and `inactive_actions` are set to "flat" and "ignore" (TorchRL needs
    numeric infos and sends an action for every robot), and asking for other values raises
    `ValueError`. `return_state=True` adds `env.state()` as `"state"`. `seed` resets the env
    with that seed at construction. See the module docstring for the tensordict's keys.
    """
    for key, value in FORCED.items():
        if key in config and config[key] != value:
            raise ValueError(
                f"{key}={config[key]!r}: the TorchRL adapter needs {key}={value!r} (TorchRL "
                "stores infos as tensors and sends an action for every robot, finished or not)"
            )
    import mrenv

    env = mrenv.parallel_env(scenario, **{**config, **FORCED})
    return wrap(env, return_state=return_state, device=device, seed=seed)


def base_env(env: Any) -> Any:
    """The `mrenv.MultiRobotEnv` inside a TorchRL env from `make_env` (for `layout`,
    `state_layout`, `team_state()`, ...)."""
    import mrenv

    return mrenv.base_env(env._env)


__all__ = ["FORCED", "GROUP", "base_env", "make_env", "wrap"]
