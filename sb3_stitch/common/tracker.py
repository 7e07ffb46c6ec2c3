"""An SB3 callback that records the training support: every state the training rollouts observe.

Recorded states are exactly the observations that enter the replay buffer: the initial observations,
each step's next observations and, for episodes that ended at that step, their terminal observations
(``infos[i]["terminal_observation"]``: SB3's vec envs have already replaced ``new_obs[i]`` with the
first observation of the next episode, which is recorded too). A Quarters episode truncated by the
region filter contributes its out-of-region terminal state: it is in the training data.

Cost: a step copies the ``(n_envs, C)`` observations into a preallocated buffer; observations are
packed into keys and merged into the :class:`~sb3_stitch.common.support.SupportIndex` only when the buffer is
full, so the per-step work is a copy plus a loop over the (few) episodes that just ended.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from envs.keys import goal_keys, grid_size_of, state_keys
from envs.validation import check_positive_int
from sb3_stitch.common.support import SupportIndex


class SupportTracker(BaseCallback):
    """Count the states (and optionally (state, goal) pairs) visited by the training rollouts.

    Parameters
    ----------
    run_dir : path, optional
        Where to save the index at the end of training (``<run_dir>/train_support.npz``, or the given
        ``.npz`` path). Nothing is saved when None; the index stays available as ``support``.
    track_pairs : bool
        Also record the commanded goals and (state, goal) pairs (needs dict observations with a
        ``desired_goal``).
    buffer_size : int
        Observations buffered between two merges into the index.
    """

    def __init__(self, run_dir: str | os.PathLike | None = None, track_pairs: bool = False,
                 buffer_size: int = 1 << 16, verbose: int = 0) -> None:
        super().__init__(verbose)
        check_positive_int(buffer_size=buffer_size)
        self.run_dir = None if run_dir is None else Path(run_dir)
        self.track_pairs = bool(track_pairs)
        self.buffer_size = int(buffer_size)
        self.support: SupportIndex | None = None
        self._obs: np.ndarray | None = None
        self._goals: np.ndarray | None = None
        self._filled = 0
        self._recorded_start = False

    def _init_callback(self) -> None:
        space = self.training_env.observation_space
        is_dict = hasattr(space, "spaces")
        if self.track_pairs and not (is_dict and "desired_goal" in space.spaces):
            raise ValueError("track_pairs=True needs dict observations with a 'desired_goal' entry")
        n_cells = int(np.prod((space["observation"] if is_dict else space).shape))
        if self.support is None:  # else a later learn() call, or a resumed run: keep counting into it
            self.support = SupportIndex(grid_size_of(n_cells), track_pairs=self.track_pairs)
        if self._obs is not None:
            return
        self._obs = np.zeros((self.buffer_size, n_cells), dtype=np.uint8)
        self._goals = np.zeros((self.buffer_size, n_cells), dtype=np.uint8) if self.track_pairs else None

    def _on_training_start(self) -> None:
        # learn() reset the env exactly when it restarted the step count: record those first states.
        if self.model.num_timesteps == 0 and not self._recorded_start:
            self._record(self.model._last_obs)
            self._recorded_start = True

    def _on_step(self) -> bool:
        self._record(self.locals["new_obs"])
        for i in np.flatnonzero(self.locals["dones"]):
            terminal = self.locals["infos"][i].get("terminal_observation")
            if terminal is not None:
                self._record({key: np.asarray(value)[None] for key, value in terminal.items()}
                             if isinstance(terminal, dict) else np.asarray(terminal)[None])
        return True

    def _on_training_end(self) -> None:
        self.save()

    def record_states(self, observations: Mapping[str, np.ndarray], grid_size: int) -> None:
        """Count states that no rollout visited: an offline run's dataset, its whole training support."""
        if self.support is None:
            self.support = SupportIndex(grid_size, track_pairs=self.track_pairs)
        obs = np.asarray(observations["observation"])
        self._add(obs, np.asarray(observations["desired_goal"]) if self.track_pairs else None)

    def save(self) -> Path | None:
        """Write the index to ``run_dir`` (nothing without one); returns the file written."""
        self.flush()
        if self.run_dir is None:
            return None
        path = self.support.save(self.run_dir)
        if self.verbose:
            print(f"Saved the training support ({len(self.support)} states) to {path}")
        return path

    def _record(self, observations: Any) -> None:
        is_dict = isinstance(observations, dict)
        obs = np.asarray(observations["observation"] if is_dict else observations)
        obs = obs.reshape(len(obs), -1)
        if self._filled + len(obs) > self.buffer_size:
            self.flush()
        if len(obs) > self.buffer_size:
            goals = np.asarray(observations["desired_goal"]).reshape(obs.shape) if self.track_pairs else None
            self._add(obs, goals)
            return
        rows = slice(self._filled, self._filled + len(obs))
        self._obs[rows] = obs
        if self.track_pairs:
            self._goals[rows] = np.asarray(observations["desired_goal"]).reshape(obs.shape)
        self._filled += len(obs)

    def _add(self, obs: np.ndarray, goals: np.ndarray | None) -> None:
        size = self.support.grid_size
        self.support.add_keys(state_keys(obs, size), None if goals is None else goal_keys(goals, size))

    def flush(self) -> None:
        """Pack the buffered observations into the index (done at training end and by ``support_index``)."""
        if self._filled:
            filled, self._filled = self._filled, 0
            self._add(self._obs[:filled], None if self._goals is None else self._goals[:filled])

    def state_dict(self) -> dict[str, Any]:
        """The index so far (the buffer is flushed into it), for a checkpoint."""
        return {"support": self.support_index(), "recorded_start": self._recorded_start}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Continue counting into a checkpoint's index (call before ``learn()``)."""
        self.support = state["support"]
        self._recorded_start = state["recorded_start"]
        self._filled = 0

    def support_index(self) -> SupportIndex:
        """The index with every observation recorded so far (flushes the buffer)."""
        self.flush()
        return self.support
