"""Level generators: vectorised samplers of start layouts for the three stitching regimes.

A generator draws ``k`` layouts at once (boxes, targets, agent cell and, for the Quarters training
filter, the allowed region) with array operations only, so a batched env resets any subset of its
envs without a Python loop.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, NamedTuple

import numpy as np

QUARTER_PAIRS = {
    # Ordered (box quarter, target quarter); quarters: 0 top-left, 1 top-right, 2 bottom-left,
    # 3 bottom-right.
    "adjacent": ((0, 1), (1, 0), (0, 2), (2, 0), (1, 3), (3, 1), (2, 3), (3, 2)),
    "diagonal": ((0, 3), (3, 0), (1, 2), (2, 1)),
}


class Layout(NamedTuple):
    """Start layouts of ``k`` episodes."""

    box: np.ndarray  # (k, C) bool
    target: np.ndarray  # (k, C) bool
    agent: np.ndarray  # (k,) int64
    allowed: np.ndarray | None  # (k, C) bool, or None when no filter applies


def _random_cells(rng: np.random.Generator, k: int, n_cells: int, n_draw: int) -> np.ndarray:
    """``n_draw`` distinct uniformly random cells per row, (k, n_draw), via a batched permutation."""
    return np.argsort(rng.random((k, n_cells)), axis=1)[:, :n_draw]


def _check_int(name: str, value: int, low: int, high: int | None = None) -> None:
    if not isinstance(value, (int, np.integer)) or isinstance(value, bool):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if value < low or (high is not None and value > high):
        allowed = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise ValueError(f"{name} must be {allowed}, got {value}")


@dataclass(frozen=True)
class DefaultGenerator:
    """Uniform layouts; ``max(0, n - n_moving_max)`` boxes start on their targets (Few-to-Many).

    ``n`` is uniform in ``[n_boxes_min, n_boxes_max]``. The boxes that must move and as many empty
    targets go on distinct uniformly random cells; the agent starts on a uniformly random cell.
    """

    grid_size: int
    n_boxes_min: int = 1
    n_boxes_max: int = 1
    n_moving_max: int | None = None

    name: ClassVar[str] = "default"

    def __post_init__(self) -> None:
        _check_int("grid_size", self.grid_size, 2)
        n_cells = self.grid_size**2
        _check_int("n_boxes_min", self.n_boxes_min, 1, n_cells)
        _check_int("n_boxes_max", self.n_boxes_max, self.n_boxes_min, n_cells)
        if self.n_moving_max is None:
            object.__setattr__(self, "n_moving_max", self.n_boxes_max)
        _check_int("n_moving_max", self.n_moving_max, 1, self.n_boxes_max)
        needed = self._cells_needed(np.arange(self.n_boxes_min, self.n_boxes_max + 1)).max()
        if needed > n_cells:
            raise ValueError(
                f"n_boxes_max={self.n_boxes_max} with n_moving_max={self.n_moving_max} needs {needed} "
                f"distinct cells (boxes on targets + moving boxes + their targets), the "
                f"{self.grid_size}x{self.grid_size} grid has {n_cells}"
            )

    @property
    def max_boxes(self) -> int:
        return self.n_boxes_max

    def _cells_needed(self, n: np.ndarray) -> np.ndarray:
        n_fixed = np.maximum(0, n - self.n_moving_max)
        return n_fixed + 2 * (n - n_fixed)

    def sample(self, rng: np.random.Generator, k: int) -> Layout:
        n_cells = self.grid_size**2
        n = rng.integers(self.n_boxes_min, self.n_boxes_max + 1, size=k)
        n_fixed = np.maximum(0, n - self.n_moving_max)
        n_moving = n - n_fixed
        width = int(self._cells_needed(np.arange(self.n_boxes_min, self.n_boxes_max + 1)).max())
        cells = _random_cells(rng, k, n_cells, width)
        column = np.arange(width)
        # Per row, the first n_fixed drawn cells hold a box on its target, the next n_moving a box,
        # the next n_moving an empty target.
        fixed = column < n_fixed[:, None]
        moving_box = ~fixed & (column < (n_fixed + n_moving)[:, None])
        moving_target = ~fixed & ~moving_box & (column < (n_fixed + 2 * n_moving)[:, None])
        rows = np.repeat(np.arange(k), width).reshape(k, width)
        box = np.zeros((k, n_cells), dtype=bool)
        target = np.zeros((k, n_cells), dtype=bool)
        box[rows, cells] = fixed | moving_box
        target[rows, cells] = fixed | moving_target
        agent = rng.integers(0, n_cells, size=k)
        return Layout(box, target, agent, None)


@dataclass(frozen=True)
class QuartersGenerator:
    """Boxes in one corner quarter, targets in another (exact stitching).

    Train draws an ordered (box quarter, target quarter) pair from the 8 adjacent pairs, test from
    the 4 diagonal ones. With ``filter_region`` the episode is truncated when the agent leaves the
    bounding rectangle of the two quarters (the "allowed region"); only training uses the filter.
    """

    grid_size: int
    n_boxes: int = 1
    quarter_size: int | None = None
    pairs: str = "adjacent"
    filter_region: bool = True

    name: ClassVar[str] = "quarters"

    def __post_init__(self) -> None:
        _check_int("grid_size", self.grid_size, 2)
        if self.grid_size % 2:
            raise ValueError(f"grid_size must be even for the Quarters generator, got {self.grid_size}")
        if self.quarter_size is None:
            object.__setattr__(self, "quarter_size", self.grid_size // 2)
        _check_int("quarter_size", self.quarter_size, 1, self.grid_size // 2)
        _check_int("n_boxes", self.n_boxes, 1, self.quarter_size**2)
        if self.pairs not in QUARTER_PAIRS:
            raise ValueError(f"quarter_pairs must be one of {sorted(QUARTER_PAIRS)}, got {self.pairs!r}")

    @property
    def max_boxes(self) -> int:
        return self.n_boxes

    def quarter_cells(self) -> np.ndarray:
        """Flat cell indices of each quarter, (4, q*q)."""
        q, n = self.quarter_size, self.grid_size
        local = np.arange(q * q)
        origin_row = np.array([0, 0, n - q, n - q])
        origin_col = np.array([0, n - q, 0, n - q])
        return (origin_row[:, None] + local // q) * n + origin_col[:, None] + local % q

    def region_masks(self) -> np.ndarray:
        """Allowed region (bounding rectangle of both quarters) per pair, (n_pairs, C) bool."""
        q, n = self.quarter_size, self.grid_size
        pairs = np.array(QUARTER_PAIRS[self.pairs])
        top = np.array([0, 0, n - q, n - q])
        left = np.array([0, n - q, 0, n - q])
        row_lo = np.minimum(top[pairs[:, 0]], top[pairs[:, 1]])
        row_hi = np.maximum(top[pairs[:, 0]], top[pairs[:, 1]]) + q
        col_lo = np.minimum(left[pairs[:, 0]], left[pairs[:, 1]])
        col_hi = np.maximum(left[pairs[:, 0]], left[pairs[:, 1]]) + q
        rows, cols = np.divmod(np.arange(n * n), n)
        return ((rows >= row_lo[:, None]) & (rows < row_hi[:, None])
                & (cols >= col_lo[:, None]) & (cols < col_hi[:, None]))

    def sample(self, rng: np.random.Generator, k: int) -> Layout:
        n_cells = self.grid_size**2
        quarters = self.quarter_cells()
        pairs = np.array(QUARTER_PAIRS[self.pairs])
        pair = rng.integers(0, len(pairs), size=k)
        box_quarter, target_quarter = pairs[pair, 0], pairs[pair, 1]
        q2 = self.quarter_size**2
        rows = np.repeat(np.arange(k), self.n_boxes).reshape(k, self.n_boxes)
        box_cells = quarters[box_quarter[:, None], _random_cells(rng, k, q2, self.n_boxes)]
        target_cells = quarters[target_quarter[:, None], _random_cells(rng, k, q2, self.n_boxes)]
        box = np.zeros((k, n_cells), dtype=bool)
        target = np.zeros((k, n_cells), dtype=bool)
        box[rows, box_cells] = True
        target[rows, target_cells] = True
        agent = quarters[box_quarter, rng.integers(0, q2, size=k)]
        allowed = self.region_masks()[pair] if self.filter_region else None
        return Layout(box, target, agent, allowed)


GENERATORS = {"default": DefaultGenerator, "quarters": QuartersGenerator}
Generator = DefaultGenerator | QuartersGenerator


def make_generator(
    grid_size: int,
    generator: str = "default",
    n_boxes: int | None = None,
    n_boxes_min: int | None = None,
    n_boxes_max: int | None = None,
    n_moving_max: int | None = None,
    quarter_size: int | None = None,
    quarter_pairs: str | None = None,
    quarter_filter: bool | None = None,
) -> Generator:
    """Build a generator from the flat env kwargs, rejecting kwargs that do not apply to it.

    ``n_boxes`` is shorthand for ``n_boxes_min = n_boxes_max = n_boxes`` with the default generator.
    """
    if generator not in GENERATORS:
        raise ValueError(f"generator must be one of {sorted(GENERATORS)}, got {generator!r}")
    if generator == "default":
        misplaced = {"quarter_size": quarter_size, "quarter_pairs": quarter_pairs,
                     "quarter_filter": quarter_filter}
        _reject(misplaced, generator)
        if n_boxes is not None:
            if n_boxes_min is not None or n_boxes_max is not None:
                raise ValueError("give either n_boxes or n_boxes_min/n_boxes_max, not both")
            # Checked under the name the caller used, before it becomes n_boxes_min = n_boxes_max.
            _check_int("grid_size", grid_size, 2)
            _check_int("n_boxes", n_boxes, 1, grid_size**2)
            n_boxes_min = n_boxes_max = n_boxes
        n_boxes_min = 1 if n_boxes_min is None else n_boxes_min
        n_boxes_max = n_boxes_min if n_boxes_max is None else n_boxes_max
        return DefaultGenerator(grid_size, n_boxes_min, n_boxes_max, n_moving_max)
    _reject({"n_boxes_min": n_boxes_min, "n_boxes_max": n_boxes_max, "n_moving_max": n_moving_max},
            generator)
    return QuartersGenerator(
        grid_size,
        n_boxes=1 if n_boxes is None else n_boxes,
        quarter_size=quarter_size,
        pairs="adjacent" if quarter_pairs is None else quarter_pairs,
        filter_region=True if quarter_filter is None else bool(quarter_filter),
    )


def _reject(kwargs: dict[str, object], generator: str) -> None:
    given = sorted(name for name, value in kwargs.items() if value is not None)
    if given:
        raise ValueError(f"{', '.join(given)} do not apply to generator={generator!r}")
