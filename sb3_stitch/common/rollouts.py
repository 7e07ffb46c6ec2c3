"""Recorded test rollouts: every state of every episode, played as one batch in the env core.

The support and optimality measures need the whole state sequence of each episode together with the
start layout *including targets* (the planner starts from it), which neither SB3's evaluation nor the
vec env keeps. One env row per episode, no auto-reset: ``n_episodes`` episodes cost
``episode_length`` batched policy calls.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as th
from tqdm import tqdm

from envs.config import EnvConfig
from envs.validation import check_positive_int

Policy = Callable[[dict[str, np.ndarray]], np.ndarray] | Any


@dataclass(frozen=True)
class Rollouts:
    """Episodes of one configuration; steps after an episode's end repeat its last state.

    Attributes
    ----------
    states : (E, T + 1, C) uint8
        Observations before the first and after every step.
    goals : (E, C) uint8
        Goal observation of each episode.
    actions : (E, T) int8
        Actions taken, -1 after the episode's end.
    rewards : (E, T) float32
        Rewards, 0 after the episode's end.
    lengths : (E,) int64
        Steps played: T, or the first success with ``terminate_on_success``.
    first_success : (E,) int64
        Steps until the box layout first matched the goal, -1 if it never did.
    success : (E,) bool
        Solved at the episode's end (the paper's success metric).
    init_grids : (E, N, N) int8
        Start grids with targets, e.g. for :func:`analysis.planner.optimal_lengths`.
    """

    states: np.ndarray
    goals: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    lengths: np.ndarray
    first_success: np.ndarray
    success: np.ndarray
    init_grids: np.ndarray

    @property
    def n_episodes(self) -> int:
        return len(self.states)

    @property
    def grid_size(self) -> int:
        return self.init_grids.shape[1]

    def step_mask(self) -> np.ndarray:
        """(E, T + 1) bool: the states that belong to their episode (start included)."""
        return np.arange(self.states.shape[1])[None, :] <= self.lengths[:, None]


def _actions_of(policy: Policy, obs: dict[str, np.ndarray], deterministic: bool) -> np.ndarray:
    if hasattr(policy, "predict"):
        return np.asarray(policy.predict(obs, deterministic=deterministic)[0])
    if callable(policy):
        return np.asarray(policy(obs))
    raise ValueError(f"policy must be callable (obs dict -> actions) or have SB3's predict(), "
                     f"got {type(policy).__name__}")


def rollout(policy: Policy, env_config: EnvConfig, n_episodes: int, seed: int,
            deterministic: bool = False, progress_bar: bool = False) -> Rollouts:
    """Play ``n_episodes`` episodes of ``env_config`` at once and record them.

    Parameters
    ----------
    policy : callable or SB3 model
        ``policy(obs_dict) -> actions (E,)``, or any object with ``predict(obs, deterministic)``.
        ``obs_dict`` has SB3's keys ``observation``, ``achieved_goal`` and ``desired_goal``.
    env_config : EnvConfig
        The configuration to play; the Quarters training filter is dropped, as in evaluation.
    n_episodes : int
        Episodes, all played in parallel.
    seed : int
        Seed of the start layouts and of a stochastic policy's torch sampling (the Boltzmann policy), in
        a forked torch generator: the same call plays the same episodes, and the caller's torch stream
        (e.g. training's) is left where it was.
    deterministic : bool
        Passed to ``predict``.
    progress_bar : bool
        Show a tqdm bar over the episode steps (all episodes advance together).
    """
    check_positive_int(n_episodes=n_episodes)
    with th.random.fork_rng():
        th.manual_seed(seed)
        return _play(policy, env_config.for_evaluation(), int(n_episodes), seed, deterministic, progress_bar)


def _play(policy: Policy, config: EnvConfig, n_episodes: int, seed: int, deterministic: bool,
          progress_bar: bool) -> Rollouts:
    """The episodes of :func:`rollout`, once torch is seeded."""
    core = config.make_core(n_episodes, seed)
    core.reset()
    horizon = config.episode_length
    states = np.zeros((n_episodes, horizon + 1, config.grid_size**2), dtype=np.uint8)
    actions = np.full((n_episodes, horizon), -1, dtype=np.int8)
    rewards = np.zeros((n_episodes, horizon), dtype=np.float32)
    first_success = np.full(n_episodes, -1, dtype=np.int64)
    lengths = np.full(n_episodes, horizon, dtype=np.int64)
    running = np.ones(n_episodes, dtype=bool)
    init_grids, goals = core.grids(), core.goal.copy()
    states[:, 0] = core.observation()
    for t in tqdm(range(horizon), desc=f"{n_episodes} episodes", unit="step", disable=not progress_bar,
                  leave=False):
        obs = states[:, t]
        chosen = _actions_of(policy, {"observation": obs, "achieved_goal": obs.copy(), "desired_goal": goals},
                             deterministic).reshape(-1)
        # Episodes that ended (terminate_on_success only) keep being stepped by the core, but their
        # record is frozen at the last state.
        result = core.step(chosen)
        actions[running, t] = chosen[running]
        rewards[running, t] = result.reward[running]
        first_success[(first_success < 0) & result.success & running] = t + 1
        states[:, t + 1] = np.where(running[:, None], core.observation(), obs)
        ended = running & result.terminated
        lengths[ended] = t + 1
        running &= ~ended
    success = first_success > 0 if config.terminate_on_success else result.success.copy()
    return Rollouts(states, goals, actions, rewards, lengths, first_success, success, init_grids)
