"""The single-env gymnasium front: a GoalEnv over a one-row batched core."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from envs.config import EnvConfig, compute_reward, goal_key
from envs.render import LEGEND, grid_to_rgb, grid_to_text


class BoxMovingEnv(gym.Env):
    """Move every box onto a target on an open N x N grid (pick up / put down, no walls).

    Observations follow gymnasium's GoalEnv convention: ``observation`` and ``achieved_goal`` are the
    grid with targets removed, ``desired_goal`` is the solved grid (a box on every target, the agent on
    its start cell, not carrying). Reward is 1.0 after every step whose box layout equals the goal's;
    ``info["is_success"]`` mirrors it. See :class:`envs.config.EnvConfig` for the kwargs.

    ``reset(options={"grid": codes (N, N), "allowed_region": bool (N, N) or None})`` starts that exact
    episode; the goal follows from the grid's targets.
    """

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, "
                             f"got {render_mode!r}")
        self.config = EnvConfig.from_kwargs(**kwargs)
        self.render_mode = render_mode
        self.observation_space = self.config.observation_space()
        self.action_space = self.config.action_space()
        self.core = self.config.make_core(1)
        self._started = False

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.core.seed(seed)
        options = options or {}
        unknown = set(options) - {"grid", "allowed_region"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}; valid: ['allowed_region', 'grid']")
        if "grid" in options:
            region = options.get("allowed_region")
            self.core.load_grids(np.zeros(1, dtype=np.int64), np.asarray(options["grid"])[None],
                                 None if region is None else np.asarray(region)[None])
        elif "allowed_region" in options:
            raise ValueError("reset option allowed_region needs a grid option too")
        else:
            self.core.reset()
        self._started = True
        return self._observation(), {"is_success": bool(self.core.mismatch[0] == 0)}

    def step(self, action):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        action = np.asarray(action)
        if action.shape not in ((), (1,)):
            raise ValueError(f"action must be a scalar in 0..{self.action_space.n - 1}, got shape {action.shape}")
        result = self.core.step(action.reshape(1))
        success = bool(result.success[0])
        info = {"is_success": success}
        return (self._observation(), float(result.reward[0]), bool(result.terminated[0]),
                bool(result.truncated[0]), info)

    def compute_reward(self, achieved_goal, desired_goal, info) -> np.ndarray:
        return compute_reward(achieved_goal, desired_goal, info)

    def goal_key(self, goals: np.ndarray) -> np.ndarray:
        """Integer key whose equality is ``compute_reward`` (the replay buffer's fast path)."""
        return goal_key(goals)

    def grid(self) -> np.ndarray:
        """The current code grid (N, N) int8, targets included."""
        return self.core.grids()[0]

    def render(self):
        if self.render_mode == "ansi":
            return grid_to_text(self.grid()) + "\n"
        if self.render_mode == "rgb_array":
            return grid_to_rgb(self.grid())
        return None

    @staticmethod
    def legend() -> str:
        return LEGEND

    def _observation(self) -> dict[str, np.ndarray]:
        obs = self.core.observation()[0]
        return {"observation": obs, "achieved_goal": obs.copy(), "desired_goal": self.core.goal[0].copy()}
