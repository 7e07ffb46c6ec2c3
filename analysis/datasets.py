"""Offline datasets of a task's train split, generated with the exact planner (:mod:`analysis.planner`).

Three kinds (:data:`sb3_stitch.common.datasets.KINDS`):

- ``expert``: optimal plans, executed to the goal (an episode is exactly as long as the optimum);
- ``noisy``: the same, but each action is replaced with probability ``epsilon`` by a uniformly random
  one, after which the plan is solved again from the state it led to (OGBench's noisy datasets);
- ``explore``: a uniformly random policy, to the goal or the time limit.

Episodes follow the train split's rules, so a dataset holds the fragments and never a test task
whole: on Quarters a box is put down only inside the episode's two quarters (their bounding
rectangle; with the training filter the agent never leaves it either), on Few-to-Many a box on its
target is never picked up. Random actions are drawn uniformly among the actions those rules allow;
the planner's plans obey them already. Episodes end at the goal or at the task's episode length, as
truncations (the env never terminates).

Everything runs on a batch of episodes at once: one :class:`envs.core.BoxMovingCore` steps them all,
and the planner solves the batch's starts (and every step's re-plans) in one call each.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from analysis.planner import PLANNER_VERSION, optimal_plans_from
from envs import Task
from envs.codes import N_ACTIONS, Action
from envs.core import BoxMovingCore, move_table
from sb3_stitch.common.datasets import (KINDS, DatasetInfo, Episodes, check_new_dataset_dir,
                                        write_dataset)
from sb3_stitch.errors import DatasetError

NOISY_EPSILON = 0.2  # the noisy kind's default probability of a random action
BATCH_EPISODES = 4096  # episodes generated together (memory: batch x (T + 1) x cells bytes per key)
_MOVES = slice(Action.UP, Action.RIGHT + 1)


def check_request(kind: str, n_episodes: int, epsilon: float | None) -> float:
    """The generator's epsilon for ``kind``, after refusing bad input (DatasetError naming it)."""
    if kind not in KINDS:
        raise DatasetError(f"--kind must be one of {list(KINDS)}, got {kind!r}")
    if isinstance(n_episodes, bool) or not isinstance(n_episodes, (int, np.integer)) or n_episodes <= 0:
        raise DatasetError(f"--episodes must be a positive integer, got {n_episodes!r}")
    if kind != "noisy":
        if epsilon is not None:
            raise DatasetError(f"--epsilon applies to --kind noisy only (an {kind} dataset's actions are "
                               f"{'all random' if kind == 'explore' else 'never random'})")
        return 1.0 if kind == "explore" else 0.0
    epsilon = NOISY_EPSILON if epsilon is None else epsilon
    if isinstance(epsilon, bool) or not isinstance(epsilon, (int, float)) or not 0.0 <= epsilon <= 1.0:
        raise DatasetError(f"--epsilon must be a probability in [0, 1], got {epsilon!r}")
    return float(epsilon)


@dataclasses.dataclass
class _SplitRules:
    """The train split's constraints on actions, per episode of a batch."""

    region: np.ndarray | None  # (B, C) cells where a box may be put down (Quarters), None: anywhere
    confine: bool  # moves that leave ``region`` are refused too (the Quarters training filter)
    keep_on_target: bool  # a box on its target is never picked up (Few-to-Many)

    def allowed(self, core: BoxMovingCore, rows: np.ndarray, moves: np.ndarray) -> np.ndarray:
        """(len(rows), 6) bool: which actions the rules allow in each of ``rows``' states."""
        agent = core.agent[rows]
        allowed = np.ones((len(rows), N_ACTIONS), dtype=bool)
        if self.region is not None:
            region = self.region[rows]
            allowed[:, Action.PUT_DOWN] = ~core.carrying[rows] | region[np.arange(len(rows)), agent]
            if self.confine:
                allowed[:, _MOVES] = np.take_along_axis(region, moves[agent, _MOVES], axis=1)
        if self.keep_on_target:
            allowed[:, Action.PICK_UP] = ~(core.box[rows, agent] & core.target[rows, agent])
        return allowed


def _start(task: Task, n: int, rng: np.random.Generator) -> tuple[BoxMovingCore, _SplitRules]:
    """A core holding ``n`` fresh train episodes, and their rules."""
    config = task.train
    core = config.make_core(n)
    generator = config.level
    quarters = config.generator == "quarters"
    # The Quarters generator draws the same layouts with or without its filter; the regions are needed
    # either way (put-downs), but the core truncates at the region only where the train split does.
    sampler = dataclasses.replace(generator, filter_region=True) if quarters else generator
    layout = sampler.sample(rng, n)
    rules = _SplitRules(layout.allowed if quarters else None, confine=quarters and generator.filter_region,
                        keep_on_target=task.regime == "few_to_many")
    core.load(np.arange(n), layout if rules.confine else layout._replace(allowed=None))
    return core, rules


def _random_actions(allowed: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One action per row drawn uniformly among its allowed ones."""
    return np.argmax(rng.random(allowed.shape) * allowed, axis=1)


def generate_batch(task: Task, kind: str, n: int, epsilon: float, layout_rng: np.random.Generator,
                   action_rng: np.random.Generator) -> Episodes:
    """``n`` episodes of ``kind`` on ``task``'s train split, stepped together.

    ``epsilon`` is the probability of a random action (0 for expert, 1 for explore).
    """
    core, rules = _start(task, n, layout_rng)
    horizon, n_cells = core.episode_length, core.n_cells
    moves = move_table(core.grid_size)
    goal = core.goal.copy()
    states = np.empty((n, horizon + 1, n_cells), dtype=np.uint8)
    states[:, 0] = core.observation()
    actions = np.zeros((n, horizon), dtype=np.int64)
    rewards = np.zeros((n, horizon), dtype=np.float32)
    lengths = np.zeros(n, dtype=np.int64)
    active = np.ones(n, dtype=bool)
    planning = kind != "explore"
    if planning:
        plans = optimal_plans_from(states[:, 0], goal).actions
        step_of_plan = np.zeros(n, dtype=np.int64)
    for t in range(horizon):
        rows = np.flatnonzero(active)
        if len(rows) == 0:
            break
        chosen = np.zeros(n, dtype=np.int64)  # ended episodes step too (the core steps all): unread
        noise = action_rng.random(len(rows)) < epsilon
        if planning:
            planned = plans[rows, step_of_plan[rows]].astype(np.int64)
            if np.any(planned[~noise] < 0):
                raise RuntimeError("an optimal plan ended before its goal: the planner is inexact here")
            chosen[rows] = planned
        random_rows = rows[noise]
        chosen[random_rows] = _random_actions(rules.allowed(core, random_rows, moves), action_rng)
        result = core.step(chosen)
        states[rows, t + 1] = core.observation()[rows]
        actions[rows, t] = chosen[rows]
        rewards[rows, t] = result.reward[rows]
        ended = rows[result.success[rows] | (t + 1 >= horizon)]
        lengths[ended] = t + 1
        active[ended] = False
        if planning:
            step_of_plan[rows[~noise]] += 1
            replan = random_rows[active[random_rows]]
            if len(replan):
                new = optimal_plans_from(core.observation()[replan], goal[replan]).actions
                if new.shape[1] > plans.shape[1]:
                    plans = np.pad(plans, ((0, 0), (0, new.shape[1] - plans.shape[1])), constant_values=-1)
                plans[replan] = -1
                plans[replan, :new.shape[1]] = new
                step_of_plan[replan] = 0
    kept_states = np.arange(horizon + 1) < lengths[:, None] + 1
    kept_steps = np.arange(horizon) < lengths[:, None]
    observations = states[kept_states]
    return Episodes({"observation": observations, "achieved_goal": observations.copy(),
                     "desired_goal": np.repeat(goal, lengths + 1, axis=0)},
                    actions[kept_steps], rewards[kept_steps], lengths, np.zeros(n, dtype=bool))


def generate(task: Task, kind: str, n_episodes: int, epsilon: float | None = None, seed: int = 0,
             batch_episodes: int = BATCH_EPISODES, progress_bar: bool = False) -> Iterator[Episodes]:
    """Batches of ``n_episodes`` episodes of ``kind`` in total (see the module docstring).

    The same ``seed`` (and ``batch_episodes``) gives the same episodes: layouts and random actions
    come from two streams of it.
    """
    epsilon = check_request(kind, n_episodes, epsilon)
    layout_seed, action_seed = np.random.SeedSequence(seed).spawn(2)
    layout_rng, action_rng = np.random.default_rng(layout_seed), np.random.default_rng(action_seed)
    with tqdm(total=n_episodes, unit="episodes", disable=not progress_bar, desc=f"{kind} episodes") as bar:
        for start in range(0, n_episodes, batch_episodes):
            n = min(batch_episodes, n_episodes - start)
            yield generate_batch(task, kind, n, epsilon, layout_rng, action_rng)
            bar.update(n)


def make_dataset(task: Task, kind: str, n_episodes: int, out: str | Path, epsilon: float | None = None,
                 seed: int = 0, progress_bar: bool = False) -> Path:
    """Generate a dataset and write it to the new directory ``out`` in Minari's format; returns ``out``."""
    epsilon = check_request(kind, n_episodes, epsilon)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise DatasetError(f"--seed must be a non-negative integer, got {seed!r}")
    check_new_dataset_dir(out)
    info = DatasetInfo(task.task_id, kind, epsilon, int(seed), PLANNER_VERSION)
    batches = generate(task, kind, n_episodes, epsilon if kind == "noisy" else None, seed,
                       progress_bar=progress_bar)
    return write_dataset(out, info, batches)
