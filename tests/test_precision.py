"""The ``precision`` policy option: bf16 critics agree with fp32 ones, learn, keep fp32 state, round-trip.

bfloat16 keeps 8 significant bits (a relative rounding error of 2^-9, about 2e-3, per operation). Over
the few layers of these critics the losses of every algorithm stay within 1e-2 (relative) of fp32 and
the gradients within 3e-2 (relative L2 norm of the difference); measured here: at most 1.6e-3 and 8e-3,
small and big critics alike.
"""

from __future__ import annotations

import platform
from pathlib import Path
from typing import Any

import pytest
import torch

from algo_fixtures import BRIEF_TRAINING, SMALL, assert_learns_tiny_task, assert_round_trip, grid_batch
from sb3_stitch import CMD, CRL, GCBC, GCDQN, GCQRDQN, CLearning
from sb3_stitch.common import networks
from sb3_stitch.common.networks import (cpu_has_native_bf16, make_ensemble_network, native_bf16,
                                        shared_weight_casts)

LOSS_RTOL = 1e-2
GRADIENT_RTOL = 3e-2

needs_bf16 = pytest.mark.skipif(not native_bf16("cpu"), reason="this CPU has no native bfloat16")

ALGORITHMS: dict[str, tuple[type, dict[str, Any]]] = {
    "gcdqn-td": (GCDQN, {"target": "td"}),
    "gcdqn-mc": (GCDQN, {"target": "mc"}),
    "clearning-td": (CLearning, {"target": "td"}),
    "crl": (CRL, {}),
    "cmd": (CMD, {}),
    "gcqrdqn": (GCQRDQN, {}),
    "gcbc": (GCBC, {}),
}
# The MLP of the paper and a narrow residual net: both critic bodies, cheap enough for a unit test.
CRITICS = {"small": "small", "residual": {"arch": "residual", "width": 64, "n_blocks": 1}}


def loss_and_gradient(model, batch) -> tuple[float, torch.Tensor]:
    """The critic loss on ``batch`` and its gradient over every policy parameter, flattened."""
    torch.manual_seed(0)  # C-learning's TD weights sample next actions
    loss = model.critic_loss(batch).loss
    model.policy.optimizer.zero_grad(set_to_none=True)
    loss.backward()
    gradient = torch.cat([p.grad.flatten() for p in model.policy.parameters() if p.grad is not None])
    return loss.item(), gradient


@needs_bf16
@pytest.mark.parametrize("critic", sorted(CRITICS))
@pytest.mark.parametrize("name", sorted(ALGORITHMS))
def test_bf16_loss_and_gradients_agree_with_fp32(env, name, critic):
    algorithm, kwargs = ALGORITHMS[name]
    models = {precision: algorithm("MultiInputPolicy", env, **SMALL, **kwargs,
                                   policy_kwargs={"net_arch": CRITICS[critic], "precision": precision})
              for precision in ("fp32", "bf16")}
    models["bf16"].policy.load_state_dict(models["fp32"].policy.state_dict())
    batch = grid_batch(64)
    batch = batch._replace(mc_returns=torch.rand(64, 1, generator=torch.Generator().manual_seed(1)))
    loss_32, gradient_32 = loss_and_gradient(models["fp32"], batch)
    loss_16, gradient_16 = loss_and_gradient(models["bf16"], batch)
    assert loss_16 != loss_32  # bf16 really ran
    assert abs(loss_16 - loss_32) <= LOSS_RTOL * abs(loss_32)
    assert gradient_16.dtype == torch.float32
    assert (gradient_16 - gradient_32).norm() <= GRADIENT_RTOL * gradient_32.norm()


@needs_bf16
def test_bf16_computes_in_bf16_and_keeps_fp32_weights_outputs_and_optimizer_state(env):
    model = GCDQN("MultiInputPolicy", env, **BRIEF_TRAINING, policy_kwargs={"precision": "bf16"})
    dtypes = []  # of the first layer, in acting, TD targets and training
    for network in (model.policy.critic, model.policy.critic_target):
        network.layers[0].register_forward_hook(lambda module, args, out: dtypes.append(out.dtype))
    model.learn(100)
    assert dtypes and set(dtypes) == {torch.bfloat16}
    values = model.policy.action_values(*(torch.zeros(4, 9, dtype=torch.uint8),) * 2)
    assert values.dtype == torch.float32
    assert all(p.dtype == torch.float32 for p in model.policy.parameters())
    states = [value for state in model.policy.optimizer.state.values() for value in state.values()
              if isinstance(value, torch.Tensor) and value.dim() > 0]
    assert states and all(value.dtype == torch.float32 for value in states)


@needs_bf16
def test_fp32_is_untouched_by_autocast():
    """The default path never enters autocast: outputs equal a network built without the option."""
    torch.manual_seed(0)
    default = make_ensemble_network("mlp", 2, 10, 4)
    explicit = make_ensemble_network("mlp", 2, 10, 4, precision="fp32")
    explicit.load_state_dict(default.state_dict())
    bf16 = make_ensemble_network("mlp", 2, 10, 4, precision="bf16")
    bf16.load_state_dict(default.state_dict())
    x = torch.randn(5, 10)
    assert torch.equal(default(x), explicit(x))
    assert not torch.equal(default(x), bf16(x))
    torch.testing.assert_close(bf16(x), default(x), rtol=3e-2, atol=3e-2)


def weight_casts(run) -> int:
    """How many float32 -> bfloat16 copies ``run()`` makes (the autocast casts of the weights among them)."""
    with torch.profiler.profile() as profile:
        run()
    return sum(event.count for event in profile.key_averages() if event.key == "aten::_to_copy")


@needs_bf16
def test_shared_weight_casts_cast_once_for_several_forwards_and_change_no_value():
    torch.manual_seed(0)
    network = make_ensemble_network("residual", 2, 10, 4, precision="bf16", width=16, n_blocks=1)
    x = torch.randn(5, 10)
    with torch.no_grad():
        separate = [network(x) for _ in range(3)]
        with shared_weight_casts("bf16", "cpu"):
            shared = [network(x) for _ in range(3)]
        assert all(torch.equal(a, b) for a, b in zip(separate, shared))

        def three_forwards() -> None:
            with shared_weight_casts("bf16", "cpu"):
                for _ in range(3):
                    network(x)

        assert weight_casts(three_forwards) < weight_casts(lambda: [network(x) for _ in range(3)])


@needs_bf16
def test_a_cast_made_without_grad_does_not_cut_the_gradient_of_a_later_forward():
    torch.manual_seed(0)
    network = make_ensemble_network("mlp", 2, 10, 4, precision="bf16", hidden_sizes=(16,))
    x = torch.randn(5, 10)
    network(x).sum().backward()
    expected = [p.grad.clone() for p in network.parameters()]
    network.zero_grad()
    with shared_weight_casts("bf16", "cpu"):
        with torch.no_grad():
            network(x)  # caches nothing a forward with grad would reuse
        network(x).sum().backward()
    for param, gradient in zip(network.parameters(), expected):
        torch.testing.assert_close(param.grad, gradient, rtol=0, atol=0)


def test_shared_weight_casts_do_nothing_in_fp32():
    with shared_weight_casts("fp32", "cpu"):
        assert not torch.is_autocast_enabled("cpu")


@needs_bf16
@pytest.mark.parametrize("algorithm", [GCDQN, CRL, GCQRDQN, GCBC])
def test_save_load_keeps_precision(env, tmp_path: Path, algorithm):
    model = algorithm("MultiInputPolicy", env, **BRIEF_TRAINING, policy_kwargs={"precision": "bf16"})
    model.learn(100)
    loaded = assert_round_trip(model, env, tmp_path / "model")
    assert loaded.policy.precision == "bf16"
    networks_of = [m for m in loaded.policy.modules() if isinstance(m, networks.EnsembleNetwork)]
    assert networks_of and all(network.precision == "bf16" for network in networks_of)


@pytest.mark.parametrize("algorithm", [GCDQN, CRL])
def test_unknown_precision_names_the_allowed_values(env, algorithm):
    with pytest.raises(ValueError, match=r"precision must be one of \('fp32', 'bf16'\), got 'fp16'"):
        algorithm("MultiInputPolicy", env, **SMALL, policy_kwargs={"precision": "fp16"})


def test_bf16_without_native_support_is_an_error_naming_the_option(env, monkeypatch):
    """Not a silent slowdown: the first forward on such a device refuses, naming the option."""
    monkeypatch.setattr(networks, "native_bf16", lambda device_type: False)
    obs = env.reset()
    model = CRL("MultiInputPolicy", env, **SMALL, policy_kwargs={"precision": "bf16"})
    with pytest.raises(ValueError, match=r"precision='bf16' needs native bfloat16.*this cpu lacks"):
        model.predict(obs)
    CRL("MultiInputPolicy", env, **SMALL).predict(obs)  # fp32 never asks


@pytest.mark.skipif(platform.system() != "Linux" or platform.machine() != "x86_64",
                    reason="reads /proc/cpuinfo")
def test_cpu_bf16_check_matches_the_cpu_flags():
    flags = next(line for line in Path("/proc/cpuinfo").read_text().splitlines() if line.startswith("flags"))
    assert cpu_has_native_bf16() == bool({"avx512_bf16", "amx_bf16"} & set(flags.split()))


@needs_bf16
@pytest.mark.parametrize("arch", ["mlp", "residual"])
def test_activations_stay_bf16_through_every_layer(arch):
    """LayerNorm's float32 affine parameters must not promote the activations back to float32."""
    network = make_ensemble_network(arch, 2, 10, 4, precision="bf16",
                                    **({"width": 16} if arch == "residual" else {"hidden_sizes": (16, 16)}))
    dtypes = {}
    for name, module in network.named_modules():
        if name and not list(module.children()):
            module.register_forward_hook(
                lambda module, args, out, name=name: dtypes.update({name: out.dtype}))
    assert network(torch.randn(5, 10)).dtype == torch.float32
    assert len(dtypes) > 3 and set(dtypes.values()) == {torch.bfloat16}, dtypes


@needs_bf16
@pytest.mark.slow
@pytest.mark.parametrize("algorithm, policy_kwargs, kwargs", [
    (GCDQN, {}, {"target": "td"}),
    (CRL, {"energy": "l2"}, {}),
])
def test_learns_the_tiny_task_in_bf16(algorithm, policy_kwargs, kwargs):
    """The fp32 smoke tests' bar (30% train success) and budgets, with a bf16 critic."""
    assert_learns_tiny_task(algorithm, 16_000, policy_kwargs={**policy_kwargs, "precision": "bf16"}, **kwargs)
