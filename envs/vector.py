"""gymnasium's native vector API over the batched core (``gymnasium.make_vec`` without a per-env loop)."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from envs.config import EnvConfig, compute_reward
from envs.render import grid_to_rgb


class BoxMovingVectorEnv(VectorEnv):
    """``num_envs`` box-moving envs with same-step auto-reset.

    An ended env is reset within the step that ended it; its last observation is in
    ``infos["final_obs"]`` (masked by ``infos["_final_obs"]``), as gymnasium's ``SAME_STEP`` mode
    specifies. ``infos["is_success"]`` holds the success of every env.
    """

    metadata = {"render_modes": ["rgb_array"], "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int = 1, render_mode: str | None = None, **kwargs: Any) -> None:
        self.config = EnvConfig.from_kwargs(**kwargs)
        self.num_envs = int(num_envs)
        self.core = self.config.make_core(self.num_envs)
        self.render_mode = render_mode
        self.single_observation_space = self.config.observation_space()
        self.single_action_space = self.config.action_space()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.core.seed(seed)
        options = options or {}
        if "grid" in options:
            self.core.load_grids(self.core._rows, np.asarray(options["grid"]), options.get("allowed_region"))
        else:
            self.core.reset()
        obs = self.core.observation()
        return self._observations(obs), {"is_success": self.core.mismatch == 0}

    def step(self, actions):
        out = self.core.step_autoreset(np.asarray(actions))
        infos: dict[str, Any] = {"is_success": out.result.success}
        if out.done.any():
            final = np.empty(self.num_envs, dtype=object)
            final[out.done] = [
                {"observation": o, "achieved_goal": o.copy(), "desired_goal": g}
                for o, g in zip(out.terminal_observation, out.terminal_goal)
            ]
            infos["final_obs"] = final
            infos["_final_obs"] = out.done
        return (self._observations(out.observation), out.result.reward, out.result.terminated,
                out.result.truncated, infos)

    def compute_reward(self, achieved_goal, desired_goal, info) -> np.ndarray:
        return compute_reward(achieved_goal, desired_goal, info, n_cells=self.config.grid_size ** 2)

    def render(self):
        if self.render_mode == "rgb_array":
            return [grid_to_rgb(g) for g in self.core.grids()]
        return None

    def _observations(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        return {"observation": obs, "achieved_goal": obs.copy(), "desired_goal": self.core.goal.copy()}
