"""Tests of the MRN quasimetric and of CMD, the contrastive critic built on it."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from algo_fixtures import (BRIEF_TRAINING, LINEAR, SMALL, assert_learns_tiny_task, assert_round_trip,
                           linear_embeddings, numpy_contrastive_loss)
from sb3_stitch import CMD, CRL
from sb3_stitch.common.quasimetrics import euclidean_distances, mrn_distance
from sb3_stitch.crl.crl import contrastive_loss

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def numpy_mrn(x: np.ndarray, y: np.ndarray, n_components: int) -> float:
    """The MRN distance of two vectors, component by component, as the docstring defines it."""
    size = x.shape[-1] // n_components
    half = size // 2
    total = 0.0
    for k in range(n_components):
        xk, yk = x[k * size:(k + 1) * size], y[k * size:(k + 1) * size]
        total += np.linalg.norm(xk[:half] - yk[:half]) + max(0.0, np.max(xk[half:] - yk[half:]))
    return total / n_components


# ------------------------------------------------------------------------------------- MRN distance
def test_mrn_matches_componentwise_definition():
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=(3, 16)), rng.normal(size=(4, 16))
    expected = np.array([[numpy_mrn(a, b, 4) for b in y] for a in x])
    actual = mrn_distance(torch.as_tensor(x), torch.as_tensor(y), n_components=4)
    np.testing.assert_allclose(actual.numpy(), expected, rtol=1e-10)


def test_mrn_is_a_quasimetric_on_random_embeddings():
    torch.manual_seed(0)
    points = torch.randn(24, 64, dtype=torch.float64)
    distances = mrn_distance(points, points)
    assert torch.all(distances.diagonal() == 0)
    assert torch.all(distances >= 0)
    # d(i, k) <= d(i, j) + d(j, k) for every triple (i, j, k).
    detour = distances[:, :, None] + distances[None, :, :]
    assert torch.all(distances[:, None, :] <= detour + 1e-12)
    assert (distances - distances.T).abs().max() > 0.1


def test_mrn_broadcasts_leading_dims_and_has_finite_gradients_at_zero_distance():
    x = torch.randn(2, 5, 3, 16, requires_grad=True)
    y = x[:, :, :1].detach().clone()
    distances = mrn_distance(x, y, n_components=2)
    assert distances.shape == (2, 5, 3, 1)
    distances.sum().backward()
    assert torch.isfinite(x.grad).all()
    assert torch.all(distances[:, :, 0, 0] == 0)


def test_euclidean_distances_exact_at_zero():
    x = torch.randn(40, 8) * 100
    assert torch.all(euclidean_distances(x, x).diagonal() == 0)


@pytest.mark.parametrize("n_components", [0, 3, 2.0, True])
def test_mrn_rejects_bad_component_counts(n_components):
    with pytest.raises(ValueError, match="n_components"):
        mrn_distance(torch.zeros(2, 16), torch.zeros(2, 16), n_components)


# -------------------------------------------------------------------------------------------- CMD
def test_cmd_is_crl_with_the_mrn_energy_and_its_loss(env):
    """CMD trains with CRL's loss on e = -d(phi(s, a), psi(g)); checked against numpy with linear encoders."""
    model = CMD("MultiInputPolicy", env, loss="infonce", logsumexp_penalty=0.1, **SMALL,
                policy_kwargs={**LINEAR, "repr_dim": 8, "n_components": 2})
    assert CMD.critic_loss is CRL.critic_loss and model.policy.energy == "mrn"
    rng = np.random.default_rng(1)
    obs, goals = rng.integers(0, 12, size=(2, 5, 9), dtype=np.uint8)
    actions = rng.integers(0, 6, size=5)
    with torch.no_grad():
        logits = model.policy.energy_matrix(*map(torch.as_tensor, (obs, actions, goals)))
        loss = contrastive_loss(logits, "infonce", 0.1)
    phi, psi = linear_embeddings(model, obs, actions, goals)
    expected = -np.array([[[numpy_mrn(phi[e, i], psi[e, j], 2) for j in range(5)] for i in range(5)]
                          for e in range(2)])
    np.testing.assert_allclose(logits.numpy(), expected, rtol=1e-4, atol=1e-5)
    assert loss.item() == pytest.approx(numpy_contrastive_loss(expected, "infonce", 0.1), rel=1e-4)


def test_cmd_policy_rejects_non_quasimetric_energy_and_bad_split(env):
    with pytest.raises(ValueError, match="energy"):
        CMD("MultiInputPolicy", env, buffer_size=1000, policy_kwargs={"energy": "dot"})
    with pytest.raises(ValueError, match="repr_dim"):
        CMD("MultiInputPolicy", env, buffer_size=1000, policy_kwargs={"repr_dim": 20, "n_components": 4})


def test_cmd_save_load_round_trip(env, tmp_path):
    model = CMD("MultiInputPolicy", env, **BRIEF_TRAINING, policy_kwargs={"repr_dim": 16, "n_components": 4})
    model.learn(100)
    loaded = assert_round_trip(model, env, tmp_path / "cmd")
    assert (loaded.policy.repr_dim, loaded.policy.n_components) == (16, 4)


@pytest.mark.slow
def test_cmd_learns_the_tiny_task():
    """With its default MRN energy."""
    assert_learns_tiny_task(CMD, 12_000)
