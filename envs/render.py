"""Rendering of code grids: readable text, RGB frames drawn with numpy, and animated GIFs."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from envs.codes import HAS_AGENT, HAS_BOX, HAS_TARGET, IS_CARRYING, N_CODES

# One character per factor combination: box (#), target (o), box on target (*), agent uppercase.
_TEXT = {
    (0, 0, 0): ".", (1, 0, 0): "#", (0, 1, 0): "o", (1, 1, 0): "*",
    (0, 0, 1): "A", (1, 0, 1): "B", (0, 1, 1): "T", (1, 1, 1): "X",
}
LEGEND = (". empty  # box  o target  * box on target  |  agent: A  B on box  T on target  "
          "X on box on target  (lowercase: carrying a box)")

# GIF frame delays are whole hundredths of a second, and viewers slow delays under 0.02 s down to 0.1 s:
# a higher rate would play slower than asked, not faster.
MAX_FPS = 50
FPS_REASON = "GIF delays are whole hundredths of a second and viewers slow those under 0.02 s to 0.1 s"

_BACKGROUND = np.array([235, 235, 235], dtype=np.uint8)
_GRID_LINE = np.array([160, 160, 160], dtype=np.uint8)
_TARGET = np.array([250, 210, 60], dtype=np.uint8)
_BOX = np.array([150, 95, 45], dtype=np.uint8)
_AGENT = np.array([210, 40, 40], dtype=np.uint8)


def check_grid(grid: np.ndarray) -> np.ndarray:
    """``grid`` as a 2-D array of cell codes (an N x N grid), else a ValueError saying what was given.

    Observations are flat (N * N cells); drawing one as it is would index rows out of single codes.
    """
    array = np.asarray(grid)
    if array.ndim != 2:
        side = round(array.size ** 0.5)
        flat = array.ndim == 1 and side * side == array.size
        hint = f"; reshape a flat observation with .reshape({side}, {side})" if flat else ""
        raise ValueError(f"grid must be a 2-D (N, N) array of cell codes, got shape {array.shape}{hint}")
    if not np.issubdtype(array.dtype, np.integer):
        raise TypeError(f"grid must hold integer cell codes, got dtype {array.dtype}")
    if array.size and (array.min() < 0 or array.max() >= N_CODES):
        raise ValueError(f"grid must hold cell codes 0..{N_CODES - 1}, got values "
                         f"{array.min()}..{array.max()}")
    return array.astype(np.intp)


def grid_to_text(grid: np.ndarray) -> str:
    """A readable text grid, targets shown; the agent's letter is lowercase while carrying."""
    grid = check_grid(grid)
    lines = []
    for row in grid:
        chars = []
        for code in row:
            char = _TEXT[(int(HAS_BOX[code]), int(HAS_TARGET[code]), int(HAS_AGENT[code]))]
            chars.append(char.lower() if IS_CARRYING[code] else char)
        lines.append(" ".join(chars))
    return "\n".join(lines)


def grid_to_rgb(grid: np.ndarray, cell_pixels: int = 32) -> np.ndarray:
    """An RGB frame (H, W, 3) uint8 of a code grid, drawn with array operations only.

    Targets fill the cell in yellow, a box is a brown square inside, the agent a red disc; a carried
    box is drawn as a small brown square on the agent.
    """
    if isinstance(cell_pixels, bool) or not isinstance(cell_pixels, (int, np.integer)) or cell_pixels < 2:
        raise ValueError(f"cell_pixels must be an integer >= 2 (a cell's side in pixels; at 1 it is all grid "
                         f"line), got {cell_pixels!r}")
    grid = check_grid(grid)
    n = grid.shape[0]
    p = cell_pixels
    yy, xx = np.mgrid[0:p, 0:p]
    centre = (p - 1) / 2
    square = (np.abs(yy - centre) < 0.36 * p) & (np.abs(xx - centre) < 0.36 * p)
    disc = (yy - centre) ** 2 + (xx - centre) ** 2 < (0.28 * p) ** 2
    small = (np.abs(yy - centre) < 0.13 * p) & (np.abs(xx - centre) < 0.13 * p)
    border = (yy == 0) | (xx == 0)

    def expand(mask: np.ndarray) -> np.ndarray:  # per-cell flag (n, n) -> pixel mask (n*p, n*p)
        return np.kron(mask.astype(np.uint8), np.ones((p, p), dtype=np.uint8)).astype(bool)

    def tile(pattern: np.ndarray) -> np.ndarray:
        return np.tile(pattern, (n, n))

    frame = np.broadcast_to(_BACKGROUND, (n * p, n * p, 3)).copy()
    frame[expand(HAS_TARGET[grid])] = _TARGET
    frame[expand(HAS_BOX[grid]) & tile(square)] = _BOX
    frame[expand(HAS_AGENT[grid]) & tile(disc)] = _AGENT
    frame[expand(IS_CARRYING[grid]) & tile(small)] = _BOX
    frame[tile(border)] = _GRID_LINE
    return frame


def save_gif(grids: Sequence[np.ndarray], path: str | Path, fps: int = 4, cell_pixels: int = 32) -> Path:
    """Write an episode (sequence of code grids) as an animated GIF and return its path."""
    from PIL import Image

    if len(grids) == 0:
        raise ValueError("grids must hold at least one frame")
    if not 0 < fps <= MAX_FPS:
        raise ValueError(f"fps must be in (0, {MAX_FPS}] ({FPS_REASON}), got {fps}")
    shapes = sorted({np.shape(grid) for grid in grids})
    if len(shapes) > 1:
        raise ValueError(f"grids must all have one shape (one episode's frames), got shapes {shapes}")
    frames = [Image.fromarray(grid_to_rgb(g, cell_pixels)) for g in grids]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=int(1000 / fps), loop=0)
    return path
