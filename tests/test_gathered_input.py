"""The gathered first layer (CategoricalInput) computes what the dense one-hot product computes.

Values and gradients of every categorical encoding, ensemble size and critic size are compared with the
dense path (``gather_input=False``, the same parameters) to 1e-5 in float32; in bf16 the gathered layer
sums float32 weights where the dense product sums bf16-rounded ones, so the tolerance there is bf16's.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

import envs
from sb3_stitch import CRL, GCBC, GCDQN, GCQRDQN, CLearning
from sb3_stitch.common.networks import (
    CategoricalInput,
    EnsembleLinear,
    GridEncoding,
    cpu_has_native_bf16,
    make_ensemble_network,
)

N_CELLS = 16
pytestmark = pytest.mark.device_sensitive


def grids(batch_size: int, seed: int, occupied: float = 0.3) -> torch.Tensor:
    """Mostly empty grids like the env's, with the last rows repeating the first ones."""
    generator = torch.Generator().manual_seed(seed)
    codes = torch.randint(1, 12, (batch_size, N_CELLS), generator=generator)
    codes[torch.rand(batch_size, N_CELLS, generator=generator) > occupied] = 0
    codes[batch_size // 2:] = codes[:batch_size - batch_size // 2]
    return codes.to(torch.uint8)


def dense_input(encoding: GridEncoding, observation, goal, actions=None) -> torch.Tensor:
    parts = [encoding(observation), encoding(goal)]
    if actions is not None:
        parts.append(torch.nn.functional.one_hot(actions, 6).float())
    return torch.cat(parts, dim=-1)


@pytest.mark.parametrize("encoding", ["onehot", "factored"])
@pytest.mark.parametrize("n_members", [1, 2, 3])
@pytest.mark.parametrize("arch", ["mlp", "residual"])
@pytest.mark.parametrize("skip_empty", [True, False])
@pytest.mark.parametrize("with_action", [False, True])
def test_gathered_network_matches_dense_values_and_gradients(encoding, n_members, arch, skip_empty,
                                                             with_action, device):
    torch.manual_seed(0)
    grid_encoding = GridEncoding(encoding).to(device)
    in_dim = 2 * grid_encoding.out_dim(N_CELLS) + (6 if with_action else 0)
    kwargs = {"width": 64, "n_blocks": 1, "block_depth": 2} if arch == "residual" else {"hidden_sizes": (32,)}
    network = make_ensemble_network(arch, n_members, in_dim, 5, **kwargs).to(device)
    observation, goal = grids(24, seed=1).to(device), grids(24, seed=2).to(device)
    actions = torch.arange(24, device=device) % 6 if with_action else None
    outputs, gradients = [], []
    for x in (dense_input(grid_encoding, observation, goal, actions),
              grid_encoding.categorical([observation, goal], extra=actions, skip_empty=skip_empty)):
        network.zero_grad()
        out = network(x)
        (out * torch.linspace(-1, 1, out.numel(), device=device).view_as(out)).sum().backward()
        outputs.append(out.detach())
        gradients.append({name: p.grad.clone() for name, p in network.named_parameters()})
    torch.testing.assert_close(outputs[1], outputs[0], rtol=1e-5, atol=1e-5)
    for name, grad in gradients[0].items():
        torch.testing.assert_close(gradients[1][name], grad, rtol=1e-5, atol=1e-5, msg=name)


def test_skipping_empty_cells_gathers_only_occupied_ones():
    encoding = GridEncoding("onehot")
    grid = torch.tensor([[0, 3, 0, 1], [0, 0, 0, 0]], dtype=torch.uint8)
    skipped = encoding.categorical([grid], skip_empty=True)
    assert skipped.rows.tolist() == [15, 37]  # cell 1 (code 3) and cell 3 (code 1)
    assert skipped.counts.tolist() == [2, 0] and skipped.offsets.tolist() == [0, 2]
    assert skipped.empty.tolist() == [[1, 0, 1, 0], [1, 1, 1, 1]]  # their code-0 rows enter as a product
    every = encoding.categorical([grid], skip_empty=False)
    assert every.rows.tolist() == [0, 15, 24, 37, 0, 12, 24, 36] and every.empty is None
    # Factored code 0 has no features: empty cells add nothing, so no product is needed.
    factored = GridEncoding("factored").categorical([grid], skip_empty=True)
    assert factored.rows.tolist() == [15, 37] and factored.empty is None
    # An extra block (an action) is always gathered, action 0 included.
    with_action = encoding.categorical([grid], extra=torch.tensor([0, 5]), skip_empty=True)
    assert with_action.rows.tolist() == [15, 37, 48, 53] and with_action.counts.tolist() == [3, 1]


def test_a_cell_no_row_leaves_empty_keeps_an_exact_zero_gradient_on_its_code_zero_row():
    layer = EnsembleLinear(2, 4 * 12, 3)
    grid = torch.tensor([[1, 0, 2, 0], [5, 0, 0, 3]], dtype=torch.uint8)  # cell 0 always occupied
    layer(GridEncoding("onehot").categorical([grid], skip_empty=True)).sum().backward()
    assert torch.count_nonzero(layer.weight.grad[:, 0]) == 0
    assert torch.count_nonzero(layer.weight.grad[:, 12]) > 0  # cell 1's code-0 row is used


def test_a_batch_of_empty_grids_gathers_the_bias_and_code_zero_rows():
    layer = EnsembleLinear(2, N_CELLS * 12, 4)
    empty = torch.zeros(3, N_CELLS, dtype=torch.uint8)
    x = GridEncoding("onehot").categorical([empty], skip_empty=True)
    assert isinstance(x, CategoricalInput) and x.rows.numel() == 0 and x.counts.tolist() == [0, 0, 0]
    expected = layer(GridEncoding("onehot")(empty))
    torch.testing.assert_close(layer(x), expected)


def _models(algo, encoding: str, precision: str = "fp32", device: str = "cpu"):
    task = envs.make_task("few_to_many", grid_size=4, n_boxes=3, n_on_target=1)
    models = []
    for gather_input in (False, True):
        env = task.make_vec_env("train", 2, seed=0)
        kwargs = {"target": "td"} if algo in (GCDQN, CLearning) else {}
        # (QR-DQN's 200 quantiles would make the 100 updates of learn(300) last minutes on a CPU.)
        quantiles = {"n_quantiles": 8} if algo is GCQRDQN else {}
        models.append(algo("MultiInputPolicy", env, seed=0, learning_starts=0, device=device, policy_kwargs={
            "encoding": encoding, "gather_input": gather_input, "precision": precision, **quantiles},
            **kwargs))
    models[1].policy.load_state_dict(models[0].policy.state_dict())
    return env, models


@pytest.mark.parametrize("algo", [GCDQN, CRL])
def test_policies_act_on_the_same_values_and_save_the_same_state(algo, tmp_path, device):
    env, (dense, gathered) = _models(algo, "onehot", device=device)
    assert dense.policy.state_dict().keys() == gathered.policy.state_dict().keys()
    obs = env.reset()
    np.testing.assert_allclose(gathered.policy.predict_values(obs), dense.policy.predict_values(obs),
                               rtol=1e-5, atol=1e-5)
    dense.save(tmp_path / "dense")  # a model saved from the dense path loads into the gathered one
    loaded = algo.load(tmp_path / "dense", env=env, device=device)
    assert loaded.policy.gather_input is False
    loaded.policy.gather_input = True
    np.testing.assert_allclose(loaded.policy.predict_values(obs), dense.policy.predict_values(obs),
                               rtol=1e-5, atol=1e-5)


@pytest.mark.skipif(not cpu_has_native_bf16(), reason="this CPU has no native bfloat16")
@pytest.mark.parametrize("algo", [GCDQN, CRL])
def test_bf16_gathered_values_are_within_bf16_rounding_of_the_dense_ones(algo):
    env, (dense, gathered) = _models(algo, "onehot", precision="bf16")  # the CPU's bf16
    obs = env.reset()
    values = dense.policy.predict_values(obs)
    np.testing.assert_allclose(gathered.policy.predict_values(obs), values, rtol=0, atol=0.05)


@pytest.mark.parametrize("algo", [GCDQN, CLearning, CRL, GCQRDQN, GCBC])
def test_training_losses_and_gradients_match_the_dense_path(algo, device):
    """One relabeled batch through each algorithm's own loss: the same loss and critic gradients.

    (Whole runs are not compared: Adam turns float32 rounding in near-zero gradients into full steps,
    so two runs drift apart even between the dense path and itself on a permuted batch.)
    """
    _, models = _models(algo, "onehot", device=device)
    models[0].learn(300)
    models[1].policy.load_state_dict(models[0].policy.state_dict())
    batch = models[0].replay_buffer.sample(64, env=None)
    losses, gradients = [], []
    for model in models:
        model.policy.zero_grad()
        torch.manual_seed(0)  # C-learning TD samples the next actions of its bootstrapped positives
        loss = model.critic_loss(batch).loss
        loss.backward()
        losses.append(loss.detach())
        gradients.append({name: p.grad for name, p in model.policy.named_parameters() if p.grad is not None})
    torch.testing.assert_close(losses[1], losses[0], rtol=1e-5, atol=1e-6)
    assert gradients[1].keys() == gradients[0].keys()
    for name, grad in gradients[0].items():
        torch.testing.assert_close(gradients[1][name], grad, rtol=1e-4, atol=1e-6, msg=name)
