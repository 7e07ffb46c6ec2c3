"""The MC-target diagnostic: exact laws of the relabeled returns on planner datasets."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from analysis.datasets import make_dataset
from analysis.mc_targets import COLUMNS, main, mc_target_table
from envs import make_task
from sb3_stitch.common.datasets import read_dataset

TASK = make_task("quarters", grid_size=4, n_boxes=1)


@pytest.fixture(scope="module")
def expert(tmp_path_factory) -> Path:
    return make_dataset(TASK, "expert", 60, tmp_path_factory.mktemp("datasets") / "expert", seed=1)


def test_an_episodes_own_goal_returns_one_discounted_hit(expert):
    """Expert episodes end when their goal is reached, so its return is gamma ** k with k < the episode's
    length: never zero, never above 1."""
    table = mc_target_table(expert, goal_mixture={"env": 1.0}, n_rows=2_000, seed=0).set_index("source")
    assert list(table.index) == ["env", "all"]
    env = table.loc["env"]
    assert env.rows == 1.0 and env.zero == 0.0 and env.above_1 == 0.0
    assert env.goal_box_carried == 0.0  # the goal layout has its box on the target
    # Rows are uniform over transitions; the one at step t of an episode of length L returns gamma^(L-1-t).
    lengths = read_dataset(expert).episodes.lengths
    exact = np.mean(np.concatenate([0.99 ** np.arange(length) for length in lengths]))
    assert env.mean_target == pytest.approx(exact, abs=0.005)
    assert env.max_target == pytest.approx(1.0)  # the last transition of an episode


def test_future_goals_are_always_reached_and_carried_layouts_recur(expert):
    """A future goal is a later state of the same episode, so its return is positive; in a 1-box task
    every carrying state shares the empty board, which recurs and returns more than one hit."""
    table = mc_target_table(expert, n_rows=4_000, seed=0).set_index("source")
    assert list(table.index) == ["future", "random", "all"]
    assert list(table.reset_index().columns) == list(COLUMNS)
    np.testing.assert_allclose(table.loc[["future", "random"], "rows"].sum(), 1.0)
    future = table.loc["future"]
    assert future.zero == 0.0
    assert future.goal_box_carried > 0.3 and future.above_1 > 0.3
    assert future.max_target <= 1 / (1 - 0.99)


def test_the_table_is_reproducible_and_the_cli_prints_it(expert, capsys):
    first = mc_target_table(expert, n_rows=500, seed=3)
    assert first.equals(mc_target_table(expert, n_rows=500, seed=3))
    assert main([str(expert), "--rows", "500"]) == 0
    assert "goal_box_carried" in capsys.readouterr().out


def test_bad_input_is_named(expert, tmp_path, capsys):
    with pytest.raises(ValueError, match="n_rows"):
        mc_target_table(expert, n_rows=0)
    assert main([str(tmp_path / "missing")]) == 2
    assert "error" in capsys.readouterr().err
