"""Invariants of the dynamics under long random play, and the layout distributions of the generators.

The invariants are checked against brute-force readings of the code grids (sets of codes written
out here), not against the env's own factored state, so the factored bookkeeping (incremental
mismatch count, carrying flag) is tested from the outside.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from envs import BoxMovingVecEnv, EnvConfig, make_task
from envs.codes import remove_targets

BOX_ON_GRID = [1, 5, 8, 9, 10, 11]
CARRYING = [4, 7, 9, 11]
TARGET = [2, 6, 7, 8, 9, 10]
AGENT = [3, 4, 5, 6, 7, 8, 9, 11]
ADJACENT = {(0, 1), (1, 0), (0, 2), (2, 0), (1, 3), (3, 1), (2, 3), (3, 2)}
DIAGONAL = {(0, 3), (3, 0), (1, 2), (2, 1)}

SETTINGS = settings(max_examples=40, deadline=None)


@st.composite
def configs(draw) -> EnvConfig:
    """Any valid configuration of either generator."""
    if draw(st.booleans()):
        n = draw(st.integers(2, 6))
        high = draw(st.integers(1, min(6, n * n - 1)))
        moving = draw(st.integers(1, min(high, n * n - high)))  # the layout needs high + moving cells
        low = draw(st.integers(1, high))
        return EnvConfig(grid_size=n, n_boxes_min=low, n_boxes_max=high, n_moving_max=moving,
                         episode_length=10_000)
    n = draw(st.sampled_from([2, 4, 6]))
    q = draw(st.integers(1, n // 2))
    return EnvConfig(grid_size=n, generator="quarters", quarter_size=q, n_boxes=draw(st.integers(1, q * q)),
                     quarter_pairs=draw(st.sampled_from(["adjacent", "diagonal"])),
                     quarter_filter=draw(st.booleans()), episode_length=10_000)


def count(grids: np.ndarray, codes: list[int]) -> np.ndarray:
    """Number of cells per grid (B, N, N) holding one of ``codes``."""
    return np.isin(grids, codes).sum(axis=(1, 2))


def solved(grids: np.ndarray) -> np.ndarray:
    """Brute force: the set of cells holding a box on the grid equals the set of target cells."""
    return np.all(np.isin(grids, BOX_ON_GRID) == np.isin(grids, TARGET), axis=(1, 2))


def goal_of(grids: np.ndarray) -> np.ndarray:
    """Expected goal observation: a box on every target, the agent on its start cell, not carrying."""
    target = np.isin(grids, TARGET)
    goal = target.astype(np.uint8)
    goal[np.isin(grids, AGENT)] = np.where(target[np.isin(grids, AGENT)], 5, 3)
    return goal.reshape(len(grids), -1)


def quarter_of(rows: np.ndarray, cols: np.ndarray, n: int, q: int) -> np.ndarray:
    """Quarter index of cells (0 TL, 1 TR, 2 BL, 3 BR), -1 outside every quarter."""
    top, bottom, left, right = rows < q, rows >= n - q, cols < q, cols >= n - q
    return np.select([top & left, top & right, bottom & left, bottom & right], [0, 1, 2, 3], -1)


def bounding_rectangle(pair: tuple[int, int], n: int, q: int) -> np.ndarray:
    """The (N, N) bool region spanned by the two quarters of ``pair``."""
    origin = {0: (0, 0), 1: (0, n - q), 2: (n - q, 0), 3: (n - q, n - q)}
    (r0, c0), (r1, c1) = origin[pair[0]], origin[pair[1]]
    region = np.zeros((n, n), dtype=bool)
    region[min(r0, r1):max(r0, r1) + q, min(c0, c1):max(c0, c1) + q] = True
    return region


# -------------------------------------------------------------------------------- invariants
@SETTINGS
@given(config=configs(), seed=st.integers(0, 2**32 - 1), n_steps=st.integers(50, 300))
def test_invariants_under_random_play(config: EnvConfig, seed: int, n_steps: int) -> None:
    n_envs = 4
    core = config.make_core(n_envs, seed)
    core.reset()
    start = core.grids()
    n_boxes = count(start, BOX_ON_GRID) + count(start, CARRYING)
    targets = np.isin(start, TARGET)
    goal = core.goal.copy()
    np.testing.assert_array_equal(goal, goal_of(start))
    actions = np.random.default_rng(seed).integers(0, 6, size=(n_steps, n_envs))
    for action in actions:
        result = core.step(action)
        grids = core.grids()
        assert np.isin(grids, range(12)).all()
        np.testing.assert_array_equal(count(grids, AGENT), 1)
        np.testing.assert_array_equal(count(grids, BOX_ON_GRID) + count(grids, CARRYING), n_boxes)
        np.testing.assert_array_equal(core.carrying, count(grids, CARRYING) == 1)
        np.testing.assert_array_equal(np.isin(grids, TARGET), targets)
        np.testing.assert_array_equal(core.observation(), remove_targets(grids.reshape(n_envs, -1)))
        np.testing.assert_array_equal(core.goal, goal)
        np.testing.assert_array_equal(result.success, solved(grids))
        np.testing.assert_array_equal(result.reward, solved(grids).astype(np.float32))


@settings(max_examples=15, deadline=None)
@given(config=configs(), seed=st.integers(0, 2**32 - 1))
def test_vec_env_observations_rewards_and_goals(config: EnvConfig, seed: int) -> None:
    """The SB3 front reports what the grid shows; goals change only when an episode restarts."""
    env = BoxMovingVecEnv(3, seed=seed, **{**config.kwargs(), "episode_length": 17})
    obs = env.reset()
    actions = np.random.default_rng(seed).integers(0, 6, size=(120, 3))
    for action in actions:
        goal = obs["desired_goal"]
        obs, rewards, dones, infos = env.step(action)
        grids = env.core.grids()
        np.testing.assert_array_equal(obs["observation"], remove_targets(grids.reshape(3, -1)))
        np.testing.assert_array_equal(obs["achieved_goal"], obs["observation"])
        running = ~dones
        np.testing.assert_array_equal(obs["desired_goal"][dones], goal_of(grids)[dones])
        np.testing.assert_array_equal(obs["desired_goal"][running], goal[running])
        np.testing.assert_array_equal(rewards[running], solved(grids)[running])
        for i in np.flatnonzero(dones):
            terminal = infos[i]["terminal_observation"]
            np.testing.assert_array_equal(terminal["desired_goal"], goal[i])
            assert rewards[i] == float(infos[i]["is_success"])


# ------------------------------------------------------------------------------ default generator
def start_grids(config: EnvConfig, k: int, seed: int = 0) -> np.ndarray:
    core = config.make_core(k, seed)
    core.reset()
    return core.grids()


@pytest.mark.parametrize(("low", "high", "moving"), [(1, 4, 2), (3, 3, 2), (2, 3, 3), (4, 4, 1)])
def test_default_generator_counts(low: int, high: int, moving: int) -> None:
    k = 4000
    grids = start_grids(EnvConfig(grid_size=5, n_boxes_min=low, n_boxes_max=high, n_moving_max=moving), k)
    assert count(grids, CARRYING).sum() == 0
    n = count(grids, BOX_ON_GRID)
    assert set(np.unique(n)) == set(range(low, high + 1))
    frequencies = np.bincount(n - low) / k
    np.testing.assert_allclose(frequencies, 1 / (high - low + 1), atol=0.03)
    n_fixed = np.maximum(0, n - moving)
    np.testing.assert_array_equal(count(grids, TARGET), n)
    # Pre-placed boxes sit on their targets; the moving boxes and empty targets use distinct cells.
    np.testing.assert_array_equal(count(grids, [8, 10]), n_fixed)
    np.testing.assert_array_equal(count(grids, [1, 5]), n - n_fixed)
    np.testing.assert_array_equal(count(grids, [2, 6]), n - n_fixed)


def test_default_generator_places_agent_and_boxes_uniformly() -> None:
    k = 5000
    grids = start_grids(EnvConfig(grid_size=5, n_boxes=2), k, seed=1).reshape(k, -1)
    agent_cells = np.bincount(np.isin(grids, AGENT).argmax(axis=1), minlength=25) / k
    np.testing.assert_allclose(agent_cells, 1 / 25, atol=0.012)
    np.testing.assert_allclose(np.isin(grids, BOX_ON_GRID).mean(axis=0), 2 / 25, atol=0.02)
    np.testing.assert_allclose(np.isin(grids, TARGET).mean(axis=0), 2 / 25, atol=0.02)
    # The agent is drawn independently of boxes and targets: it may start on either.
    assert {3, 5, 6}.issubset(np.unique(grids))


@pytest.mark.parametrize(("split", "pre_placed"), [("train", 1), ("test", 0)])
def test_few_to_many_task_pre_places_exactly(split: str, pre_placed: int) -> None:
    grids = start_grids(make_task("few_to_many", 5, 3, 1).config(split), 2000, seed=2)
    np.testing.assert_array_equal(count(grids, BOX_ON_GRID), 3)
    np.testing.assert_array_equal(count(grids, [8, 10]), pre_placed)


# ----------------------------------------------------------------------------- quarters generator
@pytest.mark.parametrize(("n", "q", "n_boxes"), [(4, 2, 1), (6, 3, 3), (6, 2, 4), (6, 1, 1)])
@pytest.mark.parametrize("split", ["train", "test"])
def test_quarters_placement_and_pairs(n: int, q: int, n_boxes: int, split: str) -> None:
    k = 3000
    config = make_task("quarters", n, n_boxes, quarter_size=q, quarter_filter=True).config(split)
    core = config.make_core(k, seed=3)
    core.reset()
    grids = core.grids()
    rows, cols = np.divmod(np.arange(n * n), n)
    quarter = quarter_of(rows, cols, n, q)
    flat = grids.reshape(k, -1)
    box_q, target_q, agent_q = [
        np.where(np.isin(flat, codes), quarter, 99) for codes in (BOX_ON_GRID, TARGET, AGENT)]
    box_quarter, target_quarter = box_q.min(axis=1), target_q.min(axis=1)
    # All boxes and the agent in one quarter, all targets in one other quarter.
    np.testing.assert_array_equal(np.where(np.isin(flat, BOX_ON_GRID), quarter, box_quarter[:, None]),
                                  box_quarter[:, None].repeat(n * n, 1))
    np.testing.assert_array_equal(np.where(np.isin(flat, TARGET), quarter, target_quarter[:, None]),
                                  target_quarter[:, None].repeat(n * n, 1))
    np.testing.assert_array_equal(agent_q.min(axis=1), box_quarter)
    assert (box_quarter >= 0).all() and (target_quarter >= 0).all()
    np.testing.assert_array_equal(count(grids, BOX_ON_GRID), n_boxes)
    np.testing.assert_array_equal(count(grids, TARGET), n_boxes)
    pairs = list(zip(box_quarter.tolist(), target_quarter.tolist()))
    expected = ADJACENT if split == "train" else DIAGONAL
    assert set(pairs) == expected
    frequencies = np.array([pairs.count(p) for p in sorted(expected)]) / k
    np.testing.assert_allclose(frequencies, 1 / len(expected), atol=0.03)
    # Boxes and agent cover their whole quarter (uniform placement).
    assert np.isin(flat, BOX_ON_GRID).any(axis=0)[quarter >= 0].all()
    assert np.isin(flat, AGENT).any(axis=0)[quarter >= 0].all()
    assert not np.isin(flat, BOX_ON_GRID + TARGET + AGENT).any(axis=0)[quarter < 0].any()
    # Allowed region: the bounding rectangle of the two quarters in training, everything in test.
    for i in range(0, k, 97):
        region = bounding_rectangle(pairs[i], n, q) if split == "train" else np.ones((n, n), dtype=bool)
        np.testing.assert_array_equal(core.allowed[i].reshape(n, n), region)


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), q=st.sampled_from([2, 3]))
def test_quarters_train_truncates_exactly_when_leaving_the_region(seed: int, q: int) -> None:
    n = 6
    task = make_task("quarters", n, 1, quarter_size=q, episode_length=10_000, quarter_filter=True)
    core = task.train.make_core(8, seed)
    core.reset()
    allowed = core.allowed.copy()
    actions = np.random.default_rng(seed).integers(0, 4, size=(100, 8))
    for action in actions:
        result = core.step(action)
        agent = np.isin(core.grids().reshape(8, -1), AGENT).argmax(axis=1)
        np.testing.assert_array_equal(result.truncated, ~allowed[np.arange(8), agent])


def pairs_of(grids: np.ndarray, q: int) -> list[tuple[int, int]]:
    """(box quarter, target quarter) of start grids (B, N, N)."""
    n = grids.shape[1]
    flat = grids.reshape(len(grids), -1)
    first_box = np.isin(flat, BOX_ON_GRID).argmax(axis=1)
    first_target = np.isin(flat, TARGET).argmax(axis=1)
    box_quarter = quarter_of(*np.divmod(first_box, n), n, q)
    target_quarter = quarter_of(*np.divmod(first_target, n), n, q)
    return list(zip(box_quarter.tolist(), target_quarter.tolist()))


@pytest.mark.parametrize("config", [
    make_task("quarters", 6, 2, quarter_size=2, episode_length=10_000).test,
    make_task("quarters", 6, 2, quarter_size=2, episode_length=10_000).train,
    EnvConfig(grid_size=6, generator="quarters", n_boxes=2, quarter_filter=False, episode_length=10_000),
], ids=["test-split", "train-split", "adjacent-unfiltered"])
def test_unfiltered_quarters_never_truncate(config: EnvConfig) -> None:
    n, q, k = config.grid_size, config.level.quarter_size, 64
    core = config.make_core(k, seed=4)
    core.reset()
    assert core.allowed.all()
    rectangles = np.stack([bounding_rectangle(p, n, q).reshape(-1) for p in pairs_of(core.grids(), q)])
    left = np.zeros(k, dtype=bool)
    for action in np.random.default_rng(4).integers(0, 4, size=(300, k)):
        assert not core.step(action).truncated.any()
        left |= ~rectangles[np.arange(k), core.agent]
    # Diagonal pairs span the whole grid; adjacent ones are left, yet nothing truncates.
    assert left.any() == (config.level.pairs == "adjacent")


def test_quarters_single_env_ends_on_the_step_leaving_the_region() -> None:
    env = make_task("quarters", 4, 1, quarter_filter=True).make_env("train")
    grid = np.zeros((4, 4), dtype=np.int8)
    grid[0, 0], grid[0, 3] = 1, 2
    grid[1, 1] = 3  # box quarter TL, target quarter TR: the region is the top two rows
    region = bounding_rectangle((0, 1), 4, 2)
    env.reset(options={"grid": grid, "allowed_region": region})
    assert env.step(3)[3] is False  # right: still inside
    assert env.step(1)[3] is True  # down: leaves the region
