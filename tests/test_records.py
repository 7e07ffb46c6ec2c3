"""Run records (``analysis.records``): what is committed of a finished run, and that it reads back.

Two tiny runs are trained once per module through ``sb3-stitch train``: one evaluated on both splits,
one (a tuning run) on the train split alone.
"""

from __future__ import annotations

import importlib.util
import json
import shutil
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
import yaml
from scipy.stats import spearmanr

from algo_fixtures import TINY_CONFIG
from analysis.measures import EXAMPLE_KINDS, failures_looping, visited_pairs
from analysis.planner import optimal_lengths, optimal_lengths_from
from analysis.playback import TrainedRun, critic_values
from analysis.records import (COPIED_FILES, DEFAULT_SEED, EPISODES_FILE, EXAMPLES_FILE, PROBE_PAIRS,
                              RECORD_FILE, critic_probe, export_record, export_records, load_episodes,
                              load_examples, load_records, main, training_cost)
from analysis.runs import RUN_KEYS, load_model, load_runs
from envs.tasks import make_task, task_from_id
from sb3_stitch import GCBC
from sb3_stitch.cli import main as cli_main
from sb3_stitch.common.evaluation import evaluate_stitching, split_seed
from sb3_stitch.common.rollouts import rollout
from sb3_stitch.common.run_state import INTERRUPTED, write_run_state

EPISODES = 12


@pytest.fixture(scope="module")
def runs_root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("records")
    conf = root / "tiny.yml"
    conf.write_text(yaml.safe_dump({"default": TINY_CONFIG}))
    common = ["train", "--conf", str(conf), "--task", "few_to_many", "--grid-size", "3", "--n-boxes", "2",
              "--run-dir", str(root / "runs"), "--eval-freq", "200", "--eval-episodes", "4",
              "--no-progress-bar"]
    assert cli_main(common) == 0
    assert cli_main([*common, "--variant", "tuning", "--eval-splits", "train"]) == 0
    return root / "runs"


def run_of(root: Path, variant: str | None = None) -> Path:
    base = root / "gcdqn_td" / "few_to_many-g3-b2-m1"
    return (base / variant if variant else base) / "seed_0"


def test_a_record_holds_the_copied_files_and_the_measured_figures(runs_root, tmp_path):
    run_dir = run_of(runs_root)
    record_dir = export_record(run_dir, tmp_path / "record", n_episodes=EPISODES)
    assert sorted(p.name for p in record_dir.iterdir()) == sorted([*COPIED_FILES, RECORD_FILE, EPISODES_FILE,
                                                                   EXAMPLES_FILE])
    for name in COPIED_FILES:
        assert (record_dir / name).read_bytes() == (run_dir / name).read_bytes()
    record = json.loads((record_dir / RECORD_FILE).read_text())
    episodes = pd.read_csv(record_dir / EPISODES_FILE)
    assert len(episodes) == 2 * EPISODES and set(episodes["split"]) == {"train", "test"}
    for split, figures in record["splits"].items():
        rows = episodes[episodes["split"] == split]
        assert figures["success"] == pytest.approx(rows["success"].mean())
        assert figures["left_support"] == pytest.approx((rows["first_off_step"] >= 0).mean())
        assert figures["off_support_fraction"] == pytest.approx(rows["off_support_fraction"].mean(), abs=1e-4)
        assert 0.0 <= figures["greedy_success"] <= 1.0
        # A share of the greedy failures; None (JSON for nan) only when greedy solved every episode.
        assert (figures["greedy_failures_looping"] is None) == (figures["greedy_success"] == 1.0)
        assert figures["greedy_failures_looping"] is None or 0.0 <= figures["greedy_failures_looping"] <= 1.0
        # An episode that never left the support has no first off-support step and no off-support state.
        stayed = rows["first_off_step"] < 0
        assert (rows.loc[stayed, "off_support_fraction"] == 0).all()
        assert (rows.loc[~stayed, "off_support_fraction"] > 0).all()
        # Solved at the end means solved at some step after the start; never solved means a failure.
        assert (rows.loc[rows["success"] == 1, "first_success_step"] > 0).all()
        assert (rows.loc[rows["first_success_step"] < 0, "success"] == 0).all()
    assert record["test_setup"]["label"] in ("closed", "open")
    # Each episode's optimal solution length, from the planner, for the length-matched gap.
    for split in ("train", "test"):
        starts = rollout(load_model(run_dir), task_from_id(record["run"]["task_id"]).config(split), EPISODES,
                         split_seed(DEFAULT_SEED, split)).init_grids
        np.testing.assert_array_equal(episodes.loc[episodes["split"] == split, "optimal_length"],
                                      optimal_lengths(starts))
    # Greedy figures: the greedy evaluation's success, and the loops among the greedy failures only.
    model, task = load_model(run_dir), task_from_id(record["run"]["task_id"])
    greedy_evaluation = evaluate_stitching(model, task, EPISODES, DEFAULT_SEED, deterministic=True)
    for split, figures in record["splits"].items():
        greedy = rollout(model, task.config(split), EPISODES, split_seed(DEFAULT_SEED, split),
                         deterministic=True)
        assert figures["greedy_success"] == greedy_evaluation[split].success
        looping = failures_looping(greedy)
        assert figures["greedy_failures_looping"] == (None if np.isnan(looping) else pytest.approx(looping))
    assert 0 < record["support"]["coverage"] <= 1 and record["support"]["n_states"] > 0
    assert record["run"] == {"algo": "gcdqn_td", "task_id": "few_to_many-g3-b2-m1", "variant": None,
                             "seed": 0, "n_timesteps": 400}


def test_the_training_cost_sums_the_elapsed_time_of_every_process_of_a_run(runs_root, tmp_path):
    # Started at step 0, checkpointed at 100 (10 s), killed later; the resume cut the log back to the
    # checkpoint and went on from step 100, its clock from 0. Evaluation and closing rows have no time.
    rows = [(100, 10, 0), ("", "", ""), (200, 40, 100), (300, 90, 100), ("", "", "")]
    lines = ["time/total_timesteps,time/time_elapsed,time/process_start,train/loss"]
    lines += [f"{steps},{elapsed},{start},0.5" for steps, elapsed, start in rows]
    (tmp_path / "progress.csv").write_text("\n".join(lines) + "\n")
    assert training_cost(tmp_path) == {"wall_s": 100.0, "processes": 2, "timesteps": 300,
                                       "timesteps_per_s": pytest.approx(3.0)}
    # Without the start column (older logs) only a drop of the elapsed time shows a new process.
    old = "time/total_timesteps,time/time_elapsed\n100,10\n200,300\n300,40\n400,90\n"
    (tmp_path / "progress.csv").write_text(old)
    assert training_cost(tmp_path)["wall_s"] == 390.0 and training_cost(tmp_path)["processes"] == 2
    for text in ("train/loss\n0.3\n", ""):  # no timed row; a log opened before its first row
        (tmp_path / "progress.csv").write_text(text)
        assert training_cost(tmp_path) is None
    assert training_cost(tmp_path / "nowhere") is None
    run_dir = run_of(runs_root)
    record = json.loads((export_record(run_dir, tmp_path / "record", n_episodes=4) / RECORD_FILE).read_text())
    assert record["training"] == training_cost(run_dir) and record["training"]["timesteps"] == 400
    assert record["training"]["processes"] == 1 and record["training"]["wall_s"] >= 0
    assert "time/process_start" in pd.read_csv(run_dir / "progress.csv").columns
    table = load_records(tmp_path / "record")
    assert (table["train_wall_s"] == record["training"]["wall_s"]).all()


def test_examples_are_whole_test_episodes_of_the_records_rollouts(runs_root, tmp_path):
    run_dir = run_of(runs_root)
    record_dir = export_record(run_dir, tmp_path / "record", n_episodes=EPISODES)
    examples = load_examples(record_dir)
    assert len(examples) >= 1 and set(examples["kind"]) <= set(EXAMPLE_KINDS)
    assert list(examples.columns[:5]) == list(RUN_KEYS)
    # The same Boltzmann rollouts as the test rows of episodes.csv: each example is the first of its kind.
    model, task = load_model(run_dir), task_from_id("few_to_many-g3-b2-m1")
    test = rollout(model, task.config("test"), EPISODES, split_seed(DEFAULT_SEED, "test"))
    episodes = load_episodes(record_dir).query("split == 'test'")
    kinds = {"failure_left": (episodes["success"] == 0) & episodes["left_before_solved"],
             "failure_on_support": (episodes["success"] == 0) & ~episodes["left_before_solved"],
             "success_left": (episodes["success"] == 1) & episodes["left_before_solved"]}
    assert sorted(examples["kind"]) == sorted(kind for kind, mask in kinds.items() if mask.any())
    for row in examples.itertuples():
        assert row.episode == episodes.loc[kinds[row.kind], "episode"].min()
        np.testing.assert_array_equal(row.states, test.states[row.episode])
        assert row.first_off_step == episodes["first_off_step"].iloc[row.episode]
        assert row.on_support[max(row.first_off_step, 0)] == (row.first_off_step < 0)
        assert row.targets.sum() == 2  # two boxes, two targets
    # A tuning record has no test split, hence no examples; asking for them says why.
    tuning = export_record(run_of(runs_root, "tuning"), tmp_path / "tuning", n_episodes=EPISODES)
    assert not (tuning / EXAMPLES_FILE).exists()
    with pytest.raises(FileNotFoundError, match="lacks examples.npz.*re-export"):
        load_examples(tuning)


def test_a_record_reads_back_as_a_complete_run(runs_root, tmp_path):
    run_dir = run_of(runs_root)
    record_dir = export_record(run_dir, tmp_path / "record", n_episodes=EPISODES)
    from_run = load_runs(run_dir).drop(columns="run_dir")
    from_record = load_runs(record_dir).drop(columns="run_dir")
    pd.testing.assert_frame_equal(from_run, from_record)
    assert from_record["complete"].all()


def test_a_tuning_record_never_measures_the_test_split(runs_root, tmp_path):
    record_dir = export_record(run_of(runs_root, "tuning"), tmp_path / "record", n_episodes=EPISODES)
    record = json.loads((record_dir / RECORD_FILE).read_text())
    assert list(record["splits"]) == ["train"] and record["test_setup"] is None
    assert set(pd.read_csv(record_dir / EPISODES_FILE)["split"]) == {"train"}
    table = load_records(record_dir)
    assert list(table["split"]) == ["train"] and table["test_label"].isna().all()


def test_export_keeps_paths_and_skips_existing_records(runs_root, tmp_path):
    out = tmp_path / "records"
    written = export_records(runs_root, out, n_episodes=EPISODES)
    assert sorted(p.relative_to(out).as_posix() for p in written) == [
        "gcdqn_td/few_to_many-g3-b2-m1/seed_0", "gcdqn_td/few_to_many-g3-b2-m1/tuning/seed_0"]
    assert export_records(runs_root, out, n_episodes=EPISODES, skip_existing=True) == []
    table = load_records(out)
    # The run's key, read from its config: a run without a variant is the default one (a tiny critic).
    assert sorted(table["variant"].unique()) == ["default", "tuning"] and set(table["critic"]) == {"custom"}
    # Agents are labelled as load_runs labels them: a named variant in brackets, none for the default.
    assert sorted(table["algo"].unique()) == sorted(load_runs(out)["algo"].unique()) == [
        "gcdqn_td", "gcdqn_td[tuning]"]
    assert len(table) == 3  # two splits of the first run, the train split of the tuning run
    np.testing.assert_array_equal(table["seed"], 0)


def test_episodes_read_back_with_the_run_identity(runs_root, tmp_path):
    out = tmp_path / "records"
    export_records(runs_root, out, n_episodes=EPISODES)
    episodes = load_episodes(out)
    assert list(episodes.columns[:5]) == list(RUN_KEYS)
    assert len(episodes) == 3 * EPISODES  # both splits of the first run, the train split of the tuning run
    tuning = episodes[episodes["algo"] == "gcdqn_td[tuning]"]
    assert set(tuning["split"]) == {"train"} and set(episodes["task"]) == {"few_to_many-g3-b2-m1"}
    np.testing.assert_array_equal(episodes["left_support"], episodes["first_off_step"] >= 0)
    assert not (episodes["left_before_solved"] & ~episodes["left_support"]).any()
    with pytest.raises(FileNotFoundError, match="is not a record"):
        load_episodes(runs_root)  # run directories are not records


def test_incomplete_runs_are_refused_and_left_out(runs_root, tmp_path, capsys):
    copy = tmp_path / "runs" / "gcdqn_td" / "few_to_many-g3-b2-m1" / "seed_0"
    copy.parent.mkdir(parents=True)
    shutil.copytree(run_of(runs_root), copy)
    write_run_state(copy, INTERRUPTED, 200, 400)
    with pytest.raises(ValueError, match="interrupted at 200 / 400 env steps: only complete runs"):
        export_record(copy, tmp_path / "record")
    assert export_records(tmp_path / "runs", tmp_path / "out") == []
    assert "not recorded" in capsys.readouterr().err


def test_the_command_line_reports_a_missing_root(tmp_path, capsys):
    assert main([str(tmp_path / "nowhere"), "--out", str(tmp_path / "out")]) == 2
    assert "does not exist" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([str(tmp_path), "--out", str(tmp_path / "out"), "--episodes", "0"])


# ------------------------------------------------------------------------- the committed records
COMMITTED = Path(__file__).resolve().parents[1] / "docs" / "results"


def test_every_committed_record_names_the_task_it_trained_on():
    """config.yml's task_id, record.json's and the record's folder all name the task its ``task`` section
    builds, and a Quarters section says whether the training filter was on (issue 30: the same section
    without the key now builds the unfiltered task)."""
    configs = sorted(COMMITTED.rglob("config.yml"))
    assert configs, "docs/results/ holds records"
    for path in configs:
        where = path.relative_to(COMMITTED)
        config = yaml.safe_load(path.read_text())
        task_id = make_task(**config["task"]).task_id
        assert config["task_id"] == task_id and where.parts[2] == task_id, where
        assert config["regime"] != "quarters" or "quarter_filter" in config["task"], where
        assert json.loads((path.parent / RECORD_FILE).read_text())["run"]["task_id"] == task_id, where


@pytest.fixture
def migration():
    """docs/migrations/quarters_filtered_ids.py as a module."""
    path = COMMITTED.parent / "migrations" / "quarters_filtered_ids.py"
    spec = importlib.util.spec_from_file_location("quarters_filtered_ids", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def legacy_copy(record: Path, root: Path, old_id: str) -> Path:
    """A committed Quarters record as it was before issue 30: no quarter_filter, the id without it."""
    target = root / "sweep" / record.relative_to(COMMITTED).parts[1] / old_id / record.name
    shutil.copytree(record, target)
    config = yaml.safe_load((target / "config.yml").read_text())
    del config["task"]["quarter_filter"]
    config["task_id"] = old_id
    (target / "config.yml").write_text(yaml.safe_dump(config, sort_keys=False))
    content = json.loads((target / RECORD_FILE).read_text())
    content["run"]["task_id"] = old_id
    (target / RECORD_FILE).write_text(json.dumps(content, indent=1) + "\n")
    return target


def test_the_migration_gives_old_quarters_records_the_filtered_id_once(migration, tmp_path):
    committed = COMMITTED / "probe_quarters_6x6" / "gcdqn_td" / "quarters-g6-b1-filtered" / "seed_0"
    legacy_copy(committed, tmp_path, "quarters-g6-b1")
    other = COMMITTED / "few_to_many_cpu" / "gcdqn_td" / "few_to_many-g4-b3-m1"
    shutil.copytree(other, tmp_path / "sweep" / "gcdqn_td" / other.name)
    (tmp_path / "sweep" / "summary.csv").write_text("task,algo\nquarters-g6-b1,gcdqn_td\n"
                                                    "quarters-g6-b2-filtered,crl\nfew_to_many-g4-b3-m1,crl\n")
    assert migration.main([str(tmp_path)]) == 0
    migrated = tmp_path / "sweep" / "gcdqn_td" / "quarters-g6-b1-filtered" / "seed_0"
    assert not (tmp_path / "sweep" / "gcdqn_td" / "quarters-g6-b1").exists()
    for name in ("config.yml", RECORD_FILE):  # byte for byte the committed, migrated record
        assert (migrated / name).read_text() == (committed / name).read_text(), name
    summary = (tmp_path / "sweep" / "summary.csv").read_text()
    assert summary == ("task,algo\nquarters-g6-b1-filtered,gcdqn_td\nquarters-g6-b2-filtered,crl\n"
                       "few_to_many-g4-b3-m1,crl\n")
    for path in other.rglob("*"):  # Few-to-Many records are left alone
        if path.is_file():
            assert (tmp_path / "sweep" / "gcdqn_td" / path.relative_to(other.parent)).read_bytes() == \
                path.read_bytes()
    assert migration.migrate(tmp_path) == []  # a second run changes nothing


def test_the_record_gives_each_splits_critic_rank_correlation_on_its_rollouts_pairs(runs_root, tmp_path):
    run_dir = run_of(runs_root)
    record = json.loads((export_record(run_dir, tmp_path / "record", n_episodes=EPISODES)
                         / RECORD_FILE).read_text())
    assert record["critic_probe"] == {"pairs_per_split": PROBE_PAIRS, "values": "max_a Q(s, a, g)",
                                      "why_none": None}
    run = TrainedRun.load(run_dir)
    for split, rollouts in run.roll_out(EPISODES, DEFAULT_SEED).items():
        states, goals = visited_pairs(rollouts, PROBE_PAIRS, DEFAULT_SEED)
        assert len(states) == min(PROBE_PAIRS, int(rollouts.step_mask().sum()))
        distances = optimal_lengths_from(states, goals)  # the exact distance (tests/test_analysis_planner.py)
        expected = spearmanr(critic_values(run.model, states, goals), -distances).statistic
        assert record["splits"][split]["critic_rank_correlation"] == pytest.approx(expected)
    assert load_records(tmp_path / "record")["critic_rank_correlation"].notna().all()


def test_a_critic_that_orders_pairs_as_the_planner_scores_one_and_gcbc_has_none(runs_root):
    run = TrainedRun.load(run_of(runs_root))
    played = run.roll_out(EPISODES, DEFAULT_SEED)
    exact = SimpleNamespace(critic_values=lambda states, goals: -optimal_lengths_from(states, goals) + 0.5)
    reversed_ = SimpleNamespace(critic_values=lambda states, goals: 2.0 * optimal_lengths_from(states,
                                                                                               goals))
    assert critic_probe(exact, played) == {"train": 1.0, "test": 1.0}
    assert critic_probe(reversed_, played) == {"train": -1.0, "test": -1.0}
    task = make_task("few_to_many", grid_size=3, n_boxes=2)
    gcbc = GCBC("MultiInputPolicy", task.make_vec_env("train", n_envs=1), batch_size=16,
                policy_kwargs={"net_arch": {"arch": "mlp", "hidden_sizes": [16]}})
    cloned = replace(run, model=gcbc)
    assert cloned.critic_values(*visited_pairs(played["test"], 8, 0)) is None
    assert critic_probe(cloned, played) == {"train": None, "test": None}
