"""Native SB3 ``VecEnv`` over the batched core: no Python loop per env on the step path."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
import time
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvObs, VecEnvStepReturn

from envs.config import EnvConfig, compute_reward, goal_key
from envs.render import grid_to_rgb, grid_to_text
from envs.validation import check_positive_int, check_seed


class StepInfos(Sequence):
    """The per-env info dicts of one step, built only when someone reads them.

    SB3's ``VecEnv`` contract is a list of dicts. Building 1024 of them per step in Python costs more
    than the step, while most consumers read only the few envs whose episode ended; this sequence
    creates (and caches) ``{"is_success", "TimeLimit.truncated"}`` on access, plus for ended episodes
    ``"terminal_observation"`` and Monitor-style ``"episode": {"r", "l", "t"}`` statistics (so no
    per-env ``VecMonitor`` loop is needed).
    """

    __slots__ = ("_success", "_timeout", "_done_slot", "_terminal_obs", "_terminal_goal", "_episodes",
                 "_cache")

    def __init__(self, success: np.ndarray, timeout: np.ndarray, done: np.ndarray,
                 terminal_obs: np.ndarray, terminal_goal: np.ndarray, episodes: np.ndarray) -> None:
        self._success = success
        self._timeout = timeout
        # Position of each ended env in the terminal arrays (-1 when still running).
        self._done_slot = np.full(len(done), -1, dtype=np.int64)
        self._done_slot[done] = np.arange(int(done.sum()))
        self._terminal_obs = terminal_obs
        self._terminal_goal = terminal_goal
        self._episodes = episodes
        self._cache: dict[int, dict[str, Any]] = {}

    def __len__(self) -> int:
        return len(self._success)

    def __getitem__(self, index):
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(len(self)))]
        index = int(index)
        if index < 0:
            index += len(self)
        if not 0 <= index < len(self):
            raise IndexError(f"info index {index} out of range for {len(self)} envs")
        info = self._cache.get(index)
        if info is None:
            info = {"is_success": bool(self._success[index]),
                    "TimeLimit.truncated": bool(self._timeout[index])}
            slot = self._done_slot[index]
            if slot >= 0:
                obs = self._terminal_obs[slot]
                info["terminal_observation"] = {"observation": obs, "achieved_goal": obs.copy(),
                                                "desired_goal": self._terminal_goal[slot]}
                ret, length, elapsed = self._episodes[slot]
                info["episode"] = {"r": float(ret), "l": int(length), "t": round(float(elapsed), 6)}
            self._cache[index] = info
        return info

    def __iter__(self) -> Iterator[dict[str, Any]]:
        return (self[i] for i in range(len(self)))


class BoxMovingVecEnv(VecEnv):
    """``n_envs`` box-moving envs stepped as arrays, with SB3's auto-reset and infos.

    Parameters
    ----------
    n_envs : int or sequence of env constructors
        Number of envs. rl-zoo passes a list of ``BoxMovingEnv`` constructors instead: their count is
        used and the env kwargs are read from the first one (they must all be box-moving envs).
    seed : int, optional
        Seed of the layout stream (also settable with ``seed()`` before ``reset()``).
    **env_kwargs :
        The kwargs of :class:`envs.config.EnvConfig`.
    """

    metadata = {"render_modes": ["ansi", "rgb_array"]}

    def __init__(self, n_envs: int | Sequence[Callable[[], gym.Env]], seed: int | None = None,
                 render_mode: str | None = None, **env_kwargs: Any) -> None:
        if isinstance(n_envs, Sequence):
            n_envs, env_kwargs = self._from_constructors(n_envs, env_kwargs)
        check_positive_int(n_envs=n_envs)
        self.config = EnvConfig.from_kwargs(**env_kwargs)
        self.core = self.config.make_core(int(n_envs), seed)
        self.render_mode = render_mode
        super().__init__(int(n_envs), self.config.observation_space(), self.config.action_space())
        self._actions: np.ndarray | None = None
        self._pending_seed: int | None = None
        self._returns = np.zeros(self.num_envs, dtype=np.float64)
        self._t_start = time.time()

    @staticmethod
    def _from_constructors(env_fns: Sequence[Callable[[], gym.Env]],
                           env_kwargs: dict[str, Any]) -> tuple[int, dict[str, Any]]:
        if len(env_fns) == 0 or not all(callable(fn) for fn in env_fns):
            raise ValueError("n_envs must be a positive int or a non-empty list of env constructors")
        if env_kwargs:
            raise ValueError("give env kwargs either directly or through the env constructors, not both")
        first = env_fns[0]()
        config = getattr(first.unwrapped, "config", None)
        first.close()
        if not isinstance(config, EnvConfig):
            raise ValueError(f"BoxMovingVecEnv needs box-moving env constructors, "
                             f"got {type(first.unwrapped).__name__}")
        return len(env_fns), config.kwargs()

    # -------------------------------------------------------------------------- VecEnv contract
    def reset(self) -> VecEnvObs:
        if self._pending_seed is not None:
            self.core.seed(self._pending_seed)
            self._pending_seed = None
        options = self._options
        self._reset_options()  # options apply to this reset only, also when they are rejected below
        grids = self._batched_option(options, "grid")
        if grids is not None:
            self.reset_to(grids, self._batched_option(options, "allowed_region"))
        else:
            self.core.reset()
        self._returns[:] = 0.0
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return self._observations(self.core.observation())

    def reset_to(self, grids: np.ndarray, allowed_regions: np.ndarray | None = None) -> VecEnvObs:
        """Start the exact episodes ``grids`` (n_envs, N, N) with optional allowed regions."""
        self.core.load_grids(self.core._rows, grids, allowed_regions)
        self._returns[:] = 0.0
        return self._observations(self.core.observation())

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_async must be called before step_wait")
        out = self.core.step_autoreset(self._actions)
        self._actions = None
        result = out.result
        self._returns += result.reward
        episodes = np.empty((len(out.terminal_length), 3))
        if len(episodes):
            episodes[:, 0] = self._returns[out.done]
            episodes[:, 1] = out.terminal_length
            episodes[:, 2] = time.time() - self._t_start
            self._returns[out.done] = 0.0
        infos = StepInfos(result.success, result.truncated & ~result.terminated, out.done,
                          out.terminal_observation, out.terminal_goal, episodes)
        return self._observations(out.observation), result.reward, out.done, infos

    def seed(self, seed: int | None = None) -> Sequence[None | int]:
        """Seed the layout stream; takes effect at the next ``reset()`` (SB3 semantics)."""
        check_seed(seed)
        self._pending_seed = seed
        return [seed] * self.num_envs

    def close(self) -> None:
        return None

    def compute_reward(self, achieved_goal, desired_goal, info) -> np.ndarray:
        return compute_reward(achieved_goal, desired_goal, info, n_cells=self.config.grid_size ** 2)

    def goal_key(self, goals: np.ndarray) -> np.ndarray:
        return goal_key(goals)

    def get_images(self) -> Sequence[np.ndarray]:
        return [grid_to_rgb(g) for g in self.core.grids()]

    def render(self, mode: str | None = None):
        mode = mode or self.render_mode
        if mode == "ansi":
            return "\n\n".join(grid_to_text(g) for g in self.core.grids())
        return super().render(mode)

    # Attributes: the envs share one config, so every index sees the same values.
    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        value = getattr(self, attr_name) if hasattr(self, attr_name) else getattr(self.config, attr_name)
        return [value] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        raise AttributeError(f"BoxMovingVecEnv envs share one configuration; "
                             f"cannot set {attr_name!r} per env")

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        method = getattr(self, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._get_indices(indices))

    # ------------------------------------------------------------------------------- helpers
    def _observations(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        return {"observation": obs, "achieved_goal": obs.copy(), "desired_goal": self.core.goal.copy()}

    def _batched_option(self, options: list[dict[str, Any]], key: str) -> np.ndarray | None:
        values = [opt.get(key) for opt in options]
        if all(v is None for v in values):
            return None
        if any(v is None for v in values):
            raise ValueError(f"reset option {key!r} must be given for every env or none")
        first = np.asarray(values[0])
        if first.ndim == 3:  # set_options({key: batch}) copies the whole batch to every env
            return first
        return np.stack([np.asarray(v) for v in values])
