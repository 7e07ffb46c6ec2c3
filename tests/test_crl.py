"""Tests of contrastive RL: energies, the contrastive losses against numpy, acting, save/load, learning."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from algo_fixtures import (BRIEF_TRAINING, LINEAR, SMALL, assert_learns_tiny_task, assert_round_trip,
                           grid_batch, linear_embeddings, numpy_contrastive_loss)
from sb3_stitch import CRL
from sb3_stitch.common.networks import native_bf16
from sb3_stitch.crl.crl import contrastive_loss
from sb3_stitch.crl.policies import _input_layer_and_rest, pairwise_energy

pytestmark = pytest.mark.usefixtures("one_torch_thread")

BATCH_SIZE = 5  # of the hand-built batches, unless a test needs more rows

NUMPY_ENERGIES = {
    "dot": lambda x, y: x @ y.T / np.sqrt(x.shape[-1]),
    "l2": lambda x, y: -np.linalg.norm(x[:, None] - y[None], axis=-1),
    "cosine": lambda x, y: (x / np.linalg.norm(x, axis=-1, keepdims=True))
    @ (y / np.linalg.norm(y, axis=-1, keepdims=True)).T,
}


@pytest.mark.parametrize("energy", sorted(NUMPY_ENERGIES))
@pytest.mark.parametrize("loss", ["sigmoid_bce", "infonce"])
@pytest.mark.parametrize("penalty", [0.0, 0.3])
def test_critic_loss_matches_numpy(env, energy, loss, penalty):
    model = CRL("MultiInputPolicy", env, loss=loss, logsumexp_penalty=penalty, **SMALL,
                policy_kwargs={**LINEAR, "repr_dim": 4, "energy": energy})
    batch = grid_batch(BATCH_SIZE)
    obs, goals = batch.observations["observation"].numpy(), batch.observations["desired_goal"].numpy()
    phi, psi = linear_embeddings(model, obs, batch.actions.numpy().ravel(), goals)
    expected_logits = np.stack([NUMPY_ENERGIES[energy](phi[e], psi[e]) for e in range(2)])
    value, logs, _ = model.critic_loss(batch)
    assert value.item() == pytest.approx(numpy_contrastive_loss(expected_logits, loss, penalty), rel=1e-5)
    expected_positive = np.diagonal(expected_logits, axis1=1, axis2=2).mean()
    assert logs["logits_pos"].item() == pytest.approx(expected_positive, abs=1e-5)


def test_gradients_reach_both_encoders_and_not_the_temperature(env):
    model = CRL("MultiInputPolicy", env, policy_kwargs={"net_arch": {"arch": "mlp", "hidden_sizes": (8,)}},
                **SMALL)
    assert not hasattr(model.policy, "critic_target") and not model.uses_target_network
    value = model.critic_loss(grid_batch(BATCH_SIZE)).loss
    value.backward()
    for module in (model.policy.phi, model.policy.psi):
        assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in module.parameters())
    assert model.policy.temperature.log_alpha.grad is None


def test_acting_energies_agree_with_the_training_matrix(env):
    """The diagonal of the B x B matrix is e(s_i, a_i, g_i); acting evaluates the same e for every action."""
    model = CRL("MultiInputPolicy", env, **SMALL)
    batch = grid_batch(7)
    obs, goals = batch.observations["observation"], batch.observations["desired_goal"]
    with torch.no_grad():
        matrix = model.policy.energy_matrix(obs, batch.actions, goals)
        per_action = model.policy.action_energies(obs, goals)
        logits = model.policy.action_logits(obs, goals)
    taken = per_action.gather(2, batch.actions.view(1, -1, 1).expand(2, -1, 1)).squeeze(2)
    torch.testing.assert_close(matrix.diagonal(dim1=1, dim2=2), taken)
    # Boltzmann logits: log of the ensemble-mean Q = exp(e).
    torch.testing.assert_close(logits, per_action.exp().mean(dim=0).log())


def every_action_by_concatenation(model: CRL, obs: torch.Tensor) -> torch.Tensor:
    """phi(s, a) ``(E, B, 6, repr_dim)`` for every action the direct way: [s, one_hot(a)] through phi."""
    phi = model.policy.embed_state_actions(obs.repeat_interleave(6, dim=0), torch.arange(6).repeat(len(obs)))
    return phi.unflatten(1, (len(obs), 6))


@pytest.mark.parametrize("net_arch", [{"arch": "mlp", "hidden_sizes": (32, 32)},
                                      {"arch": "residual", "width": 32, "n_blocks": 1, "block_depth": 2}])
@pytest.mark.parametrize("encoding", ["raw", "onehot"])
def test_every_action_embeddings_equal_the_concatenated_input(env, net_arch, encoding):
    """phi's input layer evaluated as W_s s + b + W_a[a] for every action: phi(s, a) to 1e-5, gradients 1e-4.

    Both sum the same float32 terms in another order (W_a's over rows, not over a one-hot product; with
    one-hot cells, the gathered rows of the occupied cells relative to code 0), and the gradients of
    these all-occupied random grids accumulate over many rows; nothing trains through this path, the
    temperature step reads it detached.
    """
    model = CRL("MultiInputPolicy", env, **SMALL, policy_kwargs={"net_arch": net_arch, "encoding": encoding})
    obs = grid_batch(9).observations["observation"]
    weights = torch.randn(2, 9, 6, 64, generator=torch.Generator().manual_seed(0))
    embeddings, gradients = [], []
    for every_action in (model.policy.embed_every_action, lambda o: every_action_by_concatenation(model, o)):
        model.policy.phi.zero_grad()
        embeddings.append(every_action(obs))
        (embeddings[-1] * weights).sum().backward()
        gradients.append([p.grad.clone() for p in model.policy.phi.parameters()])
    torch.testing.assert_close(*embeddings, rtol=1e-5, atol=1e-5)
    for split, concatenated in zip(*gradients):
        torch.testing.assert_close(split, concatenated, rtol=1e-4, atol=1e-4)


@pytest.mark.skipif(not native_bf16("cpu"), reason="this CPU has no native bfloat16")
def test_every_action_embeddings_run_at_the_critic_precision(env):
    """With ``precision="bf16"`` the layers after the split input layer run in bf16, outputs in float32."""
    model = CRL("MultiInputPolicy", env, **SMALL, policy_kwargs={"precision": "bf16"})
    dtypes = []
    for module in model.policy.phi.layers[1:]:
        module.register_forward_hook(lambda module, args, out: dtypes.append(out.dtype))
    batch = grid_batch(5)
    with torch.no_grad():
        logits = model.policy.action_logits(batch.observations["observation"],
                                            batch.observations["desired_goal"])
    assert len(dtypes) == len(model.policy.phi.layers[1:]) and set(dtypes) == {torch.bfloat16}
    assert logits.dtype == torch.float32


def test_split_input_layer_needs_a_known_architecture():
    with pytest.raises(TypeError, match="Linear"):
        _input_layer_and_rest(torch.nn.Linear(2, 2))


def test_pairwise_energy_rejects_unknown_names():
    with pytest.raises(ValueError, match="energy"):
        pairwise_energy("manhattan", torch.zeros(2, 4), torch.zeros(2, 4))


def test_contrastive_loss_rejects_unknown_names():
    with pytest.raises(ValueError, match="loss"):
        contrastive_loss(torch.zeros(2, 3, 3), "hinge")


@pytest.mark.parametrize("kwargs, name", [
    ({"loss": "nce"}, "loss"),
    ({"logsumexp_penalty": -1.0}, "logsumexp_penalty"),
    ({"policy_kwargs": {"energy": "manhattan"}}, "energy"),
    ({"policy_kwargs": {"repr_dim": 0}}, "repr_dim"),
    ({"policy_kwargs": {"n_components": -2}}, "n_components"),
])
def test_bad_parameters_raise_value_errors_naming_them(env, kwargs, name):
    with pytest.raises(ValueError, match=name):
        CRL("MultiInputPolicy", env, **kwargs, **SMALL)


def test_defaults_follow_the_paper(env):
    model = CRL("MultiInputPolicy", env, **SMALL)
    assert model.goal_mixture == {"future": 1.0}
    assert (model.learning_rate, model.batch_size, model.gamma) == (3e-4, 256, 0.99)
    assert (model.loss, model.policy.energy, model.policy.repr_dim) == ("sigmoid_bce", "dot", 64)
    assert model.policy.temperature.target_entropy == 1.1


def test_save_load_round_trip(env, tmp_path):
    model = CRL("MultiInputPolicy", env, loss="infonce", **BRIEF_TRAINING,
                policy_kwargs={"energy": "l2", "repr_dim": 16})
    model.learn(100)
    loaded = assert_round_trip(model, env, tmp_path / "crl")
    assert (loaded.loss, loaded.policy.energy, loaded.policy.repr_dim) == ("infonce", "l2", 16)


@pytest.mark.slow
def test_learns_the_tiny_task():
    """The L2 energy, because on this task the dot energy needs several times more updates to leave chance."""
    assert_learns_tiny_task(CRL, 16_000, policy_kwargs={"energy": "l2"})
