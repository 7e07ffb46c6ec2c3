"""analysis.horizon: success of trained runs at other episode lengths, and its table over seeds."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pandas as pd
import pytest
import yaml

from algo_fixtures import TINY_CONFIG
from analysis import horizon, playback, plots, records
from analysis.planner import optimal_lengths, optimal_plans_from
from analysis.stats import iqm_ci
from envs import SPLITS
from envs.codes import Action
from envs.tasks import task_from_id
from sb3_stitch.cli import main as cli_main
from sb3_stitch.common.evaluation import split_seed
from sb3_stitch.common.rollouts import rollout
from sb3_stitch.common.run_state import INTERRUPTED, write_run_state

TASK = "few_to_many-g3-b2-m1"


@pytest.fixture(scope="module")
def runs_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("horizon")
    conf = root / "tiny.yml"
    conf.write_text(yaml.safe_dump({"default": TINY_CONFIG}))
    assert cli_main(["train", "--conf", str(conf), "--task", "few_to_many", "--grid-size", "3",
                     "--n-boxes", "2", "--run-dir", str(root / "runs"), "--eval-freq", "200",
                     "--eval-episodes", "4", "--no-progress-bar"]) == 0
    return root / "runs"


def optimal_policy(obs: dict[str, np.ndarray]) -> np.ndarray:
    """The planner's first action, replanned every step; once solved, a harmless move up."""
    plans = optimal_plans_from(obs["observation"], obs["desired_goal"])
    first = plans.actions[:, 0] if plans.actions.shape[1] else np.full(len(plans.lengths), -1)
    return np.where(plans.lengths > 0, first, Action.UP).astype(np.int64)


def half_optimal_policy(obs: dict[str, np.ndarray]) -> np.ndarray:
    """Optimal on the episodes whose goal has an even code sum, idle on the others: some succeed."""
    even = obs["desired_goal"].astype(np.int64).sum(axis=1) % 2 == 0
    return np.where(even, optimal_policy(obs), Action.UP)


def test_rows_at_the_tasks_own_length_repeat_the_records_success(runs_root, tmp_path, monkeypatch, capsys):
    (run_dir,) = list(runs_root.glob("*/*/seed_0"))
    stopped = tmp_path / "runs" / "crl" / TASK / "seed_0"  # an interrupted run is left out, and said so
    shutil.copytree(run_dir, stopped)
    write_run_state(stopped, INTERRUPTED, 200, 400)
    monkeypatch.setattr(playback, "load_model", lambda run_dir: half_optimal_policy)  # records' too
    df = horizon.success_by_episode_length([runs_root, tmp_path / "runs"], lengths=(2, 100))
    assert f"left out: {stopped} is interrupted" in capsys.readouterr().err
    assert list(df.columns) == list(horizon.COLUMNS) and len(df) == 2 * len(SPLITS)
    assert set(df["algo"]) == {"gcdqn_td"} and set(df["task"]) == {TASK} and set(df["variant"]) == {"default"}
    record_dir = records.export_record(run_dir, tmp_path / "record")
    record = json.loads((record_dir / records.RECORD_FILE).read_text())
    for split in SPLITS:
        own = df.query("episode_length == 100 and split == @split")["success"].item()
        assert 0 < own < 1 and own == record["splits"][split]["success"]


def test_an_optimal_policy_succeeds_exactly_where_the_time_limit_allows_its_plan(runs_root, monkeypatch):
    monkeypatch.setattr(playback, "load_model", lambda run_dir: optimal_policy)
    lengths = (2, 4, 8, 12, 100)
    df = horizon.success_by_episode_length(runs_root, lengths=lengths, n_episodes=64)
    task = task_from_id(TASK)
    for split in SPLITS:
        starts = rollout(optimal_policy, task.config(split), 64, split_seed(horizon.DEFAULT_SEED, split))
        needed = optimal_lengths(starts.init_grids)
        assert starts.success.all()  # at the task's own 100 steps every plan fits
        for length in lengths:
            success = df.query("episode_length == @length and split == @split")["success"].item()
            assert success == pytest.approx((needed <= length).mean())
    # The limits cut through the tasks: each split has a length where some but not all plans fit.
    assert df[(df["success"] > 0) & (df["success"] < 1)]["split"].nunique() == len(SPLITS)


def test_the_table_gives_iqm_and_ci_over_seeds_with_the_gap_taken_per_seed():
    train, test = np.array([0.9, 0.8, 0.85, 0.7, 0.95]), np.array([0.3, 0.5, 0.2, 0.6, 0.4])
    rows = [{"task": "quarters-g6-b4", "algo": "gcdqn_td", "variant": "default", "episode_length": length,
             "seed": seed, "split": split, "success": values[seed] + (length == 200) * 0.05}
            for length in (100, 200) for seed in range(5)
            for split, values in (("train", train), ("test", test))]
    table = horizon.episode_length_table(pd.DataFrame(rows), reps=500)
    assert list(table["episode_length"]) == [100, 200] and list(table["seeds"]) == [5, 5]
    first = table.iloc[0]
    for column, values in (("train", train), ("test", test), ("gap", train - test)):
        point, low, high = (float(part) for part in first[column].replace("[", "").replace(",", "")
                            .rstrip("]").split())
        assert point == pytest.approx(iqm_ci(values, reps=500)[0], abs=5e-4)
        assert low <= point <= high and low < high
    assert table.iloc[1]["train"].startswith(f"{iqm_ci(train + 0.05, reps=500)[0]:.3f} [")
    with pytest.raises(ValueError, match="'seed'"):
        horizon.episode_length_table(pd.DataFrame(rows).drop(columns="seed"))
    with pytest.raises(ValueError, match="several rows of one run and split"):  # e.g. two critic sizes
        horizon.episode_length_table(pd.concat([pd.DataFrame(rows), pd.DataFrame(rows[:1])]))
    with pytest.raises(ValueError, match=r"both splits for its gap; some lack \['test'\]"):
        horizon.episode_length_table(pd.DataFrame(rows[:-1]))


def test_bad_lengths_and_paths_get_clear_errors(runs_root, tmp_path, capsys):
    with pytest.raises(ValueError, match="episode_length must be a positive integer, got 0"):
        horizon.success_by_episode_length(runs_root, lengths=(100, 0))
    with pytest.raises(SystemExit):
        horizon.main([str(runs_root), "--out", str(tmp_path / "out.csv"), "--lengths", "100", "0"])
    assert "argument --lengths: must be a positive integer, got 0" in capsys.readouterr().err
    with pytest.raises(ValueError, match="at least one episode length"):
        horizon.success_by_episode_length(runs_root, lengths=())
    assert horizon.main([str(tmp_path / "nowhere"), "--out", str(tmp_path / "out.csv")]) == 2
    assert "nowhere" in capsys.readouterr().err
    out = tmp_path / "lengths" / "out.csv"
    assert horizon.main([str(runs_root), "--out", str(out), "--lengths", "100", "--episodes", "4"]) == 0
    assert len(pd.read_csv(out)) == len(SPLITS) and f"{len(SPLITS)} row(s) written" in capsys.readouterr().out


def test_the_figure_draws_each_agents_train_and_test_iqm_against_steps_per_episode():
    share = {"train": 0.9, "test": 0.6}  # success = share * length / 400 for every seed
    rows = pd.DataFrame([{"task": "quarters-g6-b4", "algo": algo, "variant": "default",
                          "episode_length": length, "seed": seed, "split": split,
                          "success": share[split] * length / 400}
                         for algo in ("crl", "gcdqn_td") for length in (100, 200, 400) for seed in range(3)
                         for split in SPLITS])
    ax = plots.plot_success_by_episode_length(rows, reps=100).axes[0]
    lines = {line.get_label(): line for line in ax.get_lines()}
    assert set(lines) == {f"{algo} {split}" for algo in ("crl", "gcdqn_td") for split in SPLITS}
    np.testing.assert_array_equal(lines["crl test"].get_xdata(), [100, 200, 400])
    np.testing.assert_allclose(lines["crl test"].get_ydata(), [0.15, 0.3, 0.6])
    assert lines["crl train"].get_linestyle() == "-" and lines["crl test"].get_linestyle() == "--"
    with pytest.raises(ValueError, match="episode_length"):
        plots.plot_success_by_episode_length(rows.drop(columns="episode_length"))
