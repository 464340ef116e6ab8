"""The TorchRL adapter against the real library: specs, rollouts with robots leaving, rewards."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torchrl")

from torchrl.envs.utils import check_env_specs  # noqa: E402

import mrenv  # noqa: E402
from baselines.goal_seeking import GoalSeekingPolicy  # noqa: E402
from mrenv.integrations.torchrl import GROUP, base_env, make_env  # noqa: E402


def goal_seeking_policy(env):
    """A TorchRL policy (td -> td): goal seeking for the robots still in the episode."""
    pol = GoalSeekingPolicy(base_env(env).layout)

    def act(td):
        obs = td[GROUP, "observation"].numpy()
        mask = td[GROUP, "mask"].numpy()
        out = np.zeros((len(obs), 2), dtype=np.float32)
        for i in np.flatnonzero(mask):
            out[i] = pol.act(obs[i])
        td[GROUP, "action"] = torch.from_numpy(out)
        return td

    return act


@pytest.mark.parametrize("return_state", [False, True])
def test_check_env_specs(return_state):
    env = make_env("intersection", num_robots=3, max_cycles=30, return_state=return_state,
                   seed=0)
    check_env_specs(env, seed=1)
    assert env.group_map == {GROUP: ["robot_0", "robot_1", "robot_2"]}
    assert ("state" in env.observation_spec.keys()) == return_state


def test_rollout_with_robots_leaving_runs_and_resets():
    # doorway with collision_terminates: goal seeking (no avoidance) sends robots into each
    # other and through the door, so they leave one by one; the team resets (at the latest at
    # max_cycles)
    env = make_env("doorway", collision_terminates=True, max_cycles=80, seed=0)
    td = env.rollout(200, policy=goal_seeking_policy(env), break_when_any_done=False)
    assert td.batch_size == (200,)
    nxt = td["next"]
    mask, done = nxt[GROUP, "mask"], nxt[GROUP, "done"].squeeze(-1)
    assert (~mask).any() and mask.any()
    # per-robot done: some robot is done while the team is not
    partial = done.any(-1) & ~nxt["done"].squeeze(-1)
    assert partial.any()
    # the root done is the all-done of the robots; the env then resets
    team_done = nxt["done"].squeeze(-1)
    assert torch.equal(team_done, done.all(-1))
    assert team_done.sum() >= 2
    after = torch.nonzero(team_done).flatten()[:-1] + 1
    assert td[GROUP, "mask"][after].all()
    # a robot that left before a step gets reward 0 and a zero observation from it; on the step
    # it leaves it still gets its reward and its terminal observation
    gone = ~td[GROUP, "mask"]
    assert gone.any()
    assert (nxt[GROUP, "reward"].squeeze(-1)[gone] == 0).all()
    assert (nxt[GROUP, "observation"][gone] == 0).all()
    leaving = td[GROUP, "mask"] & ~mask
    assert (nxt[GROUP, "observation"][leaving] != 0).any(-1).all()


def test_rewards_equal_the_raw_env():
    cfg = {"num_robots": 4, "collision_terminates": True, "max_cycles": 300}
    env = make_env("intersection", **cfg)
    td0 = env.reset(seed=5)
    torch.manual_seed(0)
    td = env.rollout(250, auto_reset=False, tensordict=td0, break_when_any_done=True)
    raw = mrenv.parallel_env("intersection", **cfg)
    obs, _ = raw.reset(seed=5)
    np.testing.assert_array_equal(td[GROUP, "observation"][0].numpy(),
                                  np.stack([obs[a] for a in raw.possible_agents]))
    actions = td[GROUP, "action"].numpy()
    rewards = td["next", GROUP, "reward"].squeeze(-1).numpy()
    term = td["next", GROUP, "terminated"].squeeze(-1).numpy()
    left = 0
    for k in range(len(actions)):
        active = list(raw.agents)
        _, rew, te, _, _ = raw.step({a: actions[k, i] for i, a in enumerate(raw.possible_agents)
                                     if a in active})
        for i, a in enumerate(raw.possible_agents):
            if a in active:
                assert rewards[k, i] == pytest.approx(rew[a], abs=1e-6), (k, a)
                assert term[k, i] == te[a]
            else:
                assert rewards[k, i] == 0.0
        left += len(active) - len(raw.agents)
    assert left > 0  # robots left during the comparison


def test_return_state_puts_state_in_the_tensordict():
    env = make_env("doorway", return_state=True, max_cycles=20, seed=0)
    td = env.rollout(20, break_when_any_done=False)
    inner = base_env(env)
    assert td["state"].shape == (20, inner.state_layout.size)
    assert td["next", "state"].shape == (20, inner.state_layout.size)
    np.testing.assert_array_equal(td["next", "state"][-1].numpy(), inner.state())
    low, high = inner.state_space.low, inner.state_space.high
    s = td["next", "state"].numpy()
    assert (s >= low).all() and (s <= high).all()


def test_infos_are_flat_numbers():
    env = make_env("intersection", num_robots=2, max_cycles=5, seed=0)
    td = env.rollout(5, break_when_any_done=False)
    keys = set(td["next", GROUP, "info"].keys())
    assert keys == set(mrenv.FLAT_INFO_KEYS)
    # the last step truncates both robots: outcome 'timeout'
    assert (td["next", GROUP, "info", "outcome"][-1] == mrenv.OUTCOME_CODES["timeout"]).all()


def test_conflicting_options_are_refused():
    with pytest.raises(ValueError, match="info_format"):
        make_env("intersection", info_format="nested")
    with pytest.raises(ValueError, match="inactive_actions"):
        make_env("intersection", inactive_actions="raise")
