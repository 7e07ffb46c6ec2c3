"""Cell codes, actions and the lookup tables between factored state and codes.

The env keeps its state factored (box / target masks, agent cell, carrying flag) because that makes a
batched step a handful of array operations; the cell codes below are only the observation format, and
they are fixed by the benchmark (data recorded from the paper's implementation relies on them).
"""

from __future__ import annotations

from enum import IntEnum
from typing import NamedTuple

import numpy as np


class Cell(IntEnum):
    """Cell codes of the grid (targets included)."""

    EMPTY = 0
    BOX = 1
    TARGET = 2
    AGENT = 3
    AGENT_CARRYING_BOX = 4
    AGENT_ON_BOX = 5
    AGENT_ON_TARGET = 6
    AGENT_ON_TARGET_CARRYING_BOX = 7
    AGENT_ON_TARGET_WITH_BOX = 8
    AGENT_ON_TARGET_WITH_BOX_CARRYING_BOX = 9
    BOX_ON_TARGET = 10
    AGENT_ON_BOX_CARRYING_BOX = 11


class Action(IntEnum):
    """The six actions; moves change the row/column by one."""

    UP = 0
    DOWN = 1
    LEFT = 2
    RIGHT = 3
    PICK_UP = 4
    PUT_DOWN = 5


N_CODES = len(Cell)
N_ACTIONS = len(Action)

# CODE_OF[box, target, agent, carrying]: carrying only matters where the agent stands.
CODE_OF = np.zeros((2, 2, 2, 2), dtype=np.int8)
CODE_OF[0, 0, 0, :] = Cell.EMPTY
CODE_OF[1, 0, 0, :] = Cell.BOX
CODE_OF[0, 1, 0, :] = Cell.TARGET
CODE_OF[1, 1, 0, :] = Cell.BOX_ON_TARGET
CODE_OF[0, 0, 1, 0] = Cell.AGENT
CODE_OF[0, 0, 1, 1] = Cell.AGENT_CARRYING_BOX
CODE_OF[1, 0, 1, 0] = Cell.AGENT_ON_BOX
CODE_OF[1, 0, 1, 1] = Cell.AGENT_ON_BOX_CARRYING_BOX
CODE_OF[0, 1, 1, 0] = Cell.AGENT_ON_TARGET
CODE_OF[0, 1, 1, 1] = Cell.AGENT_ON_TARGET_CARRYING_BOX
CODE_OF[1, 1, 1, 0] = Cell.AGENT_ON_TARGET_WITH_BOX
CODE_OF[1, 1, 1, 1] = Cell.AGENT_ON_TARGET_WITH_BOX_CARRYING_BOX

# Inverse table: the four factors of every code (agent-free codes have carrying 0).
FACTORS_OF = np.zeros((N_CODES, 4), dtype=bool)
for _box in (0, 1):
    for _target in (0, 1):
        for _agent in (0, 1):
            for _carry in ((0, 1) if _agent else (0,)):
                FACTORS_OF[CODE_OF[_box, _target, _agent, _carry]] = (_box, _target, _agent, _carry)

HAS_BOX = FACTORS_OF[:, 0].copy()
HAS_TARGET = FACTORS_OF[:, 1].copy()
HAS_AGENT = FACTORS_OF[:, 2].copy()
IS_CARRYING = FACTORS_OF[:, 3].copy()

# The observation hides targets: map every code to the code of the same cell without its target.
WITHOUT_TARGET = CODE_OF[FACTORS_OF[:, 0].astype(int), 0, FACTORS_OF[:, 2].astype(int),
                         FACTORS_OF[:, 3].astype(int)].astype(np.uint8)

# Codes an observation (targets removed) can hold, and those among them with a box on the grid.
OBSERVATION_CODES = np.unique(WITHOUT_TARGET)
BOX_OBS_CODES = np.array([c for c in OBSERVATION_CODES if HAS_BOX[c]], dtype=np.uint8)


class FactoredGrid(NamedTuple):
    """A batch of grids in factored form (what the env core stores)."""

    box: np.ndarray  # (B, C) bool, a box lies on the cell (a carried box is not on the grid)
    target: np.ndarray  # (B, C) bool
    agent: np.ndarray  # (B,) int64 flat cell index
    carrying: np.ndarray  # (B,) bool


def encode(box: np.ndarray, target: np.ndarray, agent: np.ndarray, carrying: np.ndarray) -> np.ndarray:
    """Cell codes (B, C) int8 of factored grids, targets included."""
    rows = np.arange(box.shape[0])
    agent_mask = np.zeros(box.shape, dtype=np.intp)
    agent_mask[rows, agent] = 1
    carry = np.zeros(box.shape, dtype=np.intp)
    carry[rows, agent] = carrying
    return CODE_OF[box.astype(np.intp), target.astype(np.intp), agent_mask, carry]


def decode(grids: np.ndarray) -> FactoredGrid:
    """Factored form of code grids (B, ...) ; raises ValueError on invalid codes or agent counts."""
    grids = np.asarray(grids)
    flat = grids.reshape(grids.shape[0], -1)
    if not np.issubdtype(flat.dtype, np.integer):
        raise ValueError(f"grid must hold integer cell codes, got dtype {flat.dtype}")
    if flat.size and (flat.min() < 0 or flat.max() >= N_CODES):
        raise ValueError(f"grid holds codes outside 0..{N_CODES - 1}: {np.unique(flat).tolist()}")
    codes = flat.astype(np.intp)
    agents = HAS_AGENT[codes]
    n_agents = agents.sum(axis=1)
    if np.any(n_agents != 1):
        raise ValueError(f"grid must hold exactly one agent, got counts {n_agents.tolist()}")
    agent = agents.argmax(axis=1)
    rows = np.arange(flat.shape[0])
    return FactoredGrid(HAS_BOX[codes], HAS_TARGET[codes], agent, IS_CARRYING[codes[rows, agent]])


def remove_targets(grids: np.ndarray) -> np.ndarray:
    """Observation codes (uint8) of code grids: the agent never sees targets."""
    return WITHOUT_TARGET[np.asarray(grids, dtype=np.intp)]


def with_targets(observations: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Code grids (int8) of observations with their targets put back: the inverse of :func:`remove_targets`.

    An episode's targets never move, so its observations and the target mask of its start grid say
    everything a picture of it needs (where the boxes are and where they had to go).

    Parameters
    ----------
    observations : (..., C) integer array
        Observation codes (targets removed).
    targets : (..., C) bool array
        Target cells, broadcast against ``observations``.
    """
    factors = FACTORS_OF[np.asarray(observations, dtype=np.intp)].astype(np.intp)
    target = np.broadcast_to(np.asarray(targets, dtype=bool), factors.shape[:-1]).astype(np.intp)
    return CODE_OF[factors[..., 0], target, factors[..., 2], factors[..., 3]]


def box_key(observations: np.ndarray) -> np.ndarray:
    """uint64 bitmask of the cells holding a box, for observations (..., C) with C <= 64.

    Two observations have the same key exactly when their box layouts agree, which is what the reward
    compares; the replay buffer uses it to relabel rewards with one integer comparison.
    """
    observations = np.asarray(observations)
    n_cells = observations.shape[-1]
    if n_cells > 64:
        raise ValueError(f"box_key packs at most 64 cells (grid_size <= 8), got {n_cells}")
    packed = np.packbits(HAS_BOX[observations], axis=-1, bitorder="little")
    padded = np.zeros(packed.shape[:-1] + (8,), dtype=np.uint8)
    padded[..., : packed.shape[-1]] = packed
    return padded.view("<u8")[..., 0]
