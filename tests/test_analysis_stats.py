"""IQM and bootstrap intervals (analysis.stats) on arrays whose answers are known exactly."""

import numpy as np
import pandas as pd
import pytest
import scipy.stats
from rich.console import Console

from analysis.stats import (STAT_COLUMNS, SUMMARY_KEYS, final_summary, format_summary, iqm, iqm_ci,
                            iqm_difference_ci, iqm_intervals, learning_curves, print_summary, save_table,
                            success_overview, summarize)

REPS = 300


def tidy(values_by_algo, split="test", metric="success", task="quarters-g4-b1", critic="small"):
    """A final-values table: one row per (algo, seed), the identity columns of load_runs first."""
    return pd.DataFrame([
        {"algo": algo, "task": task, "critic": critic, "variant": "default", "seed": seed, "timesteps": 1000,
         "split": split, "metric": metric, "value": value, "run_dir": f"runs/{algo}/{task}/seed_{seed}"}
        for algo, values in values_by_algo.items() for seed, value in enumerate(values)
    ])


@pytest.mark.parametrize("n", [4, 8, 12, 20])
def test_iqm_is_the_25_percent_trimmed_mean_and_the_ci_brackets_it(n):
    x = np.random.default_rng(n).random(n)
    point, low, high = iqm_ci(x, reps=REPS)
    assert iqm(x) == pytest.approx(scipy.stats.trim_mean(x, 0.25))
    assert point == pytest.approx(scipy.stats.trim_mean(x, 0.25))
    assert low <= point <= high
    assert x.min() <= low and high <= x.max()


def test_iqm_intervals_per_column_match_trim_mean_and_are_reproducible():
    scores = np.random.default_rng(0).random((8, 5))
    point, low, high = iqm_intervals(scores, reps=REPS, seed=3)
    np.testing.assert_allclose(point, scipy.stats.trim_mean(scores, 0.25, axis=0))
    assert np.all(low <= point) and np.all(point <= high)
    again = iqm_intervals(scores, reps=REPS, seed=3)
    np.testing.assert_array_equal(np.stack([point, low, high]), np.stack(again))


def test_the_difference_of_two_groups_is_bracketed_by_its_interval_and_excludes_zero_only_when_apart():
    rng = np.random.default_rng(1)
    low_group, high_group = 0.2 + 0.05 * rng.random(5), 0.6 + 0.05 * rng.random(5)
    difference, low, high = iqm_difference_ci(high_group, low_group, reps=REPS)
    assert difference == pytest.approx(iqm(high_group) - iqm(low_group))
    assert 0 < low <= difference <= high
    # The extremes of the replicates: the largest of one group against the smallest of the other.
    assert high <= high_group.max() - low_group.min() and low >= high_group.min() - low_group.max()
    assert iqm_difference_ci(low_group, high_group, reps=REPS)[2] < 0  # the sign follows the order
    overlapping = rng.random(5), rng.random(5)
    _, low, high = iqm_difference_ci(*overlapping, reps=REPS)
    assert low < 0 < high
    assert iqm_difference_ci(*overlapping, reps=REPS, seed=7) == iqm_difference_ci(*overlapping, reps=REPS,
                                                                                    seed=7)
    assert iqm_difference_ci([0.3] * 3, [0.1] * 4, reps=REPS) == pytest.approx((0.2, 0.2, 0.2))
    with pytest.raises(ValueError, match="b must be a non-empty 1-D array"):
        iqm_difference_ci([0.1, 0.2], [], reps=REPS)


def test_bootstrap_leaves_the_global_random_state_alone():
    np.random.seed(123)
    expected = np.random.random()
    np.random.seed(123)
    iqm_intervals(np.arange(8.0)[:, None], reps=50)
    assert np.random.random() == expected


def test_constant_scores_give_a_degenerate_interval():
    assert iqm_ci(np.full(5, 0.5), reps=REPS) == (0.5, 0.5, 0.5)


@pytest.mark.parametrize("kwargs, match", [
    ({"reps": 0}, "reps"), ({"reps": 2.5}, "reps"), ({"confidence": 1.5}, "confidence"),
])
def test_bad_bootstrap_parameters_are_named(kwargs, match):
    with pytest.raises(ValueError, match=match):
        iqm_intervals(np.ones((4, 1)), **kwargs)


@pytest.mark.parametrize("scores, match", [
    (np.ones(4), "matrix"), (np.ones((0, 2)), "matrix"), (np.array([[1.0], [np.nan]]), "NaN"),
])
def test_bad_score_matrices_are_rejected(scores, match):
    with pytest.raises(ValueError, match=match):
        iqm_intervals(scores, reps=10)


def test_empty_values_are_rejected():
    with pytest.raises(ValueError, match="values"):
        iqm([])


def test_summary_table_has_one_row_per_group_and_the_stat_columns():
    values = {"crl": [0.1, 0.2, 0.3, 0.4], "gcdqn_td": [0.5, 0.6, 0.7, 0.9]}
    table = summarize(tidy(values), reps=REPS)
    assert list(table.columns) == [*SUMMARY_KEYS, *STAT_COLUMNS]
    assert table["algo"].tolist() == ["crl", "gcdqn_td"]
    assert table["n_seeds"].tolist() == [4, 4]
    for (_, row), x in zip(table.iterrows(), values.values()):
        assert row["iqm"] == pytest.approx(scipy.stats.trim_mean(x, 0.25))
        assert row["mean"] == pytest.approx(np.mean(x))
        assert row["std"] == pytest.approx(np.std(x, ddof=1))
        assert row["ci_low"] <= row["iqm"] <= row["ci_high"]


def test_a_groups_interval_does_not_depend_on_the_other_runs_loaded():
    both = summarize(tidy({"crl": [0.1, 0.5, 0.3, 0.4], "cmd": [0.9, 0.2, 0.7, 0.6]}), reps=REPS)
    alone = summarize(tidy({"crl": [0.1, 0.5, 0.3, 0.4]}), reps=REPS)
    pd.testing.assert_frame_equal(both[both["algo"] == "crl"].reset_index(drop=True), alone)


def test_missing_values_are_dropped_and_an_empty_group_has_nan_statistics():
    df = pd.concat([tidy({"crl": [10.0, np.nan, 30.0]}, metric="first_success_step"),
                    tidy({"cmd": [np.nan, np.nan]}, metric="first_success_step")])
    table = summarize(df, reps=REPS).set_index("algo")
    assert table.loc["crl", "n_seeds"] == 2
    assert table.loc["crl", "iqm"] == pytest.approx(20.0)
    assert table.loc["cmd", "n_seeds"] == 0
    assert table.loc["cmd", ["iqm", "ci_low", "ci_high", "mean"]].isna().all()


def test_summarize_refuses_several_rows_per_run_in_a_group():
    df = tidy({"crl": [0.1, 0.2]})
    df = pd.concat([df, df.assign(timesteps=2000)])
    with pytest.raises(ValueError, match="final_values"):
        summarize(df, reps=REPS)
    assert len(summarize(df, by=(*SUMMARY_KEYS, "timesteps"), reps=REPS)) == 2


def test_summarize_names_missing_columns():
    with pytest.raises(ValueError, match="critic"):
        summarize(tidy({"crl": [0.1]}).drop(columns="critic"))


def test_final_summary_uses_the_last_evaluation_of_each_run():
    last = tidy({"crl": [0.2, 0.4, 0.6, 0.8]})
    df = pd.concat([last.assign(timesteps=500, value=0.0), last])
    table = final_summary(df, reps=REPS)
    assert table["mean"].item() == pytest.approx(0.5)


def test_learning_curves_have_one_row_per_step_and_split():
    final = tidy({"crl": [0.2, 0.4, 0.6]})
    df = pd.concat([final.assign(timesteps=t, split=split)
                    for t in (100, 200) for split in ("train", "test")])
    curves = learning_curves(df, reps=REPS)
    assert len(curves) == 4
    assert set(curves["timesteps"]) == {100, 200}
    with pytest.raises(ValueError, match="metric='boxes_on_target'"):
        learning_curves(df, metric="boxes_on_target")


def test_printing_and_saving_the_summary(tmp_path):
    table = pd.concat([summarize(tidy({"crl": [0.8, 0.9, 1.0]}, split=split), reps=REPS)
                       for split in ("train", "test", "gap")], ignore_index=True)
    console = Console(record=True, width=200)
    print_summary(table, title="final", console=console)
    text = console.export_text()
    assert "final" in text and "IQM [95% CI]" in text and "0.900 [" in text
    assert list(format_summary(table).columns) == [*SUMMARY_KEYS, "IQM [95% CI]", "mean", "std", "n_seeds"]
    overview = success_overview(table)
    assert list(overview.columns) == ["algo", "task", "critic", "train", "test", "gap", "n_seeds"]
    path = save_table(table, tmp_path / "tables" / "summary.csv")
    pd.testing.assert_frame_equal(pd.read_csv(path), table, check_dtype=False)


def test_printing_a_table_without_statistics_is_refused():
    with pytest.raises(ValueError, match="summarize"):
        print_summary(pd.DataFrame({"algo": ["crl"]}))
