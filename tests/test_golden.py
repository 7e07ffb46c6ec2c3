"""Golden-file test: the env replays trajectories recorded from the paper's original implementation.

``tests/data/box_moving_golden.npz`` (see ``tests/data/README.md``; read by the ``golden`` fixture of
``conftest.py``) holds, for six configurations, start layouts, random action sequences with the grid,
reward and Quarters-filter flag after every step, and exact optimal plans. Any difference in the
dynamics, the reward, the goal or the filter shows up here as a step that disagrees with the original env.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest

from envs import BoxMovingEnv, BoxMovingVecEnv, EnvConfig
from envs.codes import remove_targets
from envs.generators import QUARTER_PAIRS

LETTERS = "abcdef"
N_SINGLE = 8  # episodes per configuration also replayed through the single env


def env_kwargs(original: dict[str, Any]) -> dict[str, Any]:
    """Our env kwargs for a configuration given in the original code's names."""
    common = {"grid_size": original["grid_size"], "episode_length": original["episode_length"]}
    if original["level_generator"] == "default":
        return {**common, "n_boxes_min": original["number_of_boxes_min"],
                "n_boxes_max": original["number_of_boxes_max"],
                "n_moving_max": original["number_of_moving_boxes_max"]}
    assert original["level_generator"] == "variable"  # the original's name for Quarters
    test = original["generator_special"]  # diagonal pairs, no filter
    return {**common, "generator": "quarters", "quarter_size": original["quarter_size"],
            "n_boxes": original["number_of_boxes_max"], "quarter_pairs": "diagonal" if test else "adjacent",
            "quarter_filter": not test}


class Case:
    """One recorded configuration: our config and its arrays without the letter prefix."""

    def __init__(self, golden: dict[str, np.ndarray], letter: str) -> None:
        self.kwargs = env_kwargs(json.loads(str(golden["config_json"]))[letter])
        self.config = EnvConfig(**self.kwargs)
        self.data = {key[2:]: value for key, value in golden.items() if key.startswith(f"{letter}_")}
        self.n_episodes, self.n_steps = self.data["actions"].shape
        self.n = self.config.grid_size
        self.filtered = self.kwargs.get("quarter_filter", False)

    @property
    def regions(self) -> np.ndarray | None:
        """The recorded allowed regions where the training filter applies."""
        return self.data["fields_allowed"] if self.filtered else None

    def observations(self, grids: np.ndarray) -> np.ndarray:
        return remove_targets(grids.reshape(*grids.shape[:-2], self.n * self.n))


@pytest.fixture(params=list(LETTERS))
def case(golden: dict[str, np.ndarray], request) -> Case:
    return Case(golden, request.param)


def test_golden_file_covers_every_configuration(golden: dict[str, np.ndarray]) -> None:
    assert sorted(json.loads(str(golden["config_json"]))) == list(LETTERS)


def test_recorded_layouts_fit_our_generators(case: Case) -> None:
    """The recorded starts are layouts our generators could draw (same box counts, regions)."""
    grids = case.data["init_grid"]
    boxes = np.isin(grids, [1, 5, 8, 10]).sum(axis=(1, 2))
    np.testing.assert_array_equal(boxes, case.data["number_of_boxes"])
    assert not np.isin(grids, [4, 7, 9, 11]).any()  # nobody carries at the start
    level = case.config.level
    if level.name == "default":
        pre_placed = np.isin(grids, [8, 10]).sum(axis=(1, 2))
        np.testing.assert_array_equal(pre_placed, np.maximum(0, boxes - level.n_moving_max))
        return
    flat = grids.reshape(case.n_episodes, -1)
    quarter_of_cell = np.full(case.n * case.n, -1)
    for index, cells in enumerate(level.quarter_cells()):
        quarter_of_cell[cells] = index
    regions = level.region_masks()
    box_quarter = quarter_of_cell[np.isin(flat, [1, 5]).argmax(axis=1)]
    target_quarter = quarter_of_cell[np.isin(flat, [2, 6]).argmax(axis=1)]
    pair_index = {pair: i for i, pair in enumerate(QUARTER_PAIRS[level.pairs])}
    for i in range(case.n_episodes):
        pair = (int(box_quarter[i]), int(target_quarter[i]))
        assert pair in pair_index, f"episode {i}: quarters {pair} not {level.pairs}"
        region = regions[pair_index[pair]].reshape(case.n, case.n)
        np.testing.assert_array_equal(region, case.data["fields_allowed"][i])
    if not case.filtered:
        assert not case.data["quarter_truncated"].any()


def test_goal_observations(case: Case) -> None:
    vec = BoxMovingVecEnv(case.n_episodes, **case.kwargs)
    obs = vec.reset_to(case.data["init_grid"], case.regions)
    np.testing.assert_array_equal(obs["desired_goal"], case.observations(case.data["goal_obs"]))
    np.testing.assert_array_equal(obs["observation"], case.observations(case.data["init_grid"]))


def test_replay_random_actions_through_the_core(case: Case) -> None:
    """All 80 recorded steps, without auto-reset, so the filter flag is compared on every step."""
    core = case.config.make_core(case.n_episodes)
    core.load_grids(np.arange(case.n_episodes), case.data["init_grid"], case.regions)
    goal = core.goal.copy()
    for t in range(case.n_steps):
        result = core.step(case.data["actions"][:, t])
        np.testing.assert_array_equal(core.grids(), case.data["grids"][:, t], err_msg=f"step {t}")
        np.testing.assert_array_equal(result.reward, case.data["reward"][:, t], err_msg=f"step {t}")
        expected_truncated = case.data["quarter_truncated"][:, t] if case.filtered else False
        np.testing.assert_array_equal(result.truncated, expected_truncated, err_msg=f"step {t}")
        assert not result.terminated.any()
        np.testing.assert_array_equal(core.goal, goal)


def test_replay_random_actions_through_the_vec_env(case: Case) -> None:
    """SB3 front: every step up to each episode's end, which is the filter's first truncation."""
    vec = BoxMovingVecEnv(case.n_episodes, seed=0, **case.kwargs)
    vec.reset_to(case.data["init_grid"], case.regions)
    expected_obs = case.observations(case.data["grids"])
    running = np.ones(case.n_episodes, dtype=bool)
    for t in range(case.n_steps):
        obs, rewards, dones, infos = vec.step(case.data["actions"][:, t])
        ends = case.data["quarter_truncated"][:, t] if case.filtered else np.zeros(case.n_episodes, bool)
        np.testing.assert_array_equal(dones[running], ends[running], err_msg=f"step {t}")
        np.testing.assert_array_equal(rewards[running], case.data["reward"][running, t], err_msg=f"step {t}")
        live = running & ~dones
        np.testing.assert_array_equal(obs["observation"][live], expected_obs[live, t], err_msg=f"step {t}")
        for i in np.flatnonzero(running & dones):
            assert infos[i]["TimeLimit.truncated"] is True
            np.testing.assert_array_equal(infos[i]["terminal_observation"]["observation"], expected_obs[i, t])
        running &= ~dones
    if case.filtered:
        np.testing.assert_array_equal(~running, case.data["quarter_truncated"].any(axis=1))


def test_replay_random_actions_through_the_single_env(case: Case) -> None:
    env = BoxMovingEnv(**case.kwargs)
    goals = case.observations(case.data["goal_obs"])
    for i in range(N_SINGLE):
        region = None if case.regions is None else case.regions[i]
        obs, _ = env.reset(options={"grid": case.data["init_grid"][i], "allowed_region": region})
        for t, action in enumerate(case.data["actions"][i]):
            obs, reward, terminated, truncated, info = env.step(int(action))
            where = f"episode {i} step {t}"
            np.testing.assert_array_equal(env.grid(), case.data["grids"][i, t], err_msg=where)
            assert reward == case.data["reward"][i, t] and info["is_success"] == (reward == 1.0)
            assert truncated == (case.filtered and bool(case.data["quarter_truncated"][i, t]))
            assert not terminated
            np.testing.assert_array_equal(obs["desired_goal"], goals[i])


def test_optimal_plans(case: Case) -> None:
    """Each plan solves its layout exactly at its last step, in the recorded optimal number of steps."""
    env = BoxMovingEnv(**case.kwargs, terminate_on_success=True)  # no region option: no filter
    plans, lengths = case.data["opt_actions"], case.data["optimal_steps"]
    for i in range(case.n_episodes):
        length = int((plans[i] >= 0).sum())
        assert length == lengths[i] and (plans[i, length:] == -1).all() and (plans[i, :length] >= 0).all()
        env.reset(options={"grid": case.data["init_grid"][i]})
        rewards, ends = [], []
        for t in range(length):
            _, reward, terminated, truncated, _ = env.step(int(plans[i, t]))
            where = f"episode {i} step {t}"
            np.testing.assert_array_equal(env.grid(), case.data["opt_grids"][i, t], err_msg=where)
            rewards.append(reward)
            ends.append(terminated or truncated)
        np.testing.assert_array_equal(rewards, case.data["opt_reward"][i, :length])
        assert rewards == [0.0] * (length - 1) + [1.0]
        assert ends == [False] * (length - 1) + [True]


def test_optimal_plans_batched(case: Case) -> None:
    """The same plans stepped together in one core: rows whose plan ended repeat a no-op."""
    core = case.config.make_core(case.n_episodes)
    core.load_grids(np.arange(case.n_episodes), case.data["init_grid"])
    plans, lengths = case.data["opt_actions"], case.data["optimal_steps"]
    for t in range(plans.shape[1]):
        active = t < lengths
        # After its plan an episode is solved, hence not carrying, so a put-down changes nothing.
        result = core.step(np.where(active, plans[:, t], 5))
        grids = core.grids()
        np.testing.assert_array_equal(grids[active], case.data["opt_grids"][active, t], err_msg=f"step {t}")
        np.testing.assert_array_equal(result.reward[active], case.data["opt_reward"][active, t])
        np.testing.assert_array_equal(result.reward[~active], 1.0)
    last = case.data["opt_grids"][np.arange(case.n_episodes), lengths - 1]
    np.testing.assert_array_equal(core.grids(), last)
