"""Tests of GC-QR-DQN: the quantile critic's conventions, its target and loss, save/load and learning."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from algo_fixtures import (BRIEF_TRAINING, LINEAR, SMALL, assert_learns_tiny_task, assert_round_trip,
                           grid_batch, linear_outputs, set_linear_weights)
from sb3_contrib.common.utils import quantile_huber_loss

from envs import make_task
from sb3_stitch import GCQRDQN, ConfigError
from sb3_stitch.common.buffers import GoalReplaySamples

GAMMA = 0.9
N_QUANTILES = 5


def make_model(env) -> GCQRDQN:
    """A linear GC-QR-DQN whose online and target critics hold different fixed weights."""
    model = GCQRDQN("MultiInputPolicy", env, gamma=GAMMA, **SMALL,
                    policy_kwargs={**LINEAR, "n_quantiles": N_QUANTILES})
    set_linear_weights(model, online_scale=0.1, target_scale=0.3)
    return model


def rewarded_batch(batch_size: int) -> GoalReplaySamples:
    """:func:`grid_batch` with random rewards and some terminal rows, so the target's every term counts."""
    generator = torch.Generator().manual_seed(2)
    batch = grid_batch(batch_size)
    return batch._replace(rewards=torch.randint(0, 2, (batch_size, 1), generator=generator).float(),
                          dones=torch.randint(0, 2, (batch_size, 1), generator=generator).float())


def quantiles_of(network, obs: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """(E, B, n_quantiles, n_actions) quantiles of a linear network, QR-DQN's output layout per member."""
    outputs = linear_outputs(network, obs, goals)
    return outputs.reshape(*outputs.shape[:2], N_QUANTILES, -1)


def test_quantiles_follow_qrdqns_layout_and_act_on_their_mean(env):
    model = make_model(env)
    batch = grid_batch(8)
    obs, goals = (batch.observations[key] for key in ("observation", "desired_goal"))
    quantiles = model.policy.quantiles(obs, goals).detach()
    assert quantiles.shape == (2, 8, N_QUANTILES, 6)
    expected = quantiles_of(model.policy.critic, obs.numpy(), goals.numpy())
    np.testing.assert_allclose(quantiles.numpy(), expected, rtol=1e-5, atol=1e-5)
    logits = model.policy.action_logits(obs, goals).detach().numpy()
    np.testing.assert_allclose(logits, expected.mean(axis=(0, 2)), rtol=1e-5, atol=1e-5)
    greedy = model.predict({"observation": obs.numpy(), "achieved_goal": obs.numpy(),
                            "desired_goal": goals.numpy()}, deterministic=True)[0]
    np.testing.assert_array_equal(greedy, expected.mean(axis=(0, 2)).argmax(axis=1))


def test_loss_is_sb3_contribs_quantile_huber_loss_towards_the_greedy_target(env):
    model = make_model(env)
    batch = rewarded_batch(32)
    obs, next_obs, goals = (batch.observations["observation"].numpy(),
                            batch.next_observations["observation"].numpy(),
                            batch.observations["desired_goal"].numpy())
    # The target: the ensemble-mean target quantiles of the action with the largest mean.
    next_quantiles = quantiles_of(model.policy.critic_target, next_obs, goals).mean(axis=0)
    greedy = next_quantiles.mean(axis=1).argmax(axis=1)
    rewards, dones = batch.rewards.numpy(), batch.dones.numpy()
    targets = rewards + GAMMA * (1 - dones) * next_quantiles[np.arange(32), :, greedy]
    np.testing.assert_allclose(model.target_quantiles(batch).numpy(), targets, rtol=1e-5, atol=1e-5)
    taken = quantiles_of(model.policy.critic, obs, goals)[:, np.arange(32), :, batch.actions.view(-1).numpy()]
    # (advanced indexing puts the batch axis first: (B, E, N) -> (E, B, N))
    taken = np.transpose(taken, (1, 0, 2))
    expected = np.mean([quantile_huber_loss(torch.as_tensor(member), torch.as_tensor(targets)).item()
                        for member in taken])
    assert model.critic_loss(batch).loss.item() == pytest.approx(expected, rel=1e-5)


def test_terminal_rows_target_their_reward(env):
    model = make_model(env)
    batch = rewarded_batch(16)._replace(dones=torch.ones(16, 1))
    targets = model.target_quantiles(batch)
    torch.testing.assert_close(targets, batch.rewards.expand(-1, N_QUANTILES))


@pytest.mark.parametrize("n_quantiles", [0, -3, 2.5, True, "8"])
def test_bad_n_quantiles_is_a_config_error(env, n_quantiles):
    with pytest.raises(ConfigError, match=r"n_quantiles must be an integer >= 1 \(QR-DQN uses 200\), got"):
        GCQRDQN("MultiInputPolicy", env, policy_kwargs={"n_quantiles": n_quantiles}, **SMALL)


def test_one_quantile_builds_a_q_network(env):
    model = GCQRDQN("MultiInputPolicy", env, policy_kwargs={"n_quantiles": 1}, **SMALL)
    assert model.policy.quantiles(*(torch.zeros(3, 9, dtype=torch.uint8),) * 2).shape == (2, 3, 1, 6)


def test_save_load_round_trip(env, tmp_path):
    model = GCQRDQN("MultiInputPolicy", env, **BRIEF_TRAINING, policy_kwargs={"n_quantiles": 7})
    initial_target = [p.clone() for p in model.policy.critic_target.parameters()]
    model.learn(100)
    assert any(not torch.equal(a, b) for a, b in zip(initial_target, model.policy.critic_target.parameters()))
    loaded = assert_round_trip(model, env, tmp_path / "gcqrdqn")
    assert loaded.policy.n_quantiles == 7 and loaded.goal_mixture == {"future": 0.5, "random": 0.5}
    for network in ("critic", "critic_target"):
        pairs = zip(getattr(loaded.policy, network).parameters(), getattr(model.policy, network).parameters())
        for a, b in pairs:
            torch.testing.assert_close(a, b, rtol=0, atol=0)


@pytest.mark.slow
def test_learns_4x4_without_stitching():
    """4 quantiles lift seed 0 from ~2% (uniform) to ~27% train success at 40k steps on 4x4, 1 box."""
    assert_learns_tiny_task(GCQRDQN, 40_000, policy_kwargs={"n_quantiles": 4}, threshold=0.2,
                            task=make_task("no_stitching", grid_size=4, n_boxes=1))
