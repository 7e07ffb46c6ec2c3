"""Tests of the learned Boltzmann temperature: entropy, the alpha loss and action sampling."""

from __future__ import annotations

import math

import pytest
import torch

from sb3_stitch.common.temperature import BoltzmannTemperature

# 0.999 quantile of the chi-square distribution with 5 degrees of freedom (six actions).
CHI2_5DOF_999 = 20.515


def test_alpha_starts_at_init_alpha_and_is_exp_log_alpha():
    temperature = BoltzmannTemperature(init_alpha=0.3)
    assert temperature.alpha.item() == pytest.approx(0.3, rel=1e-6)
    with torch.no_grad():
        temperature.log_alpha.fill_(math.log(2.0))
    assert temperature.alpha.item() == pytest.approx(2.0, rel=1e-6)


def test_entropy_matches_categorical_of_tempered_logits():
    torch.manual_seed(0)
    logits = torch.randn(7, 6) * 2
    temperature = BoltzmannTemperature(init_alpha=0.4)
    expected = torch.distributions.Categorical(logits=logits / 0.4).entropy()
    torch.testing.assert_close(temperature.entropy(logits), expected)


def test_entropy_limits_and_stability():
    temperature = BoltzmannTemperature(init_alpha=1e-3)
    uniform = torch.zeros(3, 6)
    torch.testing.assert_close(temperature.entropy(uniform), torch.full((3,), math.log(6)))
    # Logits / alpha ~ 1e7 would overflow a naive softmax; the entropy of a near one-hot policy is 0.
    peaked = torch.tensor([[1e4, 0.0, -1e4, 5.0, 3.0, 2.0]])
    entropy = temperature.entropy(peaked)
    assert torch.isfinite(entropy).all()
    assert entropy.item() == pytest.approx(0.0, abs=1e-6)


def test_loss_value_and_gradient_only_reach_log_alpha():
    torch.manual_seed(1)
    logits = torch.randn(32, 6, requires_grad=True)
    temperature = BoltzmannTemperature(init_alpha=0.7, target_entropy=1.1)
    loss = temperature.loss(logits)
    expected = (temperature.entropy(logits.detach()).mean() - 1.1) ** 2
    torch.testing.assert_close(loss, expected)
    loss.backward()
    assert logits.grad is None
    assert temperature.log_alpha.grad is not None and temperature.log_alpha.grad.abs().item() > 0


@pytest.mark.parametrize("init_alpha", [1.0, 10.0])
def test_adam_on_loss_reaches_target_entropy(init_alpha):
    torch.manual_seed(2)
    logits = torch.randn(512, 6) * 3  # entropy ~0.7 at alpha = 1, ~1.75 at alpha = 10
    temperature = BoltzmannTemperature(init_alpha=init_alpha, target_entropy=1.1)
    start = temperature.entropy(logits).mean().item()
    optimizer = torch.optim.Adam(temperature.parameters(), lr=0.05)
    for _ in range(500):
        optimizer.zero_grad()
        temperature.loss(logits).backward()
        optimizer.step()
    assert abs(start - 1.1) > 0.3  # the test starts far from the target
    assert abs(temperature.entropy(logits).mean().item() - 1.1) < 0.02


def test_loss_rejects_unreachable_target():
    temperature = BoltzmannTemperature(target_entropy=1.1)
    with pytest.raises(ValueError, match="target_entropy"):
        temperature.loss(torch.zeros(4, 3))  # ln 3 = 1.0986 < 1.1
    temperature.loss(torch.zeros(4, 4))  # ln 4 = 1.386: reachable


def test_deterministic_sample_is_argmax():
    torch.manual_seed(3)
    logits = torch.randn(5, 4, 6)
    actions = BoltzmannTemperature(init_alpha=100.0).sample(logits, deterministic=True)
    assert actions.dtype == torch.int64
    assert torch.equal(actions, logits.argmax(dim=-1))


def test_stochastic_sample_frequencies_match_tempered_softmax():
    torch.manual_seed(4)
    alpha = 0.5
    logits = torch.tensor([1.0, 0.5, 0.0, -0.5, 0.2, 0.8])
    temperature = BoltzmannTemperature(init_alpha=alpha)
    n = 20_000
    actions = temperature.sample(logits.expand(n, 6), deterministic=False)
    assert actions.shape == (n,) and actions.dtype == torch.int64
    counts = torch.bincount(actions, minlength=6).double()
    expected = torch.softmax(logits.double() / alpha, dim=0) * n
    chi2 = ((counts - expected) ** 2 / expected).sum().item()
    assert chi2 < CHI2_5DOF_999
    # The same counts are far from the untempered softmax, so ignoring alpha would fail the test.
    untempered = torch.softmax(logits.double(), dim=0) * n
    assert ((counts - untempered) ** 2 / untempered).sum().item() > 10 * CHI2_5DOF_999


def test_sample_keeps_leading_dimensions_and_does_not_track_gradients():
    logits = torch.randn(3, 4, 6, requires_grad=True)
    actions = BoltzmannTemperature().sample(logits)
    assert actions.shape == (3, 4)
    assert ((actions >= 0) & (actions < 6)).all()
    assert not actions.requires_grad


def test_distribution_is_tempered_softmax_with_detached_alpha():
    logits = torch.randn(8, 6, requires_grad=True)
    temperature = BoltzmannTemperature(init_alpha=0.25)
    distribution = temperature.distribution(logits)
    torch.testing.assert_close(distribution.probs, torch.softmax(logits / 0.25, dim=-1))
    distribution.entropy().sum().backward()
    assert logits.grad is not None and logits.grad.abs().sum() > 0
    assert temperature.log_alpha.grad is None


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"init_alpha": 0.0}, "init_alpha"),
        ({"init_alpha": -1.0}, "init_alpha"),
        ({"init_alpha": float("nan")}, "init_alpha"),
        ({"init_alpha": float("inf")}, "init_alpha"),
        ({"target_entropy": 0.0}, "target_entropy"),
        ({"target_entropy": -0.5}, "target_entropy"),
        ({"target_entropy": float("nan")}, "target_entropy"),
    ],
)
def test_bad_parameters_raise(kwargs, name):
    with pytest.raises(ValueError, match=name):
        BoltzmannTemperature(**kwargs)
