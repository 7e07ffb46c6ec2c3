"""Agents read at equal train success (``analysis.train_matched``): the first evaluation reaching a level."""

from __future__ import annotations

import pandas as pd
import pytest

from analysis.runs import load_runs
from analysis.train_matched import at_train_level, train_matched_table
from test_experiments import fake_record

CURVES = {  # seed: train and test success at 100, 200, 300 and 400 env steps
    0: {"train": [0.1, 0.3, 0.6, 0.7], "test": [0.0, 0.1, 0.3, 0.6]},
    1: {"train": [0.2, 0.55, 0.8, 0.9], "test": [0.1, 0.2, 0.6, 0.8]},
    2: {"train": [0.0, 0.1, 0.2, 0.2], "test": [0.0, 0.0, 0.1, 0.1]},  # never reaches 0.5
}


@pytest.fixture
def records(tmp_path):
    for seed, curve in CURVES.items():
        fake_record(tmp_path, "crl", "default", curve, seed)
    return tmp_path


def test_each_run_is_read_where_its_train_success_first_reaches_the_level(records):
    first = at_train_level(load_runs(records), 0.5).set_index("seed")
    assert first.index.tolist() == [0, 1]  # seed 2 never gets there
    # Seed 0 crosses 0.5 two thirds of the way from (200 steps: 0.3 / 0.1) to (300: 0.6 / 0.3), seed 1
    # six sevenths of the way from (100: 0.2 / 0.1) to (200: 0.55 / 0.2).
    assert first["timesteps"].tolist() == pytest.approx([200 + 100 * 2 / 3, 100 + 100 * 6 / 7])
    assert first["train"].tolist() == pytest.approx([0.5, 0.5])
    assert first["test"].tolist() == pytest.approx([0.1 + 0.2 * 2 / 3, 0.1 + 0.1 * 6 / 7])
    low = at_train_level(load_runs(records), 0.2).set_index("seed")
    # Seed 1's first evaluation is already at 0.2: read as it is; seed 2 reaches 0.2 exactly at 300.
    assert low["timesteps"].tolist() == pytest.approx([150, 100, 300])
    assert low["test"].tolist() == pytest.approx([0.05, 0.1, 0.1])


def test_the_table_says_how_many_runs_reach_each_level_and_gives_na_where_none_does(records):
    table = train_matched_table(records, levels=(0.5, 0.95), reps=200).set_index("level")
    assert table.loc[0.5, "reached"] == "2 of 3" and table.loc[0.5, "timesteps"] == 226  # median 226.2
    test = ((0.1 + 0.2 * 2 / 3) + (0.1 + 0.1 * 6 / 7)) / 2  # the IQM of two values is their mean
    assert table.loc[0.5, "train"].startswith("0.500 [")
    assert table.loc[0.5, "test"].startswith(f"{test:.3f} [")
    assert table.loc[0.95, "reached"] == "0 of 3"
    assert (table.loc[0.95, ["train", "test"]] == "n/a").all()
    assert pd.isna(table.loc[0.95, "timesteps"])


def test_a_level_outside_the_unit_interval_or_runs_without_a_test_split_are_refused(records, tmp_path):
    with pytest.raises(ValueError, match=r"level must be a train success in \(0, 1\], got 0"):
        at_train_level(load_runs(records), 0)
    fake_record(tmp_path / "train_only", "crl", "default", {"train": [0.5]})
    with pytest.raises(ValueError, match="both splits"):
        train_matched_table(tmp_path / "train_only")
