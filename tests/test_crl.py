"""Tests of contrastive RL: energies, the contrastive losses against numpy, acting, save/load, learning."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from envs import make_task
from sb3_stitch import CRL, evaluate_stitching
from sb3_stitch.common.buffers import GoalReplaySamples
from sb3_stitch.crl.crl import contrastive_loss
from sb3_stitch.crl.policies import pairwise_energy

LINEAR = {"net_arch": {"arch": "mlp", "hidden_sizes": ()}, "repr_dim": 4}
SMALL = {"buffer_size": 1000, "seed": 0}


@pytest.fixture(autouse=True)
def _one_intra_op_thread():
    """One torch thread: the tensors are tiny and parallel test workers would oversubscribe the cores."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


@pytest.fixture(scope="module")
def env():
    return make_task("no_stitching", grid_size=3, n_boxes=1).make_vec_env("train", n_envs=2, seed=0)


def hand_built_batch(batch_size: int = 5, seed: int = 0) -> GoalReplaySamples:
    """A batch of random 3x3 grids; only observations, actions and relabeled goals matter to CRL."""
    rng = np.random.default_rng(seed)
    obs, next_obs, goals = (torch.as_tensor(rng.integers(0, 12, size=(batch_size, 9), dtype=np.uint8))
                            for _ in range(3))
    zeros = torch.zeros(batch_size, 1)
    return GoalReplaySamples(
        observations={"observation": obs, "achieved_goal": obs, "desired_goal": goals},
        actions=torch.as_tensor(rng.integers(0, 6, size=(batch_size, 1))),
        next_observations={"observation": next_obs, "achieved_goal": next_obs, "desired_goal": goals},
        dones=zeros, rewards=zeros, mc_returns=None, goal_sources=torch.zeros(batch_size, dtype=torch.int8),
    )


def numpy_embeddings(model: CRL, batch: GoalReplaySamples) -> tuple[np.ndarray, np.ndarray]:
    """phi(s, onehot(a)) and psi(g) of the linear encoders (raw encoding: features are the cell codes)."""
    phi_layer, psi_layer = model.policy.phi.layers[0], model.policy.psi.layers[0]
    obs = batch.observations["observation"].numpy().astype(np.float64)
    phi_inputs = np.concatenate([obs, np.eye(6)[batch.actions.numpy().ravel()]], axis=1)
    phi = phi_inputs @ phi_layer.weight.detach().numpy() + phi_layer.bias.detach().numpy()
    goals = batch.observations["desired_goal"].numpy().astype(np.float64)
    psi = goals @ psi_layer.weight.detach().numpy() + psi_layer.bias.detach().numpy()
    return phi, psi


NUMPY_ENERGIES = {
    "dot": lambda x, y: x @ y.T / np.sqrt(x.shape[-1]),
    "l2": lambda x, y: -np.linalg.norm(x[:, None] - y[None], axis=-1),
    "cosine": lambda x, y: (x / np.linalg.norm(x, axis=-1, keepdims=True))
    @ (y / np.linalg.norm(y, axis=-1, keepdims=True)).T,
}


def numpy_loss(logits: np.ndarray, loss: str, penalty: float) -> float:
    """The contrastive losses written out: per member, then averaged."""
    eye = np.eye(logits.shape[1])
    log_sigmoid = lambda x: -np.logaddexp(0.0, -x)  # noqa: E731
    lse = np.log(np.exp(logits).sum(axis=2))
    if loss == "sigmoid_bce":
        value = -np.mean(eye * log_sigmoid(logits) + (1 - eye) * log_sigmoid(-logits))
    else:
        value = -np.mean(np.diagonal(logits, axis1=1, axis2=2) - lse)
    return value + penalty * np.mean(lse ** 2)


@pytest.mark.parametrize("energy", sorted(NUMPY_ENERGIES))
@pytest.mark.parametrize("loss", ["sigmoid_bce", "infonce"])
@pytest.mark.parametrize("penalty", [0.0, 0.3])
def test_critic_loss_matches_numpy(env, energy, loss, penalty):
    model = CRL("MultiInputPolicy", env, loss=loss, logsumexp_penalty=penalty, **SMALL,
                policy_kwargs={**LINEAR, "energy": energy})
    batch = hand_built_batch()
    phi, psi = numpy_embeddings(model, batch)
    expected_logits = np.stack([NUMPY_ENERGIES[energy](phi[e], psi[e]) for e in range(2)])
    value, logs = model.critic_loss(batch)
    assert value.item() == pytest.approx(numpy_loss(expected_logits, loss, penalty), rel=1e-5)
    expected_positive = np.diagonal(expected_logits, axis1=1, axis2=2).mean()
    assert logs["logits_pos"].item() == pytest.approx(expected_positive, abs=1e-5)


def test_gradients_reach_both_encoders_and_not_the_temperature(env):
    model = CRL("MultiInputPolicy", env, policy_kwargs={"net_arch": {"arch": "mlp", "hidden_sizes": (8,)}},
                **SMALL)
    assert not hasattr(model.policy, "critic_target") and not model.uses_target_network
    value, _ = model.critic_loss(hand_built_batch())
    value.backward()
    for module in (model.policy.phi, model.policy.psi):
        assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in module.parameters())
    assert model.policy.temperature.log_alpha.grad is None


def test_acting_energies_agree_with_the_training_matrix(env):
    """The diagonal of the B x B matrix is e(s_i, a_i, g_i); acting evaluates the same e for every action."""
    model = CRL("MultiInputPolicy", env, **SMALL)
    batch = hand_built_batch(batch_size=7)
    obs, goals = batch.observations["observation"], batch.observations["desired_goal"]
    with torch.no_grad():
        matrix = model.policy.energy_matrix(obs, batch.actions, goals)
        per_action = model.policy.action_energies(obs, goals)
        logits = model.policy.action_logits(obs, goals)
    taken = per_action.gather(2, batch.actions.view(1, -1, 1).expand(2, -1, 1)).squeeze(2)
    torch.testing.assert_close(matrix.diagonal(dim1=1, dim2=2), taken)
    # Boltzmann logits: log of the ensemble-mean Q = exp(e).
    torch.testing.assert_close(logits, per_action.exp().mean(dim=0).log())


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
    model = CRL("MultiInputPolicy", env, loss="infonce", batch_size=16, learning_starts=40, train_freq=10,
                gradient_steps=5, buffer_size=400, seed=0, policy_kwargs={"energy": "l2", "repr_dim": 16})
    model.learn(100)
    model.save(tmp_path / "crl")
    loaded = CRL.load(tmp_path / "crl", env=env)
    assert (loaded.loss, loaded.policy.energy, loaded.policy.repr_dim) == ("infonce", "l2", 16)
    assert loaded.policy.temperature.alpha.item() == model.policy.temperature.alpha.item() != 1.0
    obs = {key: np.stack([space.sample() for _ in range(8)]) for key, space in env.observation_space.items()}
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0],
                                  model.predict(obs, deterministic=True)[0])


# A budget of seconds: a short horizon (the 3x3 task takes about ten steps) separates positives from
# negatives faster than gamma = 0.99, and one-hot cells make "same content" an easy feature. The L2
# energy is used because on this task the dot energy needs several times more updates to leave chance.
SMOKE_KWARGS = {"batch_size": 64, "learning_rate": 1e-3, "gamma": 0.9, "learning_starts": 800,
                "train_freq": 25, "gradient_steps": 25, "buffer_size": 32_000, "seed": 0,
                "policy_kwargs": {"encoding": "onehot", "energy": "l2"}}


@pytest.mark.slow
def test_learns_the_tiny_task():
    """A uniform policy ends about 5% of these episodes solved."""
    task = make_task("no_stitching", grid_size=3, n_boxes=1)
    model = CRL("MultiInputPolicy", task.make_vec_env("train", n_envs=16, seed=0), **SMOKE_KWARGS)
    model.learn(16_000)
    success = evaluate_stitching(model, task, n_episodes=100, seed=0)["train"].success
    assert success >= 0.3, success
