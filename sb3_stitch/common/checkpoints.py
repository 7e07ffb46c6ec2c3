"""Checkpoints from which training continues exactly, written so that a crash never corrupts one.

A checkpoint is taken at a *safe point* of ``learn()``: the start of a rollout, when the last update
phase is complete and no env step of the new rollout has been taken (see
:meth:`GoalConditionedAlgorithm.request_stop`). It is a directory holding

- ``model.zip``: the model with both optimizers' states, ``num_timesteps``, ``_n_updates``, the last
  observations and the episode counters (SB3's own save);
- ``replay_buffer.pkl``: the replay buffer, with the generator it samples from;
- ``state.pkl``: what SB3 does not save: the global random states (numpy, torch, Python), the training
  VecEnv (its layouts, counters and generator) and the state of every :class:`Resumable` part of the run
  (evaluation callback, support tracker, logger);
- ``manifest.json``, written last: the size and SHA-256 of every other file.

It is built in a temporary sibling directory, every file is fsynced, and only then is it renamed over
the previous checkpoint (which is kept as ``<name>.old`` until the rename is done). A directory
without a manifest that matches its files is never read, so a crash at any moment leaves the previous
complete checkpoint to resume from.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import random
import shutil
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback

from envs.validation import check_positive_int
from sb3_stitch.errors import CheckpointError
from sb3_stitch.layout import (BUFFER_FILE, CHECKPOINT_FILES, CHECKPOINT_STATE_FILE, MANIFEST_FILE,
                               MODEL_FILE)

STATE_KEYS = ("random", "env", "parts")  # what state.pkl maps
FORMAT_VERSION = 1
_HASH_CHUNK = 1 << 22


class Resumable(Protocol):
    """A part of a run with state of its own that a checkpoint must carry (callbacks, the logger)."""

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, state: Mapping[str, Any]) -> None: ...


def random_states() -> dict[str, Any]:
    """The global random states training draws from: numpy's (warm-up actions), torch's, Python's."""
    states = {"numpy": np.random.get_state(), "torch": th.get_rng_state(), "python": random.getstate()}
    if th.cuda.is_available():
        states["cuda"] = th.cuda.get_rng_state_all()
    return states


def set_random_states(states: Mapping[str, Any]) -> None:
    np.random.set_state(states["numpy"])
    th.set_rng_state(states["torch"])
    random.setstate(states["python"])
    if "cuda" in states and th.cuda.is_available():
        th.cuda.set_rng_state_all(states["cuda"])


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        while chunk := handle.read(_HASH_CHUNK):
            digest.update(chunk)
    return digest.hexdigest()


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@dataclass(frozen=True)
class Checkpoint:
    """A verified checkpoint directory.

    Attributes
    ----------
    path : Path
        The directory.
    num_timesteps : int
        Env steps (all envs together) the model had taken when it was written.
    written : str
        When it was written (ISO 8601, UTC).
    """

    path: Path
    num_timesteps: int
    written: str

    @property
    def model_path(self) -> Path:
        return self.path / MODEL_FILE

    def load_state(self) -> dict[str, Any]:
        """The contents of ``state.pkl`` (random states, the training env, the parts' states).

        Raises
        ------
        CheckpointError
            When the file does not unpickle to the mapping :func:`write_checkpoint` writes (a file
            made or edited by hand that still matches its manifest).
        """
        path = self.path / CHECKPOINT_STATE_FILE
        try:
            with path.open("rb") as handle:
                state = pickle.load(handle)
        except (pickle.UnpicklingError, EOFError, AttributeError, ImportError, ValueError) as error:
            raise CheckpointError(f"{path} is corrupt: it does not unpickle ({error})") from None
        missing = sorted(set(STATE_KEYS) - set(state)) if isinstance(state, Mapping) else list(STATE_KEYS)
        if missing:
            raise CheckpointError(f"{path} is not a checkpoint state: it lacks {missing} (a state.pkl "
                                  f"holds {list(STATE_KEYS)}, as write_checkpoint writes it)")
        return state

    def load_model(self, algo_class: type[BaseAlgorithm], device: th.device | str = "auto",
                   parts: Mapping[str, Resumable] | None = None) -> BaseAlgorithm:
        """The model, ready for ``learn(..., reset_num_timesteps=False)`` to continue exactly.

        Restores the model, its replay buffer, the training env it was stepping, the ``parts``' states
        and, last (loading seeds the generators), the global random states.
        """
        state = self.load_state()
        model = algo_class.load(self.model_path, env=pickle.loads(state["env"]), device=device,
                                force_reset=False)
        # load() re-seeds the env (SB3's set_random_seed), which would apply at its next reset(); the
        # env as it was at the safe point replaces it.
        model.set_env(pickle.loads(state["env"]), force_reset=False)
        model.load_replay_buffer(self.path / BUFFER_FILE)
        for name, part in (parts or {}).items():
            if name not in state["parts"]:
                raise CheckpointError(f"{self.path} holds no state for {name!r} "
                                      f"(it has {sorted(state['parts'])})")
            part.load_state_dict(state["parts"][name])
        set_random_states(state["random"])
        return model


def write_checkpoint(directory: str | os.PathLike, model: BaseAlgorithm,
                     parts: Mapping[str, Resumable] | None = None) -> Checkpoint:
    """Write ``model`` (at a safe point) and the ``parts``' states atomically to ``directory``.

    Returns the written :class:`Checkpoint`. The previous checkpoint in ``directory`` stays readable
    until the new one is complete.
    """
    directory = Path(directory)
    tmp = directory.with_name(f".{directory.name}.tmp-{os.getpid()}")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    model.save(tmp / MODEL_FILE)
    model.save_replay_buffer(tmp / BUFFER_FILE)
    state = {"random": random_states(),
             "env": pickle.dumps(model.get_env(), protocol=pickle.HIGHEST_PROTOCOL),
             "parts": {name: part.state_dict() for name, part in (parts or {}).items()}}
    with (tmp / CHECKPOINT_STATE_FILE).open("wb") as handle:
        pickle.dump(state, handle, protocol=pickle.HIGHEST_PROTOCOL)
    files = {}
    for name in CHECKPOINT_FILES:
        _fsync(tmp / name)
        files[name] = {"size": (tmp / name).stat().st_size, "sha256": _sha256(tmp / name)}
    written = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    manifest = {"format": FORMAT_VERSION, "num_timesteps": int(model.num_timesteps), "written": written,
                "files": files}
    (tmp / MANIFEST_FILE).write_text(json.dumps(manifest, indent=2))
    _fsync(tmp / MANIFEST_FILE)
    _fsync(tmp)
    previous = directory.with_name(f"{directory.name}.old")
    if previous.exists():
        shutil.rmtree(previous)
    if directory.exists():
        os.rename(directory, previous)
    os.rename(tmp, directory)
    _fsync(directory.parent)
    if previous.exists():
        shutil.rmtree(previous)
    return Checkpoint(directory, int(model.num_timesteps), written)


def read_checkpoint(directory: str | os.PathLike, verify_hashes: bool = True) -> Checkpoint:
    """The checkpoint in ``directory``, checked against its manifest (CheckpointError otherwise).

    A reader beside a running training (``sweep --dry-run``, a test polling for progress) can see the
    directory renamed to ``.old`` or removed between two of its reads: that too is a CheckpointError
    (not there any more), never a FileNotFoundError from halfway through.
    """
    directory = Path(directory)
    try:
        return _read_checkpoint(directory, verify_hashes)
    except FileNotFoundError as error:
        raise CheckpointError(f"{directory} changed while it was read (a newer checkpoint replacing it): "
                              f"{error.filename} is gone") from None


def _read_checkpoint(directory: Path, verify_hashes: bool) -> Checkpoint:
    manifest_path = directory / MANIFEST_FILE
    if not manifest_path.is_file():
        raise CheckpointError(f"{directory} is not a complete checkpoint: no {MANIFEST_FILE} "
                              f"(it is written last)")
    try:
        manifest = json.loads(manifest_path.read_text())
        files = manifest["files"]
        num_timesteps = int(manifest["num_timesteps"])
    except (ValueError, KeyError, TypeError) as error:
        raise CheckpointError(f"{manifest_path} is corrupt: {error}") from None
    if manifest.get("format") != FORMAT_VERSION:
        raise CheckpointError(f"{manifest_path} has format {manifest.get('format')!r}; this version reads "
                              f"format {FORMAT_VERSION}")
    for name in CHECKPOINT_FILES:
        path = directory / name
        expected = files.get(name, {})
        if not path.is_file() or path.stat().st_size != expected.get("size"):
            raise CheckpointError(f"{path} is missing or does not have the size its manifest records")
        if verify_hashes and _sha256(path) != expected.get("sha256"):
            raise CheckpointError(f"{path} does not match the SHA-256 its manifest records")
    return Checkpoint(directory, num_timesteps, str(manifest.get("written", "")))


def latest_checkpoint(directory: str | os.PathLike, verify_hashes: bool = True,
                      strict: bool = False) -> Checkpoint | None:
    """The complete checkpoint at ``directory``, else the previous one a crash left at ``<name>.old``.

    None when there is none. With ``strict``, checkpoints that exist but none of which verifies (a
    truncated or edited file) raise a CheckpointError saying why, rather than reading as "no
    checkpoint": a run that has one must not be mistaken for a run that can only start again.
    """
    directory = Path(directory)
    problems = []
    for candidate in (directory, directory.with_name(f"{directory.name}.old")):
        if candidate.is_dir():
            try:
                return read_checkpoint(candidate, verify_hashes)
            except CheckpointError as error:
                problems.append(str(error))
    if strict and problems:
        raise CheckpointError(f"the checkpoint is corrupt and no earlier one verifies: {'; '.join(problems)}")
    return None


class RunCheckpointer(BaseCallback):
    """Write a checkpoint at the first safe point after every ``save_freq`` env steps and every
    ``max_interval`` seconds of wall time.

    Not SB3's ``CheckpointCallback``, whose name it does not take: that one saves a model every
    ``save_freq`` calls of ``_on_step``, mid-rollout; this one writes a whole resumable checkpoint
    (model, buffer, random states, the run's parts) at rollout starts only, replacing the previous one.

    Parameters
    ----------
    directory : path
        The checkpoint directory (``<run_dir>/checkpoint``).
    save_freq : int, optional
        Env steps, all envs together, between checkpoints; None for wall-time checkpoints only.
    max_interval : float, optional
        Seconds of wall time after which a checkpoint is written at the next safe point whatever
        ``save_freq`` says; None for none.
    parts : mapping of name to Resumable
        The run's other stateful parts, saved with each checkpoint.
    on_save : callable, optional
        Called with the :class:`Checkpoint` after each write (e.g. to record progress in the run state).
    """

    def __init__(self, directory: str | os.PathLike, save_freq: int | None = None,
                 max_interval: float | None = 600.0, parts: Mapping[str, Resumable] | None = None,
                 on_save=None, verbose: int = 0) -> None:
        super().__init__(verbose)
        if save_freq is not None:
            check_positive_int(save_freq=save_freq)
        if max_interval is not None and max_interval <= 0:
            raise ValueError(f"max_interval must be None or positive seconds, got {max_interval!r}")
        self.directory = Path(directory)
        self.save_freq = save_freq
        self.max_interval = max_interval
        self.parts = dict(parts or {})
        self.on_save = on_save
        self.last: Checkpoint | None = None
        self._next_save: int | None = None
        self._last_save_time = time.monotonic()

    def _init_callback(self) -> None:
        self._last_save_time = time.monotonic()
        if self._next_save is None and self.save_freq is not None:
            self._next_save = (self.model.num_timesteps // self.save_freq + 1) * self.save_freq

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:
        steps = self.model.num_timesteps
        if steps == 0 or (self.last is not None and self.last.num_timesteps == steps):
            return
        by_steps = self._next_save is not None and steps >= self._next_save
        by_time = (self.max_interval is not None
                   and time.monotonic() - self._last_save_time >= self.max_interval)
        if by_steps or by_time:
            self.save()

    def save(self) -> Checkpoint:
        """Write a checkpoint now; only call it at a safe point (a rollout start, or after learn())."""
        self.last = write_checkpoint(self.directory, self.model, self.parts)
        self._last_save_time = time.monotonic()
        if self.save_freq is not None:
            self._next_save = (self.model.num_timesteps // self.save_freq + 1) * self.save_freq
        if self.verbose:
            print(f"Checkpoint at {self.model.num_timesteps} env steps in {self.directory}")
        if self.on_save is not None:
            self.on_save(self.last)
        return self.last
