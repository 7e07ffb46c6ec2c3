"""Tests of C-learning: TD and MC classifier losses against numpy, gradient paths, save/load, learning."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from algo_fixtures import (BRIEF_TRAINING, LINEAR, SMALL, assert_learns_tiny_task, assert_round_trip,
                           grid_batch, linear_outputs, log_sigmoid, set_linear_weights)
from sb3_stitch import CLearning
from sb3_stitch.common.buffers import GoalReplaySamples

pytestmark = pytest.mark.usefixtures("one_torch_thread")

GAMMA = 0.9
BATCH_SIZE = 6  # of the hand-built batches, unless a test needs more rows


def make_model(env, target: str, weighting: str = "self_normalized") -> CLearning:
    """A linear C-learning model with fixed online and target weights and a near-zero temperature.

    The target weights are large so that the [-10, 20] logit clip and the ratio clip are exercised; the
    tiny temperature makes the Boltzmann sample a' the argmax, which numpy can reproduce.
    """
    model = CLearning("MultiInputPolicy", env, target=target, weighting=weighting, gamma=GAMMA,
                      policy_kwargs=LINEAR, **SMALL)
    set_linear_weights(model, online_scale=0.05, target_scale=1.0)
    with torch.no_grad():
        model.policy.temperature.log_alpha.fill_(-30.0)
    return model


def numpy_terms(model: CLearning, batch: GoalReplaySamples) -> tuple[np.ndarray, np.ndarray]:
    """The positive and negative terms of the issue's formulas, from the weights alone."""
    obs = batch.observations["observation"].numpy()
    next_obs = batch.next_observations["observation"].numpy()
    goals = batch.observations["desired_goal"].numpy()
    negatives = np.roll(batch.next_observations["achieved_goal"].numpy(), 1, axis=0)
    rows, actions = np.arange(len(obs)), batch.actions.numpy().ravel()
    positive_logits = linear_outputs(model.policy.critic, obs, goals)[:, rows, actions]
    negative_logits = linear_outputs(model.policy.critic, obs, negatives)[:, rows, actions]
    negative = log_sigmoid(-negative_logits)
    if model.target == "mc":
        return log_sigmoid(positive_logits), negative
    next_actions = linear_outputs(model.policy.critic, next_obs, negatives).mean(axis=0).argmax(axis=1)
    target_logits = linear_outputs(model.policy.critic_target, next_obs, negatives)[:, rows, next_actions]
    target_logits = np.clip(target_logits, -10, 20)
    odds = np.exp(target_logits.min(axis=0))
    if model.weighting == "self_normalized":
        weights = odds / odds.mean()
    else:
        weights = np.minimum(odds, 1 / (1 - GAMMA))
    positive = (1 - GAMMA) * log_sigmoid(positive_logits) + GAMMA * weights * log_sigmoid(negative_logits)
    return positive, negative


@pytest.mark.parametrize("target, weighting",
                         [("td", "self_normalized"), ("td", "ratio"), ("mc", "self_normalized")])
def test_loss_matches_numpy(env, target, weighting):
    model = make_model(env, target, weighting)
    batch = grid_batch(BATCH_SIZE)
    positive, negative = numpy_terms(model, batch)
    actual_positive, actual_negative, _ = model.classifier_terms(batch)
    np.testing.assert_allclose(actual_positive.detach().numpy(), positive, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(actual_negative.detach().numpy(), negative, rtol=1e-5, atol=1e-6)
    loss = model.critic_loss(batch).loss
    assert loss.item() == pytest.approx(-np.mean(positive + negative), rel=1e-5)


def test_ratio_weights_are_clipped_and_self_normalized_weights_average_one(env):
    batch = grid_batch(32)
    negatives = torch.roll(batch.next_observations["achieved_goal"], 1, 0)
    next_obs = batch.next_observations["observation"]
    ratio = make_model(env, "td", "ratio").negative_weights(next_obs, negatives)
    assert ratio.max().item() == pytest.approx(1 / (1 - GAMMA)) and ratio.min() < 1 / (1 - GAMMA)
    normalized = make_model(env, "td").negative_weights(next_obs, negatives)
    assert normalized.mean().item() == pytest.approx(1.0)


def test_td_mc_switch_changes_exactly_the_positive_term(env):
    batch = grid_batch(BATCH_SIZE)
    td_positive, td_negative, _ = make_model(env, "td").classifier_terms(batch)
    mc_positive, mc_negative, _ = make_model(env, "mc").classifier_terms(batch)
    torch.testing.assert_close(td_negative, mc_negative)
    assert (td_positive - mc_positive).abs().min() > 0


def test_gradients_reach_only_the_online_critic(env):
    model = make_model(env, "td")
    batch = grid_batch(BATCH_SIZE)
    weights = model.negative_weights(batch.next_observations["observation"],
                                     torch.roll(batch.next_observations["achieved_goal"], 1, 0))
    assert not weights.requires_grad
    loss = model.critic_loss(batch).loss
    loss.backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in model.policy.critic.parameters())
    assert all(p.grad is None for p in model.policy.critic_target.parameters())
    assert model.policy.temperature.log_alpha.grad is None


@pytest.mark.parametrize("target, mixture", [("td", {"next": 1.0}), ("mc", {"future": 1.0})])
def test_defaults_follow_the_issue_and_paper(env, target, mixture):
    model = CLearning("MultiInputPolicy", env, target=target, **SMALL)
    assert model.goal_mixture == mixture
    assert {key: value for key, value in model.replay_buffer.goal_mixture.items() if value} == mixture
    assert model.uses_target_network == (target == "td")
    assert (model.learning_rate, model.batch_size, model.gamma, model.weighting) == (3e-4, 256, 0.99,
                                                                                     "self_normalized")
    assert model.policy.n_critics == 2 and model.policy.temperature.target_entropy == 1.1
    override = CLearning("MultiInputPolicy", env, target=target, goal_mixture={"future": 0.5, "random": 0.5},
                         **SMALL)
    assert override.goal_mixture == {"future": 0.5, "random": 0.5}


@pytest.mark.parametrize("kwargs, name",
                         [({"target": "q"}, "target"), ({"weighting": "clipped"}, "weighting")])
def test_bad_parameters_raise_value_errors_naming_them(env, kwargs, name):
    with pytest.raises(ValueError, match=name):
        CLearning("MultiInputPolicy", env, **kwargs, **SMALL)


@pytest.mark.parametrize("target", ["td", "mc"])
def test_save_load_round_trip_and_target_updates(env, tmp_path, target):
    model = CLearning("MultiInputPolicy", env, target=target, weighting="ratio", **BRIEF_TRAINING)
    if target == "td":
        initial_target = [p.clone() for p in model.policy.critic_target.parameters()]
        model.learn(100)
        final_target = model.policy.critic_target.parameters()
        assert any(not torch.equal(a, b) for a, b in zip(initial_target, final_target))  # Polyak-updated
    else:  # MC does not bootstrap: no target critic at all
        model.learn(100)
        assert model.policy.critic_target is None
    loaded = assert_round_trip(model, env, tmp_path / "clearning")
    assert (loaded.target, loaded.weighting, loaded.goal_mixture) == (target, "ratio", model.goal_mixture)


@pytest.mark.slow
@pytest.mark.parametrize("target", ["td", "mc"])
def test_learns_the_tiny_task(target):
    """Both targets learn the tiny task within the same budget."""
    assert_learns_tiny_task(CLearning, 32_000, target=target)
