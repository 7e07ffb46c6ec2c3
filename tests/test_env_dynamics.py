"""Exact transition tables of the box-moving dynamics, reward, episode ends and observation mapping.

The expected tables are written out by hand from the issue's semantics rather than derived from the
env's lookup tables, so that a wrong entry in ``envs.codes`` cannot make its own test pass.
"""

from __future__ import annotations

import numpy as np
import pytest

from envs import BoxMovingEnv, compute_reward
from envs.codes import HAS_TARGET, remove_targets, with_targets

UP, DOWN, LEFT, RIGHT, PICK_UP, PUT_DOWN = range(6)
MOVES = (UP, DOWN, LEFT, RIGHT)
STEP = {UP: (-1, 0), DOWN: (1, 0), LEFT: (0, -1), RIGHT: (0, 1)}

AGENT_CODES = (3, 4, 5, 6, 7, 8, 9, 11)
FREE_CODES = (0, 1, 2, 10)  # cells without the agent: empty, box, target, box on target

# Boxes (on the grid or carried) and targets of every code, to build valid grids around a case.
BOXES = {0: 0, 1: 1, 2: 0, 3: 0, 4: 1, 5: 1, 6: 0, 7: 1, 8: 1, 9: 2, 10: 1, 11: 2}
TARGETS = {0: 0, 1: 0, 2: 1, 3: 0, 4: 0, 5: 0, 6: 1, 7: 1, 8: 1, 9: 1, 10: 1, 11: 0}

# (code under the agent, code of the cell it moves onto) -> (cell left behind, cell entered).
MOVE = {
    # not carrying
    (3, 0): (0, 3), (3, 1): (0, 5), (3, 2): (0, 6), (3, 10): (0, 8),
    (5, 0): (1, 3), (5, 1): (1, 5), (5, 2): (1, 6), (5, 10): (1, 8),
    (6, 0): (2, 3), (6, 1): (2, 5), (6, 2): (2, 6), (6, 10): (2, 8),
    (8, 0): (10, 3), (8, 1): (10, 5), (8, 2): (10, 6), (8, 10): (10, 8),
    # carrying
    (4, 0): (0, 4), (4, 1): (0, 11), (4, 2): (0, 7), (4, 10): (0, 9),
    (7, 0): (2, 4), (7, 1): (2, 11), (7, 2): (2, 7), (7, 10): (2, 9),
    (9, 0): (10, 4), (9, 1): (10, 11), (9, 2): (10, 7), (9, 10): (10, 9),
    (11, 0): (1, 4), (11, 1): (1, 11), (11, 2): (1, 7), (11, 10): (1, 9),
}
# Code under the agent -> code after pick up / put down (the agent does not move).
PICK = {3: 3, 4: 4, 5: 4, 6: 6, 7: 7, 8: 7, 9: 9, 11: 11}
PUT = {3: 3, 4: 5, 5: 5, 6: 6, 7: 8, 8: 8, 9: 9, 11: 11}
# Observation code of every grid code: targets removed.
WITHOUT_TARGET = {0: 0, 1: 1, 2: 0, 3: 3, 4: 4, 5: 5, 6: 3, 7: 4, 8: 5, 9: 11, 10: 1, 11: 11}

N = 5
CENTRE = (2, 2)
# The outer ring of the 5x5 grid: never next to the centre, so fillers cannot take part in a move.
RING = [(r, c) for r in range(N) for c in range(N) if r in (0, N - 1) or c in (0, N - 1)]


def balanced(cells: dict[tuple[int, int], int], size: int = N,
             fillers: list[tuple[int, int]] | None = None) -> np.ndarray:
    """A valid grid holding ``cells``: spare boxes or targets go on ``fillers`` to even the counts."""
    grid = np.zeros((size, size), dtype=np.int8)
    for cell, code in cells.items():
        grid[cell] = code
    diff = sum(BOXES[c] for c in cells.values()) - sum(TARGETS[c] for c in cells.values())
    spare = [cell for cell in (RING if fillers is None else fillers) if cells.get(cell, 0) == 0]
    if diff == 0 and not any(TARGETS[c] for c in cells.values()):
        grid[spare.pop()] = 10
    for _ in range(abs(diff)):
        grid[spare.pop()] = 2 if diff > 0 else 1
    return grid


def solved(grid: np.ndarray) -> bool:
    """Brute force: the cells holding a box on the grid are exactly the target cells."""
    boxes = {cell for cell, code in np.ndenumerate(grid) if code in (1, 5, 8, 9, 10, 11)}
    targets = {cell for cell, code in np.ndenumerate(grid) if code in (2, 6, 7, 8, 9, 10)}
    return boxes == targets


def observe(grid: np.ndarray) -> np.ndarray:
    return np.vectorize(WITHOUT_TARGET.get)(grid).reshape(-1).astype(np.uint8)


@pytest.fixture
def env() -> BoxMovingEnv:
    return BoxMovingEnv(grid_size=N)


def start(env: BoxMovingEnv, grid: np.ndarray, region: np.ndarray | None = None):
    options = {"grid": grid} if region is None else {"grid": grid, "allowed_region": region}
    return env.reset(options=options)


def test_tables_cover_every_case() -> None:
    assert set(MOVE) == {(a, f) for a in AGENT_CODES for f in FREE_CODES}
    assert set(PICK) == set(PUT) == set(AGENT_CODES)
    assert set(WITHOUT_TARGET) == set(range(12))


@pytest.mark.parametrize("action", MOVES)
@pytest.mark.parametrize(("here", "there"), sorted(MOVE))
def test_move_onto_each_kind_of_cell(env: BoxMovingEnv, here: int, there: int, action: int) -> None:
    dest = (CENTRE[0] + STEP[action][0], CENTRE[1] + STEP[action][1])
    grid = balanced({CENTRE: here, dest: there})
    start(env, grid)
    obs, reward, terminated, truncated, info = env.step(action)
    expected = grid.copy()
    expected[CENTRE], expected[dest] = MOVE[here, there]
    np.testing.assert_array_equal(env.grid(), expected)
    np.testing.assert_array_equal(obs["observation"], observe(expected))
    assert not terminated and not truncated
    assert reward == float(info["is_success"]) == float(solved(expected))


def border_cases() -> list[tuple[tuple[int, int], int]]:
    """Every (border cell, action) whose move would leave the 4x4 grid: corners twice, edges once."""
    n = 4
    cases = []
    for r in range(n):
        for c in range(n):
            for action, (dr, dc) in STEP.items():
                if not (0 <= r + dr < n and 0 <= c + dc < n):
                    cases.append(((r, c), action))
    return cases


def test_border_cases_are_complete() -> None:
    assert len(border_cases()) == 4 * 2 + 8 * 1


@pytest.mark.parametrize("code", AGENT_CODES)
def test_moves_off_the_grid_do_nothing(code: int) -> None:
    env = BoxMovingEnv(grid_size=4)
    for cell, action in border_cases():
        # A busy background, so that a move wrapping around to the next row would show.
        others = [(r, c) for r in range(4) for c in range(4) if (r, c) != cell]
        background = {x: (1, 2, 10, 0, 0)[i % 5] for i, x in enumerate(others)}
        grid = balanced({**background, cell: code}, size=4,
                        fillers=[x for x, v in background.items() if v == 0])
        start(env, grid)
        env.step(action)
        np.testing.assert_array_equal(env.grid(), grid, err_msg=f"code {code} at {cell}, action {action}")


@pytest.mark.parametrize("corner", [(0, 0), (0, 4), (4, 0), (4, 4)])
def test_moves_from_a_corner_into_the_grid(env: BoxMovingEnv, corner: tuple[int, int]) -> None:
    inward = [a for a, (dr, dc) in STEP.items() if 0 <= corner[0] + dr < N and 0 <= corner[1] + dc < N]
    assert len(inward) == 2
    for action in inward:
        dest = (corner[0] + STEP[action][0], corner[1] + STEP[action][1])
        grid = balanced({corner: 4, dest: 10}, fillers=[(2, 2)])
        start(env, grid)
        env.step(action)
        expected = grid.copy()
        expected[corner], expected[dest] = 0, 9
        np.testing.assert_array_equal(env.grid(), expected)


@pytest.mark.parametrize("code", AGENT_CODES)
@pytest.mark.parametrize(("action", "table"), [(PICK_UP, PICK), (PUT_DOWN, PUT)])
def test_pick_up_and_put_down(env: BoxMovingEnv, code: int, action: int, table: dict[int, int]) -> None:
    grid = balanced({CENTRE: code, (1, 2): 1, (2, 3): 2})
    start(env, grid)
    obs, *_ = env.step(action)
    expected = grid.copy()
    expected[CENTRE] = table[code]
    np.testing.assert_array_equal(env.grid(), expected)
    np.testing.assert_array_equal(obs["observation"], observe(expected))


def test_carry_a_box_onto_its_target_and_back(env: BoxMovingEnv) -> None:
    grid = np.zeros((N, N), dtype=np.int8)
    grid[0, 0], grid[0, 2] = 5, 2  # agent on the box, target two cells to the right
    start(env, grid)
    rewards, codes = [], []
    for action in (PICK_UP, RIGHT, RIGHT, PUT_DOWN, PICK_UP, LEFT, PUT_DOWN):
        _, reward, _, _, info = env.step(action)
        assert info["is_success"] == (reward == 1.0)
        rewards.append(reward)
        codes.append(env.grid()[0, :3].tolist())
    assert codes == [[4, 0, 2], [0, 4, 2], [0, 0, 7], [0, 0, 8], [0, 0, 7], [0, 4, 2], [0, 5, 2]]
    assert rewards == [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]


# ------------------------------------------------------------------------------------ reward
@pytest.mark.parametrize(("grid", "action", "reward"), [
    # Solved with the agent elsewhere, on an empty cell, on a box on its target.
    ([[10, 0, 0], [0, 3, 0], [0, 0, 10]], UP, 1.0),
    ([[8, 0, 0], [0, 0, 0], [0, 0, 10]], PICK_UP, 0.0),
    ([[8, 0, 0], [0, 0, 0], [0, 0, 10]], RIGHT, 1.0),
    # Carrying the last box over an empty target: no box on that target yet.
    ([[10, 0, 0], [0, 7, 0], [0, 0, 0]], UP, 0.0),
    ([[10, 0, 0], [0, 7, 0], [0, 0, 0]], PUT_DOWN, 1.0),
    ([[10, 0, 0], [0, 7, 0], [0, 0, 0]], PICK_UP, 0.0),
    # Carrying a box while every other box is on a target and one target is empty elsewhere.
    ([[10, 0, 0], [0, 4, 0], [0, 0, 2]], PUT_DOWN, 0.0),
    # A box off its target.
    ([[1, 0, 0], [0, 3, 0], [0, 0, 2]], DOWN, 0.0),
    # Standing on the last empty target without its box.
    ([[10, 0, 0], [0, 6, 0], [0, 0, 1]], UP, 0.0),
])
def test_reward_is_box_layout_equals_targets(grid, action: int, reward: float) -> None:
    env = BoxMovingEnv(grid_size=3)
    start(env, np.array(grid, dtype=np.int8))
    _, got, terminated, truncated, info = env.step(action)
    assert got == reward and isinstance(got, float)
    assert info == {"is_success": reward == 1.0}
    assert not terminated and not truncated


def test_reset_info_reports_success_of_the_start_grid() -> None:
    env = BoxMovingEnv(grid_size=3)
    assert start(env, np.array([[10, 0, 0], [0, 3, 0], [0, 0, 0]], dtype=np.int8))[1] == {"is_success": True}
    assert start(env, np.array([[10, 0, 0], [0, 4, 0], [0, 0, 2]], dtype=np.int8))[1] == {"is_success": False}


def test_compute_reward_compares_box_layouts_only() -> None:
    # 3x3 observations: same boxes, agent elsewhere / on a box / carrying.
    desired = np.array([1, 0, 0, 0, 3, 0, 0, 0, 1], dtype=np.uint8)
    same_boxes = np.array([[5, 0, 0, 0, 0, 0, 0, 0, 1], [1, 0, 3, 0, 0, 0, 0, 0, 1]], dtype=np.uint8)
    other_boxes = np.array([[1, 0, 0, 0, 4, 0, 0, 0, 0], [1, 1, 0, 0, 3, 0, 0, 0, 1],
                            [0, 0, 0, 0, 11, 0, 0, 0, 1]], dtype=np.uint8)
    achieved = np.concatenate([same_boxes, other_boxes])
    expected = np.array([1, 1, 0, 0, 0], dtype=np.float32)
    env = BoxMovingEnv(grid_size=3)
    np.testing.assert_array_equal(env.compute_reward(achieved, desired[None].repeat(5, 0), {}), expected)
    # Any leading dimensions (HER relabels (batch, k) goals at once).
    reward = compute_reward(achieved.reshape(5, 1, 9).repeat(2, 1), desired, None)
    assert reward.shape == (5, 2) and reward.dtype == np.float32
    np.testing.assert_array_equal(reward, expected[:, None].repeat(2, 1))


def test_compute_reward_on_grids_larger_than_64_cells() -> None:
    desired = np.zeros(81, dtype=np.uint8)
    desired[[0, 80]] = 1
    desired[40] = 3
    achieved = np.stack([desired, desired, desired])
    achieved[1, 40], achieved[1, 41] = 0, 3  # agent moved: same boxes
    achieved[2, 80], achieved[2, 79] = 0, 1  # a box moved
    np.testing.assert_array_equal(compute_reward(achieved, desired, None), [1.0, 1.0, 0.0])


# ------------------------------------------------------------------------------- episode ends
def test_truncation_at_episode_length() -> None:
    env = BoxMovingEnv(grid_size=3, episode_length=5)
    for _ in range(2):  # the counter restarts with every reset
        env.reset(seed=0)
        ends = [env.step(UP)[2:4] for _ in range(5)]
        assert ends == [(False, False)] * 4 + [(False, True)]


def test_no_termination_on_success_by_default() -> None:
    env = BoxMovingEnv(grid_size=3, episode_length=3)
    start(env, np.array([[10, 0, 0], [0, 3, 0], [0, 0, 0]], dtype=np.int8))
    assert [env.step(LEFT)[1:4] for _ in range(3)] == [(1.0, False, False)] * 2 + [(1.0, False, True)]


def test_terminate_on_success() -> None:
    env = BoxMovingEnv(grid_size=3, terminate_on_success=True)
    start(env, np.array([[2, 0, 0], [0, 0, 0], [0, 0, 4]], dtype=np.int8))
    assert env.step(UP)[1:4] == (0.0, False, False)
    start(env, np.array([[7, 0, 0], [0, 0, 0], [0, 0, 0]], dtype=np.int8))
    assert env.step(PUT_DOWN)[1:4] == (1.0, True, False)
    # Already solved: the first step ends the episode.
    start(env, np.array([[10, 0, 0], [0, 0, 0], [0, 0, 3]], dtype=np.int8))
    assert env.step(RIGHT)[1:4] == (1.0, True, False)


def test_success_on_the_last_step_terminates_rather_than_truncates() -> None:
    env = BoxMovingEnv(grid_size=3, episode_length=2, terminate_on_success=True)
    start(env, np.array([[7, 0, 0], [0, 0, 0], [0, 0, 0]], dtype=np.int8))
    assert env.step(UP)[1:4] == (0.0, False, False)
    assert env.step(PUT_DOWN)[1:4] == (1.0, True, False)


# ----------------------------------------------------------------------- observation and goal
def test_remove_targets_table() -> None:
    codes = np.arange(12)
    np.testing.assert_array_equal(remove_targets(codes), [WITHOUT_TARGET[c] for c in range(12)])
    assert remove_targets(codes).dtype == np.uint8


def test_with_targets_puts_back_what_remove_targets_hid() -> None:
    codes = np.arange(12, dtype=np.int8)
    np.testing.assert_array_equal(with_targets(remove_targets(codes), HAS_TARGET[codes]), codes)
    # One target mask for a batch of observations (an episode's targets never move).
    grids = np.array([[3, 2, 10], [0, 6, 1]], dtype=np.int8)
    np.testing.assert_array_equal(with_targets(remove_targets(grids), np.array([False, True, True])),
                                  [[3, 2, 10], [0, 6, 10]])


@pytest.mark.parametrize("agent_code", AGENT_CODES)
def test_observation_hides_targets(agent_code: int) -> None:
    env = BoxMovingEnv(grid_size=3)
    cells = {(0, 0): 1, (0, 1): 2, (0, 2): 10, (1, 1): agent_code, (2, 0): 0}
    grid = balanced(cells, size=3, fillers=[(2, 2), (2, 1), (1, 0), (1, 2)])
    obs, _ = start(env, grid)
    assert set(obs) == {"observation", "achieved_goal", "desired_goal"}
    for key in ("observation", "achieved_goal"):
        assert obs[key].dtype == np.uint8 and obs[key].shape == (9,)
        np.testing.assert_array_equal(obs[key], observe(grid))
    assert obs in env.observation_space


@pytest.mark.parametrize(("grid", "goal"), [
    # agent on an empty cell; box off target -> gone from the goal, target -> box
    ([[1, 0, 2], [0, 3, 0], [10, 0, 0]], [[0, 0, 1], [0, 3, 0], [1, 0, 0]]),
    # agent starts on a target: in the goal it stands on that target's box
    ([[1, 0, 0], [0, 6, 0], [0, 0, 0]], [[0, 0, 0], [0, 5, 0], [0, 0, 0]]),
    # agent starts on a box with no target: the goal has no box there
    ([[2, 0, 0], [0, 5, 0], [0, 0, 0]], [[1, 0, 0], [0, 3, 0], [0, 0, 0]]),
    # carrying at the start: never carrying in the goal
    ([[2, 0, 0], [0, 4, 0], [0, 0, 0]], [[1, 0, 0], [0, 3, 0], [0, 0, 0]]),
    ([[0, 0, 0], [0, 7, 0], [0, 0, 0]], [[0, 0, 0], [0, 5, 0], [0, 0, 0]]),
    ([[0, 0, 0], [0, 8, 0], [0, 0, 0]], [[0, 0, 0], [0, 5, 0], [0, 0, 0]]),
    ([[2, 0, 0], [0, 9, 0], [0, 0, 0]], [[1, 0, 0], [0, 5, 0], [0, 0, 0]]),
    ([[2, 2, 0], [0, 11, 0], [0, 0, 0]], [[1, 1, 0], [0, 3, 0], [0, 0, 0]]),
])
def test_goal_is_the_solved_grid_without_targets(grid, goal) -> None:
    env = BoxMovingEnv(grid_size=3)
    obs, _ = start(env, np.array(grid, dtype=np.int8))
    expected = np.array(goal, dtype=np.uint8).reshape(-1)
    np.testing.assert_array_equal(obs["desired_goal"], expected)
    for action in (UP, PICK_UP, RIGHT, PUT_DOWN, DOWN):
        obs, reward, *_ = env.step(action)
        np.testing.assert_array_equal(obs["desired_goal"], expected)
        assert reward == env.compute_reward(obs["achieved_goal"], obs["desired_goal"], {})
