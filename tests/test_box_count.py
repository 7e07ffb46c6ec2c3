"""Issue 31's box-count table and figure (``analysis.box_count``, ``analysis.plots``), on fabricated
records."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from analysis import plots
from analysis.box_count import box_count_ranking, box_count_summary, box_count_table, task_setting
from sb3_stitch.common.run_state import COMPLETE, write_run_state
from sb3_stitch.runs import write_config

SETTINGS = {"no_stitching-g4-b4": 0, "few_to_many-g4-b4-m1": 1, "few_to_many-g4-b4-m3": 3}


def box_record(root: Path, algo: str, task: str, seed: int, train: float, test: float, label: str,
               coverage: float) -> Path:
    """A record with one final evaluation and the record.json figures the table reads."""
    run_dir = root / algo / task / "default" / f"seed_{seed}"
    run_dir.mkdir(parents=True)
    write_config(run_dir, {"algo": algo, "task_id": task, "critic": "small", "variant": "default",
                           "seed": seed, "n_timesteps": 100})
    pd.DataFrame([{"timesteps": 100, "split": split, "metric": "success", "value": value}
                  for split, value in (("train", train), ("test", test), ("gap", train - test))]
                 ).to_csv(run_dir / "evaluations.csv", index=False)
    write_run_state(run_dir, COMPLETE, 100, 100)
    split = {"success": test, "left_support": 0.0, "off_support_fraction": 0.0, "success_stayed": None,
             "success_left": None, "greedy_success": 0.0, "greedy_failures_looping": None}
    (run_dir / "record.json").write_text(json.dumps({
        "run": {"algo": algo, "task_id": task, "variant": "default", "seed": seed, "n_timesteps": 100},
        "support": {"n_states": 10, "coverage": coverage, "n_reachable": 10},
        "test_setup": {"label": label, "closed_fraction": 1.0 if label == "closed" else 0.5},
        "splits": {"test": split}}))
    (run_dir / "episodes.csv").write_text("split,episode,success,first_off_step,first_success_step\n")
    return run_dir


def test_the_boxes_on_target_come_from_the_task():
    assert task_setting("no_stitching-g4-b4") == {"grid_size": 4, "n_boxes": 4, "n_on_target": 0}
    assert task_setting("few_to_many-g5-b4-m2") == {"grid_size": 5, "n_boxes": 4, "n_on_target": 2}
    with pytest.raises(ValueError, match="regimes"):
        task_setting("quarters-g6-b1")


@pytest.fixture
def records(tmp_path) -> Path:
    """DQN-TD on three settings, its test success falling with the boxes on target; CRL on one; 3 seeds.
    The last setting is open on one seed only."""
    for seed in range(3):
        for task, n in SETTINGS.items():
            label = "open" if n == 3 and seed == 0 else "closed"
            box_record(tmp_path, "gcdqn_td", task, seed, train=1.0, test=1.0 - 0.2 * n, label=label,
                       coverage=0.9 - 0.1 * n)
        box_record(tmp_path, "crl", "few_to_many-g4-b4-m1", seed, 0.8, 0.5, "closed", 0.6)
    return tmp_path


def test_the_box_count_table_has_a_row_per_agent_and_boxes_on_target(records):
    summary = box_count_summary(records, reps=100)
    table = box_count_table(records, summary)
    dqn = table[table["algo"] == "gcdqn_td"]
    assert dqn["n_on_target"].tolist() == [0, 1, 3]
    assert dqn["gap"].tolist()[2].startswith("0.600 [")  # train 1.0 - test 0.4
    assert dqn["test_label"].tolist() == ["closed", "closed", "mixed"]
    assert dqn["support_coverage"].tolist() == pytest.approx([0.9, 0.8, 0.6])
    assert dqn["test_closed_fraction"].tolist() == pytest.approx([1.0, 1.0, 0.833], abs=1e-3)
    assert table.loc[table["algo"] == "crl", "n_seeds"].tolist() == [3]
    fig = plots.plot_by_n_on_target(summary)
    assert [ax.get_title() for ax in fig.axes[:2]] == ["crl, 4x4", "gcdqn_td, 4x4"]
    (gap,) = [bars.lines[0] for bars in fig.axes[1].containers if bars.get_label() == "gap (train - test)"]
    assert list(gap.get_xdata()) == [0, 1, 3] and list(gap.get_ydata()) == pytest.approx([0.0, 0.2, 0.6])


def test_tasks_of_one_grid_with_different_box_counts_are_refused(records):
    box_record(records, "gcdqn_td", "few_to_many-g4-b3-m1", 0, 1.0, 0.5, "closed", 1.0)
    with pytest.raises(ValueError, match="one box count"):
        box_count_summary(records, reps=50)


def test_the_ranking_gives_dqn_tds_lead_where_both_agents_ran(records):
    """CRL ran with 1 on target only: one comparison per split there, DQN-TD's test success 0.8 against
    CRL's 0.5 and its gap 0.2 against 0.3 (every seed alike, so the CI is the point)."""
    box_record(records, "crl", "few_to_many-g4-b4-m1", 3, 0.8, 0.3, "closed", 0.6)  # a weaker fourth seed
    ranking = box_count_ranking(records, reps=200)
    assert ranking[["n_on_target", "split", "comparison", "n_seeds"]].values.tolist() == [
        [1, "test", "gcdqn_td - crl", "3 / 4"], [1, "gap", "gcdqn_td - crl", "3 / 4"]]
    test, gap = ranking.itertuples()
    assert test.difference == pytest.approx(0.3) and test.ci_low == pytest.approx(0.3)
    # CRL's IQM is 0.5 (the middle two of four); a resample with 3 or 4 draws of the weak seed (5% of
    # them) takes it to 0.3, so the 97.5% end is DQN-TD's lead of 0.5.
    assert test.ci_high == pytest.approx(0.5)
    assert gap.difference == pytest.approx(-0.1)
    with pytest.raises(ValueError, match="reference 'gcdqn_mc' has no records"):
        box_count_ranking(records, reference="gcdqn_mc")
