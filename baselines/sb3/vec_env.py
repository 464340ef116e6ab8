"""An SB3 `VecEnv` with one slot per robot of one or more copies of an mrenv ParallelEnv.

Parameter sharing: every robot is one slot (`num_envs = copies * num_robots`; slot
`c * num_robots + i` is robot `i` of copy `c`), so one SB3 policy drives every robot, each from
its own observation. Written instead of SuperSuit's `concat_vec_envs_v1`, which breaks on
`seed=`, reports time-limit truncation as termination and hides per-robot termination.

**Per-robot episodes.** A robot's episode ends when the env terminates it (arrived, or collided
with `collision_terminates=True`) or truncates it (`max_cycles`): its slot reports `done=True`
once, with `infos[slot]["terminal_observation"]`, `infos[slot]["TimeLimit.truncated"]`
(True only for truncation, so SB3 bootstraps the value there), `"episode"` (`r`, `l`, `t`, as
SB3's Monitor writes it), `"is_success"` and `"outcome"`.

**Robots that leave early.** SB3 expects every slot to auto-reset after `done`, but the other
robots of that copy are still running. The slot therefore *waits*: until every robot of its copy
is done it is fed a dummy observation (all zeros) with reward 0 and `done=False`, and its actions
are ignored (`infos[slot]["waiting"] = True`). When the whole copy resets, each waiting slot
reports `done=True` once more (no `"episode"` key, not truncated), so that the dummy segment is a
zero-return episode of its own and no value is bootstrapped across it into the new episode. The
dummy segments are a small, zero-advantage share of the rollout (shorter with a smaller
`max_cycles`); the Monitor rows, `ep_rew_mean` and `success_rate` count real robot episodes only.

**Seeding.** `seed(s)` makes copy `c` reset with seed `s + c` at the next `reset()`; later
resets of a copy continue its generator, so a seeded run is reproducible.

**Stepping.** The copies are the worlds of one `mrenv.MultiRobotVectorEnv` (`self.vector`), so
one step of every copy is one batched `step` with arrays (one dynamics call, one lidar call, one
observation pass for all copies) and one `features` call for all slots; `self.envs[c]` is copy
`c`'s `MultiRobotEnv`, kept up to date by the vector env. Slot `c * num_robots + i` is row
`[c, i]` of the vector env's arrays; a copy whose last robot finished is reset inside that step
(the vector env's same-step autoreset), its final observations taken from `infos["final_obs"]`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

from baselines.features import EgoFeatures
from mrenv import OUTCOME_CODES, MultiRobotVectorEnv


class MultiRobotVecEnv(VecEnv):
    """`copies` ParallelEnvs (from `make_env()`) as one VecEnv of `copies * num_robots` slots.

    `make_env()` must return a new `mrenv.MultiRobotEnv` (not wrapped) on every call, all of one
    scenario and config. `features` turns raw observations (batched) into the policy's input and
    maps the policy's actions back (`to_env_action(obs, action)`); `"ego"` (default) uses
    `EgoFeatures`, None the raw observation and action. `monitor_file` writes one CSV row per
    robot episode, in SB3's Monitor format (readable by
    `stable_baselines3.common.monitor.load_results`).
    """

    def __init__(self, make_env: Callable[[], Any], copies: int = 1,
                 features: EgoFeatures | str | None = "ego",
                 monitor_file: str | Path | None = None) -> None:
        if copies < 1:
            raise ValueError(f"copies = {copies!r}; allowed: an int >= 1")
        envs = [make_env() for _ in range(copies)]
        if len({id(e) for e in envs}) != copies:
            raise ValueError("make_env() must build a new env on every call")
        self.vector = MultiRobotVectorEnv.from_envs(envs)
        self.envs = self.vector.envs
        env0 = self.envs[0]
        self.copies = copies
        self.num_robots = len(env0.possible_agents)
        self.agents = list(env0.possible_agents)
        if features == "ego":
            features = EgoFeatures(env0.layout)
        self.features = features
        agent0 = self.agents[0]
        obs_space = (features.observation_space if features is not None
                     else env0.observation_space(agent0))
        self._raw_size = int(np.prod(env0.observation_space(agent0).shape))
        super().__init__(copies * self.num_robots, obs_space, env0.action_space(agent0))
        n = self.num_envs
        self._obs = np.zeros((n, *obs_space.shape), dtype=np.float32)
        self._raw = np.zeros((n, self._raw_size), dtype=np.float32)
        self._alive = np.zeros(n, dtype=bool)
        self._waiting = np.zeros(n, dtype=bool)
        self._ep_return = np.zeros(n)
        self._ep_len = np.zeros(n, dtype=np.int64)
        self._contacts = np.zeros(n, dtype=np.int64)
        self._actions = np.zeros((n, 2), dtype=np.float32)
        self._arrived = OUTCOME_CODES["arrived"]
        self._t_start = time.time()
        self._writer = None
        if monitor_file is not None:
            from stable_baselines3.common.monitor import ResultsWriter

            self._writer = ResultsWriter(
                str(monitor_file),
                header={"t_start": self._t_start, "env_id": getattr(env0, "scenario_name", "")},
                extra_keys=("is_success", "outcome", "robot"),
            )

    # --- helpers ------------------------------------------------------------------------
    def _slots(self, c: int) -> range:
        return range(c * self.num_robots, (c + 1) * self.num_robots)

    def _transform(self, raw: np.ndarray) -> np.ndarray:
        if self.features is None:
            return raw.astype(np.float32)
        return self.features(raw)

    def _start_copy(self, c: int, raw: np.ndarray) -> None:
        """Copy c began a new episode with raw observations `raw` (N, D)."""
        sl = self._slots(c)
        self._raw[sl.start:sl.stop] = raw
        self._obs[sl.start:sl.stop] = self._transform(raw)
        self._alive[sl.start:sl.stop] = True
        self._waiting[sl.start:sl.stop] = False
        self._ep_return[sl.start:sl.stop] = 0.0
        self._ep_len[sl.start:sl.stop] = 0
        self._contacts[sl.start:sl.stop] = 0

    # --- VecEnv API -----------------------------------------------------------------------
    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Copy c resets with `seed + c` at the next `reset()`; returns the seed of each slot."""
        if seed is None:
            seed = int(np.random.default_rng().integers(0, np.iinfo(np.uint32).max))
        self._seeds = [seed + j // self.num_robots for j in range(self.num_envs)]
        return self._seeds

    def reset(self) -> VecEnvObs:
        n = self.num_robots
        seeds = [self._seeds[c * n] for c in range(self.copies)]
        options = next((o for o in self._options if o), None)
        obs, infos = self.vector.reset(seed=seeds, options=options)
        for c in range(self.copies):
            self._start_copy(c, obs[c])
            for j, i in zip(self._slots(c), range(n)):
                self.reset_infos[j] = self.vector.agent_info(infos, c, i)
        self._reset_seeds()
        self._reset_options()
        return self._obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float32).reshape(self.num_envs, -1)

    def step_wait(self) -> VecEnvStepReturn:
        n, nr = self.num_envs, self.num_robots
        live = self._alive.copy()
        env_act = np.zeros((n, 2), dtype=np.float32)  # rows of finished robots are ignored
        if self.features is not None:
            if live.all():
                env_act[:] = self.features.to_env_action(self._raw, self._actions)
            elif live.any():
                env_act[live] = self.features.to_env_action(self._raw[live], self._actions[live])
        else:
            env_act[live] = np.clip(self._actions[live], -1.0, 1.0)
        obs, rew, term, trunc, info = self.vector.step(env_act.reshape(self.copies, nr, 2))
        reset_mask = info.get("_final_obs")
        raw_all = obs.reshape(n, -1)
        if reset_mask is not None:  # the copies that reset: their step ended in final_obs
            raw_all = raw_all.copy()
            for c in np.flatnonzero(reset_mask):
                raw_all[c * nr:(c + 1) * nr] = info["final_obs"][c]
        stepped = np.flatnonzero(live)
        rew_f, term_f, trunc_f = rew.reshape(-1), term.reshape(-1), trunc.reshape(-1)
        contacts = (info["contacts_robot"] + info["contacts_static"]).reshape(-1)
        outcome = info["outcome"].reshape(-1)
        rewards = np.zeros(n, dtype=np.float32)
        rewards[stepped] = rew_f[stepped]
        self._ep_return[stepped] += rew_f[stepped]
        self._ep_len[stepped] += 1
        self._contacts[stepped] += contacts[stepped]
        self._raw[stepped] = raw_all[stepped]
        feats = self._transform(raw_all[stepped]) if len(stepped) else None
        if feats is not None:
            self._obs[stepped] = feats
        dones = np.zeros(n, dtype=bool)
        infos: list[dict[str, Any]] = [{} for _ in range(n)]
        zero = np.zeros(self.observation_space.shape, dtype=np.float32)
        for k, j in enumerate(stepped.tolist()):
            c, i = divmod(j, nr)
            inf = self.vector.agent_info(info, c, i)
            if term_f[j] or trunc_f[j]:
                dones[j] = True
                inf["terminal_observation"] = feats[k].copy()
                inf["TimeLimit.truncated"] = bool(trunc_f[j] and not term_f[j])
                success = outcome[j] == self._arrived and self._contacts[j] == 0
                inf["is_success"] = bool(success)
                ep = {"r": round(float(self._ep_return[j]), 6), "l": int(self._ep_len[j]),
                      "t": round(time.time() - self._t_start, 6)}
                inf["episode"] = ep
                if self._writer is not None:
                    self._writer.write_row({**ep, "is_success": int(success),
                                            "outcome": inf.get("outcome"),
                                            "robot": self.agents[i]})
                self._alive[j] = False
                self._obs[j] = zero
            infos[j] = inf
        for j in np.flatnonzero(~self._alive & ~dones).tolist():
            infos[j] = {"waiting": True}
            self._waiting[j] = True
        if reset_mask is not None:
            for c in np.flatnonzero(reset_mask).tolist():
                sl = self._slots(c)
                waited = [j for j in sl if self._waiting[j]]
                self._start_copy(c, obs[c])
                for j, i in zip(sl, range(nr)):
                    self.reset_infos[j] = self.vector.agent_info(self.vector.reset_infos, c, i)
                for j in waited:
                    dones[j] = True
                    infos[j] = {"waiting": True, "terminal_observation": zero.copy(),
                                "TimeLimit.truncated": False}
        return self._obs.copy(), rewards, dones, infos

    def close(self) -> None:
        self.vector.close()
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def _target_envs(self, indices: VecEnvIndices) -> list[Any]:
        return [self.envs[j // self.num_robots] for j in self._get_indices(indices)]
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The attribute of the ParallelEnv behind each slot."""
        return [getattr(e, attr_name) for e in self._target_envs(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for e in self._target_envs(indices):
            setattr(e, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None,
                   **method_kwargs) -> list[Any]:
        return [getattr(e, method_name)(*method_args, **method_kwargs)
                for e in self._target_envs(indices)]

    def env_is_wrapped(self, wrapper_class: type[gymnasium.Wrapper],
                       indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [e.render() for e in self.envs]
