"""Coverage, off-support statistics, the (state, goal) view, closed vs open, optimality and rollouts.

Supports are built by hand, so every expected figure follows from the test's own construction.
"""

from __future__ import annotations

import dataclasses
from itertools import product

import numpy as np
import pytest

from analysis.measures import (CLOSED_THRESHOLD, EXAMPLE_FIELDS, closed_vs_open, coverage,
                               critic_rank_correlation, ends_in_loop, episode_table, example_episodes,
                               failures_looping, left_while_solving, off_support, optimality_ratio,
                               pair_novelty, reachable_state_count, reachable_states, state_count,
                               state_distances)
from analysis.planner import optimal_lengths, optimal_plans
from envs import EnvConfig, make_task
from envs.keys import state_keys
from sb3_stitch.common.rollouts import Rollouts, rollout
from sb3_stitch.common.support import SupportIndex

OBSERVATION_CODES = (0, 1, 3, 4, 5, 11)
BOXES_OF_CODE = {0: 0, 1: 1, 3: 0, 4: 1, 5: 1, 11: 2}  # boxes on the cell plus a carried one


def brute_force_state_count(grid_size: int, n_boxes: int) -> int:
    """Count every assignment of observation codes to cells with one agent and ``n_boxes`` boxes."""
    total = 0
    for cells in product(OBSERVATION_CODES, repeat=grid_size**2):
        if sum(code >= 3 for code in cells) == 1 and sum(BOXES_OF_CODE[c] for c in cells) == n_boxes:
            total += 1
    return total


class PlanPolicy:
    """Plays each episode's optimal plan (found from the start grids at the first call), then stays put."""

    def __init__(self) -> None:
        self.actions: np.ndarray | None = None
        self.t = 0

    def start(self, grids: np.ndarray) -> None:
        self.actions, self.t = optimal_plans(grids).actions, 0

    def __call__(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        column = self.actions[:, self.t] if self.t < self.actions.shape[1] else np.full(len(self.actions), -1)
        self.t += 1
        return np.where(column >= 0, column, 5).astype(np.int64)  # put down, not carrying: a no-op


def plan_rollouts(config: EnvConfig, n_episodes: int, seed: int) -> Rollouts:
    core = config.make_core(n_episodes, seed)
    core.reset()
    policy = PlanPolicy()
    policy.start(core.grids())
    return rollout(policy, config, n_episodes, seed)


# ------------------------------------------------------------------------------------ coverage
@pytest.mark.parametrize("grid_size, n_boxes", [(2, 1), (2, 2), (2, 3)])
def test_state_count_equals_brute_force_enumeration(grid_size: int, n_boxes: int) -> None:
    assert state_count(grid_size, n_boxes, n_boxes) == brute_force_state_count(grid_size, n_boxes)


@pytest.mark.parametrize("config", [EnvConfig(grid_size=3, n_boxes_min=1, n_boxes_max=2),
                                    EnvConfig(grid_size=3, n_boxes=3, n_moving_max=1),
                                    EnvConfig(grid_size=4, n_boxes=2)],
                         ids=["3x3-1to2", "3x3-3-few", "4x4-2"])
def test_closed_form_equals_enumeration_through_the_core(config: EnvConfig) -> None:
    reachable = reachable_states(config)
    assert len(reachable) == reachable_state_count(config)
    assert len(reachable) == state_count(config.grid_size, config.level.n_boxes_min, config.level.n_boxes_max)


def test_filtered_quarters_reach_the_hand_counted_states() -> None:
    # 4x4, one box, regions are half grids: a box in a quarter lies in two halves, and with the step
    # that leaves a half (observed, then truncated) the agent reaches every cell but the opposite
    # corner: 16 box cells x 15 agent cells, plus the 16 cells where the agent carries the box.
    train = make_task("quarters", 4, 1, quarter_filter=True).train
    assert reachable_state_count(train) == 16 * 15 + 16
    assert reachable_state_count(make_task("quarters", 4, 1).test) == state_count(4, 1, 1)
    # Without the filter (the paper's set-up) training reaches every state of the grid.
    assert reachable_state_count(make_task("quarters", 4, 1).train) == state_count(4, 1, 1)


def test_coverage_counts_reachable_visited_states() -> None:
    config = EnvConfig(grid_size=3, n_boxes=1)
    reachable = reachable_states(config)
    support = SupportIndex(3)
    support.states.add(reachable[::3])
    result = coverage(support, config)
    assert result.n_reachable == 90 and result.n_visited == len(reachable[::3])
    assert result.fraction == pytest.approx(len(reachable[::3]) / 90)
    quarters = make_task("quarters", 4, 1, quarter_filter=True).train
    support = SupportIndex(4)
    support.states.add(reachable_states(quarters)[:100])
    assert coverage(support, quarters).fraction == pytest.approx(100 / 256)


def test_enumeration_refuses_large_or_terminating_set_ups() -> None:
    with pytest.raises(ValueError, match="max_states"):
        reachable_states(make_task("quarters", 6, 4).train, max_states=1000)
    with pytest.raises(ValueError, match="terminate_on_success"):
        reachable_states(EnvConfig(grid_size=3, n_boxes=1, terminate_on_success=True))
    with pytest.raises(ValueError, match="grid_size"):
        coverage(SupportIndex(5), EnvConfig(grid_size=3, n_boxes=1))


# ---------------------------------------------------------------------------------- rollouts
def test_rollouts_of_optimal_plans() -> None:
    config = make_task("few_to_many", 4, 2, 1, episode_length=20).test
    rollouts = plan_rollouts(config, 16, seed=4)
    optimal = optimal_lengths(rollouts.init_grids)
    assert rollouts.states.shape == (16, 21, 16) and rollouts.actions.shape == (16, 20)
    np.testing.assert_array_equal(rollouts.first_success, optimal)
    assert rollouts.success.all() and (rollouts.lengths == 20).all()
    np.testing.assert_array_equal(optimality_ratio(rollouts), 1.0)
    np.testing.assert_array_equal(rollouts.rewards.sum(axis=1), 21 - optimal)  # solved from there on
    distances = state_distances(rollouts)
    np.testing.assert_array_equal(distances[:, 0], optimal)
    np.testing.assert_array_equal(distances[np.arange(16), optimal], 0)


def test_rollouts_freeze_after_termination_and_accept_predict_objects() -> None:
    config = make_task("no_stitching", 3, 1, episode_length=30).test
    terminating = EnvConfig.from_kwargs(**{**config.kwargs(), "terminate_on_success": True})
    rollouts = plan_rollouts(terminating, 8, seed=2)
    np.testing.assert_array_equal(rollouts.lengths, rollouts.first_success)
    for e in range(8):
        end = rollouts.lengths[e]
        assert (rollouts.actions[e, end:] == -1).all()
        assert (rollouts.states[e, end:] == rollouts.states[e, end]).all()
    assert rollouts.step_mask().sum() == (rollouts.lengths + 1).sum()

    class Model:
        def predict(self, obs, deterministic=False):
            assert deterministic
            return np.zeros(len(obs["observation"]), dtype=np.int64), None

    still = rollout(Model(), config, 3, seed=0, deterministic=True)
    assert (still.actions == 0).all()
    with pytest.raises(ValueError, match="policy"):
        rollout(object(), config, 3, seed=0)


# ------------------------------------------------------------------------------- off-support
def scripted_rollouts(grid_size: int = 3) -> Rollouts:
    """Two recorded 3-step episodes of a box-free walk, with the goal and success set by hand."""
    cells = grid_size**2
    states = np.zeros((2, 4, cells), dtype=np.uint8)
    for e, path in enumerate([(0, 1, 2, 2), (0, 3, 6, 7)]):
        states[e, np.arange(4), list(path)] = 4  # the agent carries the only box
    goals = np.zeros((2, cells), dtype=np.uint8)
    goals[:, 8], goals[:, 0] = 1, 3
    return Rollouts(states, goals, np.zeros((2, 3), np.int8), np.zeros((2, 3), np.float32),
                    np.array([3, 2]), np.array([-1, -1]), np.array([True, False]),
                    np.zeros((2, grid_size, grid_size), np.int8))


def test_off_support_statistics_on_a_hand_built_support() -> None:
    rollouts = scripted_rollouts()
    support = SupportIndex(3)
    support.add(rollouts.states[0])  # episode 0 entirely
    support.add(rollouts.states[1, :2])  # episode 1 leaves at step 2 (step 3 is after its end)
    stats = off_support(rollouts, support)
    assert stats.stayed.tolist() == [True, False]
    assert stats.first_off_step.tolist() == [-1, 2]
    np.testing.assert_allclose(stats.off_fraction, [0.0, 1 / 3])
    assert stats.success_stayed == 1.0 and stats.success_left == 0.0
    empty = off_support(rollouts, SupportIndex(3))
    assert empty.first_off_step.tolist() == [0, 0] and np.isnan(empty.success_stayed)


def test_the_episode_table_has_each_episodes_success_and_first_steps() -> None:
    rollouts = dataclasses.replace(scripted_rollouts(),
                                   first_success=np.array([3, -1]))  # 0 solved at its end
    support = SupportIndex(3)
    support.add(rollouts.states[0])
    support.add(rollouts.states[1, :2])
    table = episode_table("test", rollouts, off_support(rollouts, support))
    assert table.to_dict("list") == {"split": ["test", "test"], "episode": [0, 1], "success": [1, 0],
                                     "off_support_fraction": [0.0, 0.3333], "first_off_step": [-1, 2],
                                     "first_success_step": [3, -1]}
    with_lengths = episode_table("test", rollouts, off_support(rollouts, support), np.array([7, 9]))
    assert list(with_lengths.columns) == [*table.columns, "optimal_length"]
    assert with_lengths["optimal_length"].tolist() == [7, 9]


def test_leaving_while_solving_is_an_off_support_visit_not_after_the_first_solved_state() -> None:
    # never left; left, never solved; left before solving; left at the solved state; left after solving
    first_off = np.array([-1, 4, 2, 5, 6])
    first_success = np.array([3, -1, 5, 5, 5])
    assert left_while_solving(first_off, first_success).tolist() == [False, True, True, True, False]


def test_examples_are_the_first_episode_of_each_kind() -> None:
    # Six 3-step episodes of a 3x3 grid; the agent (code 4) walks along a row, one row per episode pair.
    paths = [(0, 1, 2, 2), (3, 4, 5, 5), (0, 1, 2, 2), (3, 4, 5, 5), (6, 7, 8, 8), (6, 7, 8, 8)]
    states = np.zeros((6, 4, 9), dtype=np.uint8)
    for e, path in enumerate(paths):
        states[e, np.arange(4), list(path)] = 4
    init_grids = np.zeros((6, 3, 3), np.int8)
    init_grids[:, 2, 2] = 2  # a target in the corner
    rollouts = Rollouts(states, np.zeros((6, 9), np.uint8), np.zeros((6, 3), np.int8),
                        np.zeros((6, 3), np.float32), np.full(6, 3), np.array([1, -1, -1, -1, 3, 1]),
                        np.array([False, False, False, False, True, True]), init_grids)
    support = SupportIndex(3)
    support.add(states[0, :2])  # episodes 0 and 2 leave the support at step 2; 1, 3, 4 and 5 at step 0
    off = off_support(rollouts, support)
    examples = example_episodes(rollouts, off)
    assert tuple(examples) == EXAMPLE_FIELDS
    # Failures: 0 solved at step 1 and left at 2 (after solving: on support while solving), 2 left at 2,
    # 1 and 3 at 0 (never solved). Successes: 4 left before solving at 3; 5 solved at 1 after leaving at
    # 0. So: first failure that left = 1, on support while solving = 0, success that left = 4.
    assert examples["kind"].tolist() == ["failure_left", "failure_on_support", "success_left"]
    assert examples["episode"].tolist() == [1, 0, 4]
    np.testing.assert_array_equal(examples["states"], states[[1, 0, 4]])
    np.testing.assert_array_equal(examples["on_support"], off.on_support[[1, 0, 4]])
    assert examples["targets"].shape == (3, 9) and examples["targets"][:, 8].all()
    assert examples["targets"].sum() == 3
    assert examples["first_off_step"].tolist() == [0, 2, 0]
    assert examples["first_success_step"].tolist() == [-1, 1, 3]
    assert examples["success"].tolist() == [False, False, True] and examples["length"].tolist() == [3, 3, 3]
    # A kind that does not occur is left out, and no example leaves the arrays empty but well-shaped.
    solved = dataclasses.replace(rollouts, success=np.ones(6, bool), first_success=np.full(6, 3))
    assert example_episodes(solved, off)["kind"].tolist() == ["success_left"]
    everywhere = SupportIndex(3)
    everywhere.add(states.reshape(-1, 9))
    none = example_episodes(solved, off_support(solved, everywhere))
    assert none["kind"].tolist() == [] and none["states"].shape == (0, 4, 9)


def test_an_episode_ends_in_a_loop_when_its_last_states_repeat_with_period_two_at_most() -> None:
    # Episodes of a 3x3 grid, told apart by where the agent (code 4) stands at each step: frozen from
    # step 2, a two-state cycle from step 2, a three-state cycle, a walk that ends standing still for 8
    # states (the last 6 equal the state two steps before), all of 14 steps; and a 9-step episode that
    # never moves (long enough for a window of 8 at most).
    positions = [[0, 1] + [2] * 13, [0, 1] + [2, 5] * 6 + [2], [0, 1, 2] * 5,
                 [0, 1, 2, 5, 8, 7, 3] + [4] * 8, [0] * 15]
    states = np.zeros((5, 15, 9), dtype=np.uint8)
    for e, path in enumerate(positions):
        states[e, np.arange(15), path] = 4
    lengths = np.array([14, 14, 14, 14, 9])
    rollouts = Rollouts(states, np.zeros((5, 9), np.uint8), np.zeros((5, 14), np.int8),
                        np.zeros((5, 14), np.float32), lengths, np.full(5, -1), np.zeros(5, bool),
                        np.zeros((5, 3, 3), np.int8))
    assert ends_in_loop(rollouts).tolist() == [True, True, False, False, False]
    assert ends_in_loop(rollouts, window=6).tolist() == [True, True, False, True, True]
    assert ends_in_loop(rollouts, window=8)[4] and not ends_in_loop(rollouts, window=9)[4]
    with pytest.raises(ValueError, match="window must be a positive integer"):
        ends_in_loop(rollouts, window=0)
    # Among the failures only: with the first (looping) episode a success, 1 of the 4 failures loops.
    assert failures_looping(dataclasses.replace(rollouts, success=np.arange(5) == 0)) == 0.25
    assert np.isnan(failures_looping(dataclasses.replace(rollouts, success=np.ones(5, bool))))


def test_pair_novelty_on_a_hand_built_support() -> None:
    rollouts = scripted_rollouts()
    other_goal = rollouts.goals.copy()
    other_goal[:, 8], other_goal[:, 4] = 0, 1
    support = SupportIndex(3, track_pairs=True)
    support.add(rollouts.states[0, :1], other_goal[:1])  # both starts seen, with another goal
    support.add(rollouts.states[0, 3:], rollouts.goals[:1])  # the test goal seen elsewhere
    novelty = pair_novelty(rollouts, support)
    assert novelty.start_seen.all() and novelty.goal_seen.all() and not novelty.pair_seen.any()
    assert novelty.novel.all() and novelty.novel_fraction == 1.0
    support.add(rollouts.states[1, :1], rollouts.goals[1:])  # now the pair itself was trained on
    assert pair_novelty(rollouts, support).novel.tolist() == [False, False]
    with pytest.raises(ValueError, match="track_pairs"):
        pair_novelty(rollouts, SupportIndex(3))


# ---------------------------------------------------------------------------- closed vs open
def full_training_support(config: EnvConfig) -> SupportIndex:
    support = SupportIndex(config.grid_size)
    support.states.add(reachable_states(config))
    return support


def test_few_to_many_is_closed_and_two_box_quarters_open_on_full_training_support() -> None:
    few = make_task("few_to_many", 4, 3, 1)
    core = few.test.make_core(40, seed=0)
    core.reset()
    closed = closed_vs_open(core.grids(), full_training_support(few.train))
    assert closed.label == "closed" and closed.closed.all()
    quarters = make_task("quarters", 6, 2, quarter_filter=True)
    core = quarters.test.make_core(40, seed=0)
    core.reset()
    result = closed_vs_open(core.grids(), full_training_support(quarters.train))
    # Moving two boxes diagonally, some state always has the boxes in two non-adjacent quarters.
    assert result.label == "open" and not result.closed.any()


def test_closed_label_threshold() -> None:
    rollouts = plan_rollouts(make_task("no_stitching", 3, 1, episode_length=12).test, 20, seed=1)
    support = SupportIndex(3)
    support.add(rollouts.states)  # every state of the optimal plans that were played
    result = closed_vs_open(rollouts.init_grids, support)
    assert result.closed.all() and result.label == "closed" and result.threshold == CLOSED_THRESHOLD
    # Without the first episode's start state, the episodes starting there cannot be closed.
    keys = state_keys(rollouts.states)
    pruned = SupportIndex(3)
    pruned.states.add(np.unique(keys[keys != keys[0, 0]]))
    result = closed_vs_open(rollouts.init_grids, pruned)
    assert not result.closed[keys[:, 0] == keys[0, 0]].any()
    assert result.closed_fraction == result.closed.mean() < 1.0
    # 19 of 20 episodes closed: exactly the default threshold, which counts as closed.
    assert result.closed_fraction == CLOSED_THRESHOLD == 0.95 and result.label == "closed"
    assert closed_vs_open(rollouts.init_grids, pruned, threshold=result.closed_fraction).label == "closed"
    above = min(1.0, result.closed_fraction + 1e-9)
    assert closed_vs_open(rollouts.init_grids, pruned, threshold=above).label == "open"
    with pytest.raises(ValueError, match="threshold"):
        closed_vs_open(rollouts.init_grids, pruned, threshold=0.0)


# ---------------------------------------------------------------------------------- optimality
def test_optimality_ratio_and_critic_rank_correlation() -> None:
    rollouts = scripted_rollouts()
    ratio = optimality_ratio(rollouts, optimal=np.array([4, 5]))
    assert np.isnan(ratio).all()  # neither episode solved
    distances = np.array([0, 1, 2, 3, 5, 8])
    assert critic_rank_correlation(-distances * 0.3, distances) == pytest.approx(1.0)
    assert critic_rank_correlation(np.exp(distances), distances) == pytest.approx(-1.0)
    with pytest.raises(ValueError, match="same number"):
        critic_rank_correlation(np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match="one length per episode"):
        optimality_ratio(rollouts, optimal=np.array([1, 2, 3]))
