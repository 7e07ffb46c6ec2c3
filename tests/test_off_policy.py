"""Tests of the shared goal-conditioned training loop, through GCDQN, C-learning and CRL.

The loop is where the algorithms meet the temperature and the target network: which goals the
temperature's entropy is measured on, the Polyak update, the temperature's direction, logging, and
what save/load and a missing env do to it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from stable_baselines3.common.logger import Logger

from algo_fixtures import BRIEF_TRAINING, SMALL
from sb3_stitch import CRL, GCDQN, CLearning
from sb3_stitch.common.off_policy import TEMPERATURE_GOALS

pytestmark = pytest.mark.usefixtures("one_torch_thread")

STEPS = 3  # gradient steps of the train() calls under test
BATCH = 16


def trained(algorithm, env, **kwargs: Any):
    """A model whose buffer holds about 100 transitions (``learn(100)`` already made a few updates).

    Its logger records into memory only, so the tests read what ``train`` logged.
    """
    model = algorithm("MultiInputPolicy", env, **{**BRIEF_TRAINING, **kwargs})
    model.learn(100)
    model.set_logger(Logger(folder=None, output_formats=[]))
    return model


def count_calls(monkeypatch, obj, name: str) -> list:
    """Wrap ``obj.name`` so that every call's result is appended to the returned list."""
    results, original = [], getattr(obj, name)

    def wrapper(*args, **kwargs):
        results.append(original(*args, **kwargs))
        return results[-1]

    monkeypatch.setattr(obj, name, wrapper)
    return results


def test_learn_without_a_logger_writes_into_pytests_temporary_directory(env, tmp_path_factory):
    """The conftest's log folder holds SB3's default logger: no ``SB3-<date>`` folder in the system temp."""
    model = GCDQN("MultiInputPolicy", env, **BRIEF_TRAINING)
    model.learn(10)
    folder = Path(model.logger.get_dir())
    assert folder.is_dir() and folder.is_relative_to(tmp_path_factory.getbasetemp())
    assert not folder.name.startswith("SB3-")


@pytest.mark.parametrize("value", ["fresh", "env", "", None])
def test_unknown_temperature_goals_raise_value_errors_naming_them(env, value):
    with pytest.raises(ValueError, match="temperature_goals"):
        GCDQN("MultiInputPolicy", env, temperature_goals=value, **SMALL)


@pytest.mark.parametrize("value", TEMPERATURE_GOALS)
def test_every_documented_temperature_goal_choice_trains(env, value):
    """Each choice the docstring lists is accepted, kept, saved with the model and used by train()."""
    model = trained(GCDQN, env, temperature_goals=value)
    alpha = model.policy.temperature.alpha.item()
    model.train(STEPS, batch_size=BATCH)
    assert model.temperature_goals == value and model.policy.temperature.alpha.item() != alpha


@pytest.mark.parametrize("algorithm, kwargs, n_calls", [
    # The default mixture relabels half of GCDQN's rows with random goals: their logits are reused.
    (GCDQN, {}, 0),
    # Without random rows the loss has no logits to lend, so fresh random goals are drawn.
    (GCDQN, {"goal_mixture": {"future": 1.0}}, STEPS),
    # C-learning's negatives are random stored states paired with the batch observations.
    (CLearning, {}, 0),
    (CRL, {}, STEPS),
    (GCDQN, {"temperature_goals": "fresh_random"}, STEPS),
    (CRL, {"temperature_goals": "fresh_random"}, STEPS),
    (CLearning, {"temperature_goals": "fresh_random"}, STEPS),
    (GCDQN, {"temperature_goals": "batch"}, 0),
    (CRL, {"temperature_goals": "batch"}, 0),
])
def test_fresh_random_goals_are_drawn_only_when_needed(env, monkeypatch, algorithm, kwargs, n_calls):
    model = trained(algorithm, env, **kwargs)
    calls = count_calls(monkeypatch, model.replay_buffer, "sample_goals")
    model.train(STEPS, batch_size=BATCH)
    assert len(calls) == n_calls
    assert all(goals.shape == (BATCH, 9) for goals in calls)


@pytest.mark.parametrize("temperature_batch_size", [None, 5])
@pytest.mark.parametrize("temperature_goals, kwargs", [
    ("random", {}),
    ("random", {"goal_mixture": {"future": 1.0}}),
    ("fresh_random", {}),
    ("batch", {}),
])
def test_temperature_loss_measures_the_documented_logits(env, monkeypatch, temperature_goals, kwargs,
                                                         temperature_batch_size):
    """The logits the temperature loss receives, recomputed from the batch and goals of the same step."""
    model = trained(GCDQN, env, temperature_goals=temperature_goals,
                    temperature_batch_size=temperature_batch_size, **kwargs)
    batches = count_calls(monkeypatch, model.replay_buffer, "sample")
    losses = count_calls(monkeypatch, model, "critic_loss")
    goals = count_calls(monkeypatch, model.replay_buffer, "sample_goals")
    seen: list[tuple[torch.Tensor, torch.Tensor]] = []
    temperature_loss = model.policy.temperature.loss

    def recording_loss(logits):
        batch = batches[-1]
        obs = batch.observations["observation"]
        if temperature_goals == "random" and losses[-1].random_goal_logits is not None:
            rows = batch.goal_rows("random")
            obs, goal = obs[rows], batch.observations["desired_goal"][rows]
        elif temperature_goals == "batch":
            goal = batch.observations["desired_goal"]
        else:
            goal = goals[-1]
            assert len(goal) == (temperature_batch_size or BATCH)
        # A sub-batch is the first rows of whichever pairs the temperature measures.
        obs, goal = obs[:temperature_batch_size], goal[:temperature_batch_size]
        with torch.no_grad():  # before this step's optimizer update, as the loop computes them
            seen.append((logits, model.policy.action_logits(obs, goal)))
        return temperature_loss(logits)

    monkeypatch.setattr(model.policy.temperature, "loss", recording_loss)
    model.train(2, batch_size=BATCH)
    assert len(seen) == 2
    for logits, expected in seen:
        assert not logits.requires_grad
        if temperature_batch_size is not None:
            assert len(logits) == temperature_batch_size
        torch.testing.assert_close(logits, expected)


@pytest.mark.parametrize("value", [0, -1, BRIEF_TRAINING["batch_size"] + 1, 2.5, True])
def test_bad_temperature_batch_size_raises_naming_it(env, value):
    with pytest.raises(ValueError, match="temperature_batch_size"):
        GCDQN("MultiInputPolicy", env, temperature_batch_size=value, **BRIEF_TRAINING)


def test_temperature_batch_size_survives_save_load(env, tmp_path):
    model = GCDQN("MultiInputPolicy", env, temperature_batch_size=8, **BRIEF_TRAINING)
    model.save(tmp_path / "model")
    assert GCDQN.load(tmp_path / "model", env=env).temperature_batch_size == 8


def perturbed_target(model) -> list[torch.Tensor]:
    """Move the target critic away from the online one (they start equal) and return its new values."""
    generator = torch.Generator().manual_seed(1)
    with torch.no_grad():
        for p in model.policy.critic_target.parameters():
            p.add_(torch.randn(p.shape, generator=generator))
    return [p.clone() for p in model.policy.critic_target.parameters()]


def test_polyak_update_with_a_frozen_critic_is_a_geometric_lerp(env):
    """With lr = 0 the online critic stays put, so k updates leave (1 - tau)^k of the target's offset."""
    tau = 0.25
    model = trained(GCDQN, env, learning_rate=0.0, tau=tau, policy_kwargs={"temperature_lr": 0.1})
    online = [p.clone() for p in model.policy.critic.parameters()]
    before = perturbed_target(model)
    model.train(STEPS, batch_size=BATCH)
    for p, q in zip(model.policy.critic.parameters(), online):
        torch.testing.assert_close(p, q, rtol=0, atol=0)
    for target, start, theta in zip(model.policy.critic_target.parameters(), before, online):
        torch.testing.assert_close(target, theta + (1 - tau) ** STEPS * (start - theta))


def test_one_train_call_updates_target_counter_temperature_and_logs(env, monkeypatch):
    tau = 0.25
    model = trained(GCDQN, env, tau=tau)
    before = perturbed_target(model)
    online = [p.clone() for p in model.policy.critic.parameters()]
    log_alpha, n_updates = model.policy.temperature.log_alpha.item(), model._n_updates
    model.train(1, batch_size=BATCH)
    # The target moves by tau towards the online critic after the critic's own step.
    for target, start, theta in zip(model.policy.critic_target.parameters(), before,
                                    model.policy.critic.parameters()):
        torch.testing.assert_close(target, start + tau * (theta - start))
    assert any(not torch.equal(p, q) for p, q in zip(model.policy.critic.parameters(), online))
    assert model.policy.temperature.log_alpha.item() != log_alpha

    losses = count_calls(monkeypatch, model, "critic_loss")
    temperature_losses = count_calls(monkeypatch, model.policy.temperature, "loss")
    model.train(STEPS, batch_size=BATCH)
    assert len(losses) == len(temperature_losses) == STEPS
    assert model._n_updates == n_updates + 1 + STEPS
    logged = model.logger.name_to_value
    assert logged["train/n_updates"] == model._n_updates
    assert logged["train/alpha"] == pytest.approx(model.policy.temperature.alpha.item())
    # Averages over the gradient steps of the call.
    for key, values in (("loss", [c.loss.item() for c in losses]),
                        ("temperature_loss", [loss.item() for loss in temperature_losses]),
                        ("q_mean", [c.logs["q_mean"].item() for c in losses])):
        assert logged[f"train/{key}"] == pytest.approx(np.mean(values), rel=1e-6), key


@pytest.mark.parametrize("algorithm", [CLearning, GCDQN])
def test_target_network_is_skipped_without_bootstrapping(env, algorithm):
    """Monte-Carlo targets never read a target critic: none is built, so none is Polyak-updated."""
    model = trained(algorithm, env, target="mc", tau=0.5)
    assert not model.uses_target_network
    assert model.policy.critic_target is None
    model.train(STEPS, batch_size=BATCH)  # no Polyak step to take
    with pytest.raises(RuntimeError, match="without a target critic"):
        model.policy.action_values(torch.zeros(1, 9, dtype=torch.uint8), torch.zeros(1, 9, dtype=torch.uint8),
                                   target=True)


@pytest.mark.parametrize("temperature_lr, expected", [(None, "schedule"), (0.02, 0.02)])
def test_temperature_learning_rate_follows_the_schedule_unless_fixed(env, temperature_lr, expected):
    model = trained(GCDQN, env, learning_rate=lambda progress: 1e-3 * progress,
                    policy_kwargs={"temperature_lr": temperature_lr})
    model._current_progress_remaining = 0.25
    model.train(1, batch_size=BATCH)
    critic_lr = model.policy.optimizer.param_groups[0]["lr"]
    temperature_lr_now = model.policy.temperature_optimizer.param_groups[0]["lr"]
    assert critic_lr == pytest.approx(2.5e-4)
    assert temperature_lr_now == pytest.approx(critic_lr if expected == "schedule" else expected)


@pytest.mark.parametrize("init_alpha", [1.0, 1e-3])
def test_temperature_moves_towards_the_target_entropy(env, init_alpha):
    """A fresh critic's logits are nearly flat: at alpha = 1 the policy is almost uniform (entropy above
    the 1.1-nat target), at alpha = 1e-3 almost greedy (below it), so alpha must fall or rise.

    The entropies are compared on the initial logits: the critic changes too during ``learn``.
    """
    model = GCDQN("MultiInputPolicy", env, **BRIEF_TRAINING,
                  policy_kwargs={"init_alpha": init_alpha, "temperature_lr": 0.01})
    temperature = model.policy.temperature
    obs = torch.as_tensor(np.stack([env.observation_space["observation"].sample() for _ in range(64)]))
    goals = torch.as_tensor(np.stack([env.observation_space["desired_goal"].sample() for _ in range(64)]))
    with torch.no_grad():
        logits = model.policy.action_logits(obs, goals)
        initial_entropy = temperature.entropy(logits).mean().item()
    above = initial_entropy > temperature.target_entropy
    assert above == (init_alpha == 1.0)
    model.learn(100)
    assert model._n_updates > 0
    alpha = temperature.alpha.item()
    assert (alpha < init_alpha) if above else (alpha > init_alpha)
    with torch.no_grad():
        entropy = temperature.entropy(logits).mean().item()
    assert abs(entropy - temperature.target_entropy) < abs(initial_entropy - temperature.target_entropy)


def assert_state_dicts_equal(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for key in a:
        if isinstance(a[key], dict):
            assert_state_dicts_equal(a[key], b[key])
        elif isinstance(a[key], torch.Tensor):
            torch.testing.assert_close(a[key], b[key], rtol=0, atol=0)
        else:
            assert a[key] == b[key], key


@pytest.mark.parametrize("algorithm", [GCDQN, CRL])
def test_save_load_keeps_both_optimizer_states(env, tmp_path, algorithm):
    model = trained(algorithm, env)
    model.save(tmp_path / "model")
    loaded = algorithm.load(tmp_path / "model", env=env)
    for name in ("optimizer", "temperature_optimizer"):
        state = getattr(model.policy, name).state_dict()
        assert state["state"], name  # Adam moments exist after training
        assert_state_dicts_equal(getattr(loaded.policy, name).state_dict(), state)
    assert loaded.temperature_goals == model.temperature_goals


def test_loaded_model_without_env_refuses_to_relabel_until_given_one(env, tmp_path):
    """Loaded without env, the buffer has no reward function: sampling must say so, not crash obscurely."""
    model = trained(GCDQN, env)
    model.save(tmp_path / "model")
    model.save_replay_buffer(tmp_path / "buffer")
    loaded = GCDQN.load(tmp_path / "model")
    assert loaded.env is None
    loaded.load_replay_buffer(tmp_path / "buffer")
    assert loaded.replay_buffer.size() == model.replay_buffer.size()
    loaded.set_logger(Logger(folder=None, output_formats=[]))
    with pytest.raises(RuntimeError, match="no env to relabel rewards with"):
        loaded.train(1, batch_size=BATCH)
    loaded.set_env(env)
    loaded.train(1, batch_size=BATCH)
    assert loaded._n_updates == model._n_updates + 1
