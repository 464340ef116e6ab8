"""K mrenv worlds as one batched TorchRL env (batch size (K,)), on `mrenv.vector_env`.

    from mrenv.integrations.torchrl_vector import make_vector_env
    env = make_vector_env("intersection", num_envs=16, num_robots=8, seed=0)
    td = env.rollout(200, break_when_any_done=False)   # td.batch_size == (16, 200)

One `step` of the TorchRL env is one batched `MultiRobotVectorEnv.step` (arrays in, arrays out:
no per-agent dicts, no per-world Python beyond pymunk). The keys follow the single-env adapter
`mrenv.integrations.torchrl` (group `"robot"`, one row per robot of `possible_agents`), with the
world as the leading batch dimension:

- `("robot", "observation")` (K, N, D) float32: the flat mrenv observation (`env.layout`);
  zeros for a robot that has left.
- `("robot", "action")` (K, N, 2) in [-1, 1]; the actions of finished robots are ignored.
- `("next", "robot", "reward")` (K, N, 1); `("next", "robot", "terminated" / "truncated" /
  "done")` (K, N, 1): per robot, staying True once the robot has left; its reward is 0 then.
- `("robot", "mask")` (K, N): True for the robots still in the episode after that step (mask
  transitions with the root mask of the step, as with the single-env adapter).
- `("robot", "info", key)` (K, N): the per-robot infos of `mrenv.vector` (outcome code,
  waypoint index, contacts begun this step, reward terms).
- root `"done"` / `"terminated"` / `"truncated"` (K, 1): True once every robot of the world is
  done (truncated when any of them was truncated). TorchRL then resets only those worlds (its
  `"_reset"` mask): the vector env runs with `autoreset=False` and `reset(mask=...)`, so a reset
  world continues its own generator.

Seeding: `seed=s` (or `env.set_seed(s)`) makes the next full reset give world k the seed `s + k`;
partial resets continue each world's generator, so world k runs exactly the episodes of
`mrenv.parallel_env` seeded with `s + k` (the vector env's rule).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mrenv.integrations.torchrl import GROUP
from mrenv.rewards import TERMS

INFO_KEYS: tuple[str, ...] = ("outcome", "waypoint_index", "contacts_robot", "contacts_static",
                              *(f"reward_{term}" for term in TERMS))
"""Per-robot infos under `("robot", "info", key)`."""

_CLASS: Any = None


def _env_class() -> Any:
    """The EnvBase subclass, made on first use (TorchRL is an optional dependency)."""
    global _CLASS
    if _CLASS is not None:
        return _CLASS
    try:
        import torch
        from tensordict import TensorDict
        from torchrl.data import Bounded, Categorical, Composite, Unbounded
        from torchrl.envs import EnvBase
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError("mrenv.integrations.torchrl_vector needs TorchRL: pip install "
                          f"'mrenv[marl]' (import failed: {exc})") from exc

    class MrenvVectorEnv(EnvBase):
        """A `mrenv.MultiRobotVectorEnv` (autoreset off) as a TorchRL env of batch size (K,)."""

        def __init__(self, venv: Any, device: str = "cpu", seed: int | None = None) -> None:
            if venv.autoreset:
                raise ValueError("the TorchRL env resets worlds itself: build the vector env "
                                 "with autoreset=False")
            k, n, d = venv.num_envs, venv.num_robots, venv.layout.size
            super().__init__(device=device, batch_size=torch.Size([k]))
            self.venv = venv
            self._seed: int | None = seed
            obs_space = venv.single_observation_space
            low = torch.as_tensor(np.broadcast_to(obs_space.low, (k, n, d)).copy())
            high = torch.as_tensor(np.broadcast_to(obs_space.high, (k, n, d)).copy())
            flags = {name: Categorical(2, shape=(k, n, 1), dtype=torch.bool, device=device)
                     for name in ("done", "terminated", "truncated")}
            infos = {key: Unbounded(shape=(k, n), device=device,
                                    dtype=torch.float64 if key.startswith("reward_")
                                    else torch.int64) for key in INFO_KEYS}
            self.observation_spec = Composite(
                {GROUP: Composite(
                    observation=Bounded(low, high, shape=(k, n, d), dtype=torch.float32,
                                        device=device),
                    mask=Categorical(2, shape=(k, n), dtype=torch.bool, device=device),
                    info=Composite(infos, shape=(k, n), device=device),
                    shape=(k, n), device=device)},
                shape=(k,), device=device)
            self.action_spec = Composite(
                {GROUP: Composite(action=Bounded(-1.0, 1.0, shape=(k, n, 2), dtype=torch.float32,
                                                 device=device),
                                  shape=(k, n), device=device)},
                shape=(k,), device=device)
            self.reward_spec = Composite(
                {GROUP: Composite(reward=Unbounded(shape=(k, n, 1), dtype=torch.float32,
                                                   device=device),
                                  shape=(k, n), device=device)},
                shape=(k,), device=device)
            self.done_spec = Composite(
                {GROUP: Composite(flags, shape=(k, n), device=device),
                 **{name: Categorical(2, shape=(k, 1), dtype=torch.bool, device=device)
                    for name in ("done", "terminated", "truncated")}},
                shape=(k,), device=device)
            self._term = np.zeros((k, n), dtype=bool)
            self._trunc = np.zeros((k, n), dtype=bool)

        # --- helpers ------------------------------------------------------------------------
        def _t(self, a: np.ndarray, dtype: Any = None) -> Any:
            return torch.as_tensor(a, dtype=dtype, device=self.device)

        def _out(self, obs: np.ndarray, infos: dict[str, np.ndarray],
                 reward: np.ndarray | None) -> Any:
            term, trunc = self._term, self._trunc
            done = term | trunc
            world_done = done.all(axis=1, keepdims=True)
            world_trunc = world_done & trunc.any(axis=1, keepdims=True)
            group: dict[str, Any] = {
                "observation": self._t(obs),
                "mask": self._t(self.venv.active),
                "info": {key: self._t(infos[key]) for key in INFO_KEYS},
                "done": self._t(done[..., None]),
                "terminated": self._t(term[..., None].copy()),
                "truncated": self._t(trunc[..., None].copy()),
            }
            if reward is not None:
                group["reward"] = self._t(reward[..., None], torch.float32)
            k, n = term.shape
            group["info"] = TensorDict(group["info"], batch_size=(k, n), device=self.device)
            return TensorDict(
                {GROUP: TensorDict(group, batch_size=(k, n), device=self.device),
                 "done": self._t(world_done),
                 "terminated": self._t(world_done & ~world_trunc),
                 "truncated": self._t(world_trunc)},
                batch_size=self.batch_size, device=self.device)

        # --- EnvBase ------------------------------------------------------------------------
        def _reset(self, tensordict: Any = None, **kwargs: Any) -> Any:
            mask = None
            if tensordict is not None and "_reset" in tensordict.keys():
                mask = tensordict.get("_reset").reshape(-1).cpu().numpy().astype(bool)
                if mask.all():
                    mask = None
            seed, self._seed = (self._seed, None) if mask is None else (None, self._seed)
            obs, infos = self.venv.reset(seed=seed, mask=mask)
            rows = slice(None) if mask is None else mask
            self._term[rows] = False
            self._trunc[rows] = False
            return self._out(obs, infos, None)

        def _step(self, tensordict: Any) -> Any:
            act = tensordict.get((GROUP, "action")).detach().cpu().numpy()
            obs, rew, term, trunc, infos = self.venv.step(act)
            self._term |= term
            self._trunc |= trunc
            return self._out(obs, infos, rew)

        def _set_seed(self, seed: int | None) -> None:
            self._seed = seed

        def close(self, *, raise_if_closed: bool = True) -> None:
            self.venv.close()
            super().close(raise_if_closed=raise_if_closed)

    _CLASS = MrenvVectorEnv
    return _CLASS


def make_vector_env(scenario: str = "intersection", num_envs: int = 1, *, device: str = "cpu",
                    seed: int | None = None, workers: int = 1, **config: Any) -> Any:
    """A TorchRL env of batch size (K,) = (`num_envs`,) over `mrenv.vector_env(scenario,
    num_envs, workers=workers, autoreset=False, **config)`; `seed` is used by the first reset
    (world k: `seed + k`). See the module docstring for the keys."""
    import mrenv

    venv = mrenv.vector_env(scenario, num_envs=num_envs, workers=workers, autoreset=False,
                            **config)
    return _env_class()(venv, device=device, seed=seed)


def base_vector_env(env: Any) -> Any:
    """The `mrenv` vector env inside a TorchRL env from `make_vector_env`."""
    return env.venv


__all__ = ["INFO_KEYS", "base_vector_env", "make_vector_env"]
