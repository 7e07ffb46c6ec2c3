"""Tests of GCBC: its cross-entropy on relabeled goals, its fixed temperature, acting, save/load, learning."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from algo_fixtures import (BRIEF_TRAINING, LINEAR, SMALL, assert_learns_tiny_task, assert_round_trip,
                           grid_batch)

from sb3_stitch import GCBC, ConfigError


def linear_model(env, n_critics: int = 2) -> GCBC:
    """A linear GCBC ensemble with fixed random weights large enough to make its policy far from uniform."""
    model = GCBC("MultiInputPolicy", env, policy_kwargs={**LINEAR, "n_critics": n_critics}, **SMALL)
    generator = torch.Generator().manual_seed(0)
    layer = model.policy.actor.layers[0]
    with torch.no_grad():
        layer.weight.copy_(torch.randn(layer.weight.shape, generator=generator) * 0.1)
        layer.bias.copy_(torch.randn(layer.bias.shape, generator=generator))
    return model


def numpy_logits(model: GCBC, obs: np.ndarray, goals: np.ndarray) -> np.ndarray:
    layer = model.policy.actor.layers[0]
    inputs = np.concatenate([obs, goals], axis=1).astype(np.float64)
    return inputs @ layer.weight.detach().numpy().astype(np.float64) + layer.bias.detach().numpy()


def test_loss_is_the_members_cross_entropy_of_the_buffer_actions(env):
    model = linear_model(env)
    batch = grid_batch(32)
    logits = numpy_logits(model, batch.observations["observation"].numpy(),
                          batch.observations["desired_goal"].numpy())
    log_probs = logits - np.log(np.exp(logits).sum(axis=2, keepdims=True))
    expected = -log_probs[:, np.arange(32), batch.actions.view(-1).numpy()].mean()
    assert model.critic_loss(batch).loss.item() == pytest.approx(expected, rel=1e-5)


def test_defaults_clone_future_goals_with_one_network_and_no_target(env):
    model = GCBC("MultiInputPolicy", env, **SMALL)
    assert model.goal_mixture == {"future": 1.0} and model.policy.n_critics == 1
    assert not hasattr(model.policy, "critic_target") and not model.learns_temperature


def test_training_fits_the_actions_and_leaves_the_temperature_at_init_alpha(env):
    model = GCBC("MultiInputPolicy", env, **{**BRIEF_TRAINING, "learning_rate": 1e-2},
                 policy_kwargs={"init_alpha": 0.5})
    model.learn(100)
    batch = model.replay_buffer.sample(64, env=None)
    before = model.critic_loss(batch).loss.item()
    model.train(gradient_steps=20, batch_size=64)
    assert model.policy.temperature.alpha.item() == pytest.approx(0.5)
    assert "train/temperature_loss" not in model.logger.name_to_value
    assert model.critic_loss(batch).loss.item() < before


def test_predict_samples_the_cloned_policy_or_takes_its_argmax(env):
    model = linear_model(env, n_critics=1)
    obs = {key: np.repeat(space.sample()[None], 20_000, axis=0)
           for key, space in env.observation_space.items()}
    logits = numpy_logits(model, obs["observation"][:1], obs["desired_goal"][:1])[0, 0]
    probs = np.exp(logits - logits.max()) / np.exp(logits - logits.max()).sum()
    assert probs.max() > 0.3  # far from uniform, so a sampler ignoring the logits fails
    torch.manual_seed(0)
    actions = model.predict(obs, deterministic=False)[0]
    np.testing.assert_allclose(np.bincount(actions, minlength=6) / len(actions), probs, atol=0.015)
    assert set(model.predict(obs, deterministic=True)[0]) == {probs.argmax()}


def test_a_temperature_learning_rate_is_refused(env):
    with pytest.raises(ConfigError, match="temperature_lr must be None for GCBC"):
        GCBC("MultiInputPolicy", env, policy_kwargs={"temperature_lr": 3e-3}, **SMALL)


def test_save_load_round_trip(env, tmp_path):
    model = GCBC("MultiInputPolicy", env, **BRIEF_TRAINING, policy_kwargs={"n_critics": 2})
    model.learn(100)
    loaded = assert_round_trip(model, env, tmp_path / "gcbc")
    assert loaded.policy.n_critics == 2 and loaded.goal_mixture == {"future": 1.0}
    for a, b in zip(loaded.policy.actor.parameters(), model.policy.actor.parameters()):
        torch.testing.assert_close(a, b, rtol=0, atol=0)


@pytest.mark.slow
def test_learns_the_tiny_task():
    """Cloning its own relabeled experience (GCSL) lifts seed 0 from ~5% (uniform) to ~16% at 48k steps.

    gamma 0.99 sets the future goals' law: the smoke tests' 0.9 relabels too near (~5% at 32k).
    """
    assert_learns_tiny_task(GCBC, 48_000, threshold=0.1, gamma=0.99)
