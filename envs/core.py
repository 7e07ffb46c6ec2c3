"""The batched box-moving core: the state of B envs as arrays, stepped with array operations.

Every front (the single gymnasium env, the SB3 ``VecEnv``, gymnasium's vector API) runs on this one
core, so there is exactly one implementation of the dynamics, the reward and the auto-reset.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from envs.codes import CODE_OF, N_ACTIONS, Action, decode, remove_targets
from envs.generators import Generator, Layout
from envs.validation import check_positive_int

# Observation code of the agent's cell, indexed [box on the cell, carrying].
_AGENT_CELL_CODE = np.array([[3, 4], [5, 11]], dtype=np.uint8)
# Goal code of the agent's start cell, indexed [target on the cell] (never carrying).
_GOAL_AGENT_CODE = np.array([3, 5], dtype=np.uint8)


def move_table(grid_size: int) -> np.ndarray:
    """Destination cell of every (cell, action), (C, 6); moves off the grid and pick/put stay."""
    n = grid_size
    rows, cols = np.divmod(np.arange(n * n), n)
    here = np.arange(n * n)
    table = np.repeat(here[:, None], N_ACTIONS, axis=1)
    table[:, Action.UP] = np.where(rows > 0, here - n, here)
    table[:, Action.DOWN] = np.where(rows < n - 1, here + n, here)
    table[:, Action.LEFT] = np.where(cols > 0, here - 1, here)
    table[:, Action.RIGHT] = np.where(cols < n - 1, here + 1, here)
    return table


class StepResult(NamedTuple):
    """Per-env outcome of one batched step (arrays of shape (B,))."""

    reward: np.ndarray  # float32
    success: np.ndarray  # bool: box layout equals the target layout after the step
    terminated: np.ndarray  # bool: success with terminate_on_success
    truncated: np.ndarray  # bool: time limit or the Quarters region filter


class AutoResetStep(NamedTuple):
    """A batched step followed by the reset of the envs whose episode ended."""

    observation: np.ndarray  # (B, C) uint8, already the reset observation for ended envs
    result: StepResult
    done: np.ndarray  # (B,) bool
    terminal_observation: np.ndarray  # (n_done, C) uint8, last observations of ended envs
    terminal_goal: np.ndarray  # (n_done, C) uint8, their goals
    terminal_length: np.ndarray  # (n_done,) int64, their episode lengths


def check_actions(actions: np.ndarray, n_envs: int) -> np.ndarray:
    """Validate a batch of actions: integer dtype, shape (n_envs,), values in 0..5 (never wrapped)."""
    actions = np.asarray(actions)
    if actions.shape == (n_envs, 1):
        actions = actions[:, 0]
    if actions.shape != (n_envs,):
        raise ValueError(f"actions must have shape ({n_envs},), got {actions.shape}")
    if not np.issubdtype(actions.dtype, np.integer):
        raise ValueError(f"actions must be integers in 0..{N_ACTIONS - 1}, got dtype {actions.dtype}")
    if actions.min() < 0 or actions.max() >= N_ACTIONS:
        raise ValueError(f"actions must be in 0..{N_ACTIONS - 1}, got {np.unique(actions).tolist()}")
    return actions


class BoxMovingCore:
    """State of ``n_envs`` box-moving episodes and their batched step.

    The state is factored (box mask, target mask, agent cell, carrying flag) so that a step is a few
    gathers and scatters. Success is tracked incrementally as the number of cells whose box content
    differs from the target layout, so the reward costs O(1) per env instead of a grid comparison.
    """

    def __init__(
        self,
        n_envs: int,
        generator: Generator,
        episode_length: int = 100,
        terminate_on_success: bool = False,
        seed: int | None = None,
    ) -> None:
        check_positive_int(n_envs=n_envs, episode_length=episode_length)
        self.n_envs = int(n_envs)
        self.generator = generator
        self.grid_size = generator.grid_size
        self.n_cells = self.grid_size**2
        self.episode_length = int(episode_length)
        self.terminate_on_success = bool(terminate_on_success)
        self.rng = np.random.default_rng(seed)
        self._rows = np.arange(self.n_envs)
        self._moves = move_table(self.grid_size)
        b, c = self.n_envs, self.n_cells
        self.box = np.zeros((b, c), dtype=bool)
        self.target = np.zeros((b, c), dtype=bool)
        self.agent = np.zeros(b, dtype=np.int64)
        self.carrying = np.zeros(b, dtype=bool)
        self.start_agent = np.zeros(b, dtype=np.int64)
        self.allowed = np.ones((b, c), dtype=bool)
        self.mismatch = np.zeros(b, dtype=np.int64)
        self.elapsed = np.zeros(b, dtype=np.int64)
        self.goal = np.zeros((b, c), dtype=np.uint8)
        self._has_region = False

    def seed(self, seed: int | None) -> None:
        """Restart the layout stream: the same seed gives the same episodes."""
        self.rng = np.random.default_rng(seed)

    # ----------------------------------------------------------------------------- episode starts
    def reset(self, rows: np.ndarray | None = None) -> None:
        """Start fresh episodes from the generator in ``rows`` (all envs when None)."""
        rows = self._rows if rows is None else rows
        self.load(rows, self.generator.sample(self.rng, len(rows)))

    def load(self, rows: np.ndarray, layout: Layout, carrying: np.ndarray | None = None) -> None:
        """Start the given layouts in ``rows``; the goal follows from the targets."""
        self.box[rows] = layout.box
        self.target[rows] = layout.target
        self.agent[rows] = layout.agent
        self.start_agent[rows] = layout.agent
        self.carrying[rows] = False if carrying is None else carrying
        if layout.allowed is None:
            self.allowed[rows] = True
        else:
            self.allowed[rows] = layout.allowed
            self._has_region = True
        self.mismatch[rows] = (layout.box != layout.target).sum(axis=1) + self.carrying[rows]
        self.elapsed[rows] = 0
        goal = layout.target.astype(np.uint8)
        goal[np.arange(len(rows)), layout.agent] = _GOAL_AGENT_CODE[goal[np.arange(len(rows)), layout.agent]]
        self.goal[rows] = goal

    def load_grids(self, rows: np.ndarray, grids: np.ndarray, allowed: np.ndarray | None = None) -> None:
        """Start episodes from code grids (targets included), e.g. for reproducible case studies."""
        grids = np.asarray(grids)
        expected = (len(rows), self.grid_size, self.grid_size)
        if grids.shape != expected:
            raise ValueError(f"grid must have shape {expected[1:]} per env, got {grids.shape}")
        factored = decode(grids)
        n_box = factored.box.sum(axis=1) + factored.carrying
        n_target = factored.target.sum(axis=1)
        if np.any(n_box != n_target) or np.any(n_target == 0):
            raise ValueError(
                f"grid must hold as many boxes (on the grid or carried) as targets, at least one; "
                f"got boxes {n_box.tolist()} and targets {n_target.tolist()}"
            )
        if allowed is not None:
            allowed = np.asarray(allowed)
            if allowed.shape != expected or allowed.dtype != bool:
                raise ValueError(f"allowed_region must be a bool array of shape {expected[1:]} per env, "
                                 f"got {allowed.dtype} {allowed.shape}")
            allowed = allowed.reshape(len(rows), -1)
            if not np.all(allowed[np.arange(len(rows)), factored.agent]):
                raise ValueError("allowed_region must contain the agent's start cell")
        self.load(rows, Layout(factored.box, factored.target, factored.agent, allowed), factored.carrying)

    # ------------------------------------------------------------------------------------- views
    def observation(self) -> np.ndarray:
        """Observations (B, C) uint8: the grid with targets removed."""
        obs = self.box.view(np.uint8).copy()
        obs[self._rows, self.agent] = _AGENT_CELL_CODE[obs[self._rows, self.agent],
                                                       self.carrying.view(np.uint8)]
        return obs

    def grids(self) -> np.ndarray:
        """Full code grids (B, N, N) int8, targets included (for rendering and recording)."""
        agent = np.zeros(self.box.shape, dtype=np.intp)
        agent[self._rows, self.agent] = 1
        carry = np.zeros(self.box.shape, dtype=np.intp)
        carry[self._rows, self.agent] = self.carrying
        codes = CODE_OF[self.box.view(np.uint8), self.target.view(np.uint8), agent, carry]
        return codes.reshape(self.n_envs, self.grid_size, self.grid_size)

    # -------------------------------------------------------------------------------------- step
    def step(self, actions: np.ndarray) -> StepResult:
        """Apply one action per env (validated) and return rewards and episode ends."""
        actions = check_actions(actions, self.n_envs)
        rows, pos = self._rows, self.agent
        box_here = self.box[rows, pos]
        pick = (actions == Action.PICK_UP) & box_here & ~self.carrying
        put = (actions == Action.PUT_DOWN) & self.carrying & ~box_here
        toggle = pick | put
        if toggle.any():
            self.box[rows, pos] = box_here ^ toggle
            # A toggled cell flips its box/target agreement; carrying counts as one mismatch.
            flips = np.where(self.box[rows, pos] == self.target[rows, pos], -1, 1) * toggle
            self.mismatch += flips + np.where(pick, 1, 0) - np.where(put, 1, 0)
            self.carrying ^= toggle
        self.agent = self._moves[pos, actions]
        self.elapsed += 1
        success = self.mismatch == 0
        terminated = success & self.terminate_on_success
        truncated = self.elapsed >= self.episode_length
        if self._has_region:
            truncated |= ~self.allowed[rows, self.agent]
        truncated &= ~terminated
        return StepResult(success.astype(np.float32), success, terminated, truncated)

    def step_autoreset(self, actions: np.ndarray) -> AutoResetStep:
        """Step, then restart the envs whose episode ended (SB3 / same-step auto-reset)."""
        result = self.step(actions)
        done = result.terminated | result.truncated
        obs = self.observation()
        ended = np.flatnonzero(done)
        terminal_obs = obs[ended]
        terminal_goal = self.goal[ended]
        terminal_length = self.elapsed[ended]
        if ended.size:
            self.reset(ended)
            obs[ended] = self.observation()[ended]
        return AutoResetStep(obs, result, done, terminal_obs, terminal_goal, terminal_length)


def observation_of_grid(grid: np.ndarray) -> np.ndarray:
    """Flat observation (uint8) of one code grid: targets removed."""
    return remove_targets(np.asarray(grid)).reshape(-1).astype(np.uint8)
