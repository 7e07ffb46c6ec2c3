"""The tables of docs/results.md (``analysis.experiments``): the tuning choice and the experiment table
computed from records (the page's own machinery is tests/test_results_page.py's)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from algo_fixtures import TINY_CONFIG
from offline_records import fake_offline_record, offline_records
from analysis import plots
from analysis.experiments import (SUPPORT_COLUMNS, choose_settings, converged, experiment_table,
                                  length_matched, offline_table, support_table, tuning_table)
from analysis.records import export_records, load_episodes, load_records
from analysis.runs import final_values, load_runs, retained_values
from analysis.stats import iqm, markdown_table, summarize
from sb3_stitch.cli import main as cli_main
from sb3_stitch.common.run_state import COMPLETE, write_run_state
from sb3_stitch.runs import write_config

TASK = "few_to_many-g4-b3-m1"


def fake_record(root: Path, algo: str, variant: str, curve: dict[str, list[float]], seed: int = 0,
                critic: str = "small") -> Path:
    """A record directory with the given success per split at 100, 200, ... env steps."""
    run_dir = root / algo / TASK / critic / variant / f"seed_{seed}"
    run_dir.mkdir(parents=True)
    steps = 100 * len(next(iter(curve.values())))
    write_config(run_dir, {"algo": algo, "task_id": TASK, "critic": critic, "variant": variant, "seed": seed,
                           "n_timesteps": steps})
    rows = [{"timesteps": 100 * (i + 1), "split": split, "metric": "success", "value": value}
            for split, values in curve.items() for i, value in enumerate(values)]
    pd.DataFrame(rows).to_csv(run_dir / "evaluations.csv", index=False)
    write_run_state(run_dir, COMPLETE, steps, steps)
    return run_dir


def test_each_agent_keeps_its_best_final_train_success_ties_to_the_faster_learner(tmp_path):
    fake_record(tmp_path, "crl", "lr1e-3_dot", {"train": [0.0, 0.2, 0.5]})
    fake_record(tmp_path, "crl", "lr1e-3_l2", {"train": [0.4, 0.5, 0.5]})  # ties on final, higher mean
    fake_record(tmp_path, "crl", "lr3e-4_l2", {"train": [0.0, 0.0, 0.1]})
    fake_record(tmp_path, "gcdqn_td", "lr1e-3_tau0.05", {"train": [0.0, 0.0, 0.0]})
    fake_record(tmp_path, "gcdqn_td", "lr3e-4_tau0.05", {"train": [0.0, 0.0, 0.0]})  # all tied: the first
    fake_record(tmp_path, "gcdqn_td", "lr3e-4_tau0.005", {"train": [0.0, 0.0, 0.0]})
    table = tuning_table(tmp_path)
    assert list(table.columns) == ["agent", "setting", "final_train_success", "mean_train_success",
                                   "timesteps", "chosen"]
    chosen = table[table["chosen"]].set_index("agent")["setting"].to_dict()
    assert chosen == {"crl": "lr1e-3_l2", "gcdqn_td": "lr1e-3_tau0.05"}
    row = table[(table["agent"] == "crl") & (table["setting"] == "lr1e-3_dot")].iloc[0]
    assert row["final_train_success"] == 0.5 and row["mean_train_success"] == pytest.approx(0.7 / 3)


def test_a_tuning_study_needs_one_seed_per_trial_and_equal_trials_per_agent(tmp_path):
    fake_record(tmp_path / "seeds", "crl", "lr1e-3_dot", {"train": [0.5]}, seed=0)
    fake_record(tmp_path / "seeds", "crl", "lr1e-3_dot", {"train": [0.1]}, seed=1)
    with pytest.raises(ValueError, match="one seed per trial"):
        tuning_table(tmp_path / "seeds")
    fake_record(tmp_path / "unequal", "crl", "lr1e-3_dot", {"train": [0.5]})
    fake_record(tmp_path / "unequal", "crl", "lr1e-3_l2", {"train": [0.5]})
    fake_record(tmp_path / "unequal", "gcdqn_td", "lr1e-3_tau0.05", {"train": [0.5]})
    with pytest.raises(ValueError, match="same number of trials.*'crl': 2, 'gcdqn_td': 1"):
        tuning_table(tmp_path / "unequal")


def test_a_tuning_study_that_saw_the_test_split_is_refused(tmp_path):
    fake_record(tmp_path, "crl", "lr1e-3_dot", {"train": [0.5], "test": [0.4]})
    with pytest.raises(ValueError, match="train split only"):
        tuning_table(tmp_path)


def test_convergence_compares_the_end_with_80_percent_of_the_budget(tmp_path):
    for seed in range(3):
        fake_record(tmp_path, "rising", "default", {"train": [0.1 * i for i in range(11)]}, seed)
        fake_record(tmp_path, "flat", "default", {"train": [min(0.2 * i, 0.9) for i in range(11)]}, seed)
        fake_record(tmp_path, "zero", "default", {"train": [0.0] * 10 + [0.02]}, seed)
        fake_record(tmp_path, "late", "default", {"train": [0.0] * 10 + [0.03]}, seed)
    table = converged(load_runs(tmp_path)).set_index("algo")
    assert table["converged"].to_dict() == {"rising": "no", "flat": "yes", "zero": "never learned",
                                            "late": "no"}
    assert table.loc["rising", "train_at_80"] == pytest.approx(0.8)  # the evaluation at 800 of 1,000 steps


def test_an_agent_keeps_the_choice_of_the_first_study_that_tells_its_settings_apart(tmp_path):
    spec = tmp_path / "spec.yml"
    spec.write_text("axes: {variant: {a: {}, b: {}}}\n")
    own, proxy = tmp_path / "own", tmp_path / "proxy"
    fake_record(own, "crl", "a", {"train": [0.02]})  # at chance on the experiment's task
    fake_record(own, "crl", "b", {"train": [0.01]})
    fake_record(own, "gcdqn_td", "a", {"train": [0.3]})  # informative there
    fake_record(own, "gcdqn_td", "b", {"train": [0.5]})
    fake_record(proxy, "crl", "a", {"train": [0.4]})
    fake_record(proxy, "crl", "b", {"train": [0.6]})
    fake_record(proxy, "gcdqn_td", "a", {"train": [1.0]})
    fake_record(proxy, "gcdqn_td", "b", {"train": [0.9]})
    chosen = choose_settings([(spec, own), (spec, proxy)]).set_index("agent")
    assert chosen.loc["crl", "setting"] == "b" and chosen.loc["crl", "study"] == str(proxy)
    assert chosen.loc["gcdqn_td", "setting"] == "b" and chosen.loc["gcdqn_td", "study"] == str(own)
    # A single study's choice stands even where nothing clears chance.
    assert choose_settings([(spec, own)]).set_index("agent").loc["crl", "setting"] == "a"
    fake_record(tmp_path / "other", "crl", "a", {"train": [0.5]})
    with pytest.raises(ValueError, match="the same agents"):
        choose_settings([(spec, own), (spec, tmp_path / "other")])


@pytest.fixture(scope="module")
def records(tmp_path_factory) -> Path:
    """Records of three seeds of a tiny GCDQN-TD run on Few-to-Many 3x3."""
    root = tmp_path_factory.mktemp("experiment")
    conf = root / "tiny.yml"
    conf.write_text(yaml.safe_dump({"default": TINY_CONFIG}))
    for seed in range(3):
        assert cli_main(["train", "--conf", str(conf), "--task", "few_to_many", "--grid-size", "3",
                         "--n-boxes", "2", "--run-dir", str(root / "runs"), "--eval-freq", "100",
                         "--eval-episodes", "8", "--seed", str(seed), "--no-progress-bar"]) == 0
    export_records(root / "runs", root / "records", n_episodes=8)
    return root / "records"


def test_the_experiment_table_holds_iqm_intervals_greedy_success_and_convergence(records):
    table = experiment_table(records, reps=200)
    assert list(table.columns) == ["task", "algo", "train", "test", "gap", "retained", "n_seeds",
                                   "greedy train", "greedy test", "greedy test stuck", "train_at_80",
                                   "converged"]
    (row,) = table.itertuples(index=False)
    assert row.algo == "gcdqn_td" and row.n_seeds == 3
    df = load_runs(records)
    final = df[(df["timesteps"] == df["timesteps"].max()) & (df["metric"] == "success")]
    for split in ("train", "test", "gap"):
        expected = iqm(final.loc[final["split"] == split, "value"].to_numpy())
        assert getattr(row, split).startswith(f"{expected:.3f} [")
    by_seed = final.pivot(index="seed", columns="split", values="value")
    learned = by_seed[by_seed["train"] > 0]
    shares = (learned["test"] / learned["train"]).to_numpy()
    assert len(learned) > 0 and row.retained.startswith(f"{iqm(shares):.3f} [")
    assert row.task == "few_to_many-g3-b2-m1"
    assert 0.0 <= row._7 <= 1.0 and 0.0 <= row._8 <= 1.0  # greedy train / test IQM
    looping = load_records(records).query("split == 'test'")["greedy_failures_looping"]
    assert looping.notna().any() and row._9 == pytest.approx(looping.mean(), abs=5e-4)
    assert experiment_table(iter([records]), reps=200).equals(table)  # an iterable is read once


def test_the_share_kept_at_test_is_per_seed_and_leaves_out_seeds_that_learned_nothing(tmp_path):
    shares = {0: (0.8, 0.4), 1: (0.5, 0.5), 2: (0.4, 0.1), 3: (0.0, 0.0)}  # seed: (train, test)
    for seed, (train, test) in shares.items():
        fake_record(tmp_path, "crl", "default",
                    {"train": [0.1, train], "test": [0.0, test], "gap": [0.1, train - test]}, seed)
    final = final_values(load_runs(tmp_path))
    retained = retained_values(final).set_index("seed")
    assert set(retained["split"]) == {"retained"} and retained["timesteps"].eq(200).all()
    assert retained["value"].iloc[:3].tolist() == pytest.approx([0.5, 1.0, 0.25])
    assert np.isnan(retained.loc[3, "value"])  # 0 of 0: nothing learned, nothing to keep
    summary = summarize(retained_values(final), reps=200).iloc[0]
    assert summary["iqm"] == pytest.approx(iqm(np.array([0.5, 1.0, 0.25]))) and summary["n_seeds"] == 3
    with pytest.raises(ValueError, match="one metric"):
        retained_values(pd.concat([final, final.assign(metric="boxes_on_target")]))


def test_the_experiment_table_refuses_to_mix_critic_sizes(tmp_path):
    fake_record(tmp_path, "gcdqn_td", "default", {"train": [1.0], "test": [0.5], "gap": [0.5]})
    fake_record(tmp_path, "gcdqn_td", "default", {"train": [1.0], "test": [0.5], "gap": [0.5]}, seed=1,
                critic="big")
    with pytest.raises(ValueError, match="gcdqn_td on few_to_many-g4-b3-m1 has records of 2 critic sizes"):
        experiment_table(tmp_path)


def test_the_support_table_of_trained_runs_holds_valid_shares(records):
    table = support_table(records)
    assert list(table.columns) == ["task", "algo", *SUPPORT_COLUMNS.values()]
    (row,) = table.to_dict("records")
    assert 0 < row["train support coverage"] <= 1 and 0 <= row["test episodes closed"] <= 1
    assert row["test set-up"] in ("closed", "open")
    assert 0 <= row["test episodes leaving support"] <= 1


def with_episodes(run_dir: Path, test_episodes: list[tuple[int, int, int]], coverage: float, label: str,
                  closed_fraction: float) -> None:
    """Give a fake record its ``record.json`` and a test-split ``episodes.csv``.

    ``test_episodes``: (success, first off-support step, first solved step) per episode, -1 for never.
    """
    config = yaml.safe_load((run_dir / "config.yml").read_text())
    run = {key: config.get(key) for key in ("algo", "task_id", "variant", "seed", "n_timesteps")}
    success, first_off, first_solved = (np.array(column) for column in zip(*test_episodes))
    (run_dir / "record.json").write_text(json.dumps({
        "run": run, "support": {"n_states": 10, "coverage": coverage, "n_reachable": 10},
        "test_setup": {"label": label, "closed_fraction": closed_fraction},
        "splits": {"test": {"success": success.mean(), "left_support": 0.0, "off_support_fraction": 0.0,
                            "success_stayed": None, "success_left": None, "greedy_success": 0.0,
                            "greedy_failures_looping": None}}}))
    pd.DataFrame({"split": "test", "episode": range(len(test_episodes)), "success": success,
                  "off_support_fraction": np.where(first_off < 0, 0.0, 0.5), "first_off_step": first_off,
                  "first_success_step": first_solved}).to_csv(run_dir / "episodes.csv", index=False)


def test_the_support_table_splits_failures_by_whether_they_left_the_support(tmp_path):
    # Seed 0: a success on support, a success that left at step 20 after it was solved at 15, a failure
    # that left at step 4. Seed 1: a success that left at step 9 before it was solved at 12, failures on
    # support and leaving at step 6. Pooled: 6 episodes, 3 successes, 4 left.
    first = fake_record(tmp_path, "gcdqn_td", "default", {"train": [1.0], "test": [0.5]}, seed=0)
    with_episodes(first, [(1, -1, 7), (1, 20, 15), (0, 4, -1)], coverage=1.0, label="closed",
                  closed_fraction=1.0)
    second = fake_record(tmp_path, "gcdqn_td", "default", {"train": [1.0], "test": [0.5]}, seed=1)
    with_episodes(second, [(1, 9, 12), (0, -1, -1), (0, 6, -1)], coverage=0.5, label="open",
                  closed_fraction=0.8)
    with_episodes(fake_record(tmp_path, "crl", "default", {"train": [0.4], "test": [0.0]}),
                  [(0, -1, -1)], coverage=1.0, label="open", closed_fraction=0.8)
    table = support_table(tmp_path).set_index("algo")
    row = table.loc["gcdqn_td"]
    assert row["train support coverage"] == 0.75 and row["test episodes closed"] == 0.9
    assert (row["test success"] == 0.5
            and row["test episodes leaving support"] == pytest.approx(4 / 6, abs=1e-3))
    assert row["failures that left support"] == pytest.approx(2 / 3, abs=1e-3)
    # Of the two successes that left, only seed 1's did so before it was solved.
    assert row["successes that left support before solved"] == pytest.approx(1 / 3, abs=1e-3)
    # Episodes that left have off-support fraction 0.5 (with_episodes): successes 2 of 3, failures 2 of 3.
    assert row["off-support share of states, successes"] == pytest.approx(1 / 3, abs=1e-3)
    assert row["off-support share of states, failures"] == pytest.approx(1 / 3, abs=1e-3)
    # Left while solving: seed 0's failure, seed 1's success and failure that left; seed 0's success that
    # left after it was solved stayed while solving.
    assert row["test success, stayed while solving"] == pytest.approx(2 / 3, abs=1e-3)
    assert row["test success, left while solving"] == pytest.approx(1 / 3, abs=1e-3)
    assert row["first off-support step of failures (median)"] == 5.0
    assert row["first off-support step of successes, while solving (median)"] == 9.0  # seed 0's left after
    assert row["test set-up"] == "mixed"  # one seed closed, one open
    # No episode of crl left the support: the shares among those that left are undefined, not zero.
    assert np.isnan(table.loc["crl", "test success, left while solving"])
    assert table.loc["crl", "test set-up"] == "open"


def test_an_episode_left_before_solved_unless_it_was_solved_before_its_first_off_support_state(tmp_path):
    # (success, first off-support step, first solved step): a success whose solved state is its first
    # off-support state (a tie: it left while solving), a failure solved at 10 and lost that left at
    # 30, a success that left at 3 and was solved at 8, a failure solved and lost on support, a failure
    # never solved that left at 7.
    episodes = [(1, 5, 5), (0, 30, 10), (1, 3, 8), (0, -1, 12), (0, 7, -1)]
    record = fake_record(tmp_path, "gcdqn_td", "default", {"train": [1.0], "test": [0.4]})
    with_episodes(record, episodes, coverage=1.0, label="closed", closed_fraction=1.0)
    table = load_episodes(tmp_path)
    assert table["left_support"].tolist() == [True, True, True, False, True]
    assert table["left_before_solved"].tolist() == [True, False, True, False, True]
    # A record exported before first solved steps were recorded is refused with what to do.
    stale = pd.read_csv(record / "episodes.csv").drop(columns="first_success_step")
    stale.to_csv(record / "episodes.csv", index=False)
    with pytest.raises(ValueError, match=r"lacks \['first_success_step'\].*re-export"):
        load_episodes(tmp_path)


def test_the_support_table_needs_records_with_a_test_split(tmp_path):
    run_dir = fake_record(tmp_path, "crl", "lr1e-3_dot", {"train": [0.5]})
    with pytest.raises(FileNotFoundError, match="record.json"):  # a run folder that is not a record
        support_table(tmp_path)
    with_episodes(run_dir, [(1, -1, 3)], coverage=1.0, label="closed", closed_fraction=1.0)
    record = json.loads((run_dir / "record.json").read_text())
    record["splits"] = {"train": record["splits"]["test"]}  # a tuning record: the train split only
    (run_dir / "record.json").write_text(json.dumps(record))
    with pytest.raises(ValueError, match="no test split"):
        support_table(tmp_path)


def test_markdown_tables_format_numbers_flags_and_missing_values():
    table = pd.DataFrame({"agent": ["a", "b"], "x": [0.12345, np.nan], "ok": [True, False]})
    assert markdown_table(table).splitlines() == ["| agent | x | ok |", "|---|---|---|",
                                                  "| a | 0.123 | yes |", "| b | n/a | no |"]


def cells(split: str, *lengths: tuple[int, int, int]) -> pd.DataFrame:
    """Episodes of one split: ``(optimal length, episodes, successes)`` per length, for two seeds alike."""
    rows = [(length, int(i < wins)) for length, n, wins in lengths for i in range(n)]
    one = pd.DataFrame(rows, columns=["optimal_length", "success"]).assign(split=split)
    return pd.concat([one.assign(seed=0), one.assign(seed=1)], ignore_index=True)


def test_length_matching_compares_the_splits_at_the_lengths_both_have():
    # Train: length 5, 10 episodes all solved; length 6, 20 half solved. Test: length 6, 10 with 3 solved;
    # length 7, 10 all solved; length 9, 9 episodes (too few to count). Per seed; two seeds alike.
    train = cells("train", (5, 10, 10), (6, 20, 10))
    test = cells("test", (6, 10, 3), (7, 10, 10), (9, 9, 9))
    row = length_matched(pd.concat([train, test]).assign(task="quarters-g6-b1", algo="crl")).iloc[0]
    assert row["train"] == pytest.approx(20 / 30) and row["test"] == pytest.approx(22 / 29)
    assert row["train_length"] == 6.0 and row["test_length"] == 7.0
    assert row["shared"] == pytest.approx(10 / 29)  # only length 6 is shared
    assert row["matched_train"] == pytest.approx(0.5) and row["matched_test"] == pytest.approx(0.3)
    assert row["matched_gap"] == pytest.approx(0.2) == row["matched_gap_test_mix"]
    # With length 5 shared too (20 test episodes, half solved), the two mixes weigh the lengths
    # differently: train's 10 : 20, test's 20 : 10.
    test = cells("test", (5, 20, 10), (6, 10, 3), (7, 10, 10))
    row = length_matched(pd.concat([train, test]).assign(task="quarters-g6-b1", algo="crl")).iloc[0]
    assert row["matched_gap"] == pytest.approx((10 * 1.0 + 20 * 0.5) / 30 - (10 * 0.5 + 20 * 0.3) / 30)
    test_mix = (20 * 1.0 + 10 * 0.5) / 30 - (20 * 0.5 + 10 * 0.3) / 30
    assert row["matched_gap_test_mix"] == pytest.approx(test_mix)
    # Both seeds alike: the per-seed IQM is the pooled gap, with a CI of zero width.
    assert row["n_seeds"] == 2 and row["matched_gap_seeds"] == "0.300 [0.300, 0.300]"
    # No shared length: no matched figures. Records without optimal lengths are refused by name.
    apart = pd.concat([train, cells("test", (7, 10, 10))]).assign(task="quarters-g6-b1", algo="crl")
    row = length_matched(apart).iloc[0]
    assert np.isnan(row["matched_gap"]) and row["matched_gap_seeds"] == "n/a" and row["n_seeds"] == 0
    episodes = pd.concat([train, test]).assign(task="quarters-g6-b1", algo="crl")
    with pytest.raises(ValueError, match="optimal_length.*re-export"):
        length_matched(episodes.drop(columns="optimal_length"))
    with pytest.raises(ValueError, match="needs episodes of both splits"):
        length_matched(episodes[episodes["split"] == "train"])


def test_the_offline_table_gives_success_and_critic_ranks_per_task_dataset_and_agent(tmp_path):
    table = offline_table(offline_records(tmp_path), reps=200)
    assert list(table.columns) == ["task", "dataset", "agent", "train", "test", "gap", "n_seeds",
                                   "rank train", "rank test"]
    rows = table.set_index(["dataset", "agent"])
    assert sorted(rows.index) == [("expert", "gcbc"), ("expert", "gcdqn_mc"), ("noisy", "gcdqn_mc")]
    expert = rows.loc[("expert", "gcdqn_mc")]
    assert expert["n_seeds"] == 3 and expert["task"] == TASK
    halves = [0.45, 0.35, 0.4]
    for column, values in (("train", [0.9, 0.7, 0.8]), ("test", halves), ("gap", halves),
                           ("rank train", [0.8, 0.6, 0.7]), ("rank test", [0.3, 0.1, 0.2])):
        assert expert[column].startswith(f"{iqm(np.array(values)):.3f} [")
    assert rows.loc[("noisy", "gcdqn_mc"), "rank test"] == "0.900 [0.900, 0.900]"
    assert rows.loc[("expert", "gcbc"), ["rank train", "rank test"]].tolist() == ["n/a", "n/a"]


def test_the_offline_table_refuses_online_runs_and_two_variants_in_one_row(tmp_path):
    fake_record(tmp_path / "online", "gcdqn_td", "default", {"train": [0.5], "test": [0.2]})
    with pytest.raises(ValueError, match="online run .*names no dataset"):
        offline_table(tmp_path / "online")
    root = offline_records(tmp_path / "offline")
    other = fake_offline_record(root / "lr", "gcbc", "expert", 1, {"train": 0.5, "test": 0.1},
                                {"train": None, "test": None})
    config = yaml.safe_load((other / "config.yml").read_text())
    write_config(other, {**config, "variant": "offline_expert_small_lr"})
    with pytest.raises(ValueError, match="gcbc on the expert datasets has records of 2 variants"):
        offline_table(root)


def test_offline_curves_are_drawn_against_updates(tmp_path):
    offline = load_runs(offline_records(tmp_path / "offline"))
    online = load_runs(fake_record(tmp_path / "online", "gcdqn_td", "default",
                                   {"train": [0.5], "test": [0.2]}))
    assert plots.steps_label(offline) == "gradient updates"
    assert plots.steps_label(online) == "environment steps"
    assert plots.steps_label(online.drop(columns="run_dir")) == "environment steps"  # a table without runs
    assert plots.steps_label(pd.concat([online, offline])) == ("environment steps (online) or gradient "
                                                               "updates (offline)")
    figure = plots.plot_learning_curves(offline)
    assert {ax.get_xlabel() for ax in figure.axes if ax.get_title()} == {"gradient updates"}
