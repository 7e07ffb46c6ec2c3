"""Exact integer keys of box-moving states, goals and (state, goal) pairs.

Support statistics need to know whether two observations are *the same state*, millions of times per
training run, so every observation is packed into one integer:

    state key = box_mask << (agent_bits + 1) | agent_cell << 1 | carrying

where bit ``i`` of ``box_mask`` says that cell ``i`` (row-major) holds a box on the grid (a carried box
is not on the grid), ``agent_bits = max(1, bit_length(C - 1))`` for ``C = N * N`` cells, and the agent
cell and the carrying bit sit below the box mask. Observations hide targets, and these three factors
are all an observation holds, so the key is injective on observations. A goal key is the box mask
alone: the reward compares box layouts only, and the goal's agent cell is always its start cell.

Storage: a key of ``C + agent_bits + 1 <= 64`` bits (``grid_size <= 7``) is a ``uint64``. A wider key
is a numpy void scalar ``V{8 * n_words}`` holding the integer as big-endian 64-bit words, most
significant first, so numpy's byte-wise comparison of void values (``np.sort``, ``np.unique``,
``np.searchsorted``, ``==``) is the integer order and every array operation stays exact. A pair key
concatenates the state words and the goal words the same way (so pairs sort by state, then goal), and
is always a void key.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from math import isqrt

import numpy as np

# Observation codes: 0 empty, 1 box, 3 agent, 4 agent carrying, 5 agent on box, 11 agent on box
# carrying. The agent's cell is the only one with a code >= 3; these tables read its two flags.
_MAX_CODE = 11
_OBSERVATION_CODES = (0, 1, 3, 4, 5, 11)
_AGENT_ON_BOX = np.zeros(256, dtype=np.uint64)
_AGENT_ON_BOX[[5, 11]] = 1
_CARRYING = np.zeros(256, dtype=np.uint64)
_CARRYING[[4, 11]] = 1
_AGENT_CODE_VALID = np.zeros(256, dtype=bool)
_AGENT_CODE_VALID[[3, 4, 5, 11]] = True
# Observation code of the agent's cell, indexed [box on the cell, carrying].
_AGENT_CELL_CODE = np.array([[3, 4], [5, 11]], dtype=np.uint8)

# Multiplying a word whose 8 bytes are 0 or 1 by this constant gathers byte j into bit 56 + j.
_GATHER_BYTES = np.uint64(0x0102040810204080)
_BYTE_SHIFTS = np.arange(8, dtype=np.uint64) * np.uint64(8)
# Rows packed per pass: keeps the temporaries in cache, which doubles throughput on large batches.
_CHUNK = 8192


@dataclass(frozen=True)
class KeyLayout:
    """Bit layout and numpy dtypes of the keys of one grid size (see the module docstring)."""

    grid_size: int

    @property
    def n_cells(self) -> int:
        return self.grid_size**2

    @property
    def agent_bits(self) -> int:
        return max(1, (self.n_cells - 1).bit_length())

    @property
    def shift(self) -> int:
        """Position of the box mask in the state key (agent cell and carrying bit below it)."""
        return self.agent_bits + 1

    @property
    def state_bits(self) -> int:
        return self.n_cells + self.shift

    @property
    def state_words(self) -> int:
        return -(-self.state_bits // 64)

    @property
    def goal_words(self) -> int:
        return -(-self.n_cells // 64)

    @property
    def state_dtype(self) -> np.dtype:
        return _dtype(self.state_words)

    @property
    def goal_dtype(self) -> np.dtype:
        return _dtype(self.goal_words)

    @property
    def pair_dtype(self) -> np.dtype:
        return np.dtype(f"V{8 * (self.state_words + self.goal_words)}")


def _dtype(n_words: int) -> np.dtype:
    return np.dtype(np.uint64) if n_words == 1 else np.dtype(f"V{8 * n_words}")


@cache
def key_layout(grid_size: int) -> KeyLayout:
    """The key layout of an ``grid_size x grid_size`` grid."""
    if not isinstance(grid_size, (int, np.integer)) or isinstance(grid_size, bool) or grid_size < 2:
        raise ValueError(f"grid_size must be an integer >= 2, got {grid_size!r}")
    return KeyLayout(int(grid_size))


def grid_size_of(n_cells: int) -> int:
    """Grid size of flat observations with ``n_cells`` cells (a perfect square >= 4)."""
    size = isqrt(n_cells)
    if size < 2 or size * size != n_cells:
        raise ValueError(f"observations must have N * N cells with N >= 2 on their last axis, got {n_cells}")
    return size


# --------------------------------------------------------------------------- words <-> key arrays
def _words_to_keys(words: np.ndarray) -> np.ndarray:
    """Keys of little-endian word arrays ``(B, W)`` (word 0 least significant)."""
    if words.shape[1] == 1:
        return words[:, 0].copy()
    big = np.ascontiguousarray(words[:, ::-1]).astype(">u8")
    return big.view(f"V{8 * words.shape[1]}")[:, 0]


def _keys_to_words(keys: np.ndarray, n_words: int) -> np.ndarray:
    """Little-endian word array ``(B, W)`` of flat keys (inverse of ``_words_to_keys``)."""
    if n_words == 1:
        return keys.astype(np.uint64, copy=False)[:, None]
    big = np.ascontiguousarray(keys).view(">u8").reshape(len(keys), n_words)
    return big[:, ::-1].astype(np.uint64)


def _check_keys(keys: np.ndarray, dtype: np.dtype, name: str) -> np.ndarray:
    keys = np.asarray(keys)
    if keys.dtype != dtype:
        raise ValueError(f"{name} must have dtype {dtype} for this grid size, got {keys.dtype}")
    return keys


# ------------------------------------------------------------------------------------- packing
def _bit_words(plane: np.ndarray, n_words: int) -> np.ndarray:
    """Pack a 0/1 byte plane ``(B, 8 * k)`` (contiguous) into ``(B, n_words)`` little-endian words."""
    gathered = (plane.view("<u8") * _GATHER_BYTES) >> np.uint64(56)  # (B, k) packed bytes
    words = np.zeros((plane.shape[0], n_words), dtype=np.uint64)
    for byte in range(gathered.shape[1]):
        words[:, byte // 8] |= gathered[:, byte] << _BYTE_SHIFTS[byte % 8]
    return words


def _shift_words(words: np.ndarray, shift: int, n_words: int) -> np.ndarray:
    """``words << shift`` as a multi-word integer with ``n_words`` words (0 < shift < 64)."""
    out = np.zeros((words.shape[0], n_words), dtype=np.uint64)
    out[:, : words.shape[1]] = words << np.uint64(shift)
    carry = words >> np.uint64(64 - shift)
    out[:, 1: words.shape[1] + 1] |= carry[:, : n_words - 1]
    return out


def _check_codes(obs: np.ndarray) -> None:
    """Reject codes an observation cannot hold: 2 and 6..10 involve targets, which it hides.

    Comparisons rather than a table lookup: uint8 compares are vectorised, gathers are not. ``obs - 6``
    wraps around below 6, so ``obs - 6 <= 4`` selects exactly the codes 6..10.
    """
    if obs.max(initial=0) > _MAX_CODE or np.any(obs == 2) or np.any(obs - np.uint8(6) <= 4):
        raise ValueError(f"observations must hold the codes {list(_OBSERVATION_CODES)} (targets removed), "
                         f"got {np.unique(obs).tolist()}")


def _padded(obs: np.ndarray, n_bytes: int) -> np.ndarray:
    padded = np.zeros((obs.shape[0], n_bytes), dtype=np.uint8)
    padded[:, : obs.shape[1]] = obs
    return padded


def _pack_chunk(obs: np.ndarray, layout: KeyLayout) -> np.ndarray:
    """State key words ``(B, W)`` of a chunk of observations ``(B, C)`` uint8, validated."""
    b, c = obs.shape
    _check_codes(obs)
    padded = _padded(obs, -(-c // 8) * 8)
    n_box_words = layout.goal_words
    box = _bit_words((padded == 1).view(np.uint8), n_box_words)
    agent_bit = _bit_words((padded >= 3).view(np.uint8), n_box_words)
    # Per word (a handful, not per observation): the agent's one-hot word is a power of two, whose
    # float exponent is its bit index, exactly.
    n_agents = np.zeros(b, dtype=np.int64)
    agent = np.zeros(b, dtype=np.uint64)
    for w in range(n_box_words):
        n_agents += np.bitwise_count(agent_bit[:, w])
        bit = np.frexp(agent_bit[:, w].astype(np.float64))[1].astype(np.uint64)  # index + 1, 0 if none
        agent += np.where(bit > 0, bit - np.uint64(1) + np.uint64(64 * w), np.uint64(0))
    if np.any(n_agents != 1):
        raise ValueError("every observation must hold exactly one agent (a code >= 3)")
    code = obs.reshape(-1)[agent.astype(np.intp) + np.arange(0, b * c, c)]
    if not np.all(_AGENT_CODE_VALID[code]):
        raise ValueError(f"the agent's cell must hold code 3, 4, 5 or 11, got {np.unique(code).tolist()}")
    on_box = _AGENT_ON_BOX[code]
    for w in range(n_box_words):
        in_word = agent >> np.uint64(6) == w
        box[:, w] |= (on_box & in_word) << (agent & np.uint64(63))
    words = _shift_words(box, layout.shift, layout.state_words)
    words[:, 0] |= (agent << np.uint64(1)) | _CARRYING[code]
    return words


def _flat_observations(observations: np.ndarray, grid_size: int | None) -> tuple[np.ndarray, KeyLayout]:
    obs = np.asarray(observations)
    if obs.ndim == 0:
        raise ValueError("observations must have a cell axis (..., N * N), got a scalar")
    if not np.issubdtype(obs.dtype, np.integer):
        raise ValueError(f"observations must hold integer cell codes, got dtype {obs.dtype}")
    size = grid_size_of(obs.shape[-1])
    if grid_size is not None and size != grid_size:
        raise ValueError(f"observations have {obs.shape[-1]} cells, grid_size={grid_size} needs "
                         f"{grid_size**2}")
    if obs.dtype != np.uint8:
        if obs.size and (obs.min() < 0 or obs.max() > _MAX_CODE):
            raise ValueError(f"observations must hold codes in 0..{_MAX_CODE}, got {np.unique(obs).tolist()}")
        obs = obs.astype(np.uint8)
    return np.ascontiguousarray(obs.reshape(-1, obs.shape[-1])), key_layout(size)


def state_keys(observations: np.ndarray, grid_size: int | None = None) -> np.ndarray:
    """Exact state keys of observations ``(..., C)`` (targets removed), shape ``(...)``.

    Parameters
    ----------
    observations : array of integer cell codes, (..., N * N)
        Flat observations as the env emits them; validated (observation codes only, one agent).
    grid_size : int, optional
        Expected N; inferred from the last axis when omitted.
    """
    obs, layout = _flat_observations(observations, grid_size)
    words = np.empty((len(obs), layout.state_words), dtype=np.uint64)
    for start in range(0, len(obs), _CHUNK):
        words[start: start + _CHUNK] = _pack_chunk(obs[start: start + _CHUNK], layout)
    return _words_to_keys(words).reshape(np.shape(observations)[:-1])


def goal_keys(goals: np.ndarray, grid_size: int | None = None) -> np.ndarray:
    """Goal keys (box masks) of goal observations ``(..., C)``, shape ``(...)``.

    Equal keys mean equal box layouts, i.e. exactly the goals the reward cannot tell apart; for
    ``C <= 64`` the key equals :func:`envs.codes.box_key`. Any observation is accepted (a state's goal
    key is the goal it achieves).
    """
    obs, layout = _flat_observations(goals, grid_size)
    words = np.empty((len(obs), layout.goal_words), dtype=np.uint64)
    for start in range(0, len(obs), _CHUNK):
        chunk = obs[start: start + _CHUNK]
        _check_codes(chunk)
        padded = _padded(chunk, -(-layout.n_cells // 8) * 8)
        has_box = (padded == 1) | (padded == 5) | (padded == 11)
        words[start: start + _CHUNK] = _bit_words(has_box.view(np.uint8), layout.goal_words)
    return _words_to_keys(words).reshape(np.shape(goals)[:-1])


def pair_keys(states: np.ndarray, goals: np.ndarray, grid_size: int) -> np.ndarray:
    """(state, goal) pair keys of matching arrays of state keys and goal keys (void, sorts by state)."""
    layout = key_layout(grid_size)
    states = _check_keys(states, layout.state_dtype, "states")
    goals = _check_keys(goals, layout.goal_dtype, "goals")
    if states.shape != goals.shape:
        raise ValueError(f"states and goals must have the same shape, got {states.shape} and {goals.shape}")
    flat_states, flat_goals = states.reshape(-1), goals.reshape(-1)
    words = np.concatenate([_keys_to_words(flat_goals, layout.goal_words),
                            _keys_to_words(flat_states, layout.state_words)], axis=1)
    big = np.ascontiguousarray(words[:, ::-1]).astype(">u8")
    return big.view(layout.pair_dtype)[:, 0].reshape(states.shape)


# ------------------------------------------------------------------------------------ decoding
def _state_fields(keys: np.ndarray, layout: KeyLayout) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(box words (B, goal_words), agent (B,), carrying (B,)) of flat state keys, validated."""
    words = _keys_to_words(keys, layout.state_words)
    low = words[:, 0] & np.uint64((1 << layout.shift) - 1)
    box = words >> np.uint64(layout.shift)
    box[:, :-1] |= words[:, 1:] << np.uint64(64 - layout.shift)
    agent = (low >> np.uint64(1)).astype(np.int64)
    # Bits above the last cell must be clear (whole words beyond the box mask, then the top word's).
    spare = layout.n_cells - 64 * (layout.goal_words - 1)
    stray = np.any(box[:, layout.goal_words:] != 0) or (spare < 64 and np.any(box[:, layout.goal_words - 1]
                                                                              >> np.uint64(spare)))
    if stray or np.any(agent >= layout.n_cells):
        raise ValueError(f"keys hold bits outside the state key layout of grid_size={layout.grid_size}")
    return box[:, : layout.goal_words], agent, (low & np.uint64(1)).astype(bool)


def decode_keys(keys: np.ndarray, grid_size: int) -> np.ndarray:
    """Observations ``(..., C)`` uint8 of state keys ``(...)`` (inverse of :func:`state_keys`)."""
    layout = key_layout(grid_size)
    keys = _check_keys(keys, layout.state_dtype, "keys")
    flat = keys.reshape(-1)
    box_words, agent, carrying = _state_fields(flat, layout)
    cells = np.unpackbits(box_words.astype("<u8").view(np.uint8), axis=1, bitorder="little")
    obs = np.ascontiguousarray(cells[:, : layout.n_cells])
    rows = np.arange(len(flat))
    obs[rows, agent] = _AGENT_CELL_CODE[obs[rows, agent], carrying.view(np.uint8)]
    return obs.reshape(keys.shape + (layout.n_cells,))


def box_counts(keys: np.ndarray, grid_size: int) -> np.ndarray:
    """Number of boxes (on the grid plus the carried one) of every state key, int64 ``(...)``."""
    layout = key_layout(grid_size)
    keys = _check_keys(keys, layout.state_dtype, "keys")
    box_words, _, carrying = _state_fields(keys.reshape(-1), layout)
    counts = np.bitwise_count(box_words).sum(axis=1, dtype=np.int64) + carrying
    return counts.reshape(keys.shape)


def tagged_keys(tags: np.ndarray, keys: np.ndarray, grid_size: int, n_tags: int) -> np.ndarray:
    """Exact keys of (tag, state) pairs, e.g. (search instance, state) in a batched search.

    A ``uint64`` ``tag << state_bits | key`` when tags in ``0..n_tags - 1`` and the state key fit in
    64 bits together, else a void key with the tag as the most significant word. The dtype depends on
    ``n_tags`` only, so keys of one search stay comparable; the order is by tag, then state.
    """
    layout = key_layout(grid_size)
    keys = _check_keys(keys, layout.state_dtype, "keys").reshape(-1)
    tags = np.asarray(tags).reshape(-1)
    if tags.shape != keys.shape:
        raise ValueError(f"tags and keys must have the same length, got {tags.shape} and {keys.shape}")
    if tags.size and (tags.min() < 0 or tags.max() >= n_tags):
        raise ValueError(f"tags must be integers in 0..n_tags - 1 = {n_tags - 1}")
    tags = tags.astype(np.uint64)
    if layout.state_words == 1 and layout.state_bits + (n_tags - 1).bit_length() <= 64:
        return (tags << np.uint64(layout.state_bits)) | keys
    return _words_to_keys(np.concatenate([_keys_to_words(keys, layout.state_words), tags[:, None]], axis=1))


def sorted_contains(sorted_keys: np.ndarray, queries: np.ndarray) -> np.ndarray:
    """Membership of ``queries`` in a sorted 1-D array of keys (any key dtype of this module)."""
    queries = np.asarray(queries)
    if len(sorted_keys) == 0:
        return np.zeros(queries.shape, dtype=bool)
    index = np.minimum(np.searchsorted(sorted_keys, queries), len(sorted_keys) - 1)
    return sorted_keys[index] == queries
