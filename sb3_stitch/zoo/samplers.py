"""The Optuna search space that rl-zoo's ``-optimize`` uses for the goal-conditioned algorithms.

One space serves every algorithm of ``sb3_stitch.ALGORITHMS``: it samples only the arguments their
shared base (:class:`sb3_stitch.common.off_policy.GoalConditionedAlgorithm`) takes, so a new algorithm
is searchable as soon as it is registered. ``policy_kwargs`` are left to the config: rl-zoo replaces
the config's ``policy_kwargs`` wholesale with the sampler's, which would drop the critic settings.

rl-zoo needs two functions per algorithm: the sampler (``HYPERPARAMS_SAMPLER``), and the converter
(``HYPERPARAMS_CONVERTER``) that turns a stored trial's raw parameters back into constructor
arguments (``--trial-id``); the sampler is the converter applied to fresh suggestions.
"""

from __future__ import annotations

from typing import Any

import optuna

TRAIN_FREQS = (10, 25, 50, 100)
UPDATES_PER_STEP = (0.25, 0.5, 1.0, 2.0)


def convert_goal_conditioned_params(params: dict[str, Any]) -> dict[str, Any]:
    """Constructor arguments from raw trial parameters.

    ``updates_per_step`` is gradient updates per step of every env, the collection/update ratio that
    must survive a change of ``train_freq``: ``gradient_steps = train_freq * updates_per_step``.
    """
    return {
        "learning_rate": params["learning_rate"],
        "batch_size": 2 ** params["batch_size_pow"],
        "gamma": 1.0 - params["one_minus_gamma"],
        "tau": params["tau"],
        "train_freq": params["train_freq"],
        "gradient_steps": max(1, round(params["train_freq"] * params["updates_per_step"])),
    }


def sample_goal_conditioned_params(trial: optuna.Trial, n_actions: int, n_envs: int,
                                   additional_args: dict[str, Any]) -> dict[str, Any]:
    """rl-zoo's sampler signature; ``n_actions``, ``n_envs`` and ``additional_args`` (HER) do not apply."""
    del n_actions, n_envs, additional_args
    params = {
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 1e-3, log=True),
        "batch_size_pow": trial.suggest_int("batch_size_pow", 6, 10),
        "one_minus_gamma": trial.suggest_float("one_minus_gamma", 1e-3, 0.05, log=True),
        "tau": trial.suggest_float("tau", 1e-3, 0.05, log=True),
        "train_freq": trial.suggest_categorical("train_freq", TRAIN_FREQS),
        "updates_per_step": trial.suggest_categorical("updates_per_step", UPDATES_PER_STEP),
    }
    return convert_goal_conditioned_params(params)
