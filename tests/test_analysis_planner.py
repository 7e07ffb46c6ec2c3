"""The exact planner against breadth-first search, the env, and the paper implementation's golden plans.

BFS (``analysis.planner.bfs_lengths``) searches the full state space through the env core, so it shares
no logic with the planner's closed form; plans are replayed in the env core, and the golden optimal
lengths were computed by the paper's implementation (A* checked against BFS).
"""

from __future__ import annotations

from itertools import combinations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from analysis.planner import (MAX_MOVING_BOXES, bfs_lengths, optimal_lengths, optimal_lengths_from,
                              optimal_path_within, optimal_plans, optimal_plans_from)
from envs.codes import encode, remove_targets
from envs.core import BoxMovingCore
from envs.generators import DefaultGenerator
from envs.keys import state_keys
from envs.tasks import make_task



def grids_of(grid_size: int, boxes: list[list[int]], targets: list[list[int]], agents: list[int],
             carrying: list[bool]) -> np.ndarray:
    cells = grid_size**2
    box = np.zeros((len(boxes), cells), dtype=bool)
    target = np.zeros((len(boxes), cells), dtype=bool)
    for row, (b, t) in enumerate(zip(boxes, targets)):
        box[row, b], target[row, t] = True, True
    return encode(box, target, np.array(agents), np.array(carrying)).reshape(-1, grid_size, grid_size)


@st.composite
def instances(draw) -> np.ndarray:
    """A batch of random instances of one small grid: any boxes, targets (overlapping or not), agent cell,
    carrying or not."""
    size = draw(st.sampled_from([2, 3, 4]))
    cells = size * size
    n_boxes = draw(st.integers(1, 2 if size == 4 else min(3, cells - 1)))
    batch = draw(st.integers(1, 6))
    boxes, targets, agents, carrying = [], [], [], []
    for _ in range(batch):
        carry = draw(st.booleans())
        boxes.append(draw(st.permutations(range(cells)))[: n_boxes - carry])
        targets.append(draw(st.permutations(range(cells)))[:n_boxes])
        agents.append(draw(st.integers(0, cells - 1)))
        carrying.append(carry)
    return grids_of(size, boxes, targets, agents, carrying)


def replay(grids: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """Step of first success of padded action sequences (-1 = padding) replayed in the env core."""
    core = BoxMovingCore(len(grids), DefaultGenerator(grids.shape[1]), episode_length=10_000)
    core.load_grids(np.arange(len(grids)), grids)
    first = np.where(core.mismatch == 0, 0, -1)
    for t in range(actions.shape[1]):
        active = actions[:, t] >= 0  # rows whose plan has ended are stepped, but no longer scored
        result = core.step(np.where(active, actions[:, t], 0).astype(np.int64))
        first[(first < 0) & result.success & active] = t + 1
    return first


@settings(max_examples=60, deadline=None)
@given(instances())
def test_planner_matches_bfs(grids: np.ndarray) -> None:
    np.testing.assert_array_equal(optimal_lengths(grids), bfs_lengths(grids))


@pytest.mark.parametrize("targets", [[4], [0, 8], [1, 2], [0, 4, 8]])
def test_planner_matches_bfs_on_every_state_of_3x3(targets: list[int]) -> None:
    """Every state (boxes on or off targets, carrying or not) of a target set, as one batched search."""
    n_boxes = len(targets)
    rows = [(list(boxes), agent, carry) for carry in (False, True)
            for boxes in combinations(range(9), n_boxes - carry) for agent in range(9)]
    grids = grids_of(3, [b for b, _, _ in rows], [targets] * len(rows), [a for _, a, _ in rows],
                     [c for _, _, c in rows])
    np.testing.assert_array_equal(optimal_lengths(grids), bfs_lengths(grids))


@settings(max_examples=15, deadline=None)
@given(instances())
def test_plans_reach_the_goal_in_exactly_their_length(grids: np.ndarray) -> None:
    plans = optimal_plans(grids)
    np.testing.assert_array_equal(plans.lengths, optimal_lengths(grids))
    np.testing.assert_array_equal((plans.actions >= 0).sum(axis=1), plans.lengths)
    np.testing.assert_array_equal(replay(grids, plans.actions), plans.lengths)


def test_lengths_from_observations_match_lengths_from_grids() -> None:
    core = make_task("few_to_many", 5, 3, 1).test.make_core(200, seed=3)
    core.reset()
    grids = core.grids()
    observations = remove_targets(grids).reshape(200, -1).astype(np.uint8)
    np.testing.assert_array_equal(optimal_lengths_from(observations, core.goal), optimal_lengths(grids))
    np.testing.assert_array_equal(optimal_plans_from(observations, core.goal).actions,
                                  optimal_plans(grids).actions)


@pytest.mark.parametrize("letter", list("abcdef"))
def test_golden_optimal_lengths_are_reproduced(golden: dict[str, np.ndarray], letter: str) -> None:
    grids, expected = golden[f"{letter}_init_grid"], golden[f"{letter}_optimal_steps"]
    plans = optimal_plans(grids)
    np.testing.assert_array_equal(plans.lengths, expected)
    np.testing.assert_array_equal(replay(grids, plans.actions), expected)


def test_bfs_reproduces_golden_lengths_on_4x4(golden: dict[str, np.ndarray]) -> None:
    for letter in "ad":
        np.testing.assert_array_equal(bfs_lengths(golden[f"{letter}_init_grid"][:20]),
                                      golden[f"{letter}_optimal_steps"][:20])


def test_solved_and_carrying_edge_cases() -> None:
    # Solved already; carrying the last box next to the empty target; carrying on top of a box.
    grids = grids_of(3, [[0], [], [4]], [[0], [1], [4, 8]], [5, 0, 4], [False, True, True])
    np.testing.assert_array_equal(optimal_lengths(grids), [0, 2, 3])
    np.testing.assert_array_equal(bfs_lengths(grids), [0, 2, 3])


def test_invalid_problems_are_rejected() -> None:
    unbalanced = np.zeros((1, 3, 3), dtype=np.int8)
    unbalanced[0, 0, 0], unbalanced[0, 1, 1] = 3, 1  # a box but no target
    with pytest.raises(ValueError, match="as many boxes"):
        optimal_lengths(unbalanced)
    many = grids_of(6, [list(range(MAX_MOVING_BOXES + 1))], [list(range(30, 36))], [20], [False])
    with pytest.raises(ValueError, match="MAX_MOVING_BOXES"):
        optimal_lengths(many)


def test_optimal_path_within_needs_every_state_of_some_optimal_path() -> None:
    grid = grids_of(3, [[0]], [[8]], [0], [False])
    plan = optimal_plans(grid).actions[0]
    core = BoxMovingCore(1, DefaultGenerator(3))
    core.load_grids(np.arange(1), grid)
    path = [core.observation()[0]]
    for action in plan:
        core.step(np.array([action]))
        path.append(core.observation()[0])
    on_path = np.unique(state_keys(np.array(path)))

    def within(keys: np.ndarray) -> np.ndarray:
        return np.isin(keys, on_path)

    assert optimal_path_within(grid, within).tolist() == [True]
    middle = state_keys(path[len(path) // 2])
    assert optimal_path_within(grid, lambda keys: within(keys) & (keys != middle)).tolist() == [False]
    assert optimal_path_within(grid, lambda keys: np.ones(keys.shape, dtype=bool)).tolist() == [True]
