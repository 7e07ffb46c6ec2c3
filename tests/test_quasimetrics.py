"""Tests of the pairwise distances: the MRN kernel against its formula (values and gradients), and the L2."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import sb3_stitch.common.quasimetrics as quasimetrics
from sb3_stitch.common.quasimetrics import euclidean_distances, mrn_distance

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def formula_mrn_distance(x: torch.Tensor, y: torch.Tensor, n_components: int = 8) -> torch.Tensor:
    """The MRN distance as it was written before the hand-written kernel, differentiated by autograd.

    Kept verbatim as the reference the kernel's values and gradients must reproduce.
    """
    half = x.shape[-1] // n_components // 2
    x_parts = x.unflatten(-1, (n_components, 2 * half)).movedim(-2, -3)
    y_parts = y.unflatten(-1, (n_components, 2 * half)).movedim(-2, -3)
    symmetric = torch.cdist(x_parts[..., :half], y_parts[..., :half],
                            compute_mode="donot_use_mm_for_euclid_dist")
    asymmetric = (x_parts[..., half:].unsqueeze(-2) - y_parts[..., half:].unsqueeze(-3)).amax(dim=-1).relu()
    return (symmetric + asymmetric).mean(dim=-3)


def numpy_mrn(x: np.ndarray, y: np.ndarray, n_components: int,
              upstream: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """MRN distances ``(P, R)`` of rows ``x`` ``(P, d)`` and ``y`` ``(R, d)`` pair by pair, as documented.

    With ``upstream`` ``(P, R)`` also the gradients of ``sum(upstream * distances)`` with respect to
    ``x`` and ``y``, under the documented conventions: 0 for the norm of a zero difference, an equal
    share for each tied maximum, nothing where the maximum is not positive. Without it they are zeros.
    """
    upstream = np.zeros((len(x), len(y))) if upstream is None else upstream
    size = x.shape[-1] // n_components
    half = size // 2
    distances = np.zeros((len(x), len(y)))
    grad_x, grad_y = np.zeros_like(x, dtype=np.float64), np.zeros_like(y, dtype=np.float64)
    for p in range(len(x)):
        for r in range(len(y)):
            weight = upstream[p, r] / n_components
            for k in range(n_components):
                sym = slice(k * size, k * size + half)
                asym = slice(k * size + half, (k + 1) * size)
                difference = x[p, sym] - y[r, sym]
                norm = np.linalg.norm(difference)
                if norm > 0:
                    grad_x[p, sym] += weight * difference / norm
                    grad_y[r, sym] -= weight * difference / norm
                differences = x[p, asym] - y[r, asym]
                maximum = differences.max()
                if maximum > 0:
                    share = (differences == maximum) / np.sum(differences == maximum)
                    grad_x[p, asym] += weight * share
                    grad_y[r, asym] -= weight * share
                distances[p, r] += (norm + max(maximum, 0.0)) / n_components
    return distances, grad_x, grad_y


def values_and_gradients(distance, x: torch.Tensor, y: torch.Tensor, upstream: torch.Tensor,
                         n_components: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``distance(x, y)`` and the gradients of ``sum(upstream * distance(x, y))`` for fresh leaf copies."""
    x, y = x.detach().requires_grad_(), y.detach().requires_grad_()
    values = distance(x, y, n_components)
    grad_x, grad_y = torch.autograd.grad(values, (x, y), upstream)
    return values.detach(), grad_x, grad_y


def tied_embeddings(shape: tuple[int, ...], seed: int) -> torch.Tensor:
    """Float64 embeddings of small integers: ties in the maximum, zero maxima and zero norms abound."""
    return torch.as_tensor(np.random.default_rng(seed).integers(-2, 3, size=shape), dtype=torch.float64)


# ---------------------------------------------------------------------------------- MRN: values
def test_mrn_matches_componentwise_definition():
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=(3, 16)), rng.normal(size=(4, 16))
    actual = mrn_distance(torch.as_tensor(x), torch.as_tensor(y), n_components=4)
    np.testing.assert_allclose(actual.numpy(), numpy_mrn(x, y, 4)[0], rtol=1e-10)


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


# ------------------------------------------------------------------------------ MRN: gradients
# Block sizes that take every branch of the block plan for 6 x 7 pairs and 4 components: rows of one
# component (1 and 20 pairs, the second with a shorter last block), 2 of the 4 components (100), the
# divisor 2 of 4 when 3 would fit (126), 2 lead rows with a shorter last one (700), everything (default).
BLOCK_SIZES = [1, 20, 100, 126, 700, None]


@pytest.mark.parametrize("block_pairs, n_rows, n_cols", [(pairs, 6, 7) for pairs in BLOCK_SIZES]
                         + [(None, 6, 1), (None, 1, 7)])  # one row on a side: autograd through the formula
@pytest.mark.parametrize("embeddings", ["random", "tied"])
def test_mrn_values_and_gradients_match_numpy(monkeypatch, block_pairs, n_rows, n_cols, embeddings):
    if block_pairs is not None:
        monkeypatch.setattr(quasimetrics, "_BLOCK_PAIRS", block_pairs)
    if embeddings == "random":
        generator = torch.Generator().manual_seed(1)
        x, y = (torch.randn(3, n, 16, generator=generator, dtype=torch.float64) for n in (n_rows, n_cols))
    else:
        x, y = tied_embeddings((3, n_rows, 16), 1), tied_embeddings((3, n_cols, 16), 2)
        y[:, 0] = x[:, 0]  # a zero distance in every lead row
    upstream = torch.randn(3, n_rows, n_cols, generator=torch.Generator().manual_seed(2), dtype=torch.float64)
    values, grad_x, grad_y = values_and_gradients(mrn_distance, x, y, upstream, 4)
    for lead in range(3):
        expected = numpy_mrn(x[lead].numpy(), y[lead].numpy(), 4, upstream[lead].numpy())
        for actual, wanted in zip((values[lead], grad_x[lead], grad_y[lead]), expected):
            np.testing.assert_allclose(actual.numpy(), wanted, rtol=1e-10, atol=1e-12)
    if embeddings == "tied":
        assert torch.all(values[:, 0, 0] == 0)


@pytest.mark.parametrize("x_shape, y_shape", [
    ((2, 256, 64), (2, 256, 64)),  # CMD's training batch: the 256 x 256 pairs are split into row blocks
    ((2, 9, 6, 64), (2, 9, 1, 64)),  # acting: 6 actions of 9 rows against each row's goal
    ((2, 9, 1, 64), (2, 1, 4, 64)),  # one row against four goals
    ((5, 64), (2, 1, 7, 64)),  # leading dimensions broadcast on both sides
])
def test_mrn_matches_the_autograd_formula_in_float32(x_shape, y_shape):
    generator = torch.Generator().manual_seed(3)
    x, y = torch.randn(x_shape, generator=generator), torch.randn(y_shape, generator=generator)
    upstream = torch.randn(torch.broadcast_shapes(x_shape[:-2], y_shape[:-2]) + (x_shape[-2], y_shape[-2]),
                           generator=generator)
    actual = values_and_gradients(mrn_distance, x, y, upstream, 8)
    expected = values_and_gradients(formula_mrn_distance, x, y, upstream, 8)
    for a, e in zip(actual, expected):
        torch.testing.assert_close(a, e, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("block_pairs", [20, None])
def test_mrn_matches_the_autograd_formula_at_ties_and_zero_distances(monkeypatch, block_pairs):
    """Integer embeddings in float32: ties in the maximum, maxima of 0, zero norms and rows with x == y."""
    if block_pairs is not None:
        monkeypatch.setattr(quasimetrics, "_BLOCK_PAIRS", block_pairs)
    x, y = tied_embeddings((2, 6, 32), 3).float(), tied_embeddings((2, 7, 32), 4).float()
    y[:, :2] = x[:, 3:5]
    upstream = torch.randn(2, 6, 7, generator=torch.Generator().manual_seed(5))
    actual = values_and_gradients(mrn_distance, x, y, upstream, 4)
    expected = values_and_gradients(formula_mrn_distance, x, y, upstream, 4)
    for a, e in zip(actual, expected):
        torch.testing.assert_close(a, e, rtol=1e-5, atol=1e-5)
    assert torch.all(actual[0][:, 3:5].diagonal(dim1=1, dim2=2) == 0)
    assert all(torch.isfinite(g).all() for g in actual[1:])


def test_mrn_broadcasts_leading_dims_and_has_finite_gradients_at_zero_distance():
    x = torch.randn(2, 5, 3, 16, requires_grad=True)
    y = x[:, :, :1].detach().clone()
    distances = mrn_distance(x, y, n_components=2)
    assert distances.shape == (2, 5, 3, 1)
    distances.sum().backward()
    assert torch.isfinite(x.grad).all()
    assert torch.all(distances[:, :, 0, 0] == 0)


def test_mrn_gradient_of_one_input_only():
    """The goal embedding alone requires grad (or only the state-action one): the other gets none."""
    x = torch.randn(4, 16, dtype=torch.float64)
    y = torch.randn(5, 16, dtype=torch.float64, requires_grad=True)
    mrn_distance(x, y, 2).sum().backward()
    expected = numpy_mrn(x.numpy(), y.detach().numpy(), 2, np.ones((4, 5)))[2]
    np.testing.assert_allclose(y.grad.numpy(), expected, rtol=1e-10, atol=1e-12)


def test_mrn_of_no_rows_is_empty():
    x = torch.zeros(0, 16, requires_grad=True)
    distances = mrn_distance(x, torch.zeros(3, 16), 2)
    assert distances.shape == (0, 3)
    distances.sum().backward()
    assert x.grad.shape == (0, 16)


@pytest.mark.parametrize("n_components", [0, 3, 2.0, True])
def test_mrn_rejects_bad_component_counts(n_components):
    with pytest.raises(ValueError, match="n_components"):
        mrn_distance(torch.zeros(2, 16), torch.zeros(2, 16), n_components)


# ------------------------------------------------------------------------------------------ L2
def test_euclidean_distances_exact_at_zero():
    x = torch.randn(40, 8) * 100
    assert torch.all(euclidean_distances(x, x).diagonal() == 0)
