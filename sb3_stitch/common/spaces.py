"""The spaces and observations every goal-conditioned algorithm and its buffer take: one check each.

A GoalEnv dict of equally shaped uint8 grids (observation, achieved goal, desired goal) and discrete
actions; anything else is refused early with the expected keys, shapes and types in the message.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from envs.codes import N_CODES

GOAL_KEYS = ("observation", "achieved_goal", "desired_goal")


def check_goal_spaces(observation_space: spaces.Space, action_space: spaces.Space) -> None:
    """Raise a clear error unless the spaces are a GoalEnv dict of uint8 grids and discrete actions."""
    if not isinstance(observation_space, spaces.Dict) or set(observation_space.spaces) != set(GOAL_KEYS):
        missing = [key for key in GOAL_KEYS if not isinstance(observation_space, spaces.Dict)
                   or key not in observation_space.spaces]
        raise ValueError(f"observation space must be a GoalEnv spaces.Dict with keys {list(GOAL_KEYS)} "
                         f"(observation_space lacks {missing}), got {observation_space}")
    shapes = {key: observation_space[key].shape for key in GOAL_KEYS}
    if len(set(shapes.values())) != 1 or any(
        not isinstance(observation_space[key], spaces.Box) or observation_space[key].dtype != np.uint8
        for key in GOAL_KEYS
    ):
        raise ValueError(f"observation, achieved_goal and desired_goal must be uint8 Box spaces of one "
                         f"shape, got {observation_space}")
    if not isinstance(action_space, spaces.Discrete):
        raise ValueError(f"action space must be spaces.Discrete (action_space), got {action_space}")


def check_goal_observation(observation: Any, observation_space: spaces.Dict) -> None:
    """Raise a ValueError naming the expected keys and shapes unless ``observation`` fits the space.

    SB3 would otherwise fail deep inside its preprocessing with a KeyError or a reshape error.
    """
    shape = observation_space["observation"].shape
    expected = f"a dict with keys {list(GOAL_KEYS)}, each of shape {shape} or (n_envs, *{shape})"
    if not isinstance(observation, dict):
        raise ValueError(f"observation must be {expected}; got {type(observation).__name__}")
    missing = [key for key in GOAL_KEYS if key not in observation]
    if missing:
        raise ValueError(f"observation lacks the keys {missing}: it must be {expected}")
    shapes = {key: np.shape(observation[key]) for key in GOAL_KEYS}
    if any(s[-len(shape):] != shape or len(s) not in (len(shape), len(shape) + 1) for s in shapes.values()) \
            or len({s[:-len(shape)] for s in shapes.values()}) != 1:
        raise ValueError(f"observation must be {expected}; got shapes {shapes}")
    for key in GOAL_KEYS:
        check_cell_codes(f"observation[{key!r}]", observation[key])


def check_cell_codes(name: str, cells: Any) -> None:
    """Raise a ValueError naming ``name`` unless every value of the array ``cells`` is a code 0..11.

    Called on the host where observations enter a model (``predict``, the replay buffer's ``add``), so
    that the critics' forwards need not check: a check there would synchronise with the device at every
    call, and a code out of range would make a gathered first layer read another cell's weights.
    """
    cells = np.asarray(cells)
    if cells.size and (cells.dtype.kind not in "iu" or cells.min() < 0 or cells.max() >= N_CODES):
        values = f" with values {cells.min()}..{cells.max()}" if cells.dtype.kind in "iuf" else ""
        raise ValueError(f"{name} must hold integer cell codes in 0..{N_CODES - 1}, got dtype "
                         f"{cells.dtype}{values}")
