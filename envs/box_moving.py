"""The single-env gymnasium front: a GoalEnv over a one-row batched core, stepped by a scalar fast path.

Stepping the batched core for one env costs 25-45 us (a dozen numpy calls, each paying array overhead
for a single element), which DummyVecEnv, gymnasium's vector wrappers and other RL libraries would pay
per transition. :meth:`BoxMovingEnv.step` therefore applies the same transition to the
core's arrays with Python scalars instead. Resets, loading grids, goals and rendering stay the core's;
the fast path is pinned to the core's step by ``tests/test_env_fronts.py`` (random configurations and
action sequences, state compared after every step) and by the golden-file replays.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from envs.codes import CODE_OF, N_ACTIONS, Action
from envs.config import EnvConfig, compute_reward, goal_key
from envs.core import check_actions, move_table
from envs.render import LEGEND, grid_to_rgb, grid_to_text
from envs.validation import check_seed

# Observation code of the agent's cell, indexed [box on the cell][carrying] (targets are hidden).
AGENT_CODES = CODE_OF[:, 0, 1, :].astype(np.uint8).tolist()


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
        # Row views of the core's per-cell state (the core updates them in place), and the move table as
        # nested lists: scalar reads of those are several times cheaper than numpy indexing.
        self._box, self._target, self._allowed = self.core.box[0], self.core.target[0], self.core.allowed[0]
        self._moves = move_table(self.config.grid_size).tolist()
        self._obs = np.zeros(self.observation_space["observation"].shape, dtype=np.uint8)
        self._started = False

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        check_seed(seed)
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
        self._obs[:] = self.core.observation()[0]
        return self._observation(), {"is_success": bool(self.core.mismatch[0] == 0)}

    def step(self, action):
        """One transition of the core's dynamics, computed on scalars (see the module docstring).

        Same order as :meth:`envs.core.BoxMovingCore.step`: pick up / put down at the agent's cell
        (updating the mismatch count), then the move, then the episode-end checks. Where no region was
        loaded the allowed mask is all True, so testing it is what the core's ``_has_region`` shortcut
        skips.
        """
        if not self._started:
            raise RuntimeError("call reset() before step()")
        action = self._action_index(action)
        core, box, obs = self.core, self._box, self._obs
        pos = core.agent.item(0)
        carrying = core.carrying.item(0)
        box_here = box.item(pos)
        if (action == Action.PICK_UP and box_here and not carrying) or (
                action == Action.PUT_DOWN and carrying and not box_here):
            box_here = not box_here
            box[pos] = box_here
            # The toggled cell flips its box/target agreement; a carried box counts as one mismatch.
            core.mismatch[0] += (-1 if box_here == self._target.item(pos) else 1) + (-1 if carrying else 1)
            carrying = not carrying
            core.carrying[0] = carrying
        new = self._moves[pos][action]
        core.agent[0] = new
        core.elapsed[0] += 1
        success = core.mismatch.item(0) == 0
        terminated = success and core.terminate_on_success
        truncated = (core.elapsed.item(0) >= core.episode_length
                     or not self._allowed.item(new)) and not terminated
        obs[pos] = box_here
        obs[new] = AGENT_CODES[box.item(new)][carrying]
        return (self._observation(), 1.0 if success else 0.0, terminated, truncated, {"is_success": success})

    def _action_index(self, action) -> int:
        """The action as an int in 0..5; anything else goes through the core's checks for their errors."""
        if isinstance(action, (int, np.integer)) and not isinstance(action, bool) and 0 <= action < N_ACTIONS:
            return int(action)
        action = np.asarray(action)
        if action.shape not in ((), (1,)):
            raise ValueError(f"action must be a scalar in 0..{self.action_space.n - 1}, "
                             f"got shape {action.shape}")
        return int(check_actions(action.reshape(1), 1)[0])

    def compute_reward(self, achieved_goal, desired_goal, info) -> np.ndarray:
        return compute_reward(achieved_goal, desired_goal, info, n_cells=self.config.grid_size ** 2)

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
        """Fresh copies of the observation :meth:`step` keeps up to date, and of the goal."""
        return {"observation": self._obs.copy(), "achieved_goal": self._obs.copy(),
                "desired_goal": self.core.goal[0].copy()}
