"""Torch building blocks for critics: grid-cell encodings and ensemble-native networks.

The critics of this project are ensembles (twin Q-functions, bootstrapped heads). The layers below hold
every member's parameters in stacked tensors, so a whole ensemble is evaluated with one batched matrix
multiply per layer instead of one module call per member: that removes E-fold Python and dispatch
overhead (which dominates at acting batch sizes), lets the batched multiply spread members over CPU
threads, and leaves the optimizer E times fewer parameter tensors to loop over. At update batches of a
few hundred the layers are bound by their FLOPs, which batching does not reduce, so the gain there is
smaller.

Every network takes inputs of shape ``(E, B, in)`` (one batch per member, e.g. bootstrapped samples) or
``(B, in)`` (one batch shared by all members) and returns ``(E, B, out)``.

A network's ``precision`` ("fp32" or "bf16") sets the dtype its layers compute in. With "bf16" the body
runs under ``torch.autocast``: the matrix multiplies, whose FLOPs dominate the big critic, run in
bfloat16 (4-5x the fp32 rate on a CPU with AMX), while the parameters, and therefore their gradients
and the optimizer's state, stay float32 and the output is cast back to float32, so losses, targets and
the temperature never see bfloat16.
"""

from __future__ import annotations

import contextlib
import functools
import math
import platform
from types import MappingProxyType
from typing import Any, Mapping, NamedTuple, Sequence

import torch
import torch.nn.functional as F
from torch import nn

from envs.codes import FACTORS_OF, N_CODES
from envs.validation import check_positive_int

ENCODINGS = ("raw", "scaled", "onehot", "factored")
# Encodings whose features are a lookup table of the code: a first layer can gather their weight rows.
CATEGORICAL_ENCODINGS = ("onehot", "factored")
PRECISIONS = ("fp32", "bf16")

# Read-only so that a caller tweaking "its" defaults cannot silently change every later network.
MLP_DEFAULTS: Mapping[str, Any] = MappingProxyType({"hidden_sizes": (256, 256)})
# The "big" critic of Wang et al. (2025): width 1024, two residual blocks of four dense layers.
RESIDUAL_DEFAULTS: Mapping[str, Any] = MappingProxyType({"width": 1024, "n_blocks": 2, "block_depth": 4})


def _encoding_table(encoding: str) -> torch.Tensor:
    """Float32 table ``(N_CODES, k)`` whose row ``c`` holds the features of cell code ``c``."""
    codes = torch.arange(N_CODES, dtype=torch.float32)
    if encoding == "raw":
        return codes[:, None]
    if encoding == "scaled":
        return codes[:, None] / (N_CODES - 1)
    if encoding == "onehot":
        return torch.eye(N_CODES, dtype=torch.float32)
    if encoding == "factored":
        # Columns: box on the grid, target, agent, agent carrying a box (see envs.codes.FACTORS_OF).
        return torch.as_tensor(FACTORS_OF, dtype=torch.float32)
    raise ValueError(f"encoding must be one of {ENCODINGS}, got {encoding!r}")


def cpu_has_native_bf16() -> bool:
    """Whether this CPU has bfloat16 dot-product instructions (AVX512-BF16 or AMX on x86, BF16 on Arm).

    Without them torch still accepts bfloat16 but emulates it, converting to float32 around float32
    arithmetic: no faster than float32 and paying for the conversions, so bf16 there would be a silent
    slowdown. oneDNN's own check
    (``torch.ops.mkldnn._is_mkldnn_bf16_supported``) does not tell the two apart on x86 (it accepts any
    AVX512 core), so x86 asks cpuinfo for the instructions themselves; on Arm oneDNN's check is
    cpuinfo's BF16 flag.
    """
    if platform.machine().lower() in ("x86_64", "amd64", "i386", "i686"):
        # Private helpers (torch >= 2.3 and 2.4); every CPU with AMX tiles has AMX-BF16.
        checks = ("_is_avx512_bf16_supported", "_is_amx_tile_supported")
        return any(getattr(torch.cpu, name, lambda: False)() for name in checks)
    return torch.backends.mkldnn.is_available() and torch.ops.mkldnn._is_mkldnn_bf16_supported()


@functools.cache
def native_bf16(device_type: str) -> bool:
    """Whether devices of ``device_type`` compute in bfloat16 natively (cached: asked at every forward)."""
    if device_type == "cpu":
        return cpu_has_native_bf16()
    if device_type == "cuda":
        return torch.cuda.is_available() and torch.cuda.is_bf16_supported(including_emulation=False)
    return False


def check_precision(precision: str, device_type: str | None = None) -> None:
    """Raise ValueError if ``precision`` is unknown or, given ``device_type``, the device cannot run it.

    Raises
    ------
    ValueError
        Naming the allowed values for an unknown ``precision``, and naming the option for "bf16" on a
        device without native bfloat16 (see :func:`cpu_has_native_bf16`).
    """
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {PRECISIONS}, got {precision!r}")
    if precision == "bf16" and device_type is not None and not native_bf16(device_type):
        raise ValueError(f"precision='bf16' needs native bfloat16 arithmetic, which this {device_type} lacks "
                         f"(x86 CPUs need AVX512-BF16 or AMX); emulated bf16 is no faster than fp32, "
                         f"use precision='fp32'")


def shared_weight_casts(precision: str, device_type: str) -> contextlib.AbstractContextManager:
    """A scope in which the bf16 forwards of every network share one cast of each weight.

    autocast casts a float32 parameter to bfloat16 at its first use in an autocast region and caches the
    cast until the outermost region exits. Each :class:`EnsembleNetwork` forward is a region of its own,
    so a caller that evaluates a network in several calls (rows in blocks, a loss and then the
    temperature's logits) casts its weights every time, which for the big critic costs as much as a
    forward pass of a few hundred rows. This scope is an outer autocast region that is *disabled*: it
    runs nothing in bfloat16 itself, but keeps the casts until it exits. Weights must not change inside
    it (an optimizer step would leave stale casts); a cast made without grad is not reused by a forward
    with grad (autocast checks). For "fp32" it does nothing.
    """
    if precision == "fp32":
        return contextlib.nullcontext()
    return torch.autocast(device_type, enabled=False)


def _check_integer(cells: torch.Tensor) -> None:
    if cells.is_floating_point() or cells.is_complex() or cells.dtype == torch.bool:
        raise TypeError(f"cells must be an integer tensor of cell codes, got dtype {cells.dtype}")


class CategoricalInput(NamedTuple):
    """A first-layer input made of one-hot blocks, given by the hot index of every block.

    One-hot (and factored) cell features make a dense first layer multiply mostly zeros: with ``C``
    cells of 12 codes, ``W @ onehot(x) = sum_c W[:, 12 c + x_c]``. A layer given this input gathers and
    sums weight rows instead (:class:`EnsembleLinear`): the same values as the dense product at a
    fraction of its cost, with a scatter-add of the output gradient into those rows as weight gradient.

    On the CPU, where most cells of a grid are empty (code 0), only the occupied cells (and extra blocks,
    such as an action) are gathered; the empty cells' code-0 rows enter through a product with the
    0/1 matrix ``empty`` (one column per cell, not 12), which is exact. Elsewhere every cell is
    gathered, keeping shapes static.

    Attributes
    ----------
    rows : Tensor
        ``(n,)`` int64, batch row by batch row: the expanded-weight rows to sum. Grid cell ``c`` with
        code ``x`` is row ``12 c + x``; extra one-hot blocks follow the cells (an action ``a`` is row
        ``12 n_cells + a``).
    counts : Tensor
        ``(B,)`` int64: how many entries of ``rows`` each batch row has.
    empty : Tensor or None
        ``(B, n_cells)`` float32, 1 where a cell holds code 0 and was left out of ``rows``; None when
        every cell is in ``rows`` or code 0 has no features (factored), so that empty cells add nothing.
    n_cells : int
        Number of grid cells per batch row.
    table : Tensor or None
        ``(12, k)`` features of each code (the factored encoding); None for one-hot, whose expanded
        weight is the layer's weight itself.
    """

    rows: torch.Tensor
    counts: torch.Tensor
    empty: torch.Tensor | None
    n_cells: int
    table: torch.Tensor | None

    @property
    def device(self) -> torch.device:
        return self.rows.device

    @property
    def offsets(self) -> torch.Tensor:
        """``(B,)``: where each batch row's entries start in ``rows`` (``embedding_bag``'s offsets)."""
        return torch.cumsum(self.counts, 0) - self.counts

    @property
    def n_features(self) -> int:
        """Width of the dense features the grid cells stand for (``n_cells * k``)."""
        return self.n_cells * (N_CODES if self.table is None else self.table.shape[1])

    def expanded_weight(self, weight: torch.Tensor) -> torch.Tensor:
        """The weight ``(E, in, out)`` as one row per (cell, code) and per extra one-hot feature.

        For one-hot that is the weight itself; for a table it is ``table @ W_cell`` per cell, a small
        differentiable product (12 x k x out per cell), after which the extra features' rows follow.
        """
        if self.table is None:
            return weight
        k = self.table.shape[1]
        cells = weight[:, :self.n_cells * k].unflatten(1, (self.n_cells, k))
        per_code = torch.einsum("qk,enko->enqo", self.table, cells).flatten(1, 2)
        return torch.cat([per_code, weight[:, self.n_cells * k:]], dim=1)

    def affine(self, weight: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
        """``x @ W + b`` for every member ``(E, B, out)``, from the layer's ``(E, in, out)`` weight."""
        expanded = self.expanded_weight(weight)
        # Without a gradient to take (acting, targets) the plain gather skips autograd.Function's
        # bookkeeping, which costs as much as the gather itself at acting batch sizes.
        needs_grad = torch.is_grad_enabled() and expanded.requires_grad
        gathered = _GatherSum.apply(self, expanded) if needs_grad else _gather_sum(self, expanded)
        if self.empty is None:
            return gathered + bias
        empty_rows = expanded[:, :self.n_cells * N_CODES:N_CODES]  # each cell's code-0 row
        empty = self.empty.expand(len(expanded), *self.empty.shape)
        return torch.baddbmm(bias, empty, empty_rows).add_(gathered)


def _gather_sum(x: CategoricalInput, weight: torch.Tensor) -> torch.Tensor:
    """The forward of :class:`_GatherSum`: one ``embedding_bag`` over the members' stacked weights."""
    n_members, n_rows, out_dim = weight.shape
    member = torch.arange(n_members, device=x.rows.device).view(-1, 1)
    out = F.embedding_bag((x.rows + n_rows * member).flatten(), weight.reshape(-1, out_dim),
                          (x.offsets + len(x.rows) * member).flatten(), mode="sum")
    return out.view(n_members, len(x.counts), out_dim)


class _GatherSum(torch.autograd.Function):
    """``out[e, b] = sum of weight[e, r]`` over the rows ``r`` of batch row ``b`` in a CategoricalInput.

    Both directions are sparse kernels. Forward: one ``embedding_bag`` (sum mode) over the members'
    weights stacked into one table, each member's rows offset into its own part. Backward: the
    sparse-dense product ``S^T @ grad`` with the 0/1 matrix ``S`` of the gathered (row, batch row)
    pairs, which on the CPU runs as one row-add per pair with the members' gradients side by side in one
    row (autograd's own embedding_bag backward is several times slower).
    """

    @staticmethod
    def forward(ctx: Any, x: CategoricalInput, weight: torch.Tensor) -> torch.Tensor:
        ctx.input = x
        ctx.weight_shape = weight.shape
        return _gather_sum(x, weight)

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[None, torch.Tensor]:
        x = ctx.input
        n_members, n_rows, out_dim = ctx.weight_shape
        batch_size = len(x.counts)
        bags = torch.repeat_interleave(torch.arange(batch_size, device=grad.device), x.counts,
                                       output_size=len(x.rows))
        # Uncoalesced on purpose: coalescing sorts the pairs, which costs more than the product saves.
        gathered = torch.sparse_coo_tensor(torch.stack([x.rows, bags]),
                                           torch.ones(len(x.rows), dtype=grad.dtype, device=grad.device),
                                           (n_rows, batch_size), check_invariants=False)
        grad_weight = torch.sparse.mm(gathered, grad.transpose(0, 1).reshape(batch_size, -1))
        return None, grad_weight.view(n_rows, n_members, out_dim).transpose(0, 1)


class GridEncoding(nn.Module):
    """Map flattened grids of cell codes ``(..., C)`` to float features ``(..., C * k)``.

    Cell codes are categorical, so feeding them as numbers (``"raw"``, the paper's default) imposes a
    meaningless order; the other encodings exist to measure how much that matters. Features are laid out
    cell by cell: the ``k`` features of cell 0, then those of cell 1, and so on.

    Parameters
    ----------
    encoding : str
        ``"raw"`` (the code as a float), ``"scaled"`` (code / 11, keeping inputs in [0, 1]),
        ``"onehot"`` (12 indicator features) or ``"factored"`` (4 binary features: a box lies on the
        cell, the cell is a target, the agent stands on it, the agent carries a box).

    Raises
    ------
    ValueError
        If ``encoding`` is not one of the four names above.
    """

    def __init__(self, encoding: str = "raw") -> None:
        super().__init__()
        self.encoding = encoding
        # A lookup table turns encoding into one gather; non-persistent because it follows from
        # `encoding` alone and would only bloat (and pin the format of) saved state dicts.
        self.register_buffer("table", _encoding_table(encoding), persistent=False)

    @property
    def features_per_cell(self) -> int:
        """Number of features ``k`` each cell is encoded into."""
        return self.table.shape[1]

    def out_dim(self, n_cells: int) -> int:
        """Length of the encoded feature vector of a grid with ``n_cells`` cells."""
        check_positive_int(n_cells=n_cells)
        return n_cells * self.features_per_cell

    def forward(self, cells: torch.Tensor) -> torch.Tensor:
        """Encode integer cell codes ``(..., C)`` into float32 features ``(..., C * k)``.

        Codes are not range-checked here: that would read a value back from the device at every
        forward. They are checked once where observations enter a model (``predict``, the replay
        buffer's ``add``; see :func:`check_cell_codes`).

        Raises
        ------
        TypeError
            If ``cells`` is not an integer tensor (floats would hide a wrong preprocessing step).
        """
        _check_integer(cells)
        if self.features_per_cell == 1:
            # "raw" and "scaled": one feature per cell, a scaled cast is cheaper than a gather.
            return (cells.to(torch.float32).mul_(self.table[1, 0]) if self.encoding == "scaled"
                    else cells.float())
        return F.embedding(cells.long(), self.table).flatten(-2)

    @property
    def is_categorical(self) -> bool:
        """Whether the features are a table lookup of each code (see :class:`CategoricalInput`)."""
        return self.encoding in CATEGORICAL_ENCODINGS

    def categorical(self, grids: Sequence[torch.Tensor], extra: torch.Tensor | None = None,
                    skip_empty: bool | None = None) -> CategoricalInput:
        """The concatenated encodings of ``grids`` (each ``(B, C)``), and optionally of one more one-hot
        block whose hot index is ``extra`` ``(B,)`` (an action), as a :class:`CategoricalInput`.

        Equals ``cat([self(g) for g in grids] + [one_hot(extra)])`` as the input of a first layer.
        ``skip_empty`` gathers the occupied cells only, relative to code 0 (see
        :class:`CategoricalInput`); None does so on the CPU only.

        Raises
        ------
        ValueError
            If the encoding is not categorical ("raw" and "scaled" multiply dense features).
        TypeError
            If a grid is not an integer tensor.
        """
        if not self.is_categorical:
            raise ValueError(f"encoding {self.encoding!r} is not categorical; one of {CATEGORICAL_ENCODINGS} "
                             f"is needed for a gathered first layer")
        n_cells = 0
        rows = []
        for grid in grids:
            _check_integer(grid)
            cell_index = torch.arange(n_cells, n_cells + grid.shape[-1], device=grid.device)
            rows.append(grid.long() + cell_index * N_CODES)
            n_cells += grid.shape[-1]
        if extra is not None:
            rows.append(extra.long().view(-1, 1) + n_cells * N_CODES)
        slots = torch.cat(rows, dim=-1)  # (B, S)
        table = None if self.encoding == "onehot" else self.table
        batch_size, n_slots = slots.shape
        if not (slots.device.type == "cpu" if skip_empty is None else skip_empty):
            # A selection of the occupied cells has a data-dependent size, for which an accelerator's
            # host would wait: every cell is gathered there.
            counts = torch.full((batch_size,), n_slots, device=slots.device)
            return CategoricalInput(slots.flatten(), counts, None, n_cells, table)
        gathered = slots % N_CODES != 0
        gathered[:, n_cells:] = True  # extra blocks are always gathered
        counts = gathered.sum(dim=1)
        empty = None
        if table is None or bool(table[0].any()):  # code 0 has features: empty cells add their row
            empty = (~gathered[:, :n_cells]).to(torch.float32)
        return CategoricalInput(slots[gathered], counts, empty, n_cells, table)

    def extra_repr(self) -> str:
        return f"encoding={self.encoding!r}"


class EnsembleLinear(nn.Module):
    """``E`` independent affine maps ``x @ W[e] + b[e]`` evaluated with one ``torch.baddbmm``.

    Weights are stored as ``(E, in, out)`` (already transposed) so the batched multiply needs no copy.
    Each member's weight is drawn like ``torch.nn.Linear``'s default, U(-1/sqrt(in), 1/sqrt(in)),
    independently of the other members, so members start decorrelated; biases start at zero.

    Parameters
    ----------
    n_members : int
        Ensemble size ``E``.
    in_features, out_features : int
        Input and output sizes of every member.
    """

    def __init__(self, n_members: int, in_features: int, out_features: int) -> None:
        super().__init__()
        check_positive_int(n_members=n_members, in_features=in_features, out_features=out_features)
        self.n_members = n_members
        self.in_features = in_features
        self.out_features = out_features
        self.weight = nn.Parameter(torch.empty(n_members, in_features, out_features))
        self.bias = nn.Parameter(torch.empty(n_members, 1, out_features))
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Redraw the weights (nn.Linear's kaiming_uniform(a=sqrt(5)) bound) and zero the biases.

        ``nn.init.kaiming_uniform_`` cannot be used directly: on a 3-D tensor it would take
        ``in * out`` as the fan-in, so the bound is written out.
        """
        bound = 1.0 / math.sqrt(self.in_features)
        with torch.no_grad():
            self.weight.uniform_(-bound, bound)
            self.bias.zero_()

    def forward(self, x: torch.Tensor | CategoricalInput) -> torch.Tensor:
        """Apply every member to ``x`` of shape ``(E, B, in)`` or, shared by all members, ``(B, in)``,
        or to a :class:`CategoricalInput` shared by all members."""
        if isinstance(x, CategoricalInput):
            return self._forward_categorical(x)
        if x.dim() == 2:
            # A stride-0 view: the shared batch is not copied E times.
            x = x.expand(self.n_members, *x.shape)
        elif x.dim() != 3 or x.shape[0] != self.n_members:
            raise ValueError(
                f"x must have shape (B, {self.in_features}) or ({self.n_members}, B, {self.in_features}),"
                f" got {tuple(x.shape)}"
            )
        return torch.baddbmm(self.bias, x, self.weight)

    def forward_leading(self, x: torch.Tensor | CategoricalInput) -> torch.Tensor:
        """The layer on an input that holds only its leading features (``(B, n)``, the rest zero).

        A :class:`CategoricalInput` names the rows it uses, so it takes the plain forward.
        """
        if isinstance(x, CategoricalInput):
            return self(x)
        return torch.baddbmm(self.bias, x.expand(self.n_members, *x.shape), self.weight[:, :x.shape[-1]])

    def _forward_categorical(self, x: CategoricalInput) -> torch.Tensor:
        """Gather-sum of the weight rows ``x`` names, in float32 (exact for a sum of weights, and cheap),
        returned in autocast's dtype inside an autocast region like the dense product's output."""
        device = x.device.type
        with torch.autocast(device, enabled=False):
            out = x.affine(self.weight, self.bias)
        return out.to(torch.get_autocast_dtype(device)) if torch.is_autocast_enabled(device) else out

    def extra_repr(self) -> str:
        return f"n_members={self.n_members}, in_features={self.in_features}, out_features={self.out_features}"


class EnsembleLayerNorm(nn.Module):
    """LayerNorm over the last dimension with a separate affine transform per ensemble member.

    Parameters
    ----------
    n_members : int
        Ensemble size ``E``.
    dim : int
        Size of the normalised (last) dimension.
    eps : float
        Added to the variance, as in ``torch.nn.LayerNorm``.
    """

    def __init__(self, n_members: int, dim: int, eps: float = 1e-5) -> None:
        super().__init__()
        check_positive_int(n_members=n_members, dim=dim)
        self.n_members = n_members
        self.dim = dim
        self.eps = eps
        self.weight = nn.Parameter(torch.ones(n_members, 1, dim))
        self.bias = nn.Parameter(torch.zeros(n_members, 1, dim))
        # Not state: torch's CPU kernel normalises about twice as fast with an affine weight as without,
        # so the shared normalisation runs with a unit weight before the per-member map.
        self.register_buffer("unit_weight", torch.ones(dim), persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Normalise ``x`` of shape ``(E, B, dim)`` and apply member ``e``'s affine map to ``x[e]``."""
        if self.n_members == 1:
            # One member's affine map fits the fused kernel, whose backward also reduces the affine
            # gradients itself: about twice as fast as normalising and applying the map separately.
            return F.layer_norm(x, (self.dim,), self.weight.view(-1), self.bias.view(-1), self.eps)
        # Normalisation is member-agnostic, so the fused kernel runs once over all members. The affine
        # parameters take the activations' dtype: float32 parameters would promote bf16 activations
        # (under autocast) to float32 and double the memory traffic of every following elementwise op.
        # A product and a sum, not one addcmul: addcmul's backward reduces its broadcast operands about
        # twice as slowly on the CPU (fwd + bwd 0.71 -> 0.40 ms at (2, 256, 256)).
        normalised = F.layer_norm(x, (self.dim,), self.unit_weight, None, self.eps)
        return normalised * self.weight.to(x.dtype) + self.bias.to(x.dtype)

    def extra_repr(self) -> str:
        return f"n_members={self.n_members}, dim={self.dim}, eps={self.eps}"


class EnsembleNetwork(nn.Module):
    """Base of the critic bodies: runs :meth:`body` at the network's precision, returns float32.

    The one place where precision is applied, so every critic of every algorithm gets the same
    mechanism. Autocast is entered per forward call and only for "bf16", so the fp32 path is the plain
    body call; the device type comes from the input, so the same network runs on CPU and CUDA. Backward
    passes replay the dtypes autocast chose in the forward; parameter gradients arrive as float32.

    Parameters
    ----------
    n_members : int
        Ensemble size ``E``.
    precision : {"fp32", "bf16"}
        The dtype of the body's computations; "bf16" on a device without native bfloat16 raises a
        ValueError at the first forward (see :func:`check_precision`).
    """

    def __init__(self, n_members: int, precision: str = "fp32") -> None:
        super().__init__()
        check_precision(precision)
        self.n_members = n_members
        self.precision = precision

    def body(self, x: torch.Tensor) -> torch.Tensor:
        """The network's layers applied to ``x``, in whatever dtype autocast selects."""
        raise NotImplementedError

    def forward(self, x: torch.Tensor | CategoricalInput) -> torch.Tensor:
        """Map ``(E, B, in_dim)`` or shared ``(B, in_dim)`` inputs, or a shared :class:`CategoricalInput`,
        to float32 ``(E, B, out_dim)``."""
        if self.precision == "fp32":
            return self.body(x)
        check_precision(self.precision, x.device.type)
        with torch.autocast(x.device.type, dtype=torch.bfloat16):
            out = self.body(x)
        return out.float()

    def extra_repr(self) -> str:
        return f"precision={self.precision!r}"


class EnsembleMLP(EnsembleNetwork):
    """Ensemble of MLPs: per hidden layer Linear -> GELU -> LayerNorm, then a linear output layer.

    LayerNorm sits after the activation and not on the output, so the critic's values stay unbounded
    while its hidden features stay well scaled under the moving TD targets.

    Parameters
    ----------
    n_members : int
        Ensemble size ``E``.
    in_dim, out_dim : int
        Input and output sizes of every member.
    hidden_sizes : sequence of int
        Widths of the hidden layers; empty gives an ensemble of linear models.
    precision : {"fp32", "bf16"}
        See :class:`EnsembleNetwork`.
    """

    def __init__(
        self,
        n_members: int,
        in_dim: int,
        out_dim: int,
        hidden_sizes: Sequence[int] = MLP_DEFAULTS["hidden_sizes"],
        precision: str = "fp32",
    ) -> None:
        super().__init__(n_members, precision)
        check_positive_int(in_dim=in_dim, out_dim=out_dim)
        for i, size in enumerate(hidden_sizes):
            check_positive_int(**{f"hidden_sizes[{i}]": size})
        layers: list[nn.Module] = []
        width = in_dim
        for size in hidden_sizes:
            layers += [EnsembleLinear(n_members, width, size), nn.GELU(), EnsembleLayerNorm(n_members, size)]
            width = size
        layers.append(EnsembleLinear(n_members, width, out_dim))
        self.layers = nn.Sequential(*layers)

    def body(self, x: torch.Tensor) -> torch.Tensor:
        return self.layers(x)


def _dense_block(n_members: int, in_dim: int, width: int) -> list[nn.Module]:
    """Dense -> LayerNorm -> Swish, the unit every layer of the residual net is made of."""
    return [EnsembleLinear(n_members, in_dim, width), EnsembleLayerNorm(n_members, width), nn.SiLU()]


class ResidualBlock(nn.Module):
    """``x + f(x)`` where ``f`` is ``depth`` x [Dense -> LayerNorm -> Swish] at constant width.

    The skip is added after the last activation (Wang et al., 2025), so a block whose inner layers
    output zero is exactly the identity; that is what lets very deep critics train.
    """

    def __init__(self, n_members: int, width: int, depth: int) -> None:
        super().__init__()
        check_positive_int(block_depth=depth)
        self.inner = nn.Sequential(*(m for _ in range(depth) for m in _dense_block(n_members, width, width)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.inner(x)


class EnsembleResidualNet(EnsembleNetwork):
    """Ensemble of the scaled residual critics of Wang et al. (2025), "1000 Layer Networks for
    Self-Supervised RL".

    Structure: Dense(width) -> LayerNorm -> Swish, then ``n_blocks`` :class:`ResidualBlock` s of
    ``block_depth`` dense layers each, then a linear output layer. All biases start at zero.

    Parameters
    ----------
    n_members : int
        Ensemble size ``E``.
    in_dim, out_dim : int
        Input and output sizes of every member.
    width : int
        Width of every hidden layer (the skips need a constant width).
    n_blocks : int
        Number of residual blocks.
    block_depth : int
        Dense layers per residual block.
    precision : {"fp32", "bf16"}
        See :class:`EnsembleNetwork`.
    """

    def __init__(
        self,
        n_members: int,
        in_dim: int,
        out_dim: int,
        width: int = RESIDUAL_DEFAULTS["width"],
        n_blocks: int = RESIDUAL_DEFAULTS["n_blocks"],
        block_depth: int = RESIDUAL_DEFAULTS["block_depth"],
        precision: str = "fp32",
    ) -> None:
        super().__init__(n_members, precision)
        check_positive_int(in_dim=in_dim, out_dim=out_dim, width=width, n_blocks=n_blocks)
        self.stem = nn.Sequential(*_dense_block(n_members, in_dim, width))
        self.blocks = nn.Sequential(*(ResidualBlock(n_members, width, block_depth) for _ in range(n_blocks)))
        self.head = EnsembleLinear(n_members, width, out_dim)

    def body(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.blocks(self.stem(x)))


# Architecture name -> (network class, its default keyword arguments).
ARCHITECTURES: Mapping[str, tuple[type[EnsembleNetwork], Mapping[str, Any]]] = MappingProxyType(
    {"mlp": (EnsembleMLP, MLP_DEFAULTS), "residual": (EnsembleResidualNet, RESIDUAL_DEFAULTS)}
)


def make_ensemble_network(
    arch: str, n_members: int, in_dim: int, out_dim: int, precision: str = "fp32", **arch_kwargs: Any
) -> EnsembleNetwork:
    """Build an ensemble critic body by name, so configs can pick the architecture as a string.

    Parameters
    ----------
    arch : str
        ``"mlp"`` (:class:`EnsembleMLP`) or ``"residual"`` (:class:`EnsembleResidualNet`).
    n_members, in_dim, out_dim : int
        Ensemble size and per-member input / output sizes.
    precision : {"fp32", "bf16"}
        See :class:`EnsembleNetwork`.
    **arch_kwargs
        Overrides of the architecture's defaults (:data:`MLP_DEFAULTS` or :data:`RESIDUAL_DEFAULTS`).

    Raises
    ------
    ValueError
        If ``arch`` is unknown or ``arch_kwargs`` holds keys the architecture does not take; checked
        here, not left to a TypeError, so that a typo in a config names the allowed keys.
    """
    if arch not in ARCHITECTURES:
        raise ValueError(f"arch must be one of {tuple(ARCHITECTURES)}, got {arch!r}")
    network, defaults = ARCHITECTURES[arch]
    unknown = sorted(set(arch_kwargs) - set(defaults))
    if unknown:
        raise ValueError(f"unknown arch_kwargs {unknown} for arch {arch!r}; allowed: {sorted(defaults)}")
    return network(n_members, in_dim, out_dim, precision=precision, **{**defaults, **arch_kwargs})
