"""Stitching evaluation: success on the train and on the test split of a task, and the gap.

All episodes of a split run at once in one batched core (:func:`sb3_stitch.common.rollouts.rollout`: one row
per episode, no auto-reset), so 500 evaluation episodes cost about as much as 100 batched policy calls.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback

from envs.codes import HAS_BOX
from envs.config import EnvConfig
from envs.tasks import SPLITS, Task
from envs.validation import check_positive_int
from sb3_stitch.common.rollouts import rollout

METRICS = ("success", "success_any", "boxes_on_target", "first_success_step")


class Predictor(Protocol):
    def predict(self, observation: dict[str, np.ndarray], state=None, episode_start=None,
                deterministic: bool = False) -> tuple[np.ndarray, Any]: ...


@dataclass(frozen=True)
class SplitResult:
    """Per-split evaluation figures (the paper's metric is ``success``: solved at the episode end)."""

    success: float
    success_any: float
    boxes_on_target: float
    first_success_step: float  # mean over episodes that succeeded at some step; nan if none did
    n_episodes: int

    def as_dict(self) -> dict[str, float]:
        return {metric: getattr(self, metric) for metric in METRICS}


def rollout_split(model: Predictor, config: EnvConfig, n_episodes: int, seed: int,
                  deterministic: bool = False, progress_bar: bool = False) -> SplitResult:
    """Play ``n_episodes`` episodes of ``config`` (without the training filter) to the horizon.

    The policy's own sampling is seeded too (by :func:`~sb3_stitch.common.rollouts.rollout`, in a forked
    torch RNG, so training is not disturbed).
    """
    episodes = rollout(model, config, n_episodes, seed, deterministic, progress_bar)
    solved = episodes.first_success > 0
    final = episodes.states[np.arange(n_episodes), episodes.lengths]
    boxes_on_target = (HAS_BOX[final] & HAS_BOX[episodes.goals]).sum(axis=1)
    return SplitResult(
        success=float(episodes.success.mean()),
        success_any=float(solved.mean()),
        boxes_on_target=float(boxes_on_target.mean()),
        first_success_step=float(episodes.first_success[solved].mean()) if solved.any() else float("nan"),
        n_episodes=n_episodes,
    )


def check_splits(splits: Sequence[str]) -> tuple[str, ...]:
    """``splits`` as a tuple in the canonical order, checked: a non-empty subset of ``SPLITS``."""
    unknown = [split for split in splits if split not in SPLITS]
    if unknown or not splits:
        raise ValueError(f"splits must be a non-empty subset of {SPLITS}, got {list(splits)!r}")
    return tuple(split for split in SPLITS if split in splits)


def split_seed(seed: int, split: str) -> int:
    """The seed of ``split``'s episodes in an evaluation seeded ``seed``: ``seed + SPLITS.index(split)``.

    One rule for every evaluation (training-time, ``eval``, records, reports), so that evaluating one
    split draws the same episodes as evaluating both, and the splits never share a layout stream.
    """
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    return seed + SPLITS.index(split)


def check_model_fits_task(model: Predictor, task: Task) -> None:
    """Refuse a task that is not a Task, or whose grid is not the one ``model`` was built for."""
    if not isinstance(task, Task):
        raise TypeError(f"task must be an envs.Task (envs.make_task(...) or envs.task_from_id(...)), "
                        f"got {type(task).__name__} {task!r}")
    space = getattr(model, "observation_space", None)  # a Predictor need not have one
    cells = task.train.grid_size ** 2
    observation = space.spaces.get("observation") if isinstance(space, spaces.Dict) else None
    if observation is not None and observation.shape != (cells,):
        raise ValueError(f"the model was built for observations of shape {observation.shape}, but "
                         f"task {task.task_id} has {task.train.grid_size}x{task.train.grid_size} grids "
                         f"({cells} cells): evaluate it on a task of its own grid size")


def evaluate_stitching(model: Predictor, task: Task, n_episodes: int = 200, seed: int = 0,
                       deterministic: bool = False, progress_bar: bool = False,
                       splits: Sequence[str] = SPLITS) -> dict[str, Any]:
    """Evaluate on the task's train and test splits (or on the ``splits`` given).

    Actions are sampled from the Boltzmann policy by default, as the paper evaluates. Returns
    ``{"train": SplitResult, "test": SplitResult, "gap": train success - test success}``; ``gap`` only
    when both splits are evaluated. Each split keeps its own seed (:func:`split_seed`), so evaluating
    one split draws the same episodes as evaluating both. A tuning run evaluates the train
    split alone, so that the test split is never seen while hyperparameters are chosen.

    Raises
    ------
    TypeError
        ``task`` is not a :class:`~envs.tasks.Task` (a task id string, say).
    ValueError
        The model's observations are not the task's grid.
    """
    check_model_fits_task(model, task)
    results: dict[str, Any] = {
        split: rollout_split(model, task.config(split), n_episodes, split_seed(seed, split), deterministic,
                             progress_bar)
        for split in check_splits(splits)
    }
    if all(split in results for split in SPLITS):
        results["gap"] = results["train"].success - results["test"].success
    return results


def evaluation_rows(results: dict[str, Any], timesteps: int) -> list[dict[str, Any]]:
    """Tidy rows (timesteps, split, metric, value) of one evaluation, as in ``evaluations.csv``."""
    rows = [{"timesteps": timesteps, "split": split, "metric": metric, "value": value}
            for split in SPLITS if split in results for metric, value in results[split].as_dict().items()]
    if "gap" in results:
        rows.append({"timesteps": timesteps, "split": "gap", "metric": "success", "value": results["gap"]})
    return rows


class StitchingEvalCallback(BaseCallback):
    """Evaluate train and test success every ``eval_freq`` env steps (per env) during ``learn()``.

    Offline (:meth:`GoalConditionedAlgorithm.learn_offline`) the steps are gradient updates and the
    rollout boundaries the starts of its update phases.

    Evaluations happen at rollout boundaries, the first after every ``eval_freq`` steps per env, and
    only when the weights changed since the previous one: an off-policy algorithm updates its weights
    only between rollouts, so evaluating mid-rollout would repeat the previous figures at a later
    step (a staircase learning curve). One more evaluation comes at the end of training, unless
    ``learn()`` was stopped early (:meth:`GoalConditionedAlgorithm.request_stop`): the run continues
    from a checkpoint and evaluates where the uninterrupted run would.

    Logs ``eval/train/<metric>``, ``eval/test/<metric>`` and ``eval/gap`` to SB3's logger (so to
    tensorboard and CSV), appends tidy rows to ``log_path`` (``evaluations.csv``) and keeps the best
    model by test success in ``best_model_save_path`` (when the test split is among ``splits``). Its
    state (:meth:`state_dict`) goes into checkpoints, and restoring it truncates ``log_path`` to the
    rows written by then.
    """

    def __init__(self, task: Task, eval_freq: int = 10_000, n_eval_episodes: int = 200, seed: int = 0,
                 deterministic: bool = False, log_path: str | os.PathLike | None = None,
                 best_model_save_path: str | os.PathLike | None = None, verbose: int = 0,
                 splits: Sequence[str] = SPLITS) -> None:
        super().__init__(verbose)
        self.splits = check_splits(splits)
        # Checked here rather than at the first evaluation, partway through training.
        check_positive_int(eval_freq=eval_freq, n_eval_episodes=n_eval_episodes)
        self.task = task
        self.eval_freq = eval_freq
        self.n_eval_episodes = n_eval_episodes
        self.seed = seed
        self.deterministic = deterministic
        self.log_path = Path(log_path) if log_path is not None else None
        self.best_model_save_path = Path(best_model_save_path) if best_model_save_path is not None else None
        self.best_test_success = -np.inf
        self.last_results: dict[str, Any] | None = None
        self._next_eval: int | None = None  # num_timesteps at or after which the next evaluation is due
        self._evaluated_updates: int | None = None  # the model's _n_updates at the last evaluation
        self._rows_written = 0

    def _init_callback(self) -> None:
        if self._next_eval is None:
            self._next_eval = self._stride

    @property
    def _stride(self) -> int:
        return self.eval_freq * self.training_env.num_envs

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:
        if self.num_timesteps < self._next_eval:
            return
        self._next_eval = (self.num_timesteps // self._stride + 1) * self._stride
        if self._weights_changed():
            self.evaluate()

    def _on_training_end(self) -> None:
        if getattr(self.model, "stopped_early", False):
            return
        if self.last_results is None or self.last_results.get("timesteps") != self.num_timesteps:
            self.evaluate()

    def _weights_changed(self) -> bool:
        updates = getattr(self.model, "_n_updates", None)
        return updates is None or updates != self._evaluated_updates

    def state_dict(self) -> dict[str, Any]:
        """What a checkpoint needs to continue: the schedule, the best score and the rows written."""
        return {"next_eval": self._next_eval, "evaluated_updates": self._evaluated_updates,
                "rows_written": self._rows_written, "best_test_success": self.best_test_success,
                "last_results": self.last_results}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`, dropping rows that ``log_path`` gained after it was taken."""
        self._next_eval = state["next_eval"]
        self._evaluated_updates = state["evaluated_updates"]
        self._rows_written = state["rows_written"]
        self.best_test_success = state["best_test_success"]
        self.last_results = state["last_results"]
        if self.log_path is not None and self.log_path.exists():
            keep_csv_rows(self.log_path, self._rows_written)

    def evaluate(self) -> dict[str, Any]:
        results = evaluate_stitching(self.model, self.task, self.n_eval_episodes, self.seed,
                                     self.deterministic, splits=self.splits)
        results["timesteps"] = self.num_timesteps
        self.last_results = results
        self._evaluated_updates = getattr(self.model, "_n_updates", None)
        for split in self.splits:
            for metric, value in results[split].as_dict().items():
                self.logger.record(f"eval/{split}/{metric}", value)
        if "gap" in results:
            self.logger.record("eval/gap", results["gap"])
        if self.verbose:
            figures = [f"{split} success {results[split].success:.3f}" for split in self.splits]
            if "gap" in results:
                figures.append(f"gap {results['gap']:+.3f}")
            print(f"Eval at {self.num_timesteps} steps: {', '.join(figures)}")
        if self.log_path is not None:
            self._append_rows(evaluation_rows(results, self.num_timesteps))
        if (self.best_model_save_path is not None and "test" in results
                and results["test"].success > self.best_test_success):
            self.best_test_success = results["test"].success
            self.best_model_save_path.mkdir(parents=True, exist_ok=True)
            self.model.save(self.best_model_save_path / "best_model")
        return results

    def _append_rows(self, rows: list[dict[str, Any]]) -> None:
        new_file = not self.log_path.exists()
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        with self.log_path.open("a", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=["timesteps", "split", "metric", "value"])
            if new_file:
                writer.writeheader()
            writer.writerows(rows)
        self._rows_written += len(rows)


def keep_csv_rows(path: Path, n_rows: int) -> None:
    """Truncate the CSV file ``path`` to its header and first ``n_rows`` data rows.

    Resuming from a checkpoint drops what a crashed run logged after it, so no row is duplicated.
    """
    with path.open("r+b") as handle:
        for _ in range(n_rows + 1):  # the header, then the rows
            if not handle.readline():
                raise ValueError(f"{path} has fewer than the {n_rows} rows its checkpoint recorded")
        handle.truncate(handle.tell())
