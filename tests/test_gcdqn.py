"""Tests of goal-conditioned DQN: TD and MC targets and the loss against numpy, the temperature's reused
logits, gradient paths, defaults, input checks, env fronts, save/load and learning the tiny task."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from stable_baselines3.common.vec_env import DummyVecEnv

from algo_fixtures import (BRIEF_TRAINING, LINEAR, SMALL, assert_learns_tiny_task, assert_round_trip,
                           grid_batch, linear_outputs, set_linear_weights, tiny_task)
from envs import BoxMovingEnv, BoxMovingVecEnv
from sb3_stitch import GCDQN
from sb3_stitch.common.buffers import GOAL_SOURCES, GoalReplaySamples
from sb3_stitch.common.off_policy import CriticLoss

pytestmark = pytest.mark.usefixtures("one_torch_thread")

GAMMA = 0.9
BATCH_SIZE = 6  # of the hand-built batches, unless a test needs more rows


def make_model(env, target: str) -> GCDQN:
    """A linear GCDQN whose online and target critics hold different fixed weights.

    Distinct target weights make a TD target computed from the online critic by mistake fail.
    """
    model = GCDQN("MultiInputPolicy", env, target=target, gamma=GAMMA, policy_kwargs=LINEAR, **SMALL)
    set_linear_weights(model, online_scale=0.05, target_scale=0.2)
    return model


def with_returns(batch: GoalReplaySamples, seed: int = 1) -> GoalReplaySamples:
    """The batch with nonzero sparse rewards and Monte-Carlo returns, so both targets see them."""
    rng = np.random.default_rng(seed)
    n = len(batch.actions)
    rewards = torch.as_tensor(rng.integers(0, 2, size=(n, 1)), dtype=torch.float32)
    mc_returns = torch.as_tensor(rng.uniform(0, 1 / (1 - GAMMA), size=(n, 1)), dtype=torch.float32)
    return batch._replace(rewards=rewards, mc_returns=mc_returns)


def numpy_targets(model: GCDQN, batch: GoalReplaySamples) -> np.ndarray:
    if model.target == "mc":
        return batch.mc_returns.numpy().ravel()
    next_q = linear_outputs(model.policy.critic_target, batch.next_observations["observation"].numpy(),
                     batch.next_observations["desired_goal"].numpy())
    return batch.rewards.numpy().ravel() + GAMMA * next_q.mean(axis=0).max(axis=1)


@pytest.mark.parametrize("target", ["td", "mc"])
def test_targets_and_loss_match_numpy(env, target):
    model = make_model(env, target)
    batch = with_returns(grid_batch(BATCH_SIZE))
    expected_targets = numpy_targets(model, batch)
    targets = model.td_targets(batch)
    assert targets.shape == (BATCH_SIZE,) and not targets.requires_grad
    np.testing.assert_allclose(targets.numpy(), expected_targets, rtol=1e-5, atol=1e-6)

    q = linear_outputs(model.policy.critic, batch.observations["observation"].numpy(),
                batch.observations["desired_goal"].numpy())
    q_taken = q[:, np.arange(BATCH_SIZE), batch.actions.numpy().ravel()]  # (E, B)
    result = model.critic_loss(batch)
    assert isinstance(result, CriticLoss)
    assert result.loss.item() == pytest.approx(np.mean((q_taken - expected_targets) ** 2), rel=1e-5)
    assert result.logs["q_mean"].item() == pytest.approx(q_taken.mean(), rel=1e-5, abs=1e-6)
    assert result.logs["target_mean"].item() == pytest.approx(expected_targets.mean(), rel=1e-5, abs=1e-6)


def test_td_target_bootstraps_from_the_ensemble_mean_not_each_member(env):
    """max_a' mean_e Q differs from mean_e max_a' Q once the members disagree on the best action."""
    model = make_model(env, "td")
    batch = with_returns(grid_batch(32))
    next_q = linear_outputs(model.policy.critic_target, batch.next_observations["observation"].numpy(),
                     batch.next_observations["desired_goal"].numpy())
    assert (next_q.argmax(axis=2)[0] != next_q.argmax(axis=2)[1]).any()
    wrong = batch.rewards.numpy().ravel() + GAMMA * next_q.max(axis=2).mean(axis=0)
    targets = model.td_targets(batch).numpy()
    assert np.abs(targets - wrong).max() > 1e-3
    np.testing.assert_allclose(targets, numpy_targets(model, batch), rtol=1e-5, atol=1e-6)


def test_random_goal_logits_are_the_policy_logits_of_the_random_rows(env):
    model = make_model(env, "td")
    sources = np.array([0, 1, 1, 2, 1, 3, 0, 1], dtype=np.int8)  # indices into GOAL_SOURCES
    batch = grid_batch(len(sources))._replace(goal_sources=torch.as_tensor(sources))
    rows = torch.as_tensor(np.flatnonzero(sources == GOAL_SOURCES.index("random")))
    torch.testing.assert_close(batch.goal_rows("random"), rows)
    logits = model.critic_loss(batch).random_goal_logits
    obs, goals = batch.observations["observation"], batch.observations["desired_goal"]
    with torch.no_grad():
        expected = model.policy.action_logits(obs[rows], goals[rows])
    assert logits.shape == (len(rows), 6) and not logits.requires_grad
    torch.testing.assert_close(logits, expected)


def test_random_goal_logits_are_none_without_random_rows(env):
    model = make_model(env, "td")
    batch = grid_batch(BATCH_SIZE)._replace(goal_sources=torch.tensor([0, 2, 3, 0, 2, 3], dtype=torch.int8))
    assert model.critic_loss(batch).random_goal_logits is None


@pytest.mark.parametrize("target", ["td", "mc"])
def test_gradients_reach_only_the_online_critic(env, target):
    model = make_model(env, target)
    model.critic_loss(with_returns(grid_batch(BATCH_SIZE))).loss.backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in model.policy.critic.parameters())
    if target == "td":
        assert all(p.grad is None for p in model.policy.critic_target.parameters())
    else:  # Monte-Carlo targets read no target critic, so none is built
        assert model.policy.critic_target is None
    assert model.policy.temperature.log_alpha.grad is None


@pytest.mark.parametrize("target", ["td", "mc"])
def test_defaults_follow_the_paper(env, target):
    model = GCDQN("MultiInputPolicy", env, target=target, **SMALL)
    assert (model.learning_rate, model.batch_size, model.gamma, model.tau, model.learning_starts) == (
        3e-4, 256, 0.99, 0.005, 1000)
    assert model.goal_mixture == {"future": 0.5, "random": 0.5}
    buffer_mixture = model.replay_buffer.goal_mixture
    assert {key: value for key, value in buffer_mixture.items() if value} == model.goal_mixture
    assert model.replay_buffer.compute_mc_returns == (target == "mc")
    assert model.policy.n_critics == 2 and model.policy.temperature.target_entropy == 1.1
    assert model.policy.net_arch == {"arch": "mlp", "hidden_sizes": (256, 256)}
    assert model.temperature_goals == "random"


@pytest.mark.parametrize("kwargs, name", [
    ({"target": "xyz"}, "target"),
    ({"tau": 0.0}, "tau"),
    ({"tau": 1.5}, "tau"),
    ({"gamma": 0.0}, "gamma"),
    ({"gamma": 1.0}, "gamma"),
])
def test_bad_parameters_raise_value_errors_naming_them(env, kwargs, name):
    with pytest.raises(ValueError, match=name):
        GCDQN("MultiInputPolicy", env, **kwargs, **SMALL)


def test_tau_of_one_is_allowed(env):
    assert GCDQN("MultiInputPolicy", env, tau=1.0, **SMALL).tau == 1.0


class ContinuousActionGoalEnv(gym.Env):
    """The tiny task's observations with a continuous action space (never stepped)."""

    def __init__(self) -> None:
        self.observation_space = tiny_task().make_env().observation_space
        self.action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.observation_space.sample(), 0.0, False, False, {}


class GoalEnvWithoutReward(ContinuousActionGoalEnv):
    """Goal-dict observations and discrete actions, but no compute_reward to relabel with."""

    def __init__(self) -> None:
        super().__init__()
        self.action_space = spaces.Discrete(6)


@pytest.mark.parametrize("make_env, message", [
    (lambda: gym.make("CartPole-v1"), "observation space must be a GoalEnv spaces.Dict"),
    (ContinuousActionGoalEnv, "action space must be spaces.Discrete"),
    (GoalEnvWithoutReward, "env must provide a vectorised compute_reward"),
])
def test_unsupported_spaces_are_refused_with_clear_value_errors(make_env, message):
    with pytest.raises(ValueError, match=message):
        GCDQN("MultiInputPolicy", make_env(), **SMALL)


@pytest.mark.parametrize("front", ["BoxMovingVecEnv", "DummyVecEnv", "BoxMovingEnv"])
def test_learns_on_every_env_front(front):
    task = tiny_task()
    make = {
        "BoxMovingVecEnv": lambda: task.make_vec_env("train", n_envs=2, seed=0),
        "DummyVecEnv": lambda: DummyVecEnv([task.make_env, task.make_env]),
        "BoxMovingEnv": task.make_env,  # SB3 wraps it (Monitor, DummyVecEnv)
    }[front]
    env = make()
    model = GCDQN("MultiInputPolicy", env, **BRIEF_TRAINING)
    assert isinstance(model.env, BoxMovingVecEnv if front == "BoxMovingVecEnv" else DummyVecEnv)
    if front != "BoxMovingVecEnv":
        assert isinstance(model.env.envs[0].unwrapped, BoxMovingEnv)
    model.learn(100)
    assert model.num_timesteps >= 100 and model._n_updates > 0
    assert model.policy.temperature.alpha.item() != 1.0


@pytest.mark.parametrize("target", ["td", "mc"])
def test_save_load_round_trip(env, tmp_path, target):
    model = GCDQN("MultiInputPolicy", env, target=target, **BRIEF_TRAINING)
    initial_target = [p.clone() for p in model.policy.critic_target.parameters()] if target == "td" else []
    model.learn(100)
    if target == "td":  # (MC builds no target critic)
        final_target = model.policy.critic_target.parameters()
        assert any(not torch.equal(a, b) for a, b in zip(initial_target, final_target))
    loaded = assert_round_trip(model, env, tmp_path / "gcdqn")
    assert (loaded.target, loaded.goal_mixture) == (target, model.goal_mixture)
    assert loaded.replay_buffer.compute_mc_returns == (target == "mc")
    pairs = [(loaded.policy.critic, model.policy.critic)]
    if target == "td":
        pairs.append((loaded.policy.critic_target, model.policy.critic_target))
    else:
        assert loaded.policy.critic_target is None
    for online, target_copy in pairs:
        for a, b in zip(online.parameters(), target_copy.parameters()):
            torch.testing.assert_close(a, b, rtol=0, atol=0)


@pytest.mark.slow
@pytest.mark.parametrize("target, total_timesteps", [("td", 16_000), ("mc", 20_000)])
def test_learns_the_tiny_task(target, total_timesteps):
    """TD reaches ~70% at 16k steps and MC ~50% at 20k for seeds 0 to 2 (the bar is 30%)."""
    assert_learns_tiny_task(GCDQN, total_timesteps, target=target)
