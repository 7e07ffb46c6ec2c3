"""The box-moving stitching benchmark (Sokoban without walls, with pick-up / put-down).

Importing this package registers the gymnasium ids:

- ``BoxMoving-v0``: any configuration through kwargs (see :class:`envs.config.EnvConfig`);
- ``BoxMoving-<task id>-<split>-v0`` for the paper's set-ups in :data:`envs.tasks.PAPER_TASKS`, e.g.
  ``BoxMoving-quarters-g4-b1-train-v0`` or ``BoxMoving-few_to_many-g5-b3-m1-test-v0``.

Each id has a ``vector_entry_point``, so ``gymnasium.make_vec(id, num_envs=...)`` steps all envs as
arrays.
"""

from gymnasium.envs.registration import register, registry

from envs.box_moving import BoxMovingEnv
from envs.codes import Action, Cell
from envs.config import EnvConfig, compute_reward
from envs.render import grid_to_rgb, grid_to_text, save_gif
from envs.tasks import PAPER_TASKS, REGIMES, SPLITS, Task, make_task, task_from_id
from envs.vec_env import BoxMovingVecEnv
from envs.vector import BoxMovingVectorEnv

ENTRY_POINT = "envs.box_moving:BoxMovingEnv"
VECTOR_ENTRY_POINT = "envs.vector:BoxMovingVectorEnv"


def env_id(task: Task, split: str) -> str:
    """The registered gymnasium id of a paper task's split."""
    return f"BoxMoving-{task.task_id}-{split}-v0"


def _register_all() -> None:
    if "BoxMoving-v0" not in registry:
        register("BoxMoving-v0", entry_point=ENTRY_POINT, vector_entry_point=VECTOR_ENTRY_POINT)
    for task in PAPER_TASKS.values():
        for split in SPLITS:
            name = env_id(task, split)
            if name not in registry:
                register(name, entry_point=ENTRY_POINT, vector_entry_point=VECTOR_ENTRY_POINT,
                         kwargs=task.env_kwargs(split))


_register_all()

__all__ = [
    "Action", "BoxMovingEnv", "BoxMovingVecEnv", "BoxMovingVectorEnv", "Cell", "EnvConfig", "PAPER_TASKS",
    "REGIMES", "SPLITS", "Task", "compute_reward", "env_id", "grid_to_rgb", "grid_to_text", "make_task",
    "save_gif", "task_from_id",
]
