"""Env configuration shared by every front: validated once, turned into a core."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
from gymnasium import spaces

from envs.codes import HAS_BOX, N_ACTIONS, N_CODES, box_key
from envs.core import BoxMovingCore
from envs.generators import Generator, make_generator
from envs.validation import check_positive_int


@dataclass(frozen=True)
class EnvConfig:
    """All parameters of a box-moving env (the flat kwargs of ``gymnasium.make``).

    Parameters
    ----------
    grid_size : int
        N of the N x N grid.
    generator : {"default", "quarters"}
        Level generator; "default" covers no-stitching and Few-to-Many.
    n_boxes, n_boxes_min, n_boxes_max, n_moving_max :
        Box counts of the default generator (``n_boxes`` fixes min = max); Quarters takes ``n_boxes``.
    quarter_size, quarter_pairs, quarter_filter :
        Quarters only: corner block size (default N // 2), "adjacent" (train) or "diagonal" (test)
        pairs, and whether leaving the allowed region truncates the episode (training only).
    episode_length : int
        Truncation horizon.
    terminate_on_success : bool
        End the episode (terminated) on the first success instead of playing to the horizon.
    """

    grid_size: int = 4
    generator: str = "default"
    n_boxes: int | None = None
    n_boxes_min: int | None = None
    n_boxes_max: int | None = None
    n_moving_max: int | None = None
    quarter_size: int | None = None
    quarter_pairs: str | None = None
    quarter_filter: bool | None = None
    episode_length: int = 100
    terminate_on_success: bool = False
    level: Generator = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        level = make_generator(
            self.grid_size, self.generator, self.n_boxes, self.n_boxes_min, self.n_boxes_max,
            self.n_moving_max, self.quarter_size, self.quarter_pairs, self.quarter_filter,
        )
        object.__setattr__(self, "level", level)
        check_positive_int(episode_length=self.episode_length)

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> EnvConfig:
        """Build from kwargs, naming unknown ones and the valid choices."""
        valid = sorted(cls.__dataclass_fields__.keys() - {"level"})
        unknown = sorted(set(kwargs) - set(valid))
        if unknown:
            raise ValueError(f"unknown env kwargs {unknown}; valid: {valid}")
        return cls(**kwargs)

    def kwargs(self) -> dict[str, Any]:
        """The explicitly set kwargs (round-trips through ``from_kwargs``)."""
        values = {k: v for k, v in asdict(self).items() if k != "level"}
        defaults = EnvConfig()
        return {k: v for k, v in values.items()
                if v is not None and (v != getattr(defaults, k) or k == "grid_size")}

    def for_evaluation(self) -> EnvConfig:
        """The same configuration without the Quarters training filter (evaluation never truncates)."""
        if self.generator == "quarters" and self.level.filter_region:
            return replace(self, quarter_filter=False)
        return self

    def make_core(self, n_envs: int, seed: int | None = None) -> BoxMovingCore:
        return BoxMovingCore(n_envs, self.level, self.episode_length, self.terminate_on_success, seed)

    def observation_space(self) -> spaces.Dict:
        cell = spaces.Box(0, N_CODES - 1, (self.grid_size**2,), np.uint8)
        return spaces.Dict({"observation": cell, "achieved_goal": cell, "desired_goal": cell})

    @staticmethod
    def action_space() -> spaces.Discrete:
        return spaces.Discrete(N_ACTIONS)


def check_goals(achieved_goal: Any, desired_goal: Any, n_cells: int | None = None) -> tuple[np.ndarray, ...]:
    """The two goals as arrays of cell codes, refused (naming the argument) when they cannot be compared.

    Goals of the wrong length would otherwise compare as equal box layouts (1.0 everywhere), floats be
    cast silently and codes outside ``envs.Cell`` index past the code tables.

    Raises
    ------
    TypeError
        A goal that does not hold integer cell codes.
    ValueError
        Goals with different cell counts, not ``n_cells`` where it is given, or codes outside [0, N_CODES).
    """
    arrays = {"achieved_goal": np.asarray(achieved_goal), "desired_goal": np.asarray(desired_goal)}
    for name, goal in arrays.items():
        if goal.dtype == bool or not np.issubdtype(goal.dtype, np.integer):
            raise TypeError(f"{name} must hold integer cell codes (0..{N_CODES - 1}, envs.Cell), "
                            f"got dtype {goal.dtype}")
        if goal.ndim == 0 or (n_cells is not None and goal.shape[-1] != n_cells):
            expected = f"{n_cells} cells (grid_size ** 2)" if n_cells is not None else "a last axis of cells"
            raise ValueError(f"{name} must have {expected}, got shape {goal.shape}")
        if goal.size and (goal.min() < 0 or goal.max() >= N_CODES):
            raise ValueError(f"{name} must hold cell codes 0..{N_CODES - 1} (envs.Cell), got values "
                             f"{goal.min()}..{goal.max()}")
    achieved, desired = arrays.values()
    if achieved.shape[-1] != desired.shape[-1]:
        raise ValueError(f"achieved_goal and desired_goal must have the same number of cells, got shapes "
                         f"{achieved.shape} and {desired.shape}")
    try:  # leading (batch) axes broadcast, as HER's relabeling of one goal against many does
        np.broadcast_shapes(achieved.shape[:-1], desired.shape[:-1])
    except ValueError:
        raise ValueError(f"achieved_goal and desired_goal must have the same (or broadcastable) batch shape, "
                         f"got shapes {achieved.shape} and {desired.shape}") from None
    return achieved, desired


def compute_reward(achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None,
                   n_cells: int | None = None) -> np.ndarray:
    """1.0 where the box layouts of achieved and desired goals agree (the agent is ignored).

    Vectorised over leading dimensions, as gymnasium's GoalEnv and SB3's HER expect, so that any goal
    taken from a visited state can be relabeled. The goals are checked first (:func:`check_goals`);
    the envs pass their ``n_cells``.
    """
    del info
    achieved_goal, desired_goal = check_goals(achieved_goal, desired_goal, n_cells)
    if achieved_goal.shape[-1] <= 64:
        return (box_key(achieved_goal) == box_key(desired_goal)).astype(np.float32)
    return np.all(HAS_BOX[achieved_goal] == HAS_BOX[desired_goal], axis=-1).astype(np.float32)


def goal_key(goals: np.ndarray) -> np.ndarray:
    """Integer key with ``compute_reward(a, d) == (goal_key(a) == goal_key(d))`` (relabeling fast path)."""
    return box_key(goals)
