"""Roll out a trained run's final model: the one loop behind the records, the report and the horizon study.

Every measurement of a trained run plays the same episodes: the final model on each split the run
evaluated during training (``eval.splits`` of its config, so a tuning run's measurements never see the
test split), each split seeded by its :func:`~sb3_stitch.common.evaluation.split_seed`. With the same
episode count and seed, a record, a report and the horizon study therefore measure the same layouts.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from analysis.runs import RunKey, load_model, read_analysis_config
from envs import SPLITS, Task
from envs.config import EnvConfig
from envs.tasks import task_from_id
from sb3_stitch.common.evaluation import check_splits, split_seed
from sb3_stitch.common.rollouts import Rollouts, rollout

# rollout(policy, env_config, n_episodes, seed): functools.partial(rollout, deterministic=True) plays the
# greedy policy, and the report's tests stand in for it.
Play = Callable[[Any, EnvConfig, int, int], Rollouts]


def critic_values(model: Any, observations: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """``max_a Q(s, a, g)``: the critic's value of reaching ``g`` from ``s``, for a batch of states."""
    obs = {"observation": observations, "achieved_goal": observations, "desired_goal": goals}
    return np.asarray(model.policy.predict_values(obs)).max(axis=1)


@dataclass(frozen=True)
class TrainedRun:
    """A run's config, task, evaluated splits and final model, read once for all of its rollouts."""

    run_dir: Path
    config: dict[str, Any]
    task: Task
    splits: tuple[str, ...]
    model: Any

    @classmethod
    def load(cls, run_dir: str | Path) -> TrainedRun:
        """The run in ``run_dir``, its model read by :func:`analysis.runs.load_model`."""
        run_dir = Path(run_dir)
        config = read_analysis_config(run_dir)
        splits = check_splits(config.get("eval", {}).get("splits", SPLITS))
        return cls(run_dir, config, task_from_id(config["task_id"]), splits, load_model(run_dir))

    @property
    def key(self) -> RunKey:
        return RunKey.of(self.config)

    def roll_out(self, n_episodes: int, seed: int, episode_length: int | None = None,
                 play: Play = rollout) -> dict[str, Rollouts]:
        """``n_episodes`` episodes of the model on each evaluated split, by split.

        ``episode_length`` replaces the task's time limit (the policy sees no clock, so the same model
        plays the same start layouts for longer); ``play`` plays the episodes (:data:`Play`).
        """
        task = self.task if episode_length is None else self.task.with_episode_length(episode_length)
        return {split: play(self.model, task.config(split), n_episodes, split_seed(seed, split))
                for split in self.splits}

    @property
    def has_value_function(self) -> bool:
        """Whether the model has a critic to probe: not GCBC (its logits are the cloned policy's
        log-probabilities, which rank actions, not states), nor a scripted policy standing in for a
        model (a callable, as rollouts take)."""
        return getattr(getattr(self.model, "policy", None), "has_value_function", False)

    def critic_values(self, observations: np.ndarray, goals: np.ndarray) -> np.ndarray | None:
        """:func:`critic_values` of the run's model, or None without a value function
        (:attr:`has_value_function`)."""
        if not self.has_value_function:
            return None
        return critic_values(self.model, observations, goals)
