"""Sweeps over offline datasets: a spec's ``datasets`` section and ``dataset`` axis, checked before anything
runs, the datasets made by the sweep, and trials that train offline into ``offline_<name>`` directories."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
import yaml
from rich.console import Console

from algo_fixtures import TINY_CONFIG
from analysis.datasets import make_dataset
from envs import task_from_id
from sb3_stitch.cli import main
from sb3_stitch.cli.sweep import make_datasets
from sb3_stitch.common.datasets import read_info
from sb3_stitch.common.run_state import COMPLETE, read_run_state
from sb3_stitch.config import CONFIG_DIR
from sb3_stitch.runs import read_run_config
from sb3_stitch.sweep.spec import SpecError, expand, load_spec, select_trials
from sb3_stitch.sweep.trial import run_trial

TASKS = ["no_stitching-g3-b1", "no_stitching-g3-b2"]


@pytest.fixture
def conf(tmp_path) -> Path:
    path = tmp_path / "tiny.yml"
    path.write_text(yaml.safe_dump({"default": TINY_CONFIG}))
    return path


def offline_spec(conf: Path, root: Path, **entry) -> dict:
    """Two agents on two tasks, each on its task's expert and noisy datasets under ``root``."""
    return {"name": "offline", "base": {"timesteps": 30, "eval_freq": 30, "eval_episodes": 4},
            "datasets": {"expert": {"kind": "expert", "episodes": 20, "path": f"{root}/{{task}}/{{name}}"},
                         "noisy": {"kind": "noisy", "episodes": 20, "epsilon": 0.5, "seed": 3,
                                   "path": f"{root}/{{task}}/{{name}}", **entry}},
            "axes": {"algo": ["gcdqn_td", "gcdqn_mc"], "conf": [str(conf)], "task": TASKS,
                     "dataset": ["expert", "noisy"], "seed": [0]}}


def test_an_offline_sweep_plans_one_dataset_per_task_and_offline_variants(conf, tmp_path):
    sweep = expand(offline_spec(conf, tmp_path / "datasets"), out=tmp_path / "out")
    assert len(sweep.trials) == 8
    assert {(t.variant, t.clock, t.n_timesteps) for t in sweep.trials} == {("offline_expert", "updates", 30),
                                                                         ("offline_noisy", "updates", 30)}
    trial = sweep.trials[0]
    assert trial.run_dir == tmp_path / "out" / "gcdqn_td" / TASKS[0] / "offline_expert" / "seed_0"
    assert trial.options.dataset == tmp_path / "datasets" / TASKS[0] / "expert"
    assert [(d.task_id, d.name) for d in sweep.datasets] == [(task, name) for task in TASKS
                                                             for name in ("expert", "noisy")]
    assert sweep.missing_datasets == list(sweep.datasets)  # nothing is made while a spec is read
    assert not (tmp_path / "datasets").exists()


def test_a_named_variant_keeps_its_name_beside_the_dataset(conf, tmp_path):
    spec = offline_spec(conf, tmp_path / "datasets")
    spec["axes"].update(algo=["gcdqn_td"], task=TASKS[:1], dataset=["noisy"],
                        variant={"default": {}, "small_lr": {"learning_rate": 1e-4}})
    assert [t.variant for t in expand(spec, out=tmp_path / "out").trials] == ["offline_noisy",
                                                                              "offline_noisy_small_lr"]


@pytest.mark.parametrize("change, message", [
    ({"epsilon": None}, r"datasets.noisy.epsilon: a noisy dataset needs"),
    ({"kind": "expert"}, r"datasets.noisy.epsilon applies to kind noisy only"),
    ({"kind": "random"}, r"datasets.noisy.kind must be one of"),
    ({"episodes": 0}, r"datasets.noisy.episodes must be a positive integer"),
    ({"size": 3}, r"datasets.noisy: unknown keys \['size'\]"),
    ({"path": "{root}/x"}, r"path: '\{root\}/x' is not a valid template"),
    ({"path": "one_for_all"}, r"one_for_all would hold two datasets, 'noisy' of no_stitching-g3-b1 and "
                              r"'noisy' of no_stitching-g3-b2"),
])
def test_bad_dataset_entries_are_refused_naming_the_key(conf, tmp_path, change, message):
    spec = offline_spec(conf, tmp_path / "datasets", **change)
    with pytest.raises(SpecError, match=message):
        expand(spec, out=tmp_path / "out")


def test_a_dataset_axis_names_only_defined_datasets(conf, tmp_path):
    spec = offline_spec(conf, tmp_path / "datasets")
    spec["axes"]["dataset"] = ["expert", "explore"]
    with pytest.raises(SpecError, match=r"dataset: 'explore' is not defined .*\['expert', 'noisy'\]"):
        expand(spec, out=tmp_path / "out")


def test_an_existing_dataset_must_be_of_the_trials_task_and_hold_what_the_spec_says(conf, tmp_path):
    path = tmp_path / "shared"
    make_dataset(task_from_id(TASKS[1]), "expert", 20, path)
    spec = offline_spec(conf, tmp_path / "datasets")
    spec["datasets"]["expert"]["path"] = str(path)
    spec["axes"].update(task=TASKS[:1], dataset=["expert"])
    with pytest.raises(SpecError, match=f"holds episodes of {TASKS[1]}, but the trials that read it train "
                                        f"on {TASKS[0]}"):
        expand(spec, out=tmp_path / "out")
    spec["axes"]["task"] = TASKS[1:]
    spec["datasets"]["expert"]["episodes"] = 30
    with pytest.raises(SpecError, match=r"already exists with episodes 20 \(the spec says 30\)"):
        expand(spec, out=tmp_path / "out")
    spec["datasets"]["expert"]["episodes"] = 20
    (dataset,) = expand(spec, out=tmp_path / "out").datasets
    assert dataset.exists and not expand(spec, out=tmp_path / "out").missing_datasets


def test_the_sweep_makes_its_datasets_and_its_trials_train_offline(conf, tmp_path, one_torch_thread, capsys):
    spec = offline_spec(conf, tmp_path / "datasets")
    spec["axes"].update(algo=["gcdqn_mc"], task=TASKS[:1])
    sweep = expand(spec, out=tmp_path / "out")
    make_datasets(sweep, Console(quiet=True))
    noisy = read_info(tmp_path / "datasets" / TASKS[0] / "noisy")
    assert (noisy.task_id, noisy.kind, noisy.epsilon, noisy.seed) == (TASKS[0], "noisy", 0.5, 3)
    assert not expand(spec, out=tmp_path / "out").missing_datasets
    trial = sweep.trials[1]
    summary = run_trial(trial.options, trial.run_dir)
    assert (summary["state"], summary["num_timesteps"]) == (COMPLETE, 30)
    config = read_run_config(trial.run_dir)
    assert (config["clock"], config["variant"], config["dataset"]["kind"]) == ("updates", "offline_noisy",
                                                                               "noisy")
    assert read_run_state(trial.run_dir).is_complete
    assert pd.read_csv(trial.run_dir / "evaluations.csv")["timesteps"].max() == 30
    assert "complete at 30 / 30 updates" in (trial.run_dir.parent / "seed_0.log").read_text()
    assert main(["runs", str(tmp_path / "out"), "--json"]) == 0
    (row,) = json.loads(capsys.readouterr().out)
    assert (row["variant"], row["steps"], row["total"], row["clock"]) == ("offline_noisy", 30, 30, "updates")


def test_dry_run_gives_budgets_in_updates_and_the_commands_that_make_the_datasets(conf, tmp_path, capsys,
                                                                                  monkeypatch):
    monkeypatch.setenv("COLUMNS", "400")  # wide enough for rich not to fold a cell over lines
    spec = offline_spec(conf, tmp_path / "datasets")
    spec["axes"].update(algo=["gcdqn_td"], task=TASKS[:1])
    path = tmp_path / "spec.yml"
    path.write_text(yaml.safe_dump(spec))
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "30 updates" in out and "2 of 2 to make" in out
    assert (f"sb3-stitch dataset {TASKS[0]} --kind noisy --episodes 20 --epsilon 0.5 --seed 3 --out "
            f"{tmp_path / 'datasets' / TASKS[0] / 'noisy'}") in out
    assert not (tmp_path / "datasets").exists() and not (tmp_path / "out").exists()


def test_the_shipped_offline_spec_holds_the_data_and_the_updates_fixed():
    sweep = load_spec(CONFIG_DIR / "sweeps" / "offline_td_vs_mc_cpu.yml", out="out")
    assert len(sweep.trials) == 7 * 3 * 2 * 5
    assert {(t.n_timesteps, t.clock) for t in sweep.trials} == {(20_000, "updates")}
    assert {t.variant for t in sweep.trials} == {"offline_expert", "offline_noisy"}
    assert [(d.task_id, d.kind, d.episodes, d.epsilon) for d in sweep.datasets] == [
        (task, kind, 10_000, epsilon) for task in ("quarters-g6-b1", "quarters-g6-b4", "few_to_many-g5-b3-m1")
        for kind, epsilon in (("expert", 0.0), ("noisy", 0.2))]
    confs = {(t.algo_label, t.task_id.split("-")[0]): t.options.conf.relative_to(CONFIG_DIR).as_posix()
             for t in sweep.trials}
    assert confs == {**{(label, "quarters"): f"cpu/tuned_quarters/{label}.yml"
                        for label in ("gcdqn_td", "clearning_td", "clearning_mc", "crl")},
                     ("gcdqn_mc", "quarters"): "cpu/tuned_quarters/gcdqn_td.yml",  # no MC tuning on Quarters
                     **{(label, "few_to_many"): f"cpu/tuned/{label}.yml"
                        for label in ("gcdqn_td", "gcdqn_mc", "clearning_td", "clearning_mc", "crl")},
                     **{(label, regime): f"cpu/{label}.yml" for label in ("gcbc", "gcqrdqn")
                        for regime in ("quarters", "few_to_many")}}
    assert {t.algo_label for t in sweep.trials[:50]} == {"gcdqn_td", "gcdqn_mc"}  # the question first
    # A part of it (sweep --only) makes only the datasets its trials read.
    part = select_trials(sweep, {"dataset": ["noisy"], "task": ["quarters-g6-b4"], "seed": ["0"]})
    assert len(part.trials) == 7 and {t.dataset.name for t in part.trials} == {"noisy"}
    assert [(d.task_id, d.kind) for d in part.datasets] == [("quarters-g6-b4", "noisy")]


def test_the_env_goals_ablation_gives_half_of_each_batch_the_episodes_own_goal():
    sweep = load_spec(CONFIG_DIR / "sweeps" / "offline_env_goals_cpu.yml", out="out")
    assert [t.algo_label for t in sweep.trials[::5]] == ["gcbc", "crl", "gcdqn_td", "gcdqn_mc",  # cheap first
                                                         "clearning_mc"]
    assert {(t.task_id, t.dataset.name, t.n_timesteps, t.clock) for t in sweep.trials} == {
        ("quarters-g6-b1", "noisy", 20_000, "updates")}
    mixtures = {t.algo_label: (t.variant, t.options.params) for t in sweep.trials}
    assert mixtures["gcbc"] == mixtures["crl"] == mixtures["clearning_mc"] == (
        "offline_noisy_env_goals", ("goal_mixture.future=0.5", "goal_mixture.env=0.5"))
    assert mixtures["gcdqn_td"] == mixtures["gcdqn_mc"] == (  # DQN keeps its future:random ratio
        "offline_noisy_env_goals_random",
        ("goal_mixture.future=0.25", "goal_mixture.random=0.25", "goal_mixture.env=0.5"))
    # The same dataset as the main offline sweep's cell, so the two differ by the goals alone.
    main_sweep = load_spec(CONFIG_DIR / "sweeps" / "offline_td_vs_mc_cpu.yml", out="out")
    cell = {(d.task_id, d.kind, d.episodes, d.epsilon, d.seed) for d in main_sweep.datasets}
    assert {(d.task_id, d.kind, d.episodes, d.epsilon, d.seed) for d in sweep.datasets} <= cell
