"""The box-moving stitching benchmark (Sokoban without walls, with pick-up / put-down).

Importing this package registers the gymnasium ids:

- ``BoxMoving-v0``: any configuration through kwargs (see :class:`envs.config.EnvConfig`);
- ``BoxMoving-<task id>-<split>-v0`` for the paper's set-ups in :data:`envs.tasks.PAPER_TASKS`, e.g.
  ``BoxMoving-quarters-g4-b1-train-v0`` (Quarters as the paper's authors ran it, no training filter)
  or ``BoxMoving-few_to_many-g5-b3-m1-test-v0``, and each Quarters set-up's filtered ablation,
  ``BoxMoving-quarters-g4-b1-filtered-train-v0``.

Each id has a ``vector_entry_point``, so ``gymnasium.make_vec(id, num_envs=...)`` steps all envs as
arrays.
"""

from gymnasium.envs.registration import register, registry

from envs.box_moving import BoxMovingEnv
from envs.codes import Action, Cell
from envs.config import EnvConfig, compute_reward
from envs.render import grid_to_rgb, grid_to_text, save_gif
from envs.tasks import PAPER_TASKS, REGIMES, SPLITS, Task, make_task, task_from_id
from envs.validation import TaskError
from envs.vec_env import BoxMovingVecEnv
from envs.vector import BoxMovingVectorEnv

ENTRY_POINT = "envs.box_moving:BoxMovingEnv"
VECTOR_ENTRY_POINT = "envs.vector:BoxMovingVectorEnv"


def env_id(task: Task, split: str) -> str:
    """The registered gymnasium id of a paper task's split."""
    return f"BoxMoving-{task.task_id}-{split}-v0"


def _register_all() -> None:
    # gymnasium.make returns the env itself: gymnasium 1.x wrappers hide compute_reward, which GoalEnv
    # users (SB3's HER, check_env) call on the env. The env refuses step() before reset() by itself
    # (OrderEnforcing's job) and is checked by SB3's check_env in tests/ (the passive checker's job).
    if "BoxMoving-v0" not in registry:
        register("BoxMoving-v0", entry_point=ENTRY_POINT, vector_entry_point=VECTOR_ENTRY_POINT,
                 order_enforce=False, disable_env_checker=True)
    for task in PAPER_TASKS.values():
        for split in SPLITS:
            name = env_id(task, split)
            if name not in registry:
                register(name, entry_point=ENTRY_POINT, vector_entry_point=VECTOR_ENTRY_POINT,
                         kwargs=task.env_kwargs(split), order_enforce=False, disable_env_checker=True)


_register_all()

__all__ = [
    "Action", "BoxMovingEnv", "BoxMovingVecEnv", "BoxMovingVectorEnv", "Cell", "EnvConfig", "PAPER_TASKS",
    "REGIMES", "SPLITS", "Task", "TaskError", "compute_reward", "env_id", "grid_to_rgb", "grid_to_text",
    "make_task",
    "save_gif", "task_from_id",
]
