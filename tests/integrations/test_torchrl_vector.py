"""The batched TorchRL env on mrenv.vector_env: specs, partial resets, identity with K envs."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torchrl")

from torchrl.envs.utils import check_env_specs  # noqa: E402

import mrenv  # noqa: E402
from baselines.goal_seeking import GoalSeekingPolicy  # noqa: E402
from mrenv.integrations.torchrl import GROUP  # noqa: E402
from mrenv.integrations.torchrl_vector import (  # noqa: E402
    INFO_KEYS,
    base_vector_env,
    make_vector_env,
)

CFG = dict(num_robots=3, max_cycles=40, collision_terminates=True)


def seeking_policy(env, noise=0.4, seed=0):
    """Goal seeking plus noise for every robot still in its world (a td -> td policy)."""
    pol = GoalSeekingPolicy(base_vector_env(env).layout)
    rng = np.random.default_rng(seed)

    def act(td):
        obs = td[GROUP, "observation"].numpy()
        mask = td[GROUP, "mask"].numpy()
        out = np.zeros(obs.shape[:2] + (2,), dtype=np.float32)
        for k, i in zip(*np.nonzero(mask)):
            a = pol.act(obs[k, i]) + rng.normal(0.0, noise, 2)
            out[k, i] = np.clip(a, -1.0, 1.0)
        td[GROUP, "action"] = torch.from_numpy(out)
        return td
    return act


def test_specs_and_shapes():
    env = make_vector_env("intersection", num_envs=3, seed=0, **CFG)
    check_env_specs(env)
    td = env.reset()
    d = base_vector_env(env).layout.size
    assert td.batch_size == (3,)
    assert td[GROUP, "observation"].shape == (3, 3, d)
    assert td[GROUP, "mask"].all() and not td["done"].any()
    assert set(td[GROUP, "info"].keys()) == set(INFO_KEYS)
    env.close()


def test_rollout_with_partial_resets_matches_separate_envs():
    """A rollout with `break_when_any_done=False` (TorchRL resets finished worlds through its
    `_reset` mask) gives world k exactly the episodes of a parallel_env seeded with 4 + k."""
    k, steps = 3, 120
    env = make_vector_env("intersection", num_envs=k, seed=4, **CFG)
    td = env.rollout(steps, policy=seeking_policy(env), break_when_any_done=False)
    assert td.batch_size == (k, steps)
    envs = [mrenv.parallel_env("intersection", **CFG) for _ in range(k)]
    obs = [e.reset(seed=4 + j)[0] for j, e in enumerate(envs)]
    resets = 0
    for t in range(steps):
        for j, e in enumerate(envs):
            row = td[j, t]
            if t > 0 and td[j, t - 1]["next", "done"].item():  # TorchRL reset world j
                resets += 1
                obs[j], _ = e.reset()
            mask = row[GROUP, "mask"].numpy()
            assert mask.tolist() == [a in e.agents for a in e.possible_agents]
            for a in e.agents:
                np.testing.assert_array_equal(obs[j][a], row[GROUP, "observation"][
                    e.agent_index[a]].numpy())
            act = row[GROUP, "action"].numpy()
            stepping = list(e.agents)
            o, r, te, tr, _ = e.step({a: act[e.agent_index[a]] for a in stepping})
            nxt = row["next", GROUP]
            for a in stepping:
                i = e.agent_index[a]
                assert nxt["reward"][i, 0].item() == pytest.approx(r[a], rel=1e-6, abs=1e-6)
                assert nxt["terminated"][i, 0].item() == te[a]
                assert nxt["truncated"][i, 0].item() == tr[a]
                np.testing.assert_array_equal(o[a], nxt["observation"][i].numpy())
            left = [i for i, a in enumerate(e.possible_agents) if a not in stepping]
            assert nxt["done"][left].all() and (nxt["reward"][left] == 0).all()
            assert row["next", "done"].item() == (not e.agents)
            obs[j] = o
    assert resets >= k
    env.close()
