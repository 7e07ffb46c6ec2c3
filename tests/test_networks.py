"""Tests of the grid encodings and the ensemble-native critic networks."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from torch import nn

from sb3_stitch.common.networks import (
    MLP_DEFAULTS,
    RESIDUAL_DEFAULTS,
    EnsembleLayerNorm,
    EnsembleLinear,
    EnsembleMLP,
    EnsembleResidualNet,
    GridEncoding,
    ResidualBlock,
    make_ensemble_network,
)
from sb3_stitch.common.spaces import check_cell_codes

# A 3x3 grid, flattened: agent carrying a box on a target, a box, a box on a target, empty cells.
GRID = torch.tensor([[0, 1, 10], [7, 0, 2], [0, 0, 0]], dtype=torch.uint8).reshape(1, 9)

# Written out by hand from the code names: (box on the grid, target, agent, carrying).
FACTORED = {
    0: (0, 0, 0, 0),  # EMPTY
    1: (1, 0, 0, 0),  # BOX
    2: (0, 1, 0, 0),  # TARGET
    3: (0, 0, 1, 0),  # AGENT
    4: (0, 0, 1, 1),  # AGENT_CARRYING_BOX
    5: (1, 0, 1, 0),  # AGENT_ON_BOX
    6: (0, 1, 1, 0),  # AGENT_ON_TARGET
    7: (0, 1, 1, 1),  # AGENT_ON_TARGET_CARRYING_BOX
    8: (1, 1, 1, 0),  # AGENT_ON_TARGET_WITH_BOX
    9: (1, 1, 1, 1),  # AGENT_ON_TARGET_WITH_BOX_CARRYING_BOX
    10: (1, 1, 0, 0),  # BOX_ON_TARGET
    11: (1, 0, 1, 1),  # AGENT_ON_BOX_CARRYING_BOX
}


# ------------------------------------------------------------------------------------ encodings
def test_raw_and_scaled_encodings_exact():
    codes = [0, 1, 10, 7, 0, 2, 0, 0, 0]
    raw = GridEncoding("raw")(GRID)
    assert raw.dtype == torch.float32
    assert raw.tolist() == [[float(c) for c in codes]]
    torch.testing.assert_close(GridEncoding("scaled")(GRID), torch.tensor([[c / 11 for c in codes]]))


def test_onehot_encoding_exact():
    encoded = GridEncoding("onehot")(GRID).reshape(9, 12)
    expected = torch.zeros(9, 12)
    for cell, code in enumerate([0, 1, 10, 7, 0, 2, 0, 0, 0]):
        expected[cell, code] = 1.0
    assert torch.equal(encoded, expected)


def test_factored_encoding_exact_for_every_code():
    all_codes = torch.arange(12, dtype=torch.uint8)[None]
    encoded = GridEncoding("factored")(all_codes)
    expected = torch.tensor([FACTORED[c] for c in range(12)], dtype=torch.float32).reshape(1, 48)
    assert torch.equal(encoded, expected)
    # Cell-major layout on the hand-built grid: cell 3 (code 7) occupies features 12..15.
    assert GridEncoding("factored")(GRID)[0, 12:16].tolist() == [0.0, 1.0, 1.0, 1.0]


@pytest.mark.parametrize("encoding, k", [("raw", 1), ("scaled", 1), ("onehot", 12), ("factored", 4)])
def test_encoding_shapes_and_dims(encoding, k):
    module = GridEncoding(encoding)
    assert module.features_per_cell == k
    assert module.out_dim(25) == 25 * k
    cells = torch.randint(0, 12, (3, 4, 25))  # int64 and extra leading dimensions are accepted
    out = module(cells)
    assert out.shape == (3, 4, 25 * k) and out.dtype == torch.float32


def test_encoding_rejects_bad_input():
    with pytest.raises(ValueError, match="encoding must be one of.*'onehot'"):
        GridEncoding("one_hot")
    module = GridEncoding("onehot")
    with pytest.raises(TypeError, match="integer"):
        module(torch.zeros(1, 4))
    with pytest.raises(TypeError, match="integer"):
        module.categorical([torch.zeros(1, 4)])
    with pytest.raises(ValueError, match="'raw' is not categorical"):
        GridEncoding("raw").categorical([torch.zeros(1, 4, dtype=torch.uint8)])


@pytest.mark.parametrize("codes", [[0, 12], [0, -1], [0.0, 1.0]])
def test_cell_codes_are_checked_where_observations_enter(codes):
    """Forwards do not range-check (a device sync per call); predict and the buffer's add do."""
    message = r"observation\['observation'\] must hold integer cell codes in 0..11"
    with pytest.raises(ValueError, match=message):
        check_cell_codes("observation['observation']", np.array(codes))


# ------------------------------------------------------------------------------ EnsembleLinear
def test_ensemble_linear_matches_per_member_affine_map():
    torch.manual_seed(0)
    layer = EnsembleLinear(3, 5, 4)
    with torch.no_grad():
        layer.bias.normal_()
    x = torch.randn(3, 7, 5)
    out = layer(x)
    assert out.shape == (3, 7, 4)
    for e in range(3):
        torch.testing.assert_close(out[e], x[e] @ layer.weight[e] + layer.bias[e, 0])


def test_ensemble_linear_broadcasts_a_shared_batch():
    torch.manual_seed(1)
    layer = EnsembleLinear(2, 5, 4)
    x = torch.randn(7, 5)
    torch.testing.assert_close(layer(x), layer(x.expand(2, 7, 5).clone()))


def test_ensemble_linear_rejects_wrong_member_count():
    layer = EnsembleLinear(2, 5, 4)
    with pytest.raises(ValueError, match=r"\(2, B, 5\)"):
        layer(torch.randn(3, 7, 5))
    with pytest.raises(ValueError, match="n_members"):
        EnsembleLinear(0, 5, 4)


def test_ensemble_linear_init_bound_and_zero_bias():
    torch.manual_seed(2)
    n_in = 64
    layer = EnsembleLinear(3, n_in, 512)
    bound = 1 / math.sqrt(n_in)
    weight = layer.weight.detach()
    assert weight.abs().max() <= bound
    assert weight.abs().max() > 0.99 * bound  # fills the interval, not a smaller one
    assert weight.std().item() == pytest.approx(bound / math.sqrt(3), rel=0.02)  # uniform std
    assert torch.equal(layer.bias, torch.zeros(3, 1, 512))
    assert not torch.equal(weight[0], weight[1]) and not torch.equal(weight[1], weight[2])


@pytest.mark.parametrize("n_members", [1, 2, 3])
def test_ensemble_layer_norm_has_per_member_affine(n_members):
    # One member takes the fused-affine path, several the shared-normalisation path: same maths.
    torch.manual_seed(3)
    norm = EnsembleLayerNorm(n_members, 6)
    with torch.no_grad():
        norm.weight.normal_()
        norm.bias.normal_()
    x = torch.randn(n_members, 5, 6) * 3 + 1
    out = norm(x)
    upstream = torch.randn_like(out)
    (out * upstream).sum().backward()
    for e in range(n_members):
        weight, bias = (p[e, 0].detach().requires_grad_() for p in (norm.weight, norm.bias))
        reference = F.layer_norm(x[e], (6,), weight, bias)
        torch.testing.assert_close(out[e], reference)
        (reference * upstream[e]).sum().backward()
        torch.testing.assert_close(norm.weight.grad[e, 0], weight.grad)
        torch.testing.assert_close(norm.bias.grad[e, 0], bias.grad)


# --------------------------------------------------------------------------- member independence
NETWORKS = {
    "mlp": lambda: EnsembleMLP(3, 10, 4, hidden_sizes=(16, 8)),
    "residual": lambda: EnsembleResidualNet(3, 10, 4, width=16, n_blocks=2, block_depth=2),
}


@pytest.fixture(params=sorted(NETWORKS))
def network(request) -> nn.Module:
    torch.manual_seed(4)
    return NETWORKS[request.param]()


def test_network_output_shapes(network):
    assert network(torch.randn(6, 10)).shape == (3, 6, 4)
    assert network(torch.randn(3, 6, 10)).shape == (3, 6, 4)


def test_members_start_different(network):
    out = network(torch.randn(6, 10))
    assert not torch.allclose(out[0], out[1]) and not torch.allclose(out[1], out[2])


def test_perturbing_member_0_changes_only_member_0(network):
    x = torch.randn(6, 10)
    before = network(x).detach()
    with torch.no_grad():
        for param in network.parameters():
            param[0].add_(0.5)
    after = network(x).detach()
    assert not torch.allclose(after[0], before[0])
    torch.testing.assert_close(after[1:], before[1:], rtol=0, atol=0)


def test_member_0_output_has_no_gradient_for_other_members(network):
    network(torch.randn(6, 10))[0].sum().backward()
    for param in network.parameters():
        assert param.grad[0].abs().sum() > 0
        assert torch.equal(param.grad[1:], torch.zeros_like(param.grad[1:]))


def test_all_biases_start_at_zero(network):
    linears = [m for m in network.modules() if isinstance(m, EnsembleLinear)]
    assert linears
    for layer in linears:
        assert torch.equal(layer.bias, torch.zeros_like(layer.bias))


# --------------------------------------------------------------------------------- MLP structure
def _types(module: nn.Module) -> list[type]:
    return [type(m) for m in module]


def test_mlp_layer_order_has_layer_norm_after_each_activation_only():
    mlp = EnsembleMLP(2, 10, 4, hidden_sizes=(16, 8))
    assert _types(mlp.layers) == [
        EnsembleLinear, nn.GELU, EnsembleLayerNorm,
        EnsembleLinear, nn.GELU, EnsembleLayerNorm,
        EnsembleLinear,
    ]
    assert [(m.in_features, m.out_features) for m in mlp.layers if isinstance(m, EnsembleLinear)] == [
        (10, 16), (16, 8), (8, 4),
    ]


def test_mlp_member_equals_reference_sequential():
    torch.manual_seed(5)
    mlp = EnsembleMLP(2, 10, 4, hidden_sizes=(16, 8))
    with torch.no_grad():  # non-trivial biases and affine parameters, so every term is checked
        for param in mlp.parameters():
            param.add_(torch.randn_like(param) * 0.3)
    x = torch.randn(5, 10)
    out = mlp(x)
    for e in range(2):
        reference = []
        for layer in mlp.layers:
            if isinstance(layer, EnsembleLinear):
                linear = nn.Linear(layer.in_features, layer.out_features)
                linear.weight.data = layer.weight[e].T.detach().clone()
                linear.bias.data = layer.bias[e, 0].detach().clone()
                reference.append(linear)
            elif isinstance(layer, EnsembleLayerNorm):
                norm = nn.LayerNorm(layer.dim)
                norm.weight.data = layer.weight[e, 0].detach().clone()
                norm.bias.data = layer.bias[e, 0].detach().clone()
                reference.append(norm)
            else:
                reference.append(nn.GELU())
        torch.testing.assert_close(out[e], nn.Sequential(*reference)(x))


# ---------------------------------------------------------------------------- residual structure
def test_residual_net_layer_counts_and_order():
    net = EnsembleResidualNet(2, 10, 4, width=16, n_blocks=3, block_depth=4)
    unit = [EnsembleLinear, EnsembleLayerNorm, nn.SiLU]
    assert _types(net.stem) == unit
    assert len(net.blocks) == 3
    for block in net.blocks:
        assert isinstance(block, ResidualBlock)
        assert _types(block.inner) == unit * 4
    linears = [m for m in net.modules() if isinstance(m, EnsembleLinear)]
    assert len(linears) == 1 + 3 * 4 + 1
    assert (linears[0].in_features, linears[0].out_features) == (10, 16)
    assert all((m.in_features, m.out_features) == (16, 16) for m in linears[1:-1])
    assert linears[-1] is net.head and (net.head.in_features, net.head.out_features) == (16, 4)


def test_block_with_zeroed_inner_weights_is_identity():
    torch.manual_seed(6)
    block = ResidualBlock(2, 16, 4)
    x = torch.randn(2, 5, 16)
    assert not torch.allclose(block(x), x)
    with torch.no_grad():
        for layer in block.inner:
            if isinstance(layer, EnsembleLinear):
                layer.weight.zero_()
    assert torch.equal(block(x), x)


def test_residual_net_with_zeroed_blocks_is_stem_then_head():
    torch.manual_seed(7)
    net = EnsembleResidualNet(2, 10, 4, width=16, n_blocks=2, block_depth=3)
    with torch.no_grad():
        for block in net.blocks:
            for layer in block.inner:
                if isinstance(layer, EnsembleLinear):
                    layer.weight.zero_()
    x = torch.randn(5, 10)
    torch.testing.assert_close(net(x), net.head(net.stem(x)))


def test_residual_member_equals_reference_forward():
    torch.manual_seed(8)
    net = EnsembleResidualNet(2, 10, 4, width=16, n_blocks=2, block_depth=2)
    with torch.no_grad():
        for param in net.parameters():
            param.add_(torch.randn_like(param) * 0.3)
    x = torch.randn(5, 10)
    out = net(x)

    def dense(layer: EnsembleLinear, norm: EnsembleLayerNorm, h: torch.Tensor, e: int) -> torch.Tensor:
        h = h @ layer.weight[e] + layer.bias[e, 0]
        return F.silu(F.layer_norm(h, (norm.dim,), norm.weight[e, 0], norm.bias[e, 0]))

    for e in range(2):
        h = dense(net.stem[0], net.stem[1], x, e)
        for block in net.blocks:
            skip = h
            for i in range(0, len(block.inner), 3):
                h = dense(block.inner[i], block.inner[i + 1], h, e)
            h = h + skip
        torch.testing.assert_close(out[e], h @ net.head.weight[e] + net.head.bias[e, 0])


# ------------------------------------------------------------------------------------- factory
def test_factory_defaults_are_the_paper_critics():
    assert dict(MLP_DEFAULTS) == {"hidden_sizes": (256, 256)}
    assert dict(RESIDUAL_DEFAULTS) == {"width": 1024, "n_blocks": 2, "block_depth": 4}
    with pytest.raises(TypeError):
        MLP_DEFAULTS["hidden_sizes"] = (8,)  # read-only: a caller cannot change later defaults
    mlp = make_ensemble_network("mlp", 2, 50, 6)
    assert isinstance(mlp, EnsembleMLP)
    assert [m.out_features for m in mlp.layers if isinstance(m, EnsembleLinear)] == [256, 256, 6]
    big = make_ensemble_network("residual", 2, 50, 6)
    assert isinstance(big, EnsembleResidualNet)
    assert len(big.blocks) == 2 and all(len(b.inner) == 3 * 4 for b in big.blocks)
    assert big.head.in_features == 1024


def test_factory_overrides_kwargs():
    net = make_ensemble_network("residual", 3, 10, 4, width=32, n_blocks=1)
    assert net.head.in_features == 32 and len(net.blocks) == 1
    assert net(torch.randn(2, 10)).shape == (3, 2, 4)


def test_factory_rejects_unknown_arch_and_kwargs():
    with pytest.raises(ValueError, match="arch must be one of.*'mlp'.*'residual'"):
        make_ensemble_network("transformer", 2, 10, 4)
    with pytest.raises(ValueError, match=r"\['depth'\].*allowed: \['block_depth', 'n_blocks', 'width'\]"):
        make_ensemble_network("residual", 2, 10, 4, depth=3)
    with pytest.raises(ValueError, match=r"\['width'\].*allowed: \['hidden_sizes'\]"):
        make_ensemble_network("mlp", 2, 10, 4, width=3)


@pytest.mark.parametrize(
    "kwargs, name", [({"hidden_sizes": (16, 0)}, r"hidden_sizes\[1\]"), ({"in_dim": 0}, "in_dim")]
)
def test_mlp_rejects_bad_sizes(kwargs, name):
    arguments = {"n_members": 2, "in_dim": 10, "out_dim": 4, **kwargs}
    with pytest.raises(ValueError, match=name):
        EnsembleMLP(**arguments)
