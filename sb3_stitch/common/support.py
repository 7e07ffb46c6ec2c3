"""The training support: distinct visited states (and optionally goals and (state, goal) pairs) with counts.

Training emits millions of observations but visits comparatively few distinct states (a 5x5 grid with
3 boxes has 65,000), so the support is kept as sorted distinct keys with visit counts. New keys go to
a fixed-size staging buffer, and the buffer is merged into the sorted arrays only when full: adding a
batch is a copy, merging costs one ``np.unique`` of the buffer plus one ``np.searchsorted`` into the
sorted keys, and memory is bounded by the number of distinct keys plus the buffer. Membership and
counts are binary searches, vectorised over queries.
"""

from __future__ import annotations

import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from envs.keys import box_counts, goal_keys, key_layout, pair_keys, state_keys
from envs.validation import check_positive_int
from sb3_stitch.layout import SUPPORT_FILE

_FORMAT = "sb3-stitch-support"
_VERSION = 1
_STAGE_SIZE = 1 << 20
# Query batches from this size on are sorted before the binary searches (see KeyCounts._positions).
_SORTED_QUERIES = 4096


class KeyCounts:
    """A multiset of keys: sorted distinct keys with counts, plus a staging buffer of recent keys.

    Parameters
    ----------
    dtype : numpy dtype
        The key dtype (``uint64`` or a void key of :mod:`envs.keys`).
    stage_size : int
        Keys buffered before a merge; larger means rarer merges and more memory.
    """

    def __init__(self, dtype: np.dtype, stage_size: int = _STAGE_SIZE) -> None:
        check_positive_int(stage_size=stage_size)
        self.dtype = np.dtype(dtype)
        self.stage_size = int(stage_size)
        self._keys = np.zeros(0, dtype=self.dtype)
        self._counts = np.zeros(0, dtype=np.int64)
        self._stage: np.ndarray | None = None  # allocated by the first add: loaded indices need none
        self._staged = 0

    @classmethod
    def from_arrays(cls, keys: np.ndarray, counts: np.ndarray, dtype: np.dtype) -> KeyCounts:
        """A multiset from sorted distinct ``keys`` and their positive int64 ``counts`` (validated)."""
        keys, counts = np.asarray(keys), np.asarray(counts)
        if keys.dtype != np.dtype(dtype):
            raise ValueError(f"keys have dtype {keys.dtype}, expected {np.dtype(dtype)}")
        if keys.ndim != 1 or counts.shape != keys.shape or counts.dtype != np.int64 or np.any(counts < 1):
            raise ValueError("counts must be positive int64 counts, one per key")
        unique = np.unique(keys)
        if len(unique) != len(keys) or not np.all(unique == keys):
            raise ValueError("keys are not sorted distinct keys")
        counter = cls(dtype)
        counter._keys, counter._counts = keys, counts
        return counter

    def add(self, keys: np.ndarray, counts: np.ndarray | None = None) -> None:
        """Add keys (any shape), each once or ``counts`` times (e.g. to merge another multiset)."""
        keys = self._checked(keys).reshape(-1)
        if counts is not None:
            counts = np.asarray(counts).reshape(-1)
            valid = np.issubdtype(counts.dtype, np.integer) and counts.shape == keys.shape
            if not valid or np.any(counts < 1):
                raise ValueError(f"counts must be positive integers, one per key ({keys.shape}), "
                                 f"got {counts.dtype} {counts.shape}")
            self._merge(*_unique_counts(keys, counts))
            return
        if self._staged + len(keys) > self.stage_size:
            self.flush()
        if len(keys) > self.stage_size:
            self._merge(*np.unique(keys, return_counts=True))
            return
        if self._stage is None:
            self._stage = np.zeros(self.stage_size, dtype=self.dtype)
        self._stage[self._staged: self._staged + len(keys)] = keys
        self._staged += len(keys)

    def __getstate__(self) -> dict:
        """Pickle the merged keys only: the staging buffer is scratch space (megabytes when allocated)."""
        self.flush()
        return {**self.__dict__, "_stage": None}

    def flush(self) -> None:
        """Merge the staging buffer into the sorted keys (queries do this themselves)."""
        if self._staged:
            staged = self._stage[: self._staged]
            self._staged = 0
            self._merge(*np.unique(staged, return_counts=True))

    def _merge(self, keys: np.ndarray, counts: np.ndarray) -> None:
        """Merge sorted distinct ``keys`` with ``counts`` into the sorted arrays."""
        index = np.searchsorted(self._keys, keys)
        found = np.zeros(len(keys), dtype=bool)
        inside = index < len(self._keys)
        found[inside] = self._keys[index[inside]] == keys[inside]
        self._counts[index[found]] += counts[found]
        self._keys = np.insert(self._keys, index[~found], keys[~found])
        self._counts = np.insert(self._counts, index[~found], counts[~found].astype(np.int64))

    def _checked(self, keys: np.ndarray) -> np.ndarray:
        keys = np.asarray(keys)
        if keys.dtype != self.dtype:
            raise ValueError(f"keys must have dtype {self.dtype}, got {keys.dtype}")
        return keys

    @property
    def keys(self) -> np.ndarray:
        """Sorted distinct keys."""
        self.flush()
        return self._keys

    @property
    def counts(self) -> np.ndarray:
        """Visit count of each key in ``keys``."""
        self.flush()
        return self._counts

    @property
    def total(self) -> int:
        """Number of keys added, repeats included."""
        return int(self.counts.sum())

    def __len__(self) -> int:
        return len(self.keys)

    def _positions(self, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Position in ``keys`` and membership of every query.

        Large batches are searched in sorted order: consecutive binary searches then walk the same
        cache lines, which more than pays for the sort (about 2x on a training-sized index).
        """
        flat = self._checked(queries).reshape(-1)
        keys = self.keys
        index = np.zeros(len(flat), dtype=np.intp)
        if len(keys) == 0:
            return index, np.zeros(len(flat), dtype=bool)
        if len(flat) < _SORTED_QUERIES:
            index[:] = np.searchsorted(keys, flat)
        else:
            order = np.argsort(flat)
            index[order] = np.searchsorted(keys, flat[order])
        index = np.minimum(index, len(keys) - 1)
        return index, keys[index] == flat

    def contains(self, queries: np.ndarray) -> np.ndarray:
        """Whether each query key was added, bool array of the queries' shape."""
        return self._positions(queries)[1].reshape(np.shape(queries))

    def count(self, queries: np.ndarray) -> np.ndarray:
        """Visit count of each query key (0 if never added), int64 array of the queries' shape."""
        index, found = self._positions(queries)
        out = np.zeros(len(index), dtype=np.int64)
        out[found] = self._counts[index[found]]
        return out.reshape(np.shape(queries))


def _unique_counts(keys: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    unique, inverse = np.unique(keys, return_inverse=True)
    return unique, np.bincount(inverse.reshape(-1), weights=counts, minlength=len(unique)).astype(np.int64)


class SupportIndex:
    """Distinct states visited in training with visit counts; optionally goals and (state, goal) pairs.

    Parameters
    ----------
    grid_size : int
        N of the N x N grid (fixes the key layout; stored in the file and checked on load).
    track_pairs : bool
        Also count the commanded goals (their box layouts) and the (state, goal) pairs, for the
        (state, goal) view of stitching: test pairs whose start and goal were each seen, never together.
    stage_size : int
        Keys buffered per multiset between merges.

    Queries take observations; the multisets ``states``, ``goals`` and ``pairs`` take keys directly.
    """

    def __init__(self, grid_size: int, track_pairs: bool = False, stage_size: int = _STAGE_SIZE) -> None:
        self.layout = key_layout(grid_size)
        self.grid_size = self.layout.grid_size
        self.states = KeyCounts(self.layout.state_dtype, stage_size)
        self.goals = KeyCounts(self.layout.goal_dtype, stage_size) if track_pairs else None
        self.pairs = KeyCounts(self.layout.pair_dtype, stage_size) if track_pairs else None

    @property
    def track_pairs(self) -> bool:
        return self.pairs is not None

    def __len__(self) -> int:
        """Number of distinct states."""
        return len(self.states)

    # ---------------------------------------------------------------------------------- adding
    def add(self, observations: np.ndarray, goals: np.ndarray | None = None) -> None:
        """Count visits of observations ``(..., C)``, with their goals ``(..., C)`` when tracking pairs."""
        states = state_keys(observations, self.grid_size)
        self.add_keys(states, None if goals is None else goal_keys(goals, self.grid_size))

    def add_keys(self, states: np.ndarray, goals: np.ndarray | None = None) -> None:
        """Count visits of state keys, with the goal keys of their episodes when tracking pairs."""
        if self.track_pairs != (goals is not None):
            raise ValueError("goals must be given exactly when the index tracks pairs (track_pairs=True); "
                             f"track_pairs={self.track_pairs}, goals given: {goals is not None}")
        self.states.add(states)
        if goals is not None:
            self.goals.add(goals)
            self.pairs.add(pair_keys(states, goals, self.grid_size))

    # --------------------------------------------------------------------------------- queries
    def contains(self, observations: np.ndarray) -> np.ndarray:
        """Whether each observation ``(..., C)`` was visited in training, bool ``(...)``."""
        return self.states.contains(state_keys(observations, self.grid_size))

    def counts(self, observations: np.ndarray) -> np.ndarray:
        """Training visits of each observation ``(..., C)``, int64 ``(...)``."""
        return self.states.count(state_keys(observations, self.grid_size))

    def contains_goals(self, goals: np.ndarray) -> np.ndarray:
        """Whether each goal's box layout was commanded in training, bool ``(...)``."""
        return self._tracked("goals").contains(goal_keys(goals, self.grid_size))

    def contains_pairs(self, observations: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """Whether each observation was visited while pursuing that goal, bool ``(...)``."""
        size = self.grid_size
        keys = pair_keys(state_keys(observations, size), goal_keys(goals, size), size)
        return self._tracked("pairs").contains(keys)

    def _tracked(self, name: str) -> KeyCounts:
        counter = getattr(self, name)
        if counter is None:
            raise ValueError(f"this support index does not track {name}; build it with track_pairs=True")
        return counter

    # ------------------------------------------------------------------------------------ files
    def save(self, path: str | os.PathLike) -> Path:
        """Write the index to ``path`` (a ``.npz`` file, or a run directory: ``<dir>/train_support.npz``).

        Written to a temporary file and renamed, so a crash never leaves a truncated index behind.
        """
        path = _file_path(path)
        arrays = {"format": np.array(_FORMAT), "version": np.array(_VERSION),
                  "grid_size": np.array(self.grid_size), "track_pairs": np.array(self.track_pairs)}
        for name in ("states", "goals", "pairs"):
            counter = getattr(self, name)
            if counter is not None:
                arrays[f"{name}_keys"], arrays[f"{name}_counts"] = counter.keys, counter.counts
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path.parent, suffix=".tmp", delete=False) as tmp:
            try:
                np.savez(tmp, **arrays)
            except BaseException:
                os.unlink(tmp.name)
                raise
        os.replace(tmp.name, path)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike, grid_size: int | None = None) -> SupportIndex:
        """Read an index written by :meth:`save`; ``grid_size``, when given, must match the file's.

        Raises ValueError, naming the file and the problem, on anything but a valid index.
        """
        path = _file_path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {name: data[name] for name in data.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as error:
            raise ValueError(f"{path} is not a readable support index file: {error}") from error
        return cls._from_arrays(arrays, path, grid_size)

    @classmethod
    def _from_arrays(cls, arrays: dict[str, np.ndarray], path: Path, grid_size: int | None) -> SupportIndex:
        def fail(problem: str) -> ValueError:
            return ValueError(f"{path} is not a valid support index: {problem}")

        missing = sorted({"format", "version", "grid_size", "track_pairs", "states_keys", "states_counts"}
                         - arrays.keys())
        if missing:
            raise fail(f"missing fields {missing}")
        if arrays["format"].item() != _FORMAT:
            raise fail(f"wrong 'format' marker {arrays['format'].item()!r} (expected {_FORMAT!r})")
        if arrays["version"].item() != _VERSION:
            raise fail(f"version {arrays['version'].item()} is not the supported version {_VERSION}")
        stored = int(arrays["grid_size"].item())
        if grid_size is not None and stored != grid_size:
            raise ValueError(f"{path} holds the support of grid_size={stored}, "
                             f"expected grid_size={grid_size}")
        try:
            index = cls(stored, track_pairs=bool(arrays["track_pairs"].item()))
        except ValueError as error:
            raise fail(str(error)) from error
        for name in ("states", "goals", "pairs"):
            counter = getattr(index, name)
            if counter is None:
                continue
            if f"{name}_keys" not in arrays or f"{name}_counts" not in arrays:
                raise fail(f"missing {name}_keys or {name}_counts")
            try:
                setattr(index, name, KeyCounts.from_arrays(arrays[f"{name}_keys"], arrays[f"{name}_counts"],
                                                           counter.dtype))
            except ValueError as error:
                raise fail(f"{name}: {error}") from error
        try:
            box_counts(index.states.keys, stored)  # raises if a key holds bits outside the layout
        except ValueError as error:
            raise fail(str(error)) from error
        return index


def _file_path(path: str | os.PathLike) -> Path:
    path = Path(path)
    return path / SUPPORT_FILE if path.suffix != ".npz" else path
