"""``sb3-stitch analyze`` on really trained runs: every section, the model-based ones included, and seeded."""

from __future__ import annotations

import pandas as pd
import pytest
import yaml

from sb3_stitch.cli import main

from algo_fixtures import TINY_CONFIG


@pytest.fixture(scope="module")
def trained_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("e2e")
    conf = root / "tiny.yml"
    conf.write_text(yaml.safe_dump({"default": TINY_CONFIG}))
    for seed in (0, 1):
        assert main(["train", "--conf", str(conf), "--run-dir", str(root / "runs"), "--seed", str(seed),
                     "--eval-episodes", "4", "--no-progress-bar"]) == 0
    return root


def test_analyze_writes_the_model_based_sections_of_trained_runs_reproducibly(trained_runs, capsys):
    outs = [trained_runs / "report_a", trained_runs / "report_b"]
    for out in outs:
        assert main(["analyze", str(trained_runs / "runs"), "--out", str(out), "--episodes", "6",
                     "--reps", "100", "--value-states", "50", "--seed", "3"]) == 0
    text = (outs[0] / "report.md").read_text()
    assert "Skipped sections" not in text
    for table in ("rollout_episodes", "critic_values", "stitching_labels", "final_summary"):
        assert (outs[0] / f"{table}.csv").is_file(), table
    episodes = pd.read_csv(outs[0] / "rollout_episodes.csv")
    assert len(episodes) == 2 * 2 * 6  # runs x splits x episodes
    for table in ("rollout_episodes", "critic_values", "stitching_labels"):
        pd.testing.assert_frame_equal(pd.read_csv(outs[0] / f"{table}.csv"),
                                      pd.read_csv(outs[1] / f"{table}.csv"))
