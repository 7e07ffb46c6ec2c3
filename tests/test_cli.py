"""The ``sb3-stitch`` command line: train / eval / record end to end on a tiny budget, help, and errors.

Training runs once per module (a few hundred env steps of a tiny network); the error cases must fail
before anything is trained, so they also check that no run directory was created.
"""

from __future__ import annotations

import argparse
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
import yaml
from PIL import Image

from analysis import runs as analysis_runs
from envs import SPLITS, make_task
from sb3_stitch import ALGORITHMS
from sb3_stitch.cli import main
from sb3_stitch.cli.evaluate import add_eval_arguments, add_record_arguments
from sb3_stitch.cli.train import add_train_arguments, options_from_args
from sb3_stitch.common.evaluation import METRICS
from sb3_stitch.common.support import SupportIndex
from sb3_stitch.config import CONFIG_DIR
from sb3_stitch.experiment import TrainRequest, request_from_config, resolve
from sb3_stitch.runs import algo_class_of, load_run, read_run_config

from algo_fixtures import TINY_CONFIG

SEED = 3
EVAL_EPISODES = 4


def write_config(path: Path, section: dict, name: str = "default") -> Path:
    path.write_text(yaml.safe_dump({name: section}))
    return path


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> tuple[Path, str]:
    """A GCDQN-TD run trained through ``sb3-stitch train`` (with its printed output)."""
    root = tmp_path_factory.mktemp("cli")
    conf = write_config(root / "tiny.yml", TINY_CONFIG)
    argv = ["train", "--conf", str(conf), "--run-dir", str(root / "runs"), "--seed", str(SEED),
            "--eval-freq", "200", "--eval-episodes", str(EVAL_EPISODES)]
    assert main(argv) == 0
    return root / "runs" / "gcdqn_td" / "quarters-g4-b1" / f"seed_{SEED}", str(conf)


def test_train_writes_every_file_of_the_run_layout(trained):
    run_dir, _ = trained
    for name in ("model.zip", "config.yml", "progress.csv", "evaluations.csv", "train_support.npz"):
        assert (run_dir / name).is_file(), name


def test_train_writes_tensorboard_events(trained):
    pytest.importorskip("tensorboard", reason="tensorboard events need the tensorboard package")
    run_dir, _ = trained
    assert list((run_dir / "tb").rglob("events.out.tfevents.*"))


def test_config_is_fully_resolved_and_rebuilds_the_model(trained):
    run_dir, conf = trained
    config = yaml.safe_load((run_dir / "config.yml").read_text())
    assert config["algo"] == "gcdqn_td" and config["algo_name"] == "gcdqn"
    assert config["task_id"] == "quarters-g4-b1" and config["regime"] == "quarters"
    assert make_task(**config["task"]).task_id == config["task_id"]
    assert config["seed"] == SEED and config["n_envs"] == 4 and config["n_timesteps"] == 400
    assert config["critic"] == {"arch": "mlp", "hidden_sizes": [16]}
    assert config["conf"] == {"file": conf, "section": "default"}
    hyperparams = config["hyperparams"]
    # Values the YAML left out are recorded too, with the values the model used.
    assert hyperparams["target"] == "td" and hyperparams["gamma"] == 0.99
    assert hyperparams["goal_mixture"] == {"future": 0.5, "random": 0.5}
    assert hyperparams["policy_kwargs"]["target_entropy"] == 1.1
    algo_class = algo_class_of(config)
    assert algo_class is ALGORITHMS["gcdqn"]
    env = make_task(**config["task"]).make_vec_env("train", n_envs=config["n_envs"])
    rebuilt = algo_class(env=env, **hyperparams)
    assert rebuilt.target == "td" and rebuilt.batch_size == 16


def test_evaluations_and_progress_hold_the_stitching_evaluation(trained):
    run_dir, _ = trained
    evaluations = pd.read_csv(run_dir / "evaluations.csv")
    assert list(evaluations.columns) == ["timesteps", "split", "metric", "value"]
    assert set(evaluations["split"]) == {*SPLITS, "gap"}
    assert set(evaluations.loc[evaluations["split"] != "gap", "metric"]) == set(METRICS)
    # Evaluations every 200 env steps (50 steps of 4 envs), and the final one at the end of training.
    assert sorted(set(evaluations["timesteps"])) == [200, 400]
    success = evaluations[evaluations["metric"] == "success"]
    assert success["value"].between(-1, 1).all()
    progress = pd.read_csv(run_dir / "progress.csv")
    expected = {"eval/test/success", "eval/train/success", "eval/gap", "rollout/success_rate"}
    assert expected <= set(progress.columns)
    final = evaluations.query("timesteps == 400 and split == 'test' and metric == 'success'")["value"].item()
    assert progress["eval/test/success"].dropna().iloc[-1] == pytest.approx(final)
    support = SupportIndex.load(run_dir / "train_support.npz")
    assert len(support) > 0


def test_eval_and_record_read_the_run_directory(trained, tmp_path, capsys):
    run_dir, _ = trained
    assert main(["eval", str(run_dir), "--episodes", "3"]) == 0
    out = capsys.readouterr().out
    assert "gcdqn_td on quarters-g4-b1" in out and "generalization gap" in out
    assert re.search(r"train .*\b3\b", out) and re.search(r"test .*\b3\b", out)
    assert main(["eval", str(run_dir), "--split", "test", "--episodes", "2"]) == 0
    out = capsys.readouterr().out
    assert "test" in out and "train " not in out and "gap" not in out

    gif = tmp_path / "episode.gif"
    assert main(["record", str(run_dir), "--split", "test", "--out", str(gif), "--full-episode"]) == 0
    assert "101 frames written" in capsys.readouterr().out
    with Image.open(gif) as image:
        assert image.format == "GIF" and image.n_frames > 1


def test_eval_plays_another_episode_length_on_request(trained, capsys):
    run_dir, _ = trained
    assert main(["eval", str(run_dir), "--episodes", "3", "--episode-length", "2"]) == 0
    assert "3 episodes per split, 2 steps per episode" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["eval", str(run_dir), "--episode-length", "0"])
    assert "--episode-length: must be a positive integer, got 0" in capsys.readouterr().err


def test_train_refuses_to_overwrite_a_run(trained, capsys):
    run_dir, conf = trained
    argv = ["train", "--conf", conf, "--run-dir", str(run_dir.parents[2]), "--seed", str(SEED)]
    assert main(argv) == 2
    assert "already holds a run; pass --overwrite" in capsys.readouterr().err


def resolve_argv(argv: list[str]) -> TrainRequest:
    """The request a ``train`` command line resolves to."""
    return resolve(options_from_args(add_train_arguments(argparse.ArgumentParser()).parse_args(argv)))


def test_default_train_is_the_cpu_scale_main_job():
    request = resolve_argv([])
    assert request.algo == "gcdqn" and request.task.task_id == "quarters-g4-b1"
    assert request.conf == CONFIG_DIR / "cpu" / "gcdqn.yml"
    assert request.section == "BoxMoving-quarters-g4-b1-train-v0"
    assert (request.n_envs, request.n_timesteps) == (64, 400_000)
    hyperparams = request.hyperparams
    assert hyperparams["target"] == "td" and hyperparams["buffer_size"] == 64 * 1000
    assert (hyperparams["train_freq"], hyperparams["gradient_steps"]) == (100, 100)


def test_quarter_filter_picks_the_filtered_task_and_its_section():
    request = resolve_argv(["--grid-size", "6", "--n-boxes", "4", "--quarter-filter"])
    assert request.task == make_task("quarters", 6, 4, quarter_filter=True)
    assert request.task.task_id == "quarters-g6-b4-filtered"
    assert request.section == "BoxMoving-quarters-g6-b4-filtered-train-v0"
    assert resolve_argv(["--grid-size", "6", "--n-boxes", "4"]).task.task_id == "quarters-g6-b4"


def test_a_run_from_before_the_filter_option_reads_as_the_filtered_task(trained, tmp_path, capsys):
    """An old Quarters config.yml has no quarter_filter: those runs trained with the filter."""
    run_dir, _ = trained
    old = tmp_path / "old" / "gcdqn_td" / "quarters-g4-b1" / f"seed_{SEED}"
    shutil.copytree(run_dir, old)
    config = yaml.safe_load((old / "config.yml").read_text())
    assert config["task"].pop("quarter_filter") is False
    (old / "config.yml").write_text(yaml.safe_dump(config, sort_keys=False))
    read, task, _ = load_run(old, device="cpu")
    assert task == make_task("quarters", 4, 1, quarter_filter=True) and task.train.level.filter_region
    assert read["task_id"] == "quarters-g4-b1-filtered" and read["task"]["quarter_filter"] is True
    assert request_from_config(read).task == task  # --resume continues the filtered task
    assert main(["eval", str(old), "--episodes", "2"]) == 0
    assert "gcdqn_td on quarters-g4-b1-filtered" in capsys.readouterr().out
    assert set(analysis_runs.load_run_evaluations(old)["task"]) == {"quarters-g4-b1-filtered"}
    assert read_run_config(run_dir)["task_id"] == "quarters-g4-b1"  # a config that says it is kept


def test_overrides_pick_configs_and_keep_the_per_env_replay():
    request = resolve_argv(["--algo", "crl", "--task", "few_to_many", "--grid-size", "5",
                            "--n-boxes", "3", "--n-on-target", "1", "--critic", "big",
                            "--n-envs", "8", "--timesteps", "2000"])
    assert request.conf == CONFIG_DIR / "cpu" / "big" / "crl.yml"
    assert request.section == "BoxMoving-few_to_many-g5-b3-m1-train-v0"
    assert request.n_envs == 8 and request.n_timesteps == 2000
    assert request.hyperparams["buffer_size"] == 8 * 1000
    assert request.hyperparams["policy_kwargs"]["net_arch"] == "big"
    full = resolve_argv(["--scale", "full", "--target", "mc"])
    assert full.conf == CONFIG_DIR / "gcdqn.yml" and full.n_envs == 1024
    assert full.hyperparams["target"] == "mc"


COMMANDS = [("train", add_train_arguments), ("eval", add_eval_arguments), ("record", add_record_arguments)]


@pytest.mark.parametrize("command, add_arguments", COMMANDS)
def test_help_lists_every_option_with_its_default(command, add_arguments, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main([command, "--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    options = [action for action in add_arguments(argparse.ArgumentParser())._actions
               if action.option_strings and action.dest != "help"]
    for action in options:
        assert action.option_strings[-1] in out
    assert out.count("(default:") == len(options)


def test_play_help_lists_every_option_with_its_default(capsys):
    from envs.play import parse_args

    with pytest.raises(SystemExit):
        parse_args(["--help"])
    out = capsys.readouterr().out
    options = ("--grid-size", "--n-boxes", "--generator", "--task", "--split", "--seed")
    assert all(option in out for option in options) and out.count("(default:") == len(options)


def test_analyze_and_play_forward_to_their_packages(capsys):
    with pytest.raises(SystemExit):
        main(["analyze", "--help"])
    assert "--value-states" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["play", "--help"])
    assert "box-moving-play" in capsys.readouterr().out


BAD_ARGS = [
    (["--algo", "dqn"],
     "invalid choice: 'dqn' (choose from 'clearning', 'cmd', 'crl', 'gcbc', 'gcdqn', 'gcqrdqn')"),
    (["--task", "corners"],
     "invalid choice: 'corners' (choose from 'no_stitching', 'quarters', 'few_to_many')"),
    (["--grid-size", "0"], "argument --grid-size: must be a positive integer, got 0"),
    (["--target", "lambda"], "argument --target: invalid choice: 'lambda' (choose from 'td', 'mc')"),
    (["--critic", "huge"], "argument --critic: invalid choice: 'huge' (choose from 'big', 'small')"),
]


@pytest.mark.parametrize("argv, message", BAD_ARGS)
def test_bad_options_are_named_with_their_choices(argv, message, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["train", "--run-dir", str(tmp_path / "runs"), *argv])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()


BAD_REQUESTS = [
    ({}, ["--task", "few_to_many", "--n-boxes", "3", "--n-on-target", "3"],
     "n_on_target must be in [1, n_boxes - 1]"),
    ({}, ["--task", "quarters", "--n-on-target", "1"], "n_on_target applies to regime='few_to_many' only"),
    ({}, ["--algo", "crl", "--target", "mc"],
     "--target applies to algorithms with a TD/MC target (clearning, gcdqn)"),
    ({"lr": 0.1}, [], "unknown keys ['lr'] for GCDQN; valid keys: ['batch_size'"),
    ({"seed": 1}, [], "['seed'] are set by the launcher"),
    ({"learning_rate": -1.0}, [], "learning_rate must be a finite number > 0, got -1.0"),
    ({"learning_rate": "3e-4"}, [], "learning_rate must be a finite number > 0, got '3e-4'"),
    ({"train_freq": 0}, [], "train_freq must be an integer > 0, got 0"),
    ({"buffer_size": 6}, [], "buffer_size must give at least 2 slots per env (>= 2 * n_envs = 8), got 6"),
    ({"target": "lambda"}, [], "target must be one of ('td', 'mc'), got 'lambda'"),
    ({"policy": "CnnPolicy"}, [], "policy must be one of ['MultiInputPolicy'] or a dotted import path"),
    ({"policy_kwargs": {"net_arch": "huge"}}, [],
     "net_arch must be one of ['big', 'small'], a list of hidden sizes or a dict"),
    ({"policy_kwargs": "dict(net_arch='big')"}, [], "policy_kwargs must be a mapping, got \"dict("),
    ({"policy_kwargs": {"width": 3}}, [],
     "unknown policy_kwargs ['width'] for GCDQNPolicy; valid: ['encoding'"),
]


@pytest.mark.parametrize("change, argv, message", BAD_REQUESTS)
def test_bad_requests_fail_before_training(change, argv, message, tmp_path, capsys):
    conf = write_config(tmp_path / "conf.yml", {**TINY_CONFIG, **change})
    assert main(["train", "--conf", str(conf), "--run-dir", str(tmp_path / "runs"), *argv]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()


def test_missing_config_or_section_is_named(tmp_path, capsys):
    runs = str(tmp_path / "runs")
    assert main(["train", "--conf", str(tmp_path / "none.yml"), "--run-dir", runs]) == 2
    assert "none.yml does not exist" in capsys.readouterr().err
    conf = write_config(tmp_path / "conf.yml", TINY_CONFIG, name="BoxMoving-quarters-g6-b1-train-v0")
    assert main(["train", "--conf", str(conf), "--run-dir", runs]) == 2
    assert ("has no section 'BoxMoving-quarters-g4-b1-train-v0' and no 'default' section; its sections: "
            "['BoxMoving-quarters-g6-b1-train-v0']") in capsys.readouterr().err


def test_eval_and_record_name_a_missing_run(tmp_path, capsys):
    for command in ("eval", "record"):
        assert main([command, str(tmp_path)]) == 2
        assert f"sb3-stitch {command}: error: {tmp_path} is not a run directory" in capsys.readouterr().err


def test_make_run_calls_the_cli():
    makefile = (Path(__file__).resolve().parents[1] / "Makefile").read_text()
    recipe = makefile.split("\nrun:", 1)[1].splitlines()[1]
    assert recipe.strip().endswith("sb3-stitch train")


def test_record_stops_at_the_first_success():
    from sb3_stitch.cli.evaluate import record_episode

    class Scripted:
        """Stands in for a model: plays a fixed action sequence."""

        def __init__(self, actions):
            self.actions = iter(actions)

        def predict(self, observation, deterministic=False):
            return np.array([next(self.actions)]), None

    task = make_task("no_stitching", grid_size=3, n_boxes=1)
    config = task.config("test")
    # Find a seed whose episode some short random action sequence solves, then replay it.
    rng = np.random.default_rng(0)
    for seed in range(50):
        actions = rng.integers(0, config.action_space().n, size=config.episode_length)
        grids, first = record_episode(Scripted(actions), config, seed, stop_at_success=True)
        if first is not None:
            assert len(grids) == first + 1
            # the frames carry the targets: the last one shows every box on its target
            from envs.codes import HAS_BOX, HAS_TARGET
            assert np.array_equal(HAS_BOX[grids[-1]], HAS_TARGET[grids[-1]])
            assert HAS_TARGET[grids[0]].sum() == 1
            return
    pytest.fail("no random episode solved a 3x3 one-box layout")


@pytest.mark.skipif(torch.cuda.is_available(), reason="needs a machine without CUDA")
def test_a_cuda_device_without_a_gpu_is_an_error_naming_it(tmp_path, capsys):
    assert main(["train", "--device", "cuda", "--run-dir", str(tmp_path)]) == 2
    assert "--device cuda: CUDA is not available" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())
    with pytest.raises(ValueError, match="device='cuda:0': CUDA is not available"):
        ALGORITHMS["gcdqn"]("MultiInputPolicy", make_task("quarters").make_vec_env("train", 2),
                            device="cuda:0")


def test_num_threads_must_be_positive(capsys):
    with pytest.raises(SystemExit):
        main(["train", "--num-threads", "0"])
    assert "--num-threads: must be a positive integer" in capsys.readouterr().err
