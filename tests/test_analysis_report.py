"""Run loading, figures and the analyze command (analysis.runs / plots / report / __main__).

Run directories are written by hand (config.yml + evaluations.csv), and the model-based sections run
on a stand-in for the rollout/support modules, so these tests depend on neither training nor those
modules.
"""

import dataclasses
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
import yaml
from matplotlib.collections import PathCollection
from matplotlib.container import ErrorbarContainer

from analysis import playback, plots, report
from analysis.__main__ import main
from analysis.experiments import first_failures
from analysis.runs import (COLUMNS, RUN_KEYS, RunKey, final_values, find_run_dirs, incomplete_runs,
                           load_model, load_runs, read_analysis_config, run_key)
from analysis.stats import final_summary
from envs.tasks import task_from_id
from sb3_stitch.common.run_state import write_run_state

ALGOS = ("crl", "gcdqn_td")
SEEDS = (0, 1, 2)
TASK = "quarters-g4-b1"
STEPS = (1000, 2000, 3000)
REPS = "200"


def expected_train(algo, seed, step):
    return round(step / 3000 - 0.1 * seed, 3)


def expected_test(algo, seed, step):
    return round(expected_train(algo, seed, step) * (0.5 if algo == "crl" else 0.8), 3)


def write_run(root, algo, seed, critic="small", task=TASK, evaluations=True, gap=True, state="complete",
              n_timesteps=None):
    """A run directory as training writes it: config.yml, a tidy evaluations.csv and its run state."""
    run_dir = root / f"{algo}_{critic}" / task / f"seed_{seed}"
    run_dir.mkdir(parents=True)
    config = {"algo": algo, "algo_class": "sb3_stitch.GCDQN", "task_id": task, "regime": "quarters",
              "task": {"grid_size": 4, "n_boxes": 1}, "critic": critic, "seed": seed, "n_envs": 4,
              "n_timesteps": n_timesteps or STEPS[-1], "hyperparams": {}}
    (run_dir / "config.yml").write_text(yaml.safe_dump(config))
    write_run_state(run_dir, state, STEPS[-1] if state == "complete" else STEPS[0], config["n_timesteps"])
    if evaluations:
        rows = []
        for step in STEPS:
            train, test = expected_train(algo, seed, step), expected_test(algo, seed, step)
            for split, value in (("train", train), ("test", test)):
                rows += [(step, split, "success", value), (step, split, "success_any", value),
                         (step, split, "boxes_on_target", value), (step, split, "first_success_step", 30.0)]
            if gap:
                rows.append((step, "gap", "success", train - test))
        pd.DataFrame(rows, columns=["timesteps", "split", "metric", "value"]).to_csv(
            run_dir / "evaluations.csv", index=False)
    return run_dir


@pytest.fixture
def runs(tmp_path):
    root = tmp_path / "runs"
    for algo in ALGOS:
        for seed in SEEDS:
            write_run(root, algo, seed)
    return root


# ---------------------------------------------------------------------------------------- loading
def test_incomplete_runs_are_left_out_and_listed_unless_included(runs, tmp_path, capsys):
    interrupted = write_run(runs, "crl", 7, state="interrupted")
    failed = write_run(runs, "crl", 8, state="failed", evaluations=False)
    complete = load_runs(runs)
    assert str(interrupted) not in set(complete["run_dir"]) and complete["complete"].all()
    assert [d for d, _ in incomplete_runs(find_run_dirs(runs))] == [interrupted, failed]
    included = load_runs(runs, include_incomplete=True)
    assert set(included.loc[~included["complete"], "run_dir"]) == {str(interrupted)}  # failed has no rows
    out = tmp_path / "report"
    assert main([str(runs), "--out", str(out), "--reps", REPS]) == 0
    text = (out / "report.md").read_text()
    assert "**Incomplete runs** (left out" in text and f"`{interrupted}`: interrupted at" in text
    assert "incomplete" in capsys.readouterr().out
    assert main([str(runs), "--out", str(out), "--reps", REPS, "--include-incomplete"]) == 0
    assert "(included as agents of their own" in (out / "report.md").read_text()
    summary = pd.read_csv(out / "final_summary.csv")
    apart = summary[summary["algo"] == "crl (incomplete)"]
    assert set(apart["n_seeds"]) == {1}  # the interrupted seed 7 alone, never pooled with crl's seeds
    assert set(summary.loc[summary["algo"] == "crl", "n_seeds"]) == {len(SEEDS)}


def test_runs_with_duplicate_seeds_or_different_budgets_are_not_pooled(tmp_path):
    root = tmp_path / "runs"
    write_run(root, "gcdqn_td", 0)
    write_run(root / "copy", "gcdqn_td", 0)
    with pytest.raises(ValueError, match="seed 0 appears in 2 runs"):
        load_runs(root)
    other = tmp_path / "budgets"
    write_run(other, "gcdqn_td", 0)
    write_run(other, "gcdqn_td", 1, n_timesteps=2 * STEPS[-1])
    with pytest.raises(ValueError, match="different budgets"):
        load_runs(other)


def test_loading_a_root_gives_one_tidy_table(runs):
    df = load_runs(runs)
    assert list(df.columns) == list(COLUMNS)
    assert len(df) == len(ALGOS) * len(SEEDS) * len(STEPS) * 9
    assert df["run_dir"].nunique() == 6
    assert sorted(df["algo"].unique()) == list(ALGOS)
    assert set(df["task"]) == {TASK} and set(df["critic"]) == {"small"}
    assert sorted(df["seed"].unique()) == list(SEEDS)
    row = df[(df["algo"] == "crl") & (df["seed"] == 1) & (df["timesteps"] == 2000) & (df["split"] == "test")
             & (df["metric"] == "success")]
    assert row["value"].item() == pytest.approx(expected_test("crl", 1, 2000))


def test_explicit_run_dirs_and_roots_can_be_mixed(runs):
    one = runs / "crl_small" / TASK / "seed_0"
    assert find_run_dirs([one]) == [one]
    assert len(find_run_dirs([one, runs / "gcdqn_td_small"])) == 4


def test_final_values_keep_the_last_evaluation_per_run(runs):
    final = final_values(load_runs(runs))
    assert set(final["timesteps"]) == {STEPS[-1]}
    assert len(final) == 6 * 9
    crl = final[(final["algo"] == "crl") & (final["split"] == "train") & (final["metric"] == "success")]
    assert sorted(crl["value"]) == sorted(expected_train("crl", s, STEPS[-1]) for s in SEEDS)


def test_a_run_without_evaluations_is_an_error_naming_the_file(tmp_path):
    run_dir = write_run(tmp_path, "crl", 0, evaluations=False)
    with pytest.raises(FileNotFoundError, match="evaluations.csv"):
        load_runs(run_dir)
    with pytest.raises(FileNotFoundError, match="evaluations.csv"):
        load_runs(tmp_path)


def test_a_folder_without_runs_is_an_error_naming_config_yml(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="config.yml"):
        load_runs(tmp_path / "empty")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_runs(tmp_path / "missing")


def test_bad_config_and_evaluations_are_named(tmp_path):
    run_dir = write_run(tmp_path, "crl", 0)
    (run_dir / "config.yml").write_text(yaml.safe_dump({"algo": "crl", "seed": 0}))
    with pytest.raises(ValueError, match="task_id"):
        read_analysis_config(run_dir)
    run_dir = write_run(tmp_path, "cmd", 0)
    pd.DataFrame({"timesteps": [1], "value": [0.5]}).to_csv(run_dir / "evaluations.csv", index=False)
    with pytest.raises(ValueError, match="split"):
        load_runs(run_dir)


def test_a_runs_key_comes_from_its_config_and_its_agent_label_from_the_key(tmp_path):
    run_dir = write_run(tmp_path, "crl", 3, critic="big")
    key = run_key(run_dir)
    assert key == RunKey("crl", TASK, "big", "default", 3) and key.agent == "crl"
    named = RunKey.of({"algo": "crl", "task_id": TASK, "critic": {"hidden_sizes": [8]}, "variant": "dot",
                       "seed": 0})
    assert named.critic == "custom" and named.agent == "crl[dot]"
    assert named.columns() == {"algo": "crl[dot]", "task": TASK, "critic": "custom", "variant": "dot",
                               "seed": 0}
    assert load_runs(run_dir)[list(RUN_KEYS)].drop_duplicates().to_dict("records") == [key.columns()]


def test_load_model_resolves_algo_class_and_names_a_missing_model(tmp_path):
    run_dir = write_run(tmp_path, "crl", 0)
    with pytest.raises(FileNotFoundError, match="model.zip"):
        load_model(run_dir)
    (run_dir / "model.zip").write_bytes(b"")
    config = read_analysis_config(run_dir) | {"algo_class": "GCDQN"}
    (run_dir / "config.yml").write_text(yaml.safe_dump(config))
    with pytest.raises(ValueError, match="algo_class"):
        load_model(run_dir)


# ---------------------------------------------------------------------------------------- figures
def data_lines(ax):
    return {line.get_label(): line for line in ax.get_lines() if len(line.get_xdata())}


def test_learning_curves_draw_train_and_test_per_algo(runs):
    df = load_runs(runs)
    fig = plots.plot_learning_curves(df, reps=int(REPS))
    (ax,) = fig.axes
    lines = data_lines(ax)
    assert sorted(lines) == sorted(f"{a} {s}" for a in ALGOS for s in ("train", "test"))
    assert ax.get_xlabel() == "environment steps" and ax.get_ylabel() == "success (IQM)"
    assert ax.get_title() == TASK
    assert lines["crl train"].get_linestyle() == "-" and lines["crl test"].get_linestyle() == "--"
    np.testing.assert_array_equal(lines["crl train"].get_xdata(), STEPS)
    assert len(ax.collections) == 4  # one CI band per line


def test_several_critic_sizes_get_their_own_curves_and_markers(runs):
    for seed in SEEDS:
        write_run(runs, "crl", seed, critic="big")
    df = load_runs(runs)
    assert "crl [big] train" in data_lines(plots.plot_learning_curves(df, reps=50).axes[0])
    ax = plots.plot_train_vs_test(df, reps=50).axes[0]
    (points,) = [c for c in ax.collections if isinstance(c, PathCollection)]  # the error bars are others
    assert len(points.get_offsets()) == 3  # crl small, crl big, gcdqn_td small
    assert {"small", "big"} <= set(ax.get_legend_handles_labels()[1])


def test_the_legend_names_the_methods_of_every_panel_not_only_the_last(runs):
    # An unfinished sweep: the last task has run one agent so far, the legend must still name both.
    for seed in SEEDS:
        write_run(runs, "gcdqn_td", seed, task="quarters-g6-b1")
    fig = plots.plot_learning_curves(load_runs(runs), reps=50)
    assert [ax.get_title() for ax in fig.axes] == [TASK, "quarters-g6-b1"]
    assert "crl train" not in data_lines(fig.axes[1])
    labels = [text.get_text() for text in fig.axes[1].get_legend().get_texts()]
    assert sorted(labels) == ["crl test", "crl train", "gcdqn_td test", "gcdqn_td train"]


def test_train_vs_test_scatter_has_one_point_per_algo_and_the_identity_line(runs):
    df = load_runs(runs)
    summary = final_summary(df, reps=int(REPS))
    ax = plots.plot_train_vs_test(df, summary=summary).axes[0]
    identity = data_lines(ax)[plots.IDENTITY_LABEL]
    np.testing.assert_array_equal(identity.get_xdata(), identity.get_ydata())
    (points,) = [c for c in ax.collections if isinstance(c, PathCollection)]  # the error bars are others
    offsets = np.asarray(points.get_offsets())
    assert len(offsets) == len(ALGOS)
    expected = summary[(summary["metric"] == "success") & (summary["split"] == "train")]["iqm"]
    np.testing.assert_allclose(sorted(offsets[:, 0]), sorted(expected))
    assert ax.get_xlabel() == "train success (IQM)" and ax.get_ylabel() == "test success (IQM)"
    # Each point carries its 95% CIs: the horizontal bar spans the train interval, the vertical the test one.
    bars = [c for c in ax.containers if isinstance(c, ErrorbarContainer)]
    assert len(bars) == len(ALGOS)
    for split, axis, which in (("train", 0, 0), ("test", 1, 1)):
        spans = sorted(tuple(bar.lines[2][which].get_segments()[0][:, axis]) for bar in bars)
        rows = summary[(summary["metric"] == "success") & (summary["split"] == split)]
        np.testing.assert_allclose(spans, sorted(zip(rows["ci_low"], rows["ci_high"])))


def test_gap_bars_have_one_bar_and_error_bar_per_algo(runs):
    df = load_runs(runs)
    ax = plots.plot_generalization_gap(df, reps=int(REPS)).axes[0]
    assert len(ax.patches) == len(ALGOS)
    (errors,) = [c for c in ax.containers if isinstance(c, ErrorbarContainer)]
    assert len(errors.lines[2][0].get_segments()) == len(ALGOS)
    assert [tick.get_text() for tick in ax.get_xticklabels()] == list(ALGOS)
    assert ax.get_xlabel() == "algorithm" and "gap" in ax.get_ylabel()


def test_run_figures_refuse_tables_without_the_needed_rows(runs):
    df = load_runs(runs)
    with pytest.raises(ValueError, match="'gap'"):
        plots.plot_generalization_gap(df[df["split"] != "gap"])
    with pytest.raises(ValueError, match="'test'"):
        plots.plot_learning_curves(df[df["split"] != "test"])
    with pytest.raises(ValueError, match="seed"):
        plots.plot_train_vs_test(df.drop(columns="seed"))


def test_off_support_scatter_titles_spearman_rho():
    table = pd.DataFrame({"algo": ["crl"] * 3 + ["cmd"] * 3, "off_support_fraction": [0, .2, .4, .6, .8, 1.0],
                          "success": [1.0, .9, .8, .5, .2, 0.0]})
    ax = plots.plot_off_support_vs_success(table).axes[0]
    assert ax.get_title() == "Spearman ρ = -1.00"
    assert len(ax.collections[0].get_offsets()) == 6
    assert ax.get_xlabel() == "off-support fraction of visited states" and ax.get_ylabel() == "test success"
    with pytest.raises(ValueError, match="off_support_fraction"):
        plots.plot_off_support_vs_success(table.drop(columns="off_support_fraction"))
    constant = plots.plot_off_support_vs_success(table.assign(success=0.0)).axes[0]
    assert constant.get_title() == "Spearman ρ = n/a"
    by_task = plots.plot_off_support_vs_success(table.assign(task=["quarters-g6-b1", "quarters-g6-b2"] * 3))
    labels = [text.get_text() for text in by_task.axes[0].get_legend().get_texts()]
    assert "quarters-g6-b1" in labels and "quarters-g6-b2" in labels  # one marker per task


def box_count_summary():
    """A final summary of two algorithms on Quarters 6x6 with 1, 2 and 4 boxes (test = train / 2)."""
    rows = []
    for algo in ("crl", "gcdqn_td"):
        for boxes in (1, 2, 4):
            train = 1.0 / boxes
            for split, value in (("train", train), ("test", train / 2)):
                rows.append({"algo": algo, "task": f"quarters-g6-b{boxes}", "critic": "small", "split": split,
                             "metric": "success", "iqm": value, "ci_low": value - 0.05,
                             "ci_high": value + 0.05})
    return pd.DataFrame(rows)


def test_box_count_bars_give_train_and_test_per_box_count_and_algorithm():
    fig = plots.plot_success_by_box_count(box_count_summary())
    assert [ax.get_title() for ax in fig.axes] == ["crl", "gcdqn_td"]
    ax = fig.axes[0]
    assert [tick.get_text() for tick in ax.get_xticklabels()] == ["1", "2", "4"]
    heights = [patch.get_height() for patch in ax.patches]
    np.testing.assert_allclose(heights, [1.0, 0.5, 0.25, 0.5, 0.25, 0.125])  # train bars, then test bars
    with pytest.raises(ValueError, match="differ only in their box count"):
        plots.plot_success_by_box_count(
            box_count_summary().replace({"task": {"quarters-g6-b4": "quarters-g4-b4"}}))
    two_critics = pd.concat([box_count_summary(), box_count_summary().assign(critic="big")])
    with pytest.raises(ValueError, match="one critic size at a time"):
        plots.plot_success_by_box_count(two_critics)


def test_box_count_bars_mark_the_box_counts_an_algorithm_did_not_run():
    summary = box_count_summary()
    summary = summary[(summary["algo"] == "gcdqn_td") | (summary["task"] == "quarters-g6-b1")]
    summary.loc[summary["algo"] == "crl", ["iqm", "ci_low", "ci_high"]] = 0.0  # ran, solved nothing
    crl, dqn = plots.plot_success_by_box_count(summary).axes
    marks = {(round(text.get_position()[0]), text.get_text()) for text in crl.texts}
    assert marks == {(1, "not run"), (2, "not run")}  # box counts 2 and 4; the zero bars are not marked
    assert not dqn.texts
    assert crl.get_xlim() == dqn.get_xlim() == (-0.6, 2.6)


def test_failure_causes_stack_the_four_outcomes_of_each_box_count():
    # One box: 2 successes on support while solving (one of them left afterwards), 1 success and 1
    # failure that left while solving. Three boxes: 2 failures on support, 2 that left. The bars follow
    # left_before_solved, not left_support (every episode here left at some point).
    episodes = pd.DataFrame({"algo": "gcdqn_td", "task": ["quarters-g6-b1"] * 4 + ["quarters-g6-b3"] * 4,
                             "success": [1, 1, 1, 0, 0, 0, 0, 0], "left_support": True,
                             "left_before_solved": [False, False, True, True, False, False, True, True]})
    (ax,) = plots.plot_failure_causes(episodes).axes
    by_outcome = {}
    for container, name in zip(ax.containers, plots.OUTCOMES):
        by_outcome[name] = [patch.get_height() for patch in container]
    assert by_outcome == {"success, on support while solving": [0.5, 0.0],
                          "success, left while solving": [0.25, 0.0],
                          "failure, on support while solving": [0.0, 0.5],
                          "failure, left while solving": [0.25, 0.5]}
    with pytest.raises(ValueError, match="left_before_solved"):
        plots.plot_failure_causes(episodes.drop(columns="left_before_solved"))
    with pytest.raises(ValueError, match="test-split rows"):
        plots.plot_failure_causes(episodes.assign(split=["train"] + ["test"] * 7))


def test_first_off_support_boxes_are_the_steps_of_the_episodes_that_left_while_solving():
    # gcdqn_td, one box: successes leave at steps 10 and 20 while solving, another after it was solved
    # (not drawn), a failure leaves at 4, one episode never leaves. Three boxes: a failure leaves at 6,
    # a success at 30. crl never leaves while solving: its panel is empty, the legend still complete.
    episodes = pd.DataFrame({
        "algo": ["gcdqn_td"] * 7 + ["crl"] * 2,
        "task": ["quarters-g6-b1"] * 5 + ["quarters-g6-b3"] * 2 + ["quarters-g6-b1"] * 2,
        "success": [1, 1, 1, 0, 0, 0, 1, 1, 0], "first_off_step": [10, 20, 50, 4, -1, 6, 30, 60, -1],
        "left_before_solved": [True, True, False, True, False, True, True, False, False]})
    crl, dqn = plots.plot_first_off_support(episodes).axes
    assert crl.get_title() == "crl" and not crl.containers
    assert [label.get_text() for label in dqn.get_xticklabels()] == ["1", "3"]
    successes, failures = dqn.containers
    assert [line.get_ydata()[0] for line in successes.medians] == [15.0, 30.0]
    assert [line.get_ydata()[0] for line in failures.medians] == [4.0, 6.0]
    assert [text.get_text() for text in dqn.get_legend().get_texts()] == ["success, left while solving",
                                                                          "failure, left while solving"]
    with pytest.raises(ValueError, match="no episode left"):
        plots.plot_first_off_support(episodes.assign(left_before_solved=False))
    with pytest.raises(ValueError, match="test-split rows"):
        plots.plot_first_off_support(episodes.assign(split=["train"] + ["test"] * 8))


def test_success_by_length_draws_each_split_where_a_length_has_enough_episodes():
    n = plots.MIN_EPISODES_PER_LENGTH
    episodes = pd.DataFrame({
        "task": "quarters-g6-b1", "algo": "crl",
        "split": ["train"] * (3 * n) + ["test"] * (2 * n + 1),
        "optimal_length": [5] * n + [6] * (2 * n) + [6] * (2 * n) + [9],  # one test episode of length 9
        "success": [1] * n + [1, 0] * n + [0, 1, 0, 0] * (n // 2) + [1]})
    ax = plots.plot_success_by_length(episodes).axes[0]
    lines = {line.get_label(): line for line in ax.get_lines()}
    assert set(lines) == {"crl train", "crl test"}
    assert list(lines["crl train"].get_xdata()) == [5, 6]
    assert list(lines["crl train"].get_ydata()) == [1.0, 0.5]
    assert list(lines["crl test"].get_xdata()) == [6]  # length 9 has too few episodes to draw
    assert list(lines["crl test"].get_ydata()) == [0.25] and lines["crl test"].get_linestyle() == "--"
    with pytest.raises(ValueError, match="lacks the columns"):
        plots.plot_success_by_length(episodes.drop(columns="optimal_length"))


def test_example_frames_are_the_start_the_steps_around_leaving_and_solving_and_the_end():
    assert plots.example_steps(100, 12, -1) == {0: "start", 11: "last on support", 12: "first off support",
                                                100: "end"}
    assert plots.example_steps(100, 0, 40) == {0: "start, first off support", 40: "solved", 100: "end"}
    assert plots.example_steps(100, 100, 100) == {0: "start", 99: "last on support",
                                                  100: "first off support, solved, end"}
    assert plots.example_steps(100, 5, 5) == {0: "start", 4: "last on support",
                                              5: "first off support, solved", 100: "end"}
    # Never left: the middle and the state before the end show the loop it ends in.
    assert plots.example_steps(100, -1, -1) == {0: "start", 50: "", 99: "", 100: "end"}


def example_rows() -> pd.DataFrame:
    """Two example episodes of a 4x4 Quarters task, 6 steps each: the agent (code 3) walks along row 0."""
    states = np.zeros((2, 7, 16), dtype=np.uint8)
    states[:, np.arange(7), [0, 1, 2, 3, 7, 11, 15]] = 3
    on_support = np.ones((2, 7), bool)
    on_support[0, 4:] = False  # the first example leaves at step 4 and never comes back
    targets = np.zeros((2, 16), bool)
    targets[:, 15] = True
    return pd.DataFrame({"algo": ["gcdqn_td", "crl"], "task": ["quarters-g4-b1", "quarters-g4-b1"],
                         "seed": [0, 2], "kind": ["failure_left", "failure_on_support"], "episode": [3, 0],
                         "states": list(states), "on_support": list(on_support), "targets": list(targets),
                         "length": [6, 6], "first_off_step": [4, -1], "first_success_step": [-1, -1],
                         "success": [False, False]})


def test_example_episodes_draw_one_row_per_example_and_mark_off_support_frames():
    fig = plots.plot_example_episodes(example_rows())
    axes = np.array(fig.axes).reshape(2, 4)
    assert [ax.get_title() for ax in axes[0]] == ["t = 0\nstart", "t = 3\nlast on support",
                                                  "t = 4\nfirst off support", "t = 6\nend, off support"]
    assert [ax.get_title() for ax in axes[1]] == ["t = 0\nstart", "t = 3\n", "t = 5\n", "t = 6\nend"]
    off = {ax.get_title() for ax in fig.axes if ax.spines["top"].get_linewidth() == 3}
    assert off == {"t = 4\nfirst off support", "t = 6\nend, off support"}
    assert "failure, left while solving" in axes[0, 0].get_ylabel()
    assert "crl, 1 box" in axes[1, 0].get_ylabel() and "seed 2, episode 0" in axes[1, 0].get_ylabel()
    # The frame is the grid at that step: at t = 4 the agent (red) is in row 1, column 3.
    frame = axes[0, 2].get_images()[0].get_array()
    assert tuple(frame[16 + 8, 3 * 16 + 8]) == (210, 40, 40)
    assert len(axes[0, 0].patches) == 4  # the four quarters outlined
    with pytest.raises(ValueError, match="examples lacks the columns"):
        plots.plot_example_episodes(example_rows().drop(columns="targets"))


def test_first_failures_take_the_lowest_seed_and_the_first_episode():
    rows = pd.DataFrame({"algo": ["crl", "crl", "crl", "crl", "dqn"], "task": ["b1", "b1", "b1", "b2", "b1"],
                         "seed": [1, 0, 0, 0, 3], "episode": [0, 9, 4, 2, 1],
                         "success": [False, False, False, True, False]})
    chosen = first_failures(rows)
    assert chosen[["algo", "task", "seed", "episode"]].values.tolist() == [["crl", "b1", 0, 4],
                                                                          ["dqn", "b1", 3, 1]]


def grid_observations(agent_cells, box_cells, n_cells=16):
    """Observations with the agent (code 3, or 5 on a box) and one box (code 1) per row."""
    obs = np.zeros((len(agent_cells), n_cells), dtype=np.uint8)
    rows = np.arange(len(agent_cells))
    obs[rows, box_cells] = 1
    obs[rows, agent_cells] = np.where(np.asarray(agent_cells) == box_cells, 5, 3)
    return obs


def test_visitation_heatmaps_show_agent_and_box_frequencies():
    train = grid_observations([0, 0, 1, 5], [15, 15, 15, 5])
    test = grid_observations([2, 2], [3, 3])[None]  # (episodes, T, C) works too
    agent, box = plots.visitation(train)
    assert agent.shape == (4, 4) and agent.sum() == pytest.approx(1.0)
    assert agent[0, 0] == pytest.approx(0.5) and box[3, 3] == pytest.approx(0.75)
    assert box[1, 1] == pytest.approx(0.25)  # code 5: the agent stands on a box
    fig = plots.plot_visitation({"train": train, "test": test})
    heatmaps = [ax for ax in fig.axes if ax.get_title()]
    assert [ax.get_title() for ax in heatmaps] == ["train: agent visitation", "train: box occupancy",
                                                   "test: agent visitation", "test: box occupancy"]
    assert heatmaps[2].collections[0].get_array().reshape(4, 4)[0, 2] == pytest.approx(1.0)


@pytest.mark.parametrize("observations, match", [
    (np.zeros((3, 15), dtype=np.uint8), "square"), (np.full((2, 16), 2, dtype=np.uint8), r"\[2\]"),
])
def test_visitation_rejects_non_grids_and_target_codes(observations, match):
    with pytest.raises(ValueError, match=match):
        plots.visitation(observations)


def test_value_vs_distance_boxes_per_distance_with_spearman_rho():
    distance = np.repeat([0, 1, 2, 3, np.inf], 4)
    table = pd.DataFrame({"algo": "crl", "optimal_distance": distance, "value": np.nan_to_num(-distance)})
    ax = plots.plot_value_vs_distance(table).axes[0]
    assert ax.get_title() == "crl: Spearman ρ = -1.00"
    assert [tick.get_text() for tick in ax.get_xticklabels()] == ["0", "1", "2", "3"]
    assert ax.get_xlabel() == "optimal distance to the goal (steps)" and ax.get_ylabel() == "critic value"


def test_figures_are_saved_as_png_and_pdf(tmp_path):
    table = pd.DataFrame({"optimal_distance": [0, 1, 2], "value": [3.0, 2.0, 1.0]})
    plots.plot_value_vs_distance(table, path=tmp_path / "figs" / "value")
    assert sorted(p.name for p in (tmp_path / "figs").iterdir()) == ["value.pdf", "value.png"]


# ---------------------------------------------------------------------------------------- command
FIGURES = tuple(plots.EVALUATION_FIGURES)


def test_analyze_writes_tables_figures_and_a_report_referencing_each(runs, tmp_path, capsys):
    out = tmp_path / "report"
    assert main([str(runs), "--out", str(out), "--reps", REPS]) == 0
    for name in ("final_summary.csv", "learning_curves.csv", "report.md"):
        assert (out / name).is_file()
    for name in FIGURES:
        for fmt in ("png", "pdf"):
            assert (out / "figures" / f"{name}.{fmt}").stat().st_size > 0
    text = (out / "report.md").read_text()
    for name in FIGURES:
        assert f"](figures/{name}.png)" in text
    assert "Skipped sections" in text and "model.zip" in text
    assert "| crl | quarters-g4-b1 | small |" in text
    summary = pd.read_csv(out / "final_summary.csv")
    assert len(summary) == len(ALGOS) * 9
    printed = capsys.readouterr().out
    assert "Final success" in printed and "gcdqn_td" in printed


def test_a_report_without_gap_rows_skips_only_the_gap_figure(tmp_path):
    for seed in SEEDS:
        write_run(tmp_path / "runs", "crl", seed, gap=False)
    path = report.write_report(tmp_path / "runs", tmp_path / "out", reps=50)
    text = path.read_text()
    assert "- generalization gap: evaluations.csv holds no split=gap rows" in text
    assert "](figures/train_vs_test.png)" in text and "gap.png" not in text


def test_the_evaluation_figures_leave_out_the_ones_whose_rows_are_missing(runs):
    df = load_runs(runs)
    figures, skipped = plots.plot_evaluations(df, reps=int(REPS))
    assert list(figures) == list(plots.EVALUATION_FIGURES) and not skipped
    boxes = figures["boxes_on_target"].axes[0]
    assert boxes.get_ylabel() == "boxes_on_target (IQM)" and {"gcdqn_td train", "crl test"} <= {
        line.get_label() for line in boxes.get_lines()}
    figures, skipped = plots.plot_evaluations(df[df["metric"] != "boxes_on_target"], reps=int(REPS))
    assert "boxes_on_target" not in figures and "boxes_on_target" in skipped["boxes_on_target"]


def test_analyze_help_shows_every_default(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    help_text = capsys.readouterr().out
    defaults = ("(default: report)", "(default: 20)", "(default: 0)", "(default: 2000)", "(default: 500)")
    for default in defaults:
        assert default in help_text


def test_analyze_reports_bad_input_with_exit_status_2(tmp_path, capsys):
    assert main([str(tmp_path / "missing"), "--out", str(tmp_path / "out")]) == 2
    assert "does not exist" in capsys.readouterr().err
    with pytest.raises(ValueError, match="rollout_episodes"):
        report.write_report(tmp_path, tmp_path / "out", rollout_episodes=0)


BOX_CODES = (1, 5, 11)  # cell codes with a box on the floor: BOX, AGENT_ON_BOX, AGENT_ON_BOX_CARRYING_BOX


def box_distance(observations, goals):
    """How many cells (in index order) the one box of each observation is from its goal's box."""
    return np.abs(np.isin(observations, BOX_CODES).argmax(axis=1) - np.isin(goals, BOX_CODES).argmax(axis=1))


class FakePolicy:
    """Critic values that fall with the box's distance from its goal cell."""

    def predict_values(self, obs):
        value = -box_distance(obs["observation"], obs["desired_goal"]).astype(float)
        return np.repeat(value[:, None], 6, axis=1)


def fake_api():
    """Stand-in for the rollout/support/planner/measures modules with the signatures the report uses."""
    def rollout(policy, env_config, n_episodes, seed):
        rng = np.random.default_rng(seed)
        states = np.stack([grid_observations(rng.integers(0, 16, 5), rng.integers(0, 16, 5))
                           for _ in range(n_episodes)])
        lengths = np.full(n_episodes, 3)
        success = rng.random(n_episodes) < 0.5
        return SimpleNamespace(
            # Each episode its own goal box cell, so that distances (and values) differ from row to row.
            states=states,
            goals=grid_observations(np.zeros(n_episodes, int), rng.integers(0, 16, n_episodes)),
            success=success, first_success=np.where(success, 2, -1),
            init_grids=np.zeros((n_episodes, 4, 4), np.int8),
            step_mask=lambda: np.arange(5)[None, :] <= lengths[:, None])

    def off_support(rollouts, support):
        off = rollouts.states[:, :, 0] == 0
        return SimpleNamespace(off_fraction=off.mean(axis=1),
                               first_off_step=np.where(off.any(axis=1), off.argmax(axis=1), -1))

    return report.RolloutAPI(
        load_support=lambda path: {"path": path},
        rollout=rollout,
        off_support=off_support,
        closed_vs_open=lambda init_grids, support: SimpleNamespace(label="open", closed_fraction=0.25),
        # FakePolicy's value of the same (state, goal) pair, negated: each row of critic_values.csv must
        # hold the value and the distance of one pair.
        optimal_distances=box_distance,
    )


def test_model_sections_run_when_models_and_supports_exist(runs, tmp_path, monkeypatch):
    for run_dir in find_run_dirs(runs):
        (run_dir / "model.zip").write_bytes(b"")
        (run_dir / "train_support.npz").write_bytes(b"")
    monkeypatch.setattr(report, "rollout_api", fake_api)
    monkeypatch.setattr(playback, "load_model", lambda run_dir: SimpleNamespace(policy=FakePolicy()))
    out = tmp_path / "report"
    report.write_report(runs, out, rollout_episodes=3, reps=int(REPS), value_states=10)
    text = (out / "report.md").read_text()
    assert "Skipped sections" not in text
    names = [*FIGURES, f"off_support_{TASK}", f"critic_value_{TASK}",
             *(f"visitation_{TASK}_{algo}" for algo in ALGOS)]
    for name in names:
        assert f"](figures/{name}.png)" in text
        assert (out / "figures" / f"{name}.pdf").is_file()
    episodes = pd.read_csv(out / "rollout_episodes.csv")
    assert len(episodes) == 6 * 2 * 3
    assert set(episodes.columns) >= {"algo", "seed", "split", "episode", "success", "off_support_fraction",
                                      "first_off_step", "first_success_step"}
    values = pd.read_csv(out / "critic_values.csv")
    assert len(values) == 6 * 10 and (values["value"] == -values["optimal_distance"]).all()
    assert values["optimal_distance"].nunique() > 3  # rows differ, so a misaligned column is noticed
    labels = pd.read_csv(out / "stitching_labels.csv")
    assert labels["label"].eq("open").all() and len(labels) == 6
    assert labels["closed_fraction"].eq(0.25).all()


def test_the_rollouts_play_only_the_splits_each_run_evaluated(runs, tmp_path, monkeypatch):
    """A tuning run (``eval.splits: [train]``) is rolled out on train alone, as its record is; with no run
    on the test split, the sections about it are skipped and said so."""
    played = []

    def rollout(policy, env_config, n_episodes, seed):
        played.append(env_config)
        return base.rollout(policy, env_config, n_episodes, seed)

    base = fake_api()
    monkeypatch.setattr(report, "rollout_api", lambda: dataclasses.replace(base, rollout=rollout))
    monkeypatch.setattr(playback, "load_model", lambda run_dir: SimpleNamespace(policy=FakePolicy()))
    for run_dir in find_run_dirs(runs):
        (run_dir / "model.zip").write_bytes(b"")
        (run_dir / "train_support.npz").write_bytes(b"")
        config = yaml.safe_load((run_dir / "config.yml").read_text())
        (run_dir / "config.yml").write_text(yaml.safe_dump({**config, "eval": {"splits": ["train"]}}))
    out = tmp_path / "report"
    report.write_report(runs, out, rollout_episodes=3, reps=int(REPS), value_states=10)
    train = task_from_id(TASK).config("train")
    assert len(played) == 6 and all(config == train for config in played)
    assert set(pd.read_csv(out / "rollout_episodes.csv")["split"]) == {"train"}
    text = (out / "report.md").read_text()
    assert f"- {', '.join(report.TEST_SECTIONS)}: no run evaluated the test split (eval.splits)" in text
    assert f"](figures/visitation_{TASK}_{ALGOS[0]}.png)" in text and "critic_value_" not in text
    assert not (out / "critic_values.csv").exists() and not (out / "stitching_labels.csv").exists()


def test_an_import_error_in_our_own_modules_fails_the_report(runs, tmp_path, monkeypatch):
    run_dir = find_run_dirs(runs)[0]
    (run_dir / "model.zip").write_bytes(b"")
    (run_dir / "train_support.npz").write_bytes(b"")

    def missing():
        raise ImportError("No module named 'sb3_stitch.common.rollouts'")

    monkeypatch.setattr(report, "rollout_api", missing)
    with pytest.raises(ImportError, match="sb3_stitch.common.rollouts"):
        report.write_report(runs, tmp_path / "report", reps=50)
