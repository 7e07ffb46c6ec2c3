"""rl-zoo integration: train and enjoy the algorithms of ``sb3_stitch.ALGORITHMS`` with RL Baselines3 Zoo.

rl-zoo fixes its ``--algo`` choices from ``rl_zoo3.ALGOS`` before it imports ``--gym-packages``, so an
algorithm cannot register itself from an env package. ``python -m sb3_stitch.zoo train|enjoy ...``
(:mod:`sb3_stitch.zoo.__main__`) therefore calls :func:`register` first and then hands over to rl-zoo's
own ``train()`` / ``enjoy()``, so that every rl-zoo option keeps its meaning.
"""

from __future__ import annotations

import gymnasium as gym
import rl_zoo3.exp_manager
import rl_zoo3.utils
from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER

import envs
import sb3_stitch
from sb3_stitch import ALGORITHMS, GoalRelabelingReplayBuffer
from sb3_stitch.zoo.samplers import convert_goal_conditioned_params, sample_goal_conditioned_params
from sb3_stitch.zoo.vec_env import EpisodeMonitor, make_box_moving_vec_env

# Names made visible where rl-zoo evaluates config strings (policy_kwargs, replay_buffer_class and
# replay_buffer_kwargs in exp_manager, -params values in utils), as rl-zoo does for HerReplayBuffer.
EVAL_NAMESPACE = {"sb3_stitch": sb3_stitch, "envs": envs,
                  "GoalRelabelingReplayBuffer": GoalRelabelingReplayBuffer}


def register() -> None:
    """Add every algorithm of ``ALGORITHMS`` to rl-zoo's algorithms, samplers and converters.

    Also exposes :data:`EVAL_NAMESPACE` to rl-zoo's string evaluation, so a config may write
    ``replay_buffer_class: GoalRelabelingReplayBuffer`` (for SB3's own algorithms) or refer to
    ``sb3_stitch.<name>`` and ``envs.<name>`` (e.g. ``"dict(compute_reward=envs.compute_reward)"``).

    Raises
    ------
    RuntimeError
        If rl-zoo already has a different algorithm under one of our names.
    """
    for name, algo_class in ALGORITHMS.items():
        existing = rl_zoo3.utils.ALGOS.get(name)
        if existing is not None and existing is not algo_class:
            raise RuntimeError(f"rl_zoo3 already registers an algorithm named {name!r} "
                               f"({existing.__name__}); cannot register {algo_class.__name__} under it")
        rl_zoo3.utils.ALGOS[name] = algo_class
        HYPERPARAMS_SAMPLER[name] = sample_goal_conditioned_params
        HYPERPARAMS_CONVERTER[name] = convert_goal_conditioned_params
    for module in (rl_zoo3.exp_manager, rl_zoo3.utils):
        vars(module).update(EVAL_NAMESPACE)


def is_box_moving(env_id: str | None) -> bool:
    """Whether ``env_id`` is a registered box-moving id (``BoxMoving-v0`` or a paper task's split)."""
    spec = gym.envs.registry.get(env_id) if env_id else None
    return spec is not None and spec.entry_point == envs.ENTRY_POINT


__all__ = ["EVAL_NAMESPACE", "EpisodeMonitor", "is_box_moving", "make_box_moving_vec_env", "register"]
