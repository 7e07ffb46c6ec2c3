"""Distances between embeddings for contrastive critics: Euclidean and the MRN quasimetric.

Both are written *pairwise*: ``x`` of shape ``(..., P, d)`` and ``y`` of shape ``(..., R, d)`` give the
``(..., P, R)`` distances of every row of ``x`` to every row of ``y``. A contrastive critic needs exactly
that (every state-action of a batch against every goal), and computing it pairwise avoids
materialising the ``(P, R, d)`` differences: a dedicated kernel does it for the Euclidean distance, and
the MRN distance is built on blocks of pairs small enough to stay in cache.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator

import torch as th

from envs.validation import check_positive_int

# Pairs (one component of one (x_p, y_r) pair each) per block of the CPU MRN kernel: its buffers of
# n_dims x 2**15 float32 values (512 KiB for 4 dimensions) stay in a core's L2 cache. Measured on one
# thread at batch 256: 2**14 and 2**17 are 20-25% slower (per-op dispatch, cache misses).
_BLOCK_PAIRS = 1 << 15
# (lead rows, components, rows) of the MRN kernel's (L, K, P) grid.
_Block = tuple[slice, slice, slice]


def euclidean_distances(x: th.Tensor, y: th.Tensor) -> th.Tensor:
    """Pairwise L2 distances ``(..., P, R)`` of ``x`` ``(..., P, d)`` and ``y`` ``(..., R, d)``.

    The direct (difference-based) kernel is used instead of ``torch.cdist``'s default matrix-product
    shortcut: that shortcut loses precision to cancellation for nearby points, so ``d(x, x)`` would not
    be 0 and distances between matched embeddings (the positives of a contrastive loss) would be noisy.
    Its gradient at zero distance is 0 rather than NaN.
    """
    return th.cdist(x, y, compute_mode="donot_use_mm_for_euclid_dist")


def mrn_distance(x: th.Tensor, y: th.Tensor, n_components: int = 8) -> th.Tensor:
    """Pairwise Metric Residual Network quasimetric (Liu et al., 2022, as in Myers et al., 2024).

    Each embedding of width ``d`` is cut into ``n_components`` consecutive components of
    ``d / n_components`` dimensions, and each component into a symmetric first half and an asymmetric
    second half (``d = 64`` and 8 components: dimensions ``8k .. 8k+3`` are the symmetric part of
    component ``k``, ``8k+4 .. 8k+7`` its asymmetric part). A component contributes

        ``||x_sym - y_sym||_2 + max_i ReLU(x_asym,i - y_asym,i)``

    and the distance is the mean over components. Both terms are zero for ``x == y`` and satisfy the
    triangle inequality, the second is asymmetric, so the result is a quasimetric: it can encode that
    reaching ``y`` from ``x`` takes longer than the way back, which a norm of ``x - y`` cannot.

    The gradient is that of the formula as autograd would take it through ``torch.cdist`` (direct
    mode), ``amax`` and ``relu``: 0 for the norm of a zero difference, shared equally between tied
    maxima, 0 where the maximum is not positive. It is computed by hand (:class:`_MRNDistance`) on
    cache-sized blocks of pairs: autograd through the formula keeps a ``(..., K, P, R, d / 2K)``
    difference tensor whose ``amax`` backward alone made a CMD update several times slower than CRL's.
    That tensor is small when ``P`` or ``R`` is 1 (acting), and autograd takes the formula then.

    Parameters
    ----------
    x, y : th.Tensor
        Embeddings ``(..., P, d)`` and ``(..., R, d)`` with broadcastable leading dimensions.
    n_components : int
        Number of components ``K``; ``d`` must be a multiple of ``2 * K``.

    Returns
    -------
    th.Tensor
        ``(..., P, R)``: entry ``[p, r]`` is ``d(x_p, y_r)``.

    Raises
    ------
    ValueError
        If ``n_components`` is not a positive integer or ``d`` is not a multiple of ``2 * n_components``.
    """
    check_positive_int(n_components=n_components)
    width = x.shape[-1]
    if width % (2 * n_components) or y.shape[-1] != width:
        raise ValueError(f"embedding widths must be equal multiples of 2 * n_components = "
                         f"{2 * n_components}, got {width} and {y.shape[-1]}")
    if min(x.shape[-2], y.shape[-2]) == 1:
        return _mrn_through_autograd(x, y, n_components)
    return _MRNDistance.apply(x, y, n_components)


def mrn_parts(x: th.Tensor, y: th.Tensor, n_components: int = 8) -> tuple[th.Tensor, th.Tensor]:
    """The symmetric and asymmetric terms of :func:`mrn_distance`, each ``(..., P, R)``, summing to it.

    Each is the mean over components of its term (the Euclidean norm of the symmetric halves, the
    ReLU of the largest asymmetric difference), so ``symmetric + asymmetric == mrn_distance(x, y)``.
    Diagnostics use them to measure how much of a learned distance is asymmetric. Autograd goes
    through the formula, which keeps a ``(..., K, P, R, d / 2K)`` difference tensor: cheap for one row
    on a side (acting) or for analysis batches, too slow for training losses (:class:`_MRNDistance`).
    """
    check_positive_int(n_components=n_components)
    half = x.shape[-1] // n_components // 2
    differences = (x.unsqueeze(-2) - y.unsqueeze(-3)).unflatten(-1, (n_components, 2, half))
    symmetric = th.linalg.vector_norm(differences[..., 0, :], dim=-1)
    asymmetric = differences[..., 1, :].amax(dim=-1).relu()
    return symmetric.mean(dim=-1), asymmetric.mean(dim=-1)


def _mrn_through_autograd(x: th.Tensor, y: th.Tensor, n_components: int) -> th.Tensor:
    """:func:`mrn_distance` for a single row on one side (acting: each row's actions against its goal).

    The pairwise differences are then no larger than the other side's embeddings, so the formula can
    be differentiated by autograd at little cost, while :class:`_MRNDistance`'s broadcasts would have
    inner loops one pair long. ``vector_norm``'s gradient at 0 is 0, as ``cdist``'s.
    """
    symmetric, asymmetric = mrn_parts(x, y, n_components)
    return symmetric + asymmetric


def _component_columns(t: th.Tensor, lead: th.Size, n_components: int) -> th.Tensor:
    """Embeddings ``(..., N, K * 2h)`` as columns ``(L, K, 2h, N)``, ``L`` the flattened ``lead`` dims.

    Column ``[l, k, j]`` holds dimension ``j`` of component ``k`` for every row, contiguous, so that
    the pairwise difference of two such columns is a broadcast whose inner loop is vectorised.
    """
    rows, width = t.shape[-2:]
    parts = t.expand(*lead, rows, width).reshape(math.prod(lead), rows, n_components, width // n_components)
    return parts.permute(0, 2, 3, 1).contiguous()


def _blocks(x_cols: th.Tensor, y_cols: th.Tensor) -> Iterator[tuple[_Block, th.Tensor, th.Tensor, th.Tensor]]:
    """Blocks of the pairs of columns ``x_cols`` ``(L, K, 2h, P, 1)`` and ``y_cols`` ``(L, K, 2h, 1, R)``.

    Yields ``(block, x_block, y_block, buffer)``: the (lead, component, row) slices, the columns they
    select and a view of a buffer ``(lead rows, components, h, rows, R)`` shared by all blocks, for
    the block's differences. On a CPU a block holds about :data:`_BLOCK_PAIRS` pairs: whole lead rows
    when all ``K`` components of one fit, else a divisor of ``K`` components of one lead row when all
    ``P`` rows fit, else rows of one component; it always takes all ``R`` columns. Elsewhere one block
    holds everything, so that the kernel count stays small.
    """
    n_lead, n_components, width, n_rows, _ = x_cols.shape
    n_cols = y_cols.shape[-1]
    pairs = n_rows * n_cols
    max_pairs = _BLOCK_PAIRS if x_cols.device.type == "cpu" else max(1, n_lead * n_components * pairs)
    if pairs > max_pairs:
        rows = max(1, max_pairs // n_cols)
        shape = (1, 1, rows)
        blocks = [(slice(lead, lead + 1), slice(k, k + 1), slice(row, row + rows))
                  for lead in range(n_lead) for k in range(n_components) for row in range(0, n_rows, rows)]
    elif (per_block := max_pairs // max(pairs, 1)) >= n_components:
        leads = per_block // n_components
        shape = (min(leads, n_lead), n_components, n_rows)
        blocks = [(slice(lead, lead + leads), slice(None), slice(None)) for lead in range(0, n_lead, leads)]
    else:
        components = next(c for c in range(per_block, 0, -1) if n_components % c == 0)
        shape = (1, components, n_rows)
        blocks = [(slice(lead, lead + 1), slice(k, k + components), slice(None))
                  for lead in range(n_lead) for k in range(0, n_components, components)]
    buffer = x_cols.new_empty(shape[0], shape[1], width // 2, shape[2], n_cols)
    for block in blocks:
        leads, components, rows = block
        x_block = x_cols[leads, components, :, rows]
        yield block, x_block, y_cols[leads, components], buffer[:len(x_block), :, :, :x_block.shape[3]]


def _reduce_dims(values: th.Tensor, op: Callable[..., th.Tensor], out: th.Tensor) -> th.Tensor:
    """Reduce ``values`` ``(n, k, dims, rows, cols)`` over ``dims`` with the binary ``op`` into ``out``.

    One elementwise call per dimension: torch's reduction kernels are several times slower over such a
    short axis that is not the innermost one.
    """
    first, *rest = values.unbind(2)
    if not rest:
        return out.copy_(first)
    op(first, rest[0], out=out)
    for value in rest[1:]:
        op(out, value, out=out)
    return out


class _MRNDistance(th.autograd.Function):
    """:func:`mrn_distance` with a hand-written backward, computed block by block (:func:`_blocks`).

    The forward keeps, per pair and component, the Euclidean norm ``s`` of the symmetric differences
    and ``m``, the ReLU of the largest asymmetric difference: two ``(L, K, P, R)`` tensors. The
    differences themselves are only ever held for one block (in L2 on a CPU; on other devices the
    whole batch is one block, so that the kernel count stays small): the backward recomputes them,
    a broadcast subtraction being cheaper than storing and re-reading them. With ``g`` the incoming
    gradient over ``K`` and ``u`` a dimension's differences, the gradients are row and column sums of

    - ``g u / s`` for a symmetric dimension, 0 where ``s == 0`` (``u`` is 0 there too; ``g / s`` is
      infinite or NaN exactly there, as ``s`` is either 0 or above ``sqrt`` of the smallest subnormal);
    - ``g [u == m] [m > 0] / n`` for an asymmetric one, ``n`` the number of dimensions attaining the
      maximum, since ``amax`` shares the gradient between ties and ``relu`` passes none at 0.
    """

    @staticmethod
    def forward(ctx, x: th.Tensor, y: th.Tensor, n_components: int) -> th.Tensor:
        dtype = th.result_type(x, y)
        lead = th.broadcast_shapes(x.shape[:-2], y.shape[:-2])
        x_cols = _component_columns(x.to(dtype), lead, n_components).unsqueeze(-1)  # (L, K, 2h, P, 1)
        y_cols = _component_columns(y.to(dtype), lead, n_components).unsqueeze(-2)  # (L, K, 2h, 1, R)
        n_lead, _, width, n_rows, _ = x_cols.shape
        n_cols, half = y_cols.shape[-1], width // 2
        norms = x_cols.new_empty(n_lead, n_components, n_rows, n_cols)
        maxima = th.empty_like(norms)
        distance = x_cols.new_zeros(n_lead, n_rows, n_cols)
        for block, x_block, y_block, diff in _blocks(x_cols, y_cols):
            norm, maximum = norms[block], maxima[block]
            th.sub(x_block[:, :, :half], y_block[:, :, :half], out=diff).square_()
            _reduce_dims(diff, th.add, norm).sqrt_()
            th.sub(x_block[:, :, half:], y_block[:, :, half:], out=diff)
            _reduce_dims(diff, th.maximum, maximum).clamp_min_(0)
            distance[block[0], block[2]].add_((norm + maximum).sum(1))
        ctx.save_for_backward(x_cols, y_cols, norms, maxima)
        ctx.shapes = (x.shape, y.shape, lead)
        return distance.div_(n_components).view(*lead, n_rows, n_cols)

    @staticmethod
    def backward(ctx, grad: th.Tensor) -> tuple[th.Tensor, th.Tensor, None]:
        x_cols, y_cols, norms, maxima = ctx.saved_tensors
        x_shape, y_shape, lead = ctx.shapes
        n_lead, n_components, width, n_rows, _ = x_cols.shape
        n_cols, half = y_cols.shape[-1], width // 2
        grad = grad.to(norms.dtype).reshape(n_lead, 1, n_rows, n_cols) / n_components
        grad_x = x_cols.new_empty(n_lead, n_components, width, n_rows)
        grad_y = y_cols.new_zeros(n_lead, n_components, width, n_cols)  # summed over row blocks
        for block, x_block, y_block, diff in _blocks(x_cols, y_cols):
            leads, components, rows = block
            norm, maximum = norms[block], maxima[block]
            weight, is_positive = th.empty_like(norm), th.empty_like(norm)
            block_grad = grad[leads, :, rows]
            grad_x_block, grad_y_block = grad_x[leads, components, :, rows], grad_y[leads, components]
            th.div(block_grad, norm, out=weight).nan_to_num_(0.0, 0.0, 0.0)
            th.sub(x_block[:, :, :half], y_block[:, :, :half], out=diff).mul_(weight.unsqueeze(2))
            th.sum(diff, -1, out=grad_x_block[:, :, :half])
            grad_y_block[:, :, :half].sub_(diff.sum(-2))
            th.sub(x_block[:, :, half:], y_block[:, :, half:], out=diff)
            th.eq(diff, maximum.unsqueeze(2), out=diff)
            ties = _reduce_dims(diff, th.add, weight).clamp_min_(1)
            th.div(block_grad, ties, out=weight).mul_(th.gt(maximum, 0, out=is_positive))
            diff.mul_(weight.unsqueeze(2))
            th.sum(diff, -1, out=grad_x_block[:, :, half:])
            grad_y_block[:, :, half:].sub_(diff.sum(-2))
        grad_x = grad_x.permute(0, 3, 1, 2).reshape(*lead, n_rows, n_components * width).sum_to_size(x_shape)
        grad_y = grad_y.permute(0, 3, 1, 2).reshape(*lead, n_cols, n_components * width).sum_to_size(y_shape)
        return grad_x, grad_y, None

