"""Distances between embeddings for contrastive critics: Euclidean and the MRN quasimetric.

Both are written *pairwise*: ``x`` of shape ``(..., P, d)`` and ``y`` of shape ``(..., R, d)`` give the
``(..., P, R)`` distances of every row of ``x`` to every row of ``y``. A contrastive critic needs exactly
that (every state-action of a batch against every goal), and computing it pairwise avoids
materialising the ``(P, R, d)`` differences wherever a dedicated kernel exists.
"""

from __future__ import annotations

import torch as th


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
    if isinstance(n_components, bool) or not isinstance(n_components, int) or n_components < 1:
        raise ValueError(f"n_components must be a positive integer, got {n_components!r}")
    width = x.shape[-1]
    if width % (2 * n_components) or y.shape[-1] != width:
        raise ValueError(f"embedding widths must be equal multiples of 2 * n_components = "
                         f"{2 * n_components}, got {width} and {y.shape[-1]}")
    half = width // n_components // 2
    # (..., K, P, d / K): each component becomes a batch dimension of the pairwise computations.
    x_parts = x.unflatten(-1, (n_components, 2 * half)).movedim(-2, -3)
    y_parts = y.unflatten(-1, (n_components, 2 * half)).movedim(-2, -3)
    symmetric = euclidean_distances(x_parts[..., :half], y_parts[..., :half])
    asymmetric = (x_parts[..., half:].unsqueeze(-2) - y_parts[..., half:].unsqueeze(-3)).amax(dim=-1).relu()
    return (symmetric + asymmetric).mean(dim=-3)
