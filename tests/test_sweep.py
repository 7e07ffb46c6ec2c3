"""``sb3-stitch sweep``: spec expansion and its errors, and sweeps on local Ray and a two-node cluster.

The Ray tests run tiny trials (800 env steps of a 16-unit critic); each starts its own Ray, which
dominates their time. The fault-injection test SIGKILLs a trial's worker process mid-run: Ray
retries the task and the trial resumes from its checkpoint.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import threading
import time
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import pandas as pd
import pytest
import yaml

from algo_fixtures import assert_same_model
from envs import BoxMovingVecEnv
from sb3_stitch.cli import main
from sb3_stitch.cli.train import train
from sb3_stitch.common.checkpoints import latest_checkpoint
from sb3_stitch.common.run_state import COMPLETE, INTERRUPTED, read_run_state, write_run_state
from sb3_stitch.config import CONFIG_DIR
from sb3_stitch.layout import CHECKPOINT_DIR, RUN_STATE_FILE
from sb3_stitch.sweep.progress import TrialProgress, time_left
from sb3_stitch.sweep.runner import SweepResult, concurrent_slots, progress_table
from sb3_stitch.sweep.spec import SpecError, expand, load_spec, select_trials
from sb3_stitch.sweep.trial import trial_log_path

TINY = {"n_envs": 4, "n_timesteps": 800, "policy": "MultiInputPolicy", "buffer_size": 400,
        "learning_starts": 100, "batch_size": 16, "train_freq": 10, "gradient_steps": 4,
        "policy_kwargs": {"net_arch": {"arch": "mlp", "hidden_sizes": [16]}}}


@pytest.fixture
def conf(tmp_path) -> Path:
    path = tmp_path / "tiny.yml"
    path.write_text(yaml.safe_dump({"default": TINY}))
    return path


def tiny_spec(conf_path: Path, **axes) -> dict:
    return {"name": "tiny", "base": {"eval_freq": 400, "eval_episodes": 4, "checkpoint_freq": 120},
            "axes": {"algo": ["gcdqn_td", "crl"], "conf": [str(conf_path)], "task": ["no_stitching-g3-b1"],
                     "seed": [0, 1], **axes}}


def write_spec(path: Path, spec: dict) -> Path:
    path.write_text(yaml.safe_dump(spec))
    return path


# ------------------------------------------------------------------------------------------- spec
def test_the_shipped_specs_expand_to_the_documented_trials():
    comparison = load_spec(CONFIG_DIR / "sweeps" / "comparison.yml", out="out")
    assert len(comparison.trials) == 6 * 2 * 3
    assert comparison.trials[0].run_dir == Path("out/gcdqn_td/quarters-g4-b1/default/seed_0")
    experiments = load_spec(CONFIG_DIR / "sweeps" / "few_to_many_cpu.yml", out="out")
    names = sorted(t.run_dir.relative_to("out").as_posix() for t in experiments.trials)
    expected = [*(f"{algo}/few_to_many-g4-b3-m1/default/seed_{seed}"
                  for algo in ("crl", "clearning_td", "clearning_mc", "gcdqn_td", "gcdqn_mc")
                  for seed in range(5)),
                *(f"crl/few_to_many-g4-b3-m1/dot/seed_{seed}" for seed in range(5)),
                *(f"gcdqn_td/few_to_many-g5-b3-m1/default/seed_{seed}" for seed in range(2))]
    assert names == sorted(expected)
    dot = next(t for t in experiments.trials if t.variant == "dot")
    assert "policy_kwargs.energy=dot" in dot.options.params
    assert str(dot.options.conf).endswith("zoo_configs/cpu/tuned/crl.yml")
    probe = experiments.trials[-1]
    assert probe.task_id == "few_to_many-g5-b3-m1" and probe.options.timesteps == 1600000
    tuning = load_spec(CONFIG_DIR / "sweeps" / "tuning_few_to_many.yml", out="out")
    assert len(tuning.trials) == 6 * 4  # the same number of trials for every agent, CMD's included
    assert {t.variant for t in tuning.trials if t.algo_label == "cmd"} == {
        f"lr{lr}_mrn{k}" for lr in ("3e-4", "1e-3") for k in (4, 8)}
    quasimetric = [trial for name in ("quasimetric_few_to_many_cpu", "quasimetric_few_to_many_5x5_cpu")
                   for trial in load_spec(CONFIG_DIR / "sweeps" / f"{name}.yml", out="out").trials]
    assert {(t.algo_label, t.task_id, t.options.timesteps) for t in quasimetric} == {
        ("cmd", "few_to_many-g4-b3-m1", 800_000), ("cmd", "few_to_many-g5-b3-m1", 3_000_000)}
    assert len(quasimetric) == 2 * 5
    assert all(str(t.options.conf).endswith("tuned/cmd.yml") for t in quasimetric)
    # The longer budget: CMD's 800k runs extended to 2.4M (the same evaluations), beside CRL's.
    long = load_spec(CONFIG_DIR / "sweeps" / "quasimetric_few_to_many_long_cpu.yml", out="out").trials
    assert {(t.algo_label, t.task_id, t.n_timesteps, t.options.eval_freq) for t in long} == {
        (algo, "few_to_many-g4-b3-m1", 2_400_000, 80_000) for algo in ("cmd", "crl")}
    assert len(long) == 2 * 5 and quasimetric[0].run_dir == long[0].run_dir
    tuning_quarters = load_spec(CONFIG_DIR / "sweeps" / "tuning_quarters.yml", out="out")
    assert (len(tuning_quarters.trials) == 4 * 4
            and {t.task_id for t in tuning_quarters.trials} == {"quarters-g6-b1-filtered"})
    for trial in (*tuning.trials, *tuning_quarters.trials):  # the test split is never evaluated while tuning
        assert trial.options.eval_splits == ("train",)
    paper_scale = load_spec(CONFIG_DIR / "sweeps" / "mc_vs_td_few_to_many_5x5.yml", out="out").trials
    assert len(paper_scale) == 5 * 5 + 5  # and CRL with the l2 energy (experiment 2)
    l2 = [trial for trial in paper_scale if trial.variant == "l2"]
    assert {trial.algo_label for trial in l2} == {"crl"} and len(l2) == 5
    assert l2[0].options.params[0] == "policy_kwargs.energy=l2"
    five = load_spec(CONFIG_DIR / "sweeps" / "mc_vs_td_few_to_many_5x5_cpu.yml", out="out").trials
    assert len(five) == 5 * 5 + 5 and {t.task_id for t in five} == {"few_to_many-g5-b3-m1"}
    assert {t.options.timesteps for t in five} == {3000000}
    # The best agent first (it sets the budget), the dot energy last.
    assert [t.algo_label for t in five[:6]] == ["gcdqn_td"] * 5 + ["crl"] and five[-1].variant == "dot"
    paper_quarters = load_spec(CONFIG_DIR / "sweeps" / "quarters_6x6.yml", out="out").trials
    assert len(paper_quarters) == 4 * 4 * 5
    assert {t.task_id for t in paper_quarters} == {f"quarters-g6-b{boxes}" for boxes in range(1, 5)}


def test_the_scaling_specs_run_the_check_first_then_the_big_critics_then_the_middle_size():
    """Issue 29: at a CPU budget on 4x4 (the bf16 check, 5 agents x 5 seeds big, CRL and C-learning TD
    middle), and the paper's 5x5 panel for a GPU cluster (both sizes, full-scale configs)."""
    cpu = load_spec(CONFIG_DIR / "sweeps" / "scaling_few_to_many_cpu.yml", out="out").trials
    assert [(t.variant, t.seed) for t in cpu[:4]] == [
        ("check_fp32", 0), ("check_bf16", 0), ("check_fp32", 1), ("check_bf16", 1)]
    assert {t.options.timesteps for t in cpu[:4]} == {200_000} and {t.algo_label for t in cpu[:4]} == {"crl"}
    big = [t for t in cpu if t.variant == "big"]
    assert [t.algo_label for t in big[::5]] == ["crl", "clearning_td", "gcdqn_mc", "gcdqn_td", "clearning_mc"]
    assert len(big) == 25 and {t.options.timesteps for t in big} == {800_000}
    middle = [t for t in cpu if t.variant == "middle"]
    assert {t.algo_label for t in middle} == {"crl", "clearning_td"} and len(middle) == 10
    assert len(cpu) == 4 + 25 + 10 and cpu[-1].variant == "middle"
    assert {t.task_id for t in cpu} == {"few_to_many-g4-b3-m1"}
    assert all(str(t.options.conf).endswith(f"tuned/{t.algo_label}.yml") for t in cpu)
    gpu = load_spec(CONFIG_DIR / "sweeps" / "scaling_few_to_many_5x5.yml", out="out").trials
    assert len(gpu) == 2 * 5 * 5 and {t.task_id for t in gpu} == {"few_to_many-g5-b3-m1"}
    assert {(t.variant, Path(t.options.conf).parent.name) for t in gpu} == {("small", "zoo_configs"),
                                                                              ("big", "big")}


def test_the_paper_scale_specs_of_issue_31_name_the_papers_set_ups():
    """CMD against CRL with the l2 energy on 5x5 and 6x6 (3 boxes), and the box count on 5x5 with 4
    boxes for the paper's three agents, all with the full-scale configs (a GPU cluster's runs)."""
    quasimetric = load_spec(CONFIG_DIR / "sweeps" / "quasimetric_few_to_many.yml", out="out").trials
    assert {(t.algo_label, t.variant, t.task_id) for t in quasimetric} == {
        (algo, variant, f"few_to_many-g{grid}-b3-m1") for algo, variant in (("cmd", "default"), ("crl", "l2"))
        for grid in (5, 6)}
    assert len(quasimetric) == 2 * 2 * 5
    assert all(t.options.params == ("policy_kwargs.energy=l2",) for t in quasimetric if t.variant == "l2")
    box_count = load_spec(CONFIG_DIR / "sweeps" / "box_count_few_to_many.yml", out="out").trials
    assert {t.task_id for t in box_count} == {"no_stitching-g5-b4",
                                              *(f"few_to_many-g5-b4-m{m}" for m in (1, 2, 3))}
    assert {t.algo_label for t in box_count} == {"gcdqn_td", "crl", "clearning_td"} and len(box_count) == 60
    for trial in (*quasimetric, *box_count):
        assert Path(trial.options.conf).parent.name == "zoo_configs"
        assert trial.options.timesteps is None  # the config's own 500M env steps


def test_the_quarters_specs_name_the_filter_they_ran_with():
    """The committed Quarters records were made with the training filter, so their specs name it (and
    pass it to train); the paper's set-up, as its authors ran it, has none (issue 30)."""
    for name in ("quarters_6x6_cpu", "quarters_6x6_b4_long_cpu", "tuning_quarters", "tuning_quarters_4x4"):
        for trial in load_spec(CONFIG_DIR / "sweeps" / f"{name}.yml", out="out").trials:
            assert trial.task_id.endswith("-filtered") and trial.options.quarter_filter, name
    unfiltered = load_spec(CONFIG_DIR / "sweeps" / "quarters_6x6_unfiltered_cpu.yml", out="out").trials
    assert not any(trial.options.quarter_filter for trial in unfiltered)
    default = {(t.algo_label, t.task_id) for t in unfiltered if t.variant == "default"}
    assert default == {(agent, f"quarters-g6-b{boxes}") for agent in ("gcdqn_td", "clearning_td", "crl")
                       for boxes in range(1, 5)}
    assert len(unfiltered) == 5 * (3 * 4 + 1)  # 5 seeds of each, and of the encoding ablation
    raw = [t for t in unfiltered if t.variant == "raw"]
    assert {t.task_id for t in raw} == {"quarters-g6-b4"}
    assert raw[0].options.params == ("policy_kwargs.encoding=raw",)
    # The long spec extends both encodings' 4-box runs: the same run directories below its --out, so the
    # copied 2M runs are the ones it trains on, the one-hot trials first.
    long = load_spec(CONFIG_DIR / "sweeps" / "quarters_6x6_unfiltered_b4_long_cpu.yml", out="out").trials
    assert [(t.variant, t.seed) for t in long] == [(v, seed) for v in ("default", "raw") for seed in range(5)]
    short = {(t.variant, t.seed): t for t in unfiltered
             if (t.algo_label, t.task_id) == ("gcdqn_td", "quarters-g6-b4")}
    for trial in long:
        assert trial.run_dir == short[trial.variant, trial.seed].run_dir and trial.n_timesteps == 6_003_200
        assert trial.options.params == short[trial.variant, trial.seed].options.params


def test_expansion_is_the_product_of_the_axes(conf, tmp_path):
    sweep = expand(tiny_spec(conf, variant={"default": {}, "lr": {"learning_rate": 3e-4}}), out=tmp_path)
    assert len(sweep.trials) == 2 * 2 * 2
    assert len({t.run_dir for t in sweep.trials}) == 8
    assert {t.algo_label for t in sweep.trials} == {"gcdqn_td", "crl"}


@pytest.mark.parametrize("splits", [["train"], "train"])
def test_a_train_only_sweep_evaluates_the_train_split_alone(conf, tmp_path, splits):
    """Tuning sweeps set ``eval_splits: [train]`` in base (a list, or one name) and never see the test
    split."""
    spec = tiny_spec(conf, algo=["gcdqn_td"], seed=[0])
    spec["base"] = {"eval_freq": 400, "eval_episodes": 4, "checkpoint_freq": 0, "timesteps": 800,
                    "eval_splits": splits, "no_progress_bar": True}
    with pytest.raises(SpecError, match="no_progress_bar"):  # set by the sweep itself
        expand(spec, out=tmp_path / "out")
    del spec["base"]["no_progress_bar"]
    (trial,) = expand(spec, out=tmp_path / "out").trials
    assert trial.options.eval_splits == ("train",)
    assert train(replace(trial.options, no_progress_bar=True)) == 0
    config = yaml.safe_load((trial.run_dir / "config.yml").read_text())
    assert config["eval"]["splits"] == ["train"]
    evaluations = pd.read_csv(trial.run_dir / "evaluations.csv")
    assert set(evaluations["split"]) == {"train"} and sorted(set(evaluations["timesteps"])) == [400, 800]


def test_conf_templates_name_the_algorithm_or_its_label(conf, tmp_path):
    per_label = tmp_path / "gcdqn_mc.yml"
    per_label.write_text(conf.read_text())
    spec = tiny_spec(conf, algo=["gcdqn_mc"], seed=[0], conf=[str(tmp_path / "{label}.yml")])
    (trial,) = expand(spec, out=tmp_path / "out").trials
    assert trial.options.conf == per_label.resolve()
    spec["axes"]["conf"] = [str(tmp_path / "{target}.yml")]
    with pytest.raises(SpecError, match=r"conf: .*\{algo\}.*\{label\}"):
        expand(spec, out=tmp_path / "out")


@pytest.mark.parametrize("change, message", [
    ({"colour": "red"}, r"unknown keys \['colour'\]"),
    ({"axes": {"task": ["no_stitching-g3-b1"]}}, r"missing \['algo'\]"),
    ({"axes": {"algo": ["dqn"], "task": ["no_stitching-g3-b1"]}}, "unknown algorithm 'dqn'"),
    ({"axes": {"algo": ["crl"], "task": ["sokoban-g3-b1"]}}, "task"),
    ({"axes": {"algo": [], "task": ["no_stitching-g3-b1"]}}, "algo has no values"),
    ({"axes": {"algo": ["crl"], "task": ["no_stitching-g3-b1"], "speed": [1]}}, r"unknown axes \['speed'\]"),
    ({"base": {"seed": 3}}, "'seed' is set by the sweep"),
    ({"base": {"learning_rate": 3}}, "unknown train option 'learning_rate'"),
    ({"groups": [{"variant": ["l2"]}]}, "'l2' is not defined"),
    ({"axes": {"algo": ["crl"], "task": ["no_stitching-g3-b1"], "variant": {"x": {"energy2": "l2"}}}},
     r"unknown keys \['energy2'\]"),
    ({"axes": {"algo": ["crl"], "task": ["no_stitching-g3-b1"], "conf": ["missing.yml"]}},
     "config file .*missing.yml does not exist"),
])
def test_bad_specs_fail_before_anything_runs_naming_the_key(conf, tmp_path, change, message):
    spec = {**tiny_spec(conf), **change}
    if "axes" in change and "conf" not in change["axes"]:
        spec["axes"] = {**change["axes"], "conf": [str(conf)]}
    with pytest.raises(SpecError, match=message):
        expand(spec, out=tmp_path)


def test_two_trials_in_one_run_directory_are_refused(conf, tmp_path):
    copy = tmp_path / "copy.yml"
    copy.write_text(conf.read_text())
    with pytest.raises(SpecError, match="two trials map to one run directory"):
        expand(tiny_spec(conf, conf=[str(conf), str(copy)]), out=tmp_path)


def test_time_left_falls_back_from_the_trials_rate_to_its_task_then_its_agent():
    spec = [*[("dqn", "a", "default", 1000)] * 3, ("dqn", "a", "default", 1200),
            ("dqn", "b", "default", 1200), ("dqn", "c", "big", 1200), ("dqn", "b", "big", 1200),
            ("dqn", "b", "tiny", 1200),
            ("dqn", "a", "default", 1000), ("crl", "a", "default", 1200), ("cmd", "a", "default", 1200)]
    trials = [SimpleNamespace(algo_label=algo, task_id=task, variant=variant, n_timesteps=budget)
              for algo, task, variant, budget in spec]
    progress = [
        TrialProgress(state=COMPLETE, steps=1000, total=1000, steps_per_s=10.0, elapsed=500),
        # Resumed from its checkpoint (400, not the 600 it reached), up to the budget it records.
        TrialProgress(state=INTERRUPTED, steps=600, total=1000, steps_per_s=30.0, elapsed=300,
                      resume_from=400),
        TrialProgress(state="running", steps=300, total=1000, steps_per_s=80.0, elapsed=200, resume_from=200),
        TrialProgress(),  # new: the median of its agent, task and variant (10, 30, 80)
        TrialProgress(),  # task b: its agent and variant's median, the same rates
        TrialProgress(state="running", steps=100, total=1200, steps_per_s=60.0, elapsed=150),
        TrialProgress(),  # dqn big on task b: dqn big's median (60)
        TrialProgress(),  # dqn tiny: none measured, dqn's median (10, 30, 60, 80)
        # Its own rate after 30 s is warm-up: the group's median instead, from its checkpoint at 100.
        TrialProgress(state="running", steps=150, total=1000, steps_per_s=1000.0, elapsed=30,
                      resume_from=100),
        TrialProgress(),  # crl: no rate anywhere
        # Complete at 600 of a budget raised to 1200: extended from its final checkpoint, at its own rate.
        TrialProgress(state=COMPLETE, steps=600, total=600, steps_per_s=10.0, elapsed=500, resume_from=600),
    ]
    assert time_left(trials, progress) == pytest.approx([0.0, 20.0, 10.0, 40.0, 40.0, 20.0, 20.0, 1200 / 45,
                                                         30.0, None, 60.0])


def test_the_live_table_costs_running_trials_from_where_they_are(conf, tmp_path):
    sweep = load_spec(write_spec(tmp_path / "spec.yml", tiny_spec(conf)), out=tmp_path / "out")
    done, running, stale_failed, stale_stopped = sweep.trials
    result = SweepResult(states={done.name: "complete", running.name: "running"})
    progress = {
        done.name: TrialProgress(state=COMPLETE, steps=800, total=800, steps_per_s=4.0, elapsed=200),
        running.name: TrialProgress(state="running", steps=500, total=800, steps_per_s=0.05, elapsed=150),
        # Not submitted yet; their run directories say what an earlier sweep left.
        stale_failed.name: TrialProgress(state="failed", steps=300, total=800, steps_per_s=0.1, elapsed=300),
        stale_stopped.name: TrialProgress(state=INTERRUPTED, steps=450, total=800),
    }
    # running: 300 steps left from where it is (not 800), at its 0.05/s: 6000 s. The earlier failure is
    # resumed from its checkpoint at 200, at its 0.1/s: 6000 s; the stopped one from 400, at crl's
    # median rate (0.1): 4000 s. 16000 s in all; with 2 slots at least the longest, 8000 s.
    table = progress_table(sweep, result, progress, time.monotonic(), slots=2,
                           resume_points={stale_failed.name: 200, stale_stopped.name: 400})
    assert table.caption.endswith("time left at the measured rates: 4.4 trial-hours, about 2.2 h with 2 "
                                  "trials at a time")


@pytest.mark.parametrize("resources, limit, gpus, slots", [
    ({"CPU": 16.0, "GPU": 2.0}, 80, 1, 2), ({"CPU": 2.0}, 80, 0, 2), ({"CPU": 16.0}, 3, 0, 3), ({}, 5, 0, 1)])
def test_the_slots_are_what_the_cluster_holds(resources, limit, gpus, slots):
    assert concurrent_slots(resources, limit, cpus_per_trial=1, gpus_per_trial=gpus) == slots


def test_dry_run_prints_the_trials_and_starts_nothing(conf, tmp_path, capsys):
    spec = write_spec(tmp_path / "spec.yml", tiny_spec(conf))
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out"), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "4 trials (0 to skip, 0 to resume, 4 to start)" in out and not (tmp_path / "out").exists()
    assert "time left: not known until a trial of each agent has trained for a while" in out


def test_only_runs_a_part_of_the_sweep_in_its_order_and_refuses_what_the_sweep_lacks(conf, tmp_path):
    sweep = expand(tiny_spec(conf), out=tmp_path / "out")
    part = select_trials(sweep, {"algo": ["crl"], "seed": ["1", "0"]})
    assert [(t.algo_label, t.seed) for t in part.trials] == [("crl", 0), ("crl", 1)]  # the spec's order
    assert part.trials[0].run_dir == next(t.run_dir for t in sweep.trials if t.algo_label == "crl")
    assert select_trials(sweep, {"dataset": ["online"]}).trials == sweep.trials  # no dataset: online
    with pytest.raises(SpecError, match=r"--only algo: \['dqn'\] not in this sweep; its values: "
                                         r"\['gcdqn_td', 'crl'\]"):
        select_trials(sweep, {"algo": ["dqn"]})
    with pytest.raises(SpecError, match=r"--only colour=...: unknown key; valid keys: \['algo', 'task'"):
        select_trials(sweep, {"colour": ["red"]})
    two = expand(tiny_spec(conf, seed=[0, 1]) | {"groups": [{"algo": ["crl"], "seed": [0]},
                                                            {"algo": ["gcdqn_td"], "seed": [1]}]})
    with pytest.raises(SpecError, match="selects no trial of tiny"):
        select_trials(two, {"algo": ["crl"], "seed": ["1"]})


def test_the_only_option_selects_trials_on_the_command_line(conf, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "400")
    spec = write_spec(tmp_path / "spec.yml", tiny_spec(conf))
    out = str(tmp_path / "out")
    dry_run = ["sweep", str(spec), "--out", out, "--dry-run"]
    assert main([*dry_run, "--only", "algo=crl", "--only", "seed=0"]) == 0
    assert "1 trials (0 to skip, 0 to resume, 1 to start)" in capsys.readouterr().out
    assert main([*dry_run, "--only", "seed=0", "--only", "seed=1"]) == 0
    assert "4 trials" in capsys.readouterr().out  # one key repeated: its values add up
    assert main([*dry_run, "--only", "seed=7"]) == 2
    assert "--only seed: ['7'] not in this sweep; its values: ['0', '1']" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["sweep", str(spec), "--dry-run", "--only", "seed"])
    assert "expected KEY=V1[,V2...]" in capsys.readouterr().err


def test_dry_run_says_what_resume_would_do_with_each_trial(conf, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "400")  # wide enough for rich not to fold a cell over lines
    spec = write_spec(tmp_path / "spec.yml", tiny_spec(conf))
    done, stopped, stateless, corrupt = load_spec(spec, out=tmp_path / "out").trials
    for trial in (done, stopped, stateless, corrupt):
        trial.run_dir.mkdir(parents=True)
        (trial.run_dir / "config.yml").write_text("algo: gcdqn_td\n")
    write_run_state(done.run_dir, COMPLETE, 800, 800)
    write_run_state(stopped.run_dir, INTERRUPTED, 100, 800)
    (corrupt.run_dir / RUN_STATE_FILE).write_text("{")
    # The complete run trained at 20 env steps/s; its last progress row (the closing update) has no rate.
    progress = "time/total_timesteps,time/fps,time/time_elapsed,train/loss\n800,20,200,0.1\n,,,0.2\n"
    (done.run_dir / "progress.csv").write_text(progress)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out"), "--dry-run"]) == 0
    out = capsys.readouterr().out
    # The stopped trial of the same agent and task has no checkpoint: 800 steps left at that rate. crl
    # has no rate yet, and the unreadable trial none to give.
    assert re.search(r"interrupted at 100 / 800 env steps\s*│\s*40 s", out)
    assert re.search(r"complete at 800 / 800 env steps\s*│\s*-", out)
    assert "plus 2 trials of agents with no measured rate yet" in out
    # A begun run without a run state is resumed by the sweep (planned_action), not skipped.
    assert "4 trials (1 to skip, 2 to resume, 0 to start, 1 unreadable)" in out
    assert "complete at 800 / 800 env steps" in out and "interrupted at 100 / 800 env steps" in out
    assert "no run state" in out and "is not a valid run state" in out
    assert f"run directories: {tmp_path / 'out'}/<algo>/<task>/<variant>/seed_<seed>" in out


def test_a_diverged_trial_is_neither_resumed_nor_restarted(conf, tmp_path, capsys, monkeypatch):
    """Its resume would repeat the diverging updates (the run keeps its config): the dry run says so, and
    the trial fails at once with what to do, never training (the sweep reports it with that message)."""
    from sb3_stitch.common.run_state import FAILED
    from sb3_stitch.sweep.trial import DIVERGED, TrialError, planned_action, run_trial

    monkeypatch.setenv("COLUMNS", "400")
    spec = write_spec(tmp_path / "spec.yml", tiny_spec(conf))
    trial = load_spec(spec, out=tmp_path / "out").trials[0]
    trial.run_dir.mkdir(parents=True)
    (trial.run_dir / "config.yml").write_text("algo: gcdqn_td\n")
    state = write_run_state(trial.run_dir, FAILED, 200, 400,
                            error="TrainingDivergedError: training diverged: mean loss nan")
    assert planned_action(trial.run_dir, state) == DIVERGED
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out"), "--dry-run"]) == 0
    assert "4 trials (0 to skip, 0 to resume, 3 to start, 1 diverged)" in capsys.readouterr().out
    with pytest.raises(TrialError, match="neither resumes nor restarts a diverged trial"):
        run_trial(trial.options, trial.run_dir)
    assert read_run_state(trial.run_dir).num_timesteps == 200  # nothing trained
    other = write_run_state(trial.run_dir, FAILED, 200, 400, error="RuntimeError: a worker died")
    assert planned_action(trial.run_dir, other) == "resume"  # any other failure is resumed as before


@pytest.mark.parametrize("algo", ["gcdqn_td", "clearning_mc", "crl", "cmd", "gcqrdqn", "gcbc"])
def test_a_raised_budget_extends_a_complete_trial_exactly_and_a_lowered_one_is_refused(
        algo, conf, tmp_path, capsys, monkeypatch, one_torch_thread):
    """Raising a spec's timesteps and resuming trains each complete run on from its final checkpoint,
    ending bitwise as a run of the longer budget from the start; lowering it below a complete run is an
    error, never a silent skip."""
    from sb3_stitch.sweep.trial import (EXTEND, NO_CHECKPOINT, OVER_BUDGET, TrialError, planned_action,
                                        run_trial)

    monkeypatch.setenv("COLUMNS", "400")
    spec = tiny_spec(conf, algo=[algo], seed=[0])
    short = write_spec(tmp_path / "short.yml", spec | {"base": {**spec["base"], "timesteps": 400}})
    long = write_spec(tmp_path / "long.yml", spec | {"base": {**spec["base"], "timesteps": 810}})
    out = tmp_path / "out"
    trial = load_spec(short, out=out).trials[0]
    assert run_trial(trial.options, trial.run_dir, budget=trial.n_timesteps)["state"] == COMPLETE
    longer = load_spec(long, out=out).trials[0]
    assert longer.run_dir == trial.run_dir and longer.n_timesteps == 840  # whole rollouts of 40 steps
    assert planned_action(trial.run_dir, read_run_state(trial.run_dir), longer.n_timesteps) == EXTEND
    assert main(["sweep", str(long), "--out", str(out), "--dry-run"]) == 0
    assert "1 trials (0 to skip, 0 to resume, 0 to start, 1 to extend)" in capsys.readouterr().out
    summary = run_trial(longer.options, longer.run_dir, budget=longer.n_timesteps)
    assert (summary["state"], summary["num_timesteps"]) == (COMPLETE, 840)
    log = trial_log_path(trial.run_dir).read_text()
    assert "extending from the checkpoint at 400 env steps, to 840 env steps" in log
    fresh = load_spec(long, out=tmp_path / "fresh").trials[0]
    run_trial(fresh.options, fresh.run_dir, budget=fresh.n_timesteps)
    assert_same_model(fresh.run_dir / "model.zip", trial.run_dir / "model.zip")
    evaluations = [run_dir / "evaluations.csv" for run_dir in (fresh.run_dir, trial.run_dir)]
    assert evaluations[0].read_bytes() == evaluations[1].read_bytes()

    # A record copied without its checkpoint cannot be extended: refused before anything trains.
    record = tmp_path / "records" / trial.run_dir.relative_to(out)
    shutil.copytree(trial.run_dir, record, ignore=shutil.ignore_patterns("checkpoint*"))
    assert planned_action(record, read_run_state(record), 880) == NO_CHECKPOINT
    with pytest.raises(TrialError, match="holds no complete checkpoint to extend it from"):
        run_trial(trial.options, record, budget=880)
    (record / CHECKPOINT_DIR).mkdir()  # an empty checkpoint folder is no checkpoint either
    assert planned_action(record, read_run_state(record), 880) == NO_CHECKPOINT

    assert planned_action(trial.run_dir, read_run_state(trial.run_dir), 400) == OVER_BUDGET
    assert main(["sweep", str(short), "--out", str(out), "--dry-run"]) == 0
    assert "1 trials (0 to skip, 0 to resume, 0 to start, 1 over budget)" in capsys.readouterr().out
    with pytest.raises(TrialError, match="complete at 840 / 840 env steps, more than the spec's 400; a run "
                                         "cannot be shortened"):
        run_trial(trial.options, trial.run_dir, budget=400)
    assert read_run_state(trial.run_dir).num_timesteps == 840


# --------------------------------------------------------------------------------------- local Ray
def test_a_sweep_runs_resumes_and_skips_on_local_ray(conf, tmp_path, monkeypatch, capsys):
    """An interrupted trial resumes, new ones start, and a second --resume runs nothing."""
    spec_path = write_spec(tmp_path / "spec.yml", tiny_spec(conf))
    sweep = load_spec(spec_path, out=tmp_path / "out")
    first = sweep.trials[0]
    original, calls = BoxMovingVecEnv.step_wait, {"n": 0}

    def step_wait(self):
        calls["n"] += 1
        if calls["n"] == 70:
            os.kill(os.getpid(), signal.SIGINT)
        return original(self)

    monkeypatch.setattr(BoxMovingVecEnv, "step_wait", step_wait)
    assert train(first.options) == 130  # the trial as the sweep would start it, stopped midway
    monkeypatch.undo()
    assert read_run_state(first.run_dir).state == "interrupted"
    out = str(tmp_path / "out")
    assert main(["sweep", str(spec_path), "--out", out]) == 2
    assert "pass --resume" in capsys.readouterr().err
    assert main(["sweep", str(spec_path), "--out", out, "--resume"]) == 0
    for trial in sweep.trials:
        state = read_run_state(trial.run_dir)
        assert state.state == "complete" and state.num_timesteps == 800, trial.name
    assert "resuming from the checkpoint at" in trial_log_path(first.run_dir).read_text()
    assert all("starting" in trial_log_path(t.run_dir).read_text() for t in sweep.trials[1:])
    assert (tmp_path / "out" / "report" / "report.md").is_file()
    assert "final success" in capsys.readouterr().out
    assert main(["sweep", str(spec_path), "--out", out, "--resume"]) == 0
    # complete trials are skipped without a new attempt
    assert all(trial_log_path(t.run_dir).read_text().count("attempt ") == 1 for t in sweep.trials)


# ---------------------------------------------------------------------------- cluster + fault
def kill_when_checkpointed(run_dir: Path, steps: int, killed: dict) -> None:
    """SIGKILL the process training ``run_dir`` once its checkpoint has ``steps`` env steps."""
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        log = trial_log_path(run_dir)
        checkpoint = latest_checkpoint(run_dir / "checkpoint", verify_hashes=False)
        if log.is_file() and checkpoint is not None and checkpoint.num_timesteps >= steps:
            pid = int(re.search(r"\(pid (\d+)\)", log.read_text()).group(1))
            os.kill(pid, signal.SIGKILL)
            killed["pid"] = pid
            return
        time.sleep(0.005)


def test_a_two_node_cluster_runs_trials_on_both_and_survives_a_killed_worker(conf, tmp_path):
    ray = pytest.importorskip("ray")
    from ray.cluster_utils import Cluster

    from sb3_stitch.sweep.runner import run_sweep

    sweep = expand({**tiny_spec(conf, algo=["gcdqn_td"]), "base": {
        "eval_freq": 400, "eval_episodes": 4, "checkpoint_freq": 120, "timesteps": 2000}},
                   out=tmp_path / "out")
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    cluster.add_node(num_cpus=1)
    killed: dict = {}
    watcher = threading.Thread(target=kill_when_checkpointed, args=(sweep.trials[0].run_dir, 480, killed))
    watcher.start()
    try:
        result = run_sweep(sweep, address=cluster.address, retries=2)
    finally:
        watcher.join()
        ray.shutdown()
        cluster.shutdown()
    assert killed, "the trial ended before its worker could be killed"
    assert result.states == {t.name: "complete" for t in sweep.trials} and not result.errors
    assert len(set(result.nodes.values())) == 2  # one trial per node
    victim = sweep.trials[0].run_dir
    log = trial_log_path(victim).read_text()
    assert re.search(r"attempt 2 .*resuming from the checkpoint at \d", log), log
    assert read_run_state(victim).num_timesteps == 2000
    evaluations = pd.read_csv(victim / "evaluations.csv")
    assert not evaluations.duplicated(["timesteps", "split", "metric"]).any()


def test_a_train_only_sweep_gets_its_table_and_a_reason_for_the_missing_report(tmp_path):
    from rich.console import Console

    from sb3_stitch.cli.sweep import summarize_sweep
    from sb3_stitch.common.run_state import COMPLETE, write_run_state
    from sb3_stitch.runs import write_config

    for variant, value in (("lr3e-4", 0.25), ("lr1e-3", 0.75)):
        run_dir = tmp_path / "crl" / "quarters-g4-b1" / variant / "seed_0"
        run_dir.mkdir(parents=True)
        write_config(run_dir, {"algo": "crl", "task_id": "quarters-g4-b1", "critic": "small",
                               "variant": variant, "seed": 0, "n_timesteps": 100})
        pd.DataFrame([{"timesteps": 100, "split": "train", "metric": "success", "value": value}]).to_csv(
            run_dir / "evaluations.csv", index=False)
        write_run_state(run_dir, COMPLETE, 100, 100)
    console = Console(record=True, width=200)
    summarize_sweep(tmp_path, console)
    text = console.export_text()
    assert "crl[lr1e-3]" in text and "0.750" in text and "no summary" not in text
    assert "no report:" in text and "'test' split" in text
