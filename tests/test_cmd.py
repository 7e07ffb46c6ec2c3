"""Tests of the MRN quasimetric and of CMD, the contrastive critic built on it."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from envs import make_task
from sb3_stitch import CMD, CRL, evaluate_stitching
from sb3_stitch.common.quasimetrics import euclidean_distances, mrn_distance
from sb3_stitch.crl.crl import contrastive_loss


@pytest.fixture(autouse=True)
def _one_intra_op_thread():
    """One torch thread: the tensors are tiny and parallel test workers would oversubscribe the cores."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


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
@pytest.fixture(scope="module")
def env():
    return make_task("no_stitching", grid_size=3, n_boxes=1).make_vec_env("train", n_envs=2, seed=0)


def test_cmd_is_crl_with_the_mrn_energy_and_its_loss(env):
    """CMD trains with CRL's loss on e = -d(phi(s, a), psi(g)); checked against numpy with linear encoders."""
    model = CMD("MultiInputPolicy", env, loss="infonce", logsumexp_penalty=0.1, buffer_size=1000, seed=0,
                policy_kwargs={"net_arch": {"arch": "mlp", "hidden_sizes": ()}, "repr_dim": 8,
                               "n_components": 2})
    assert CMD.critic_loss is CRL.critic_loss and model.policy.energy == "mrn"
    rng = np.random.default_rng(1)
    obs, goals = rng.integers(0, 12, size=(2, 5, 9), dtype=np.uint8)
    actions = rng.integers(0, 6, size=5)
    phi_layer, psi_layer = model.policy.phi.layers[0], model.policy.psi.layers[0]
    with torch.no_grad():
        logits = model.policy.energy_matrix(*map(torch.as_tensor, (obs, actions, goals)))
        loss = contrastive_loss(logits, "infonce", 0.1)
    phi_inputs = np.concatenate([obs, np.eye(6)[actions]], axis=1)
    phi = phi_inputs @ phi_layer.weight.detach().numpy() + phi_layer.bias.detach().numpy()
    psi = goals.astype(np.float64) @ psi_layer.weight.detach().numpy() + psi_layer.bias.detach().numpy()
    expected = -np.array([[[numpy_mrn(phi[e, i], psi[e, j], 2) for j in range(5)] for i in range(5)]
                          for e in range(2)])
    np.testing.assert_allclose(logits.numpy(), expected, rtol=1e-4, atol=1e-5)
    lse = np.log(np.exp(expected).sum(axis=2))
    expected_loss = -np.mean(np.diagonal(expected, axis1=1, axis2=2) - lse) + 0.1 * np.mean(lse ** 2)
    assert loss.item() == pytest.approx(expected_loss, rel=1e-4)


def test_cmd_policy_rejects_non_quasimetric_energy_and_bad_split(env):
    with pytest.raises(ValueError, match="energy"):
        CMD("MultiInputPolicy", env, buffer_size=1000, policy_kwargs={"energy": "dot"})
    with pytest.raises(ValueError, match="repr_dim"):
        CMD("MultiInputPolicy", env, buffer_size=1000, policy_kwargs={"repr_dim": 20, "n_components": 4})


def test_cmd_save_load_round_trip(env, tmp_path):
    model = CMD("MultiInputPolicy", env, batch_size=16, learning_starts=40, train_freq=10, gradient_steps=5,
                buffer_size=400, seed=0, policy_kwargs={"repr_dim": 16, "n_components": 4})
    model.learn(100)
    model.save(tmp_path / "cmd")
    loaded = CMD.load(tmp_path / "cmd", env=env)
    assert (loaded.policy.repr_dim, loaded.policy.n_components) == (16, 4)
    assert loaded.policy.temperature.alpha.item() == model.policy.temperature.alpha.item() != 1.0
    obs = {key: np.stack([space.sample() for _ in range(8)]) for key, space in env.observation_space.items()}
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0],
                                  model.predict(obs, deterministic=True)[0])


# A budget of seconds: a short horizon (the 3x3 task takes about ten steps) separates positives from
# negatives faster than gamma = 0.99, and one-hot cells make "same content" an easy feature.
SMOKE_KWARGS = {"batch_size": 64, "learning_rate": 1e-3, "gamma": 0.9, "learning_starts": 800,
                "train_freq": 25, "gradient_steps": 25, "buffer_size": 32_000, "seed": 0,
                "policy_kwargs": {"encoding": "onehot"}}


@pytest.mark.slow
def test_cmd_learns_the_tiny_task():
    """A uniform policy ends about 5% of these episodes solved."""
    task = make_task("no_stitching", grid_size=3, n_boxes=1)
    model = CMD("MultiInputPolicy", task.make_vec_env("train", n_envs=16, seed=0), **SMOKE_KWARGS)
    model.learn(12_000)
    success = evaluate_stitching(model, task, n_episodes=100, seed=0)["train"].success
    assert success >= 0.3, success
