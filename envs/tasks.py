"""Tasks: a stitching regime with its train and test env configurations side by side.

Later code (training, evaluation, analysis) takes a :class:`Task` and never re-derives the test split
by hand, so the train/test pairing of each regime is defined exactly once, here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym

from envs.config import EnvConfig
from envs.validation import TaskError

REGIMES = ("no_stitching", "quarters", "few_to_many")
SPLITS = ("train", "test")
# The task-id part of a Quarters task trained with the filter (``quarters-g6-b4-filtered``): the
# ablation, and every Quarters run of this repository before the filter became an option.
FILTERED_SUFFIX = "filtered"


@dataclass(frozen=True)
class Task:
    """A regime's train and test env configurations.

    Attributes
    ----------
    regime : str
        One of ``REGIMES``.
    params : dict
        The arguments of :func:`make_task` that define it (for ids, configs and logs).
    train, test : EnvConfig
    """

    regime: str
    params: tuple[tuple[str, Any], ...]
    train: EnvConfig
    test: EnvConfig

    @property
    def task_id(self) -> str:
        """A short readable id, e.g. ``few_to_many-g5-b3-m1``, ``quarters-g4-b1`` or, with the training
        filter, ``quarters-g4-b1-filtered``."""
        p = dict(self.params)
        parts = [self.regime, f"g{p['grid_size']}", f"b{p['n_boxes']}"]
        if self.regime == "few_to_many":
            parts.append(f"m{p['n_on_target']}")
        if self.regime == "quarters" and p.get("quarter_size") not in (None, p["grid_size"] // 2):
            parts.append(f"q{p['quarter_size']}")
        if p.get("episode_length", 100) != 100:
            parts.append(f"T{p['episode_length']}")
        if p.get("quarter_filter"):
            parts.append(FILTERED_SUFFIX)
        return "-".join(parts)

    def with_episode_length(self, episode_length: int) -> Task:
        """This task with another time limit and the same start states (the policy sees no clock)."""
        return make_task(self.regime, **{**dict(self.params), "episode_length": episode_length})

    def config(self, split: str) -> EnvConfig:
        if split not in SPLITS:
            raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
        return self.train if split == "train" else self.test

    def env_kwargs(self, split: str) -> dict[str, Any]:
        """Kwargs for ``gymnasium.make("BoxMoving-v0", **kwargs)`` / ``BoxMovingVecEnv``."""
        return self.config(split).kwargs()

    def make_env(self, split: str = "train", **kwargs: Any) -> gym.Env:
        from envs.box_moving import BoxMovingEnv

        return BoxMovingEnv(**kwargs, **self.env_kwargs(split))

    def make_vec_env(self, split: str = "train", n_envs: int = 1, seed: int | None = None, **kwargs: Any):
        from envs.vec_env import BoxMovingVecEnv

        return BoxMovingVecEnv(n_envs, seed=seed, **kwargs, **self.env_kwargs(split))


def make_task(regime: str, grid_size: int = 4, n_boxes: int = 1, n_on_target: int | None = None,
              quarter_size: int | None = None, episode_length: int = 100,
              quarter_filter: bool = False) -> Task:
    """Build the train/test pair of a stitching regime.

    - ``no_stitching``: every box moves, train == test.
    - ``quarters``: train moves boxes between adjacent quarters, test between diagonal quarters. Needs
      an even grid and ``n_boxes <= quarter_size ** 2``. ``quarter_filter=True`` truncates a training
      episode when the agent leaves the two quarters' bounding rectangle (the test split never is).
      It is off by default because the paper's authors ran their exact-stitching agents without it
      (their launch scripts pass no filtering flag), so the agents roam the whole board in training;
      with it the task id ends in ``-filtered``.
    - ``few_to_many``: train with ``n_on_target`` of the ``n_boxes`` boxes already on their targets,
      test with none (``1 <= n_on_target < n_boxes``).
    """
    if regime not in REGIMES:
        raise TaskError(f"regime must be one of {REGIMES}, got {regime!r}")
    common = {"grid_size": grid_size, "episode_length": episode_length}
    if regime != "few_to_many" and n_on_target is not None:
        raise TaskError(f"n_on_target applies to regime='few_to_many' only, got regime={regime!r}")
    if regime != "quarters" and quarter_size is not None:
        raise TaskError(f"quarter_size applies to regime='quarters' only, got regime={regime!r}")
    if not isinstance(quarter_filter, bool):
        raise TaskError(f"quarter_filter must be True or False, got {quarter_filter!r}")
    if regime != "quarters" and quarter_filter:
        raise TaskError(f"quarter_filter applies to regime='quarters' only, got regime={regime!r}")
    params: dict[str, Any] = {"grid_size": grid_size, "n_boxes": n_boxes, "episode_length": episode_length}
    if regime == "no_stitching":
        train = test = EnvConfig(n_boxes=n_boxes, **common)
    elif regime == "quarters":
        params.update(quarter_size=quarter_size, quarter_filter=quarter_filter)
        quarters = {"generator": "quarters", "n_boxes": n_boxes, "quarter_size": quarter_size, **common}
        train = EnvConfig(quarter_pairs="adjacent", quarter_filter=quarter_filter, **quarters)
        test = EnvConfig(quarter_pairs="diagonal", quarter_filter=False, **quarters)
    else:
        n_on_target = 1 if n_on_target is None else n_on_target
        if not isinstance(n_on_target, int) or not 1 <= n_on_target < n_boxes:
            raise TaskError(f"n_on_target must be in [1, n_boxes - 1] = [1, {n_boxes - 1}], "
                             f"got {n_on_target}")
        params["n_on_target"] = n_on_target
        train = EnvConfig(n_boxes=n_boxes, n_moving_max=n_boxes - n_on_target, **common)
        test = EnvConfig(n_boxes=n_boxes, **common)
    return Task(regime, tuple(params.items()), train, test)


# The paper's set-ups, named by task id (also registered as gymnasium ids, see envs/__init__.py), and
# beside each Quarters one its filtered ablation (``-filtered``).
PAPER_TASKS: dict[str, Task] = {
    task.task_id: task
    for task in [
        *[make_task("quarters", grid, n, quarter_filter=filtered)
          for grid, n in ((4, 1), (6, 1), (6, 2), (6, 3), (6, 4)) for filtered in (False, True)],
        make_task("few_to_many", 4, 3, 1),
        make_task("few_to_many", 5, 3, 1),
        make_task("few_to_many", 6, 3, 1),
        make_task("no_stitching", 4, 2),
        make_task("no_stitching", 3, 1),
        # The box-count sweep (figure all_three_setups_generalized): 4 boxes with 1, 2 or 3 of them on
        # their targets in training (none at test), and 0 on target, which is no stitching.
        *[make_task("few_to_many", grid_size, 4, n_on_target)
          for grid_size in (4, 5) for n_on_target in (1, 2, 3)],
        *[make_task("no_stitching", grid_size, 4) for grid_size in (4, 5)],
    ]
}


# The parts of a task id after the regime: letter, make_task argument, and what it means.
ID_PARTS = {"g": ("grid_size", "grid"), "b": ("n_boxes", "boxes"), "m": ("n_on_target", "on target"),
            "q": ("quarter_size", "quarter"), "T": ("episode_length", "episode length")}


def _required_parts(regime: str) -> tuple[str, ...]:
    return ("g", "b", "m") if regime == "few_to_many" else ("g", "b")


def task_from_id(task_id: str) -> Task:
    """Parse a task id (``regime-gN-bK[-mM][-qQ][-TL][-filtered]``) back into a :class:`Task`.

    Only the id a task prints as its :attr:`Task.task_id` is accepted: an id that leaves a part out
    (``quarters``, ``quarters-g4``) would otherwise take a default and quietly name another task.

    Raises
    ------
    TaskError
        Naming the unparsable, missing or repeated part, or the id the described task has.
    """
    if not isinstance(task_id, str):
        raise TaskError(f"task id must be a string such as 'quarters-g4-b1', got {task_id!r}")
    regime, *parts = task_id.split("-")
    if regime not in REGIMES:
        raise TaskError(f"task id {task_id!r}: regime must be one of {REGIMES}, got {regime!r}")
    kwargs: dict[str, Any] = {}
    if parts and parts[-1] == FILTERED_SUFFIX:  # a filtered Quarters task: the id's last part
        parts, kwargs["quarter_filter"] = parts[:-1], True
    for part in parts:
        if not part or part[0] not in ID_PARTS or not part[1:].isdigit():
            raise TaskError(f"cannot parse task id {task_id!r}: part {part!r} is not one of "
                            f"{' '.join(f'{key}<{what}>' for key, (_, what) in ID_PARTS.items())}, "
                            f"then {FILTERED_SUFFIX!r} for a filtered Quarters task")
        name = ID_PARTS[part[0]][0]
        if name in kwargs:
            raise TaskError(f"task id {task_id!r} gives {part[0]}<{ID_PARTS[part[0]][1]}> twice")
        kwargs[name] = int(part[1:])
    missing = [f"{key}<{ID_PARTS[key][1]}>" for key in _required_parts(regime)
               if ID_PARTS[key][0] not in kwargs]
    if missing:
        example = "few_to_many-g5-b3-m1" if regime == "few_to_many" else f"{regime}-g4-b1"
        raise TaskError(f"task id {task_id!r} lacks {', '.join(missing)}: an id names every part, "
                        f"e.g. {example} (sb3-stitch tasks lists the paper's)")
    task = make_task(regime, **kwargs)
    if task.task_id != task_id:
        raise TaskError(f"task id {task_id!r} is not written as its task's id {task.task_id!r} "
                        f"(parts in the order g b m q T {FILTERED_SUFFIX}, defaults left out)")
    return task
