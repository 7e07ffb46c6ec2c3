"""Bad input that used to end in a traceback or be silently accepted: each gets an early, clear error now."""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from envs import BoxMovingVecEnv, make_task
from sb3_stitch import GCDQN
from sb3_stitch.cli import main
from sb3_stitch.errors import SpecError
from sb3_stitch.runs import load_model
from sb3_stitch.sweep.spec import load_spec


@pytest.fixture(scope="module")
def model() -> GCDQN:
    return GCDQN("MultiInputPolicy", BoxMovingVecEnv(2, grid_size=3, n_boxes=1, seed=0), learning_starts=10,
                 batch_size=8, buffer_size=100, train_freq=10, gradient_steps=1)


def test_learn_refuses_a_negative_budget(model):
    with pytest.raises(ValueError, match="total_timesteps must be a non-negative integer, got -5"):
        model.learn(-5)


@pytest.mark.parametrize("observation, message", [
    (np.zeros((2, 9), np.uint8), "must be a dict with keys .*got ndarray"),
    ({"observation": np.zeros((2, 9), np.uint8), "achieved_goal": np.zeros((2, 9), np.uint8)},
     r"lacks the keys \['desired_goal'\]"),
    ({key: np.zeros((2, n), np.uint8)
      for key, n in (("observation", 9), ("achieved_goal", 9), ("desired_goal", 4))},
     r"each of shape \(9,\).*'desired_goal': \(2, 4\)"),
])
def test_predict_names_the_expected_keys_and_shapes(model, observation, message):
    with pytest.raises(ValueError, match=message):
        model.predict(observation)


def test_predict_takes_one_observation_or_a_batch(model):
    obs = {key: np.zeros(9, np.uint8) for key in ("observation", "achieved_goal", "desired_goal")}
    assert model.predict(obs)[0].shape == ()
    batch = {key: np.zeros((3, 9), np.uint8) for key in obs}
    assert model.predict(batch)[0].shape == (3,)


def test_a_rejected_reset_option_does_not_stick():
    vec = BoxMovingVecEnv(2, grid_size=4, seed=0)
    vec.set_options([{"grid": np.zeros((4, 4), np.int8)}, {}])  # given for one env only
    with pytest.raises(ValueError, match="must be given for every env or none"):
        vec.reset()
    obs = vec.reset()  # the rejected options are gone
    assert obs["observation"].shape == (2, 16)


def test_grids_above_eight_by_eight_train_through_compute_reward():
    """The uint64 goal key packs 64 cells; a 9x9 grid relabels through compute_reward instead."""
    model = GCDQN("MultiInputPolicy", BoxMovingVecEnv(2, grid_size=9, n_boxes=2, seed=0), learning_starts=20,
                  batch_size=8, buffer_size=200, train_freq=10, gradient_steps=1)
    model.learn(60)
    assert model.replay_buffer._goal_key is None and model._n_updates > 0


def test_a_malformed_yaml_config_names_the_file_and_line(tmp_path, capsys):
    conf = tmp_path / "bad.yml"
    conf.write_text("default:\n  n_envs: 4\n  policy_kwargs: {net_arch: [16\n")
    assert main(["train", "--conf", str(conf), "--run-dir", str(tmp_path / "runs")]) == 2
    assert f"{conf}, line 4: malformed YAML" in capsys.readouterr().err


def test_a_malformed_sweep_spec_is_a_spec_error_naming_the_file_and_line(tmp_path):
    spec = tmp_path / "bad.yml"
    spec.write_text("name: bad\naxes: {algo: [gcdqn_td\n")
    with pytest.raises(SpecError, match=f"{spec}, line 3: malformed YAML"):
        load_spec(spec)


def test_negative_seed_names_the_option(capsys):
    with pytest.raises(SystemExit):
        main(["train", "--seed", "-1"])
    assert "--seed: must be a non-negative integer, got -1" in capsys.readouterr().err


def test_a_run_whose_config_and_model_disagree_on_the_grid_is_refused(model, tmp_path):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    model.save(run_dir / "model.zip")  # trained on 3x3
    task = make_task("quarters", grid_size=6, n_boxes=1)
    config = {"algo": "gcdqn_td", "algo_class": "sb3_stitch.GCDQN", "task_id": task.task_id,
              "task": {"regime": "quarters", "grid_size": 6, "n_boxes": 1}, "n_envs": 2, "seed": 0}
    (run_dir / "config.yml").write_text(yaml.safe_dump(config))
    with pytest.raises(ValueError, match="config.yml says a 6x6 grid but .*model.zip was trained on 9 cells"):
        load_model(run_dir)


def test_a_malformed_run_config_names_the_file_and_line(tmp_path, capsys):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "config.yml").write_text("algo: gcdqn_td\ntask: [\n")
    assert main(["eval", str(run_dir)]) == 2
    assert "config.yml, line 3: malformed YAML" in capsys.readouterr().err


@pytest.mark.parametrize("env_id", ["BoxMoving-v0", "BoxMoving-quarters-g4-b1-train-v0"])
def test_sb3_check_env_passes_on_gymnasium_make(env_id):
    """No wrapper hides the GoalEnv's compute_reward, and step() before reset() is still refused."""
    import warnings

    import gymnasium as gym
    from stable_baselines3.common.env_checker import check_env

    env = gym.make(env_id)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env)


def test_net_arch_takes_sb3s_list_of_hidden_sizes():
    env = BoxMovingVecEnv(2, grid_size=3, n_boxes=1, seed=0)
    model = GCDQN("MultiInputPolicy", env, policy_kwargs={"net_arch": [32, 16]}, buffer_size=100)
    assert model.policy.net_arch == {"arch": "mlp", "hidden_sizes": (32, 16)}
    widths = [layer.out_features for layer in model.policy.critic.layers if hasattr(layer, "out_features")]
    assert widths == [32, 16, 6]
    with pytest.raises(ValueError, match="net_arch as a list must hold positive layer widths"):
        GCDQN("MultiInputPolicy", env, policy_kwargs={"net_arch": [32, 0]}, buffer_size=100)


@pytest.mark.parametrize("name", ["GCDQN", "CLearning", "CRL", "CMD", "GCQRDQN", "GCBC"])
def test_help_shows_every_constructor_parameter(name):
    """Every parameter, forwarded ones included, is in the signature help() and IDEs read."""
    import inspect

    import sb3_stitch

    parameters = inspect.signature(getattr(sb3_stitch, name)).parameters
    for expected in ("policy", "env", "learning_rate", "buffer_size", "tau", "temperature_goals",
                     "policy_kwargs", "seed", "device"):
        assert expected in parameters, expected
    assert parameters["learning_rate"].kind is inspect.Parameter.KEYWORD_ONLY
    assert parameters["learning_rate"].default == 3e-4


# ------------------------------------------------------------------ silent wrong results (issue 28)
def tiny_conf(tmp_path, **changes) -> str:
    """The tiny CPU config of the CLI tests, with ``changes``, as a config file."""
    from algo_fixtures import TINY_CONFIG

    conf = tmp_path / "tiny.yml"
    conf.write_text(yaml.safe_dump({"default": {**TINY_CONFIG, **changes}}))
    return str(conf)


@pytest.mark.parametrize("value", [".inf", "-.inf", ".nan"])
def test_a_non_finite_learning_rate_is_a_config_error(value, tmp_path, capsys):
    argv = ["train", "--conf", tiny_conf(tmp_path), "--run-dir", str(tmp_path / "runs"),
            "--params", f"learning_rate={value}"]
    assert main(argv) == 2
    assert "hyperparameters must be finite numbers, got learning_rate=" in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()


def test_non_finite_hyperparameters_are_refused_by_the_api():
    from sb3_stitch import ConfigError

    env = BoxMovingVecEnv(2, grid_size=3, n_boxes=1, seed=0)
    with pytest.raises(ConfigError, match="must be finite numbers, got learning_rate=inf"):
        GCDQN("MultiInputPolicy", env, learning_rate=float("inf"), buffer_size=100)
    with pytest.raises(ConfigError, match=r"got policy_kwargs.temperature_lr=nan"):
        GCDQN("MultiInputPolicy", env, policy_kwargs={"temperature_lr": float("nan")}, buffer_size=100)
    with pytest.raises(ConfigError, match="learning_rate must be a finite number >= 0 or a schedule, got -1"):
        GCDQN("MultiInputPolicy", env, learning_rate=-1.0, buffer_size=100)


def test_a_diverging_loss_stops_learn_naming_the_updates_and_the_loss():
    from sb3_stitch import TrainingDivergedError

    model = GCDQN("MultiInputPolicy", BoxMovingVecEnv(2, grid_size=3, n_boxes=1, seed=0), learning_rate=1e30,
                  learning_starts=10, batch_size=8, buffer_size=100, train_freq=10, gradient_steps=2)
    with pytest.raises(TrainingDivergedError, match=r"mean loss nan.* over updates 1-2 \(at env step 20\)"):
        model.learn(200)
    assert isinstance(TrainingDivergedError("x"), FloatingPointError)


def test_a_diverging_run_fails_naming_its_last_finite_checkpoint(tmp_path, capsys):
    from sb3_stitch.common.run_state import read_run_state

    argv = ["train", "--conf", tiny_conf(tmp_path, learning_rate=1e30, learning_starts=200, n_timesteps=800),
            "--run-dir", str(tmp_path / "runs"), "--checkpoint-freq", "200", "--eval-freq", "800",
            "--no-progress-bar"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    run_dir = tmp_path / "runs" / "gcdqn_td" / "quarters-g4-b1" / "seed_0"
    assert "training diverged: mean loss nan" in err and "at env step 400" in err
    assert f"the last finite checkpoint is {run_dir / 'checkpoint'} at 200 env steps" in err
    state = read_run_state(run_dir)
    assert state.state == "failed" and "TrainingDivergedError" in state.error
    assert not (run_dir / "model.zip").exists()  # the NaN weights are never saved as the run's model
    # The hint says what --resume accepts: no config change, so the run starts again with --overwrite.
    hint = ("--resume cannot change the config stored in the run, which diverged, so train again with a "
            "changed config (e.g. --params learning_rate=...) and --overwrite, or into another --run-dir")
    assert hint in err
    assert main(["train", "--resume", str(run_dir), "--params", "learning_rate=1e-4"]) == 2
    assert "--params would change the experiment" in capsys.readouterr().err
    assert main(["train", "--resume", str(run_dir)]) == 2  # it would repeat the diverging updates
    err = capsys.readouterr().err
    assert f"run {run_dir} is failed at 400 / 800 env steps" in err and hint in err
    assert main(argv) == 2  # the same command again: the same hint, not "continue it with --resume"
    assert hint in capsys.readouterr().err
    assert main([*argv, "--params", "learning_rate=1e-4", "--overwrite"]) == 0
    assert read_run_state(run_dir).state == "complete"


@pytest.mark.parametrize("changes, argv, message", [
    ({}, ["--params", "learning_starts=100000000", "--timesteps", "6400"],
     r"learning_starts \(100,000,000\) must be below n_timesteps \(6,400\): no update would ever run"),
    ({"batch_size": 1000}, [], r"batch_size \(1,000\) must be <= buffer_size \(800\)"),
    ({"batch_size": 500, "buffer_size": 4000}, [], r"batch_size \(500\) must be <= n_timesteps \(400\)"),
    ({}, ["--n-envs", "10000000"], r"the replay buffer \(buffer_size=2,000,000,000 over n_envs=10,000,000\) "
                                   r"needs [\d,.]+ GiB, more than this machine's [\d,.]+ GiB of memory"),
])
def test_an_infeasible_budget_is_refused_before_training(changes, argv, message, tmp_path, capsys):
    assert main(["train", "--conf", tiny_conf(tmp_path, **changes), "--run-dir", str(tmp_path / "runs"),
                 *argv]) == 2
    assert re.search(message, capsys.readouterr().err)
    assert not (tmp_path / "runs").exists()



@pytest.mark.parametrize("achieved, desired, error, message", [
    (np.zeros((2, 15), np.uint8), np.zeros((2, 15), np.uint8), ValueError,
     r"achieved_goal must have 16 cells \(grid_size \*\* 2\), got shape \(2, 15\)"),
    (np.zeros(16, np.uint8), np.zeros(36, np.uint8), ValueError,
     r"desired_goal must have 16 cells .*\(36,\)"),
    (np.zeros(16), np.zeros(16), TypeError, "achieved_goal must hold integer cell codes .*got dtype float64"),
    (np.zeros(16, np.int64), np.full(16, 99), ValueError,
     r"desired_goal must hold cell codes 0..11 .*got values 99..99"),
])
def test_compute_reward_refuses_goals_it_cannot_compare(achieved, desired, error, message):
    for env in (BoxMovingVecEnv(1, grid_size=4), make_task("quarters", grid_size=4).make_env()):
        with pytest.raises(error, match=message):
            env.compute_reward(achieved, desired, None)


@pytest.mark.parametrize("task_id, message", [
    ("quarters", r"'quarters' lacks g<grid>, b<boxes>: an id names every part, e.g. quarters-g4-b1"),
    ("quarters-g4", r"'quarters-g4' lacks b<boxes>"),
    ("few_to_many-g5-b3", r"lacks m<on target>.*e.g. few_to_many-g5-b3-m1"),
    ("quarters-g4-g6-b1", r"gives g<grid> twice"),
    ("quarters-b1-g4", r"is not written as its task's id 'quarters-g4-b1'"),
    ("sokoban-g4-b1", r"regime must be one of \('no_stitching', 'quarters', 'few_to_many'\), got 'sokoban'"),
])
def test_a_task_id_names_every_part_or_is_refused(task_id, message):
    from envs import TaskError, task_from_id

    with pytest.raises(TaskError, match=message):
        task_from_id(task_id)
    assert task_from_id("quarters-g4-b1").task_id == "quarters-g4-b1"


def test_play_refuses_a_grid_size_beside_a_task_id(capsys):
    from envs.play import main as play_main

    assert play_main(["--task", "quarters-g6-b2", "--grid-size", "4"]) == 2
    assert ("--task quarters-g6-b2 is a task id, which names its grid and boxes: --grid-size cannot change "
            "them") in capsys.readouterr().out


def write_spec(tmp_path, **changes) -> str:
    """A one-trial sweep spec on the tiny config, with ``changes`` to its top level."""
    spec = {"name": "tiny", "axes": {"algo": ["gcdqn_td"], "conf": [tiny_conf(tmp_path)],
                                     "task": ["no_stitching-g3-b1"]}, **changes}
    path = tmp_path / "spec.yml"
    path.write_text(yaml.safe_dump(spec))
    return str(path)


@pytest.mark.parametrize("changes, message", [
    ({"name": ".."},
     r"name must be a plain directory name \(one level: no '/', not '.', '..' or 'seed_\*'\), got '..'"),
    ({"name": "a/b"}, "name must be a plain directory name"),
    ({"axes": {"algo": ["gcdqn_td"], "task": ["no_stitching-g3-b1"], "variant": {"../up": {}}}},
     r"axes.variant: a variant name must be a plain directory name .*got '../up'"),
])
def test_sweep_names_are_single_path_parts(changes, message, tmp_path, capsys):
    assert main(["sweep", write_spec(tmp_path, **changes), "--dry-run"]) == 2
    assert re.search(message, capsys.readouterr().err)


def test_a_spec_conf_resolves_as_train_conf_does_from_any_directory(tmp_path, monkeypatch, capsys):
    from sb3_stitch.config import CONFIG_DIR
    from sb3_stitch.experiment import TrainOptions, resolve
    from sb3_stitch.sweep.spec import expand

    monkeypatch.chdir(tmp_path)  # no zoo_configs/ here: both read the config folder
    for conf in ("zoo_configs/cpu/gcdqn.yml", "cpu/gcdqn.yml"):
        assert resolve(TrainOptions(conf=Path(conf))).conf == CONFIG_DIR / "cpu" / "gcdqn.yml"
        axes = {"algo": ["gcdqn_td"], "conf": [conf], "task": ["quarters-g4-b1"]}
        sweep = expand({"name": "s", "axes": axes}, out=tmp_path / "out")
        assert sweep.trials[0].options.conf == (CONFIG_DIR / "cpu" / "gcdqn.yml").resolve()
    Path("mine.yml").write_text(Path(tiny_conf(tmp_path)).read_text())  # the current directory first
    assert resolve(TrainOptions(conf=Path("mine.yml"))).conf == tmp_path / "mine.yml"
    assert main(["sweep", write_spec(tmp_path, axes={"algo": ["gcdqn_td"], "conf": ["nope/{algo}.yml"],
                                                     "task": ["quarters-g4-b1"]}), "--dry-run"]) == 2
    assert (f".conf: config file nope/gcdqn.yml does not exist: looked in the current directory "
            f"({tmp_path}) and in the config folder ({CONFIG_DIR})") in capsys.readouterr().err


# ------------------------------------------------------------------------ output paths (issue 28)
def test_sweep_dry_run_refuses_an_out_that_is_a_file(tmp_path, capsys):
    (tmp_path / "FILE").write_text("")
    assert main(["sweep", write_spec(tmp_path), "--dry-run", "--out", str(tmp_path / "FILE")]) == 2
    assert f"--out {tmp_path / 'FILE'} is a file, not a directory" in capsys.readouterr().err


def test_train_refuses_a_run_dir_that_is_a_file_or_lies_under_one(tmp_path, capsys):
    (tmp_path / "FILE").write_text("")
    under = f"cannot be created: {tmp_path / 'FILE'} is a file"
    for run_dir, message in [(tmp_path / "FILE", "is a file, not a directory"),
                             (tmp_path / "FILE" / "runs", under)]:
        assert main(["train", "--conf", tiny_conf(tmp_path), "--run-dir", str(run_dir)]) == 2
        assert f"--run-dir {run_dir} {message}" in capsys.readouterr().err


@pytest.mark.parametrize("out, message", [
    ("", "is a directory; give a file path ending in .gif"),
    ("episode", "must end in .gif (the file format), got no extension"),
    ("FILE/episode.gif", "folder {tmp}/FILE is a file, not a directory"),
])
def test_record_refuses_an_out_it_cannot_write_before_loading_the_run(out, message, tmp_path, capsys):
    (tmp_path / "FILE").write_text("")
    path = tmp_path / out
    assert main(["record", str(tmp_path / "no_run"), "--out", str(path)]) == 2
    assert message.format(tmp=tmp_path) in capsys.readouterr().err


def test_analyze_refuses_an_out_that_is_a_file(tmp_path, capsys):
    (tmp_path / "FILE").write_text("")
    assert main(["analyze", str(tmp_path), "--out", str(tmp_path / "FILE")]) == 2
    assert f"--out {tmp_path / 'FILE'} is a file, not a directory" in capsys.readouterr().err


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0,
                    reason="root writes into read-only directories, so there is nothing to refuse")
@pytest.mark.parametrize("argv, option", [
    (["train", "--conf", "{conf}", "--run-dir", "{ro}/runs"], "--run-dir {ro}/runs"),
    (["record", "{tmp}/no_run", "--out", "{ro}/episode.gif"], "--out {ro}/episode.gif: folder {ro}"),
    (["analyze", "{tmp}", "--out", "{ro}/report"], "--out {ro}/report"),
    (["sweep", "{spec}", "--dry-run", "--out", "{ro}/sweep"], "--out {ro}/sweep"),
])
def test_an_output_folder_without_write_permission_is_refused_before_any_work(argv, option, tmp_path, capsys):
    read_only = tmp_path / "read_only"
    read_only.mkdir()
    read_only.chmod(0o555)
    values = {"conf": tiny_conf(tmp_path), "spec": write_spec(tmp_path), "tmp": tmp_path, "ro": read_only}
    try:
        assert main([arg.format(**values) for arg in argv]) == 2
    finally:
        read_only.chmod(0o755)
    assert (f"{option.format(**values)} cannot be written: no write permission in {read_only}"
            in capsys.readouterr().err)
    assert list(read_only.iterdir()) == []


# -------------------------------------------------------------------------------- bounds (issue 28)
@pytest.mark.parametrize("argv, message", [
    (["eval", "RUN", "--seed", "-1"], "--seed: must be a non-negative integer, got -1"),
    (["record", "RUN", "--seed", "-1"], "--seed: must be a non-negative integer, got -1"),
    (["train", "--num-threads", "100000"],
     "--num-threads: must be at most {cpus:,} (this machine's CPUs; more torch threads than CPUs only "
     "contend for them), got 100,000"),
    (["eval", "RUN", "--episodes", "100000000"], "--episodes: must be at most 100,000 (the success rate's "
                                                 "standard error is below 0.002 there"),
    (["eval", "RUN", "--episode-length", "100000000"], "--episode-length: must be at most 10,000 (100x the "
                                                       "benchmark's horizon"),
])
def test_every_command_bounds_its_counts_with_the_reason(argv, message, capsys):
    with pytest.raises(SystemExit):
        main(argv)
    assert message.format(cpus=os.cpu_count()) in capsys.readouterr().err


# ------------------------------------------------------------------------- rl-zoo launcher (issue 28)
@pytest.mark.parametrize("argv, message", [
    (["train", "--algo", "gcdqn", "--env", "BoxMoving-quarters-g4-b1-train-v0", "-n", "-5"],
     r"-n/--n-timesteps must be a positive integer \(rl-zoo would read -5 as 'keep the config's "
     r"n_timesteps'\)"),
    (["train", "--algo", "gcdqn", "--env", "BoxMoving-quarters-g4-train-v0"],
     r"--env 'BoxMoving-quarters-g4-train-v0' is not a registered gymnasium id"),
    (["train", "--algo", "gcdqn", "--env", "BoxMoving-quarters-g4-b1-train-v0", "-i", "garbage.zip"],
     "-i/--trained-agent garbage.zip must be an existing .zip model file"),
    (["enjoy", "--algo", "gcdqn", "--env", "BoxMoving-quarters-g4-b1-train-v0", "-f", "no_such_logs"],
     r"-f/--folder no_such_logs is not a directory"),
    (["train", "--algo", "gcdqn", "--env", "BoxMoving-quarters-g4-b1-train-v0",
      "--env-kwargs", "grid_size:5"],
     r"--env-kwargs grid_size: BoxMoving-quarters-g4-b1-train-v0 is a task id, which sets grid_size=4; pick "
     r"the task's own id \(sb3-stitch tasks\) or BoxMoving-v0 with --env-kwargs"),
    (["train", "--algo", "gcdqn", "--env", "BoxMoving-v0", "--env-kwargs", "grid_size:5", "n_boxes:30"],
     r"--env-kwargs grid_size:5 n_boxes:30: n_boxes must be in \[1, 25\], got 30"),
    (["train", "--algo", "gcdqn", "--env", "BoxMoving-v0", "--env-kwargs", "gridsize:5"],
     r"unknown env kwargs \['gridsize'\]"),
    (["train", "--algo", "gcdqn", "--env", "BoxMoving-v0", "--env-kwargs", "grid_size"],
     r"--env-kwargs takes key:value pairs, got 'grid_size'"),
    (["train", "--algo", "dqn", "--env", "BoxMoving-quarters-g4-b1-train-v0"],
     r"--algo dqn: rl-zoo's own dqn has no config for box-moving envs \(its default MlpPolicy cannot read "
     r"their dict observations\)"),
    (["train", "--algo", "gcdqn", "--env", "NoSuchEnv-v0"], r"--env 'NoSuchEnv-v0' is not a registered"),
    (["train", "--algo", "gcdqn", "--env", "BoxMoving-quarters-g4-b1-train-v0",
      "-i", "{tmp}/not_a_model.zip"],
     r"-i/--trained-agent .*not_a_model.zip is not a saved SB3 model \(a zip archive holding 'data'"),
    (["enjoy", "--algo", "gcdqn", "--env", "BoxMoving-quarters-g4-b1-train-v0", "-f", "{tmp}"],
     r"-f/--folder .* holds no gcdqn run on BoxMoving-quarters-g4-b1-train-v0 \(rl-zoo looks for "
     r".*/gcdqn/\)"),
    (["enjoy", "--algo", "gcdqn", "--env", "BoxMoving-quarters-g4-b1-train-v0", "-f", "{tmp}",
      "--exp-id", "3"],
     r"\(rl-zoo looks for .*/gcdqn/BoxMoving-quarters-g4-b1-train-v0_3/\)"),
])
def test_the_zoo_launcher_checks_what_rl_zoo_would_misread(argv, message, tmp_path, monkeypatch, capsys):
    import sb3_stitch.zoo.__main__ as zoo_main

    monkeypatch.chdir(tmp_path)  # relative paths (garbage.zip, no_such_logs) name nothing here
    (tmp_path / "not_a_model.zip").write_text("not a zip archive")
    assert zoo_main.main([arg.format(tmp=tmp_path) for arg in argv]) == 2
    assert re.search(message, capsys.readouterr().err)


# ------------------------------------------------------------------ corrupt checkpoints (issue 28)
@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    """A complete tiny run with its final checkpoint (copy it before changing it)."""
    root = tmp_path_factory.mktemp("finished")
    assert main(["train", "--conf", tiny_conf(root), "--run-dir", str(root / "runs"), "--eval-freq", "400",
                 "--eval-episodes", "2", "--no-progress-bar"]) == 0
    return root / "runs" / "gcdqn_td" / "quarters-g4-b1" / "seed_0"


def copied_run(finished_run, tmp_path):
    import shutil

    return Path(shutil.copytree(finished_run, tmp_path / "run"))


def rewrite_in_manifest(checkpoint, name: str, content: bytes) -> None:
    """Replace a checkpoint file and record it in the manifest, as a hand-made file would be."""
    import hashlib
    import json

    (checkpoint / name).write_bytes(content)
    manifest = json.loads((checkpoint / "manifest.json").read_text())
    manifest["files"][name] = {"size": len(content), "sha256": hashlib.sha256(content).hexdigest()}
    (checkpoint / "manifest.json").write_text(json.dumps(manifest))


def test_a_truncated_checkpoint_is_called_corrupt_and_the_run_kept(finished_run, tmp_path, capsys):
    run_dir = copied_run(finished_run, tmp_path)
    buffer = run_dir / "checkpoint" / "replay_buffer.pkl"
    buffer.write_bytes(buffer.read_bytes()[:100])
    assert main(["train", "--resume", str(run_dir), "--timesteps", "800"]) == 2
    err = capsys.readouterr().err
    assert f"run {run_dir} cannot continue: the checkpoint is corrupt and no earlier one verifies" in err
    assert f"{buffer} is missing or does not have the size its manifest records" in err
    assert "The run is kept" in err and "--overwrite" not in err


def test_a_hand_made_state_file_is_named_not_a_key_error(finished_run, tmp_path, capsys):
    import pickle

    run_dir = copied_run(finished_run, tmp_path)
    rewrite_in_manifest(run_dir / "checkpoint", "state.pkl", pickle.dumps({"random": None}))
    assert main(["train", "--resume", str(run_dir), "--timesteps", "800"]) == 2
    assert "state.pkl is not a checkpoint state: it lacks ['env', 'parts']" in capsys.readouterr().err


def test_a_corrupt_checkpoint_falls_back_to_a_verified_old_one(finished_run, tmp_path, capsys):
    import shutil

    run_dir = copied_run(finished_run, tmp_path)
    shutil.copytree(run_dir / "checkpoint", run_dir / "checkpoint.old")
    (run_dir / "checkpoint" / "state.pkl").write_bytes(b"")
    assert main(["train", "--resume", str(run_dir), "--timesteps", "800", "--no-progress-bar"]) == 0


def test_a_checkpoint_replaced_while_it_is_read_is_no_checkpoint_there(finished_run, tmp_path, monkeypatch):
    """A reader beside a running training (sweep --dry-run) can lose the directory to the next rotation
    between two reads: it falls back to checkpoint.old, or reads as none, never a FileNotFoundError."""
    import shutil
    from pathlib import Path

    from sb3_stitch.common.checkpoints import latest_checkpoint, read_checkpoint
    from sb3_stitch.errors import CheckpointError

    run_dir = copied_run(finished_run, tmp_path)
    current, old = run_dir / "checkpoint", run_dir / "checkpoint.old"
    read_text = Path.read_text

    def renamed_meanwhile(path, *args, **kwargs):  # the writer renames the checkpoint just before the read
        if path.parent == current:
            raise FileNotFoundError(2, "No such file or directory", str(path))
        return read_text(path, *args, **kwargs)

    monkeypatch.setattr(Path, "read_text", renamed_meanwhile)
    with pytest.raises(CheckpointError, match="changed while it was read"):
        read_checkpoint(current)
    assert latest_checkpoint(current) is None
    shutil.copytree(current, old)
    assert latest_checkpoint(current).path == old


# ------------------------------------------------------------------- misleading messages (issue 28)
def test_a_config_or_spec_that_is_a_directory_is_called_one(tmp_path, capsys):
    assert main(["train", "--conf", str(tmp_path), "--run-dir", str(tmp_path / "runs")]) == 2
    assert (f"config file {tmp_path} is a directory; give a YAML file (e.g. {tmp_path / 'gcdqn.yml'})"
            in capsys.readouterr().err)
    assert main(["sweep", str(tmp_path), "--dry-run"]) == 2
    assert f"sweep spec {tmp_path} is a directory" in capsys.readouterr().err


def test_analyze_names_the_file_and_line_of_a_bad_evaluation(finished_run, tmp_path, capsys):
    run_dir = copied_run(finished_run, tmp_path)
    path = run_dir / "evaluations.csv"
    lines = path.read_text().splitlines()
    lines[2] = lines[2].rsplit(",", 1)[0] + ",high"
    path.write_text("\n".join(lines) + "\n")
    assert main(["analyze", str(run_dir), "--out", str(tmp_path / "report")]) == 2
    assert f"{path}, line 3: value must be a number, got 'high'" in capsys.readouterr().err


# ---------------------------------------------------------------------------- Python API (issue 28)
def test_the_constructor_names_a_missing_env_and_a_goal_mixture_that_is_no_mapping():
    from sb3_stitch import ConfigError

    with pytest.raises(ConfigError, match="env must be a GoalEnv VecEnv, .*got None"):
        GCDQN("MultiInputPolicy", None)
    with pytest.raises(ConfigError, match=r"goal_mixture must map goal sources \['future', 'random', 'next', "
                                          r"'env'\] to fractions, .*got 'future'"):
        GCDQN("MultiInputPolicy", BoxMovingVecEnv(1, grid_size=3), goal_mixture="future", buffer_size=100)


def test_loading_another_algorithms_file_names_both(model, tmp_path):
    from sb3_stitch import CRL

    model.save(tmp_path / "gcdqn.zip")
    with pytest.raises(ValueError, match=r"gcdqn holds a model whose policy comes from "
                                         r"sb3_stitch.dqn.policies, not a CRL model"):
        CRL.load(tmp_path / "gcdqn")
    assert GCDQN.load(tmp_path / "gcdqn").num_timesteps == model.num_timesteps


def test_evaluate_stitching_names_a_task_that_is_no_task_or_another_grid(model):
    from sb3_stitch import evaluate_stitching

    with pytest.raises(TypeError, match="task must be an envs.Task .*got str 'quarters-g4-b1'"):
        evaluate_stitching(model, "quarters-g4-b1", n_episodes=2)
    with pytest.raises(ValueError, match=r"built for observations of shape \(9,\), but task quarters-g6-b1 "
                                         r"has 6x6 grids \(36 cells\)"):
        evaluate_stitching(model, make_task("quarters", grid_size=6), n_episodes=2)


FLAT_MESSAGE = (r"grid must be a 2-D \(N, N\) array of cell codes, got shape \(16,\); reshape a flat "
                r"observation with .reshape\(4, 4\)")


@pytest.mark.parametrize("draw", ["grid_to_text", "grid_to_rgb"])
def test_drawing_a_flat_observation_says_how_to_reshape_it(draw):
    import envs

    flat = BoxMovingVecEnv(1, grid_size=4, seed=0).reset()["observation"][0]
    with pytest.raises(ValueError, match=FLAT_MESSAGE):
        getattr(envs, draw)(flat)
    assert getattr(envs, draw)(flat.reshape(4, 4)) is not None


def test_save_gif_of_flat_observations_says_how_to_reshape_them_and_writes_nothing(tmp_path):
    from envs import save_gif

    flat = BoxMovingVecEnv(1, grid_size=4, seed=0).reset()["observation"][0]
    with pytest.raises(ValueError, match=FLAT_MESSAGE):
        save_gif([flat, flat], tmp_path / "episode.gif")
    assert not (tmp_path / "episode.gif").exists()
    assert save_gif([flat.reshape(4, 4)] * 2, tmp_path / "episode.gif").stat().st_size > 0


# ----------------------------------------------------------------- a CLI that scripts (issue 28)
def test_tasks_lists_every_paper_task_with_its_gym_ids(capsys):
    import json

    from envs import PAPER_TASKS

    assert main(["tasks", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [row["task_id"] for row in rows] == list(PAPER_TASKS)
    assert rows[0] == {"task_id": "quarters-g4-b1", "regime": "quarters", "grid_size": 4, "n_boxes": 1,
                       "n_on_target": None, "gym_ids": ["BoxMoving-quarters-g4-b1-train-v0",
                                                        "BoxMoving-quarters-g4-b1-test-v0"]}
    assert main(["tasks"]) == 0
    assert "BoxMoving-few_to_many-g5-b3-m1-test-v0" in capsys.readouterr().out  # unfolded at 80 columns


def test_runs_lists_run_directories_with_state_steps_and_success(finished_run, capsys):
    import json

    assert main(["runs", str(finished_run.parents[2]), "--json"]) == 0
    [row] = json.loads(capsys.readouterr().out)
    assert row["run_dir"] == str(finished_run) and row["algo"] == "gcdqn_td" and row["seed"] == 0
    assert row["state"] == "complete" and row["steps"] == row["total"] == 400 and row["clock"] == "env steps"
    assert 0.0 <= row["train_success"] <= 1.0 and 0.0 <= row["test_success"] <= 1.0
    assert main(["runs", str(finished_run)]) == 0 and "complete" in capsys.readouterr().out


def test_runs_names_a_root_without_runs(tmp_path, capsys):
    assert main(["runs", str(tmp_path)]) == 2
    assert f"no run directory (holding config.yml) under {tmp_path}" in capsys.readouterr().err


def test_eval_prints_json_or_csv_for_scripts(finished_run, capsys):
    import json

    assert main(["eval", str(finished_run), "--episodes", "2", "--json"]) == 0
    document = json.loads(capsys.readouterr().out)
    assert document["task_id"] == "quarters-g4-b1" and document["episodes"] == 2
    assert set(document["splits"]) == {"train", "test"} and "success" in document["splits"]["test"]
    assert document["gap"] == document["splits"]["train"]["success"] - document["splits"]["test"]["success"]
    assert main(["eval", str(finished_run), "--episodes", "2", "--split", "test", "--csv"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "split,metric,value" and lines[1].startswith("test,success,")


def test_progress_bars_are_drawn_on_a_terminal_only(monkeypatch):
    import sys

    from sb3_stitch.cli.options import show_progress

    monkeypatch.setattr(sys.stdout, "isatty", lambda: False)
    assert not show_progress()
    monkeypatch.setattr(sys.stdout, "isatty", lambda: True)
    assert show_progress() and not show_progress(requested=False)


def test_the_last_progress_row_says_its_step(finished_run):
    import csv

    with (finished_run / "progress.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert rows[-1]["time/total_timesteps"] == "400" and rows[-1]["eval/train/success"] != ""


def test_the_checkpoint_rounding_notice_is_only_for_a_value_the_user_gave(tmp_path, capsys):
    argv = ["train", "--conf", tiny_conf(tmp_path), "--eval-freq", "300", "--eval-episodes", "2",
            "--no-progress-bar"]
    assert main([*argv, "--run-dir", str(tmp_path / "a")]) == 0
    assert "--checkpoint-freq" not in capsys.readouterr().out  # derived from --eval-freq 300: silent
    assert main([*argv, "--run-dir", str(tmp_path / "b"), "--checkpoint-freq", "300"]) == 0
    assert "--checkpoint-freq 300 is rounded up to 400 env steps" in capsys.readouterr().out


# ----------------------------------------------------------------------- the fresh pass (issue 28)
# 190 inputs not in the list: train options 28, --params 25, --resume 5, config files 10, eval /
# record 13, analyze 7, runs / tasks 4, sweep specs 18 and options 6, play 8, tasks 7, env arguments 9
# and use 9, compute_reward 3, rendering 5, constructors 14, the replay buffer 5, predict 5, load 5,
# evaluate 2, learn 2. 8 are odd but valid controls (a 100x100 grid, a .txt YAML config, an .GIF name, a
# scalar sweep axis, a rectangular grid drawn, ...). Of the 182 wrong ones, 24 ended in a traceback, an
# error that did not name the option, or went on silently; each is a row below.
@pytest.mark.parametrize("argv, message", [
    (["train", "--seed", str(2 ** 40)],
     "argument --seed: must be at most 2**32 - 1 = 4,294,967,295 (numpy and SB3 take 32-bit seeds), got "
     "1,099,511,627,776"),
    (["train", "--run-dir", ""], "argument --run-dir: must be a path, got an empty string"),
    (["eval", "RUN", "--seed", str(2 ** 32)], "argument --seed: must be at most 2**32 - 1"),
    (["record", "RUN", "--fps", "1000"],
     "argument --fps: must be at most 50 (GIF delays are whole hundredths of a second"),
    (["analyze", "RUN", "--reps", "0"], "argument --reps: must be a positive integer, got 0"),
    (["analyze", "RUN", "--episodes", "-5"], "argument --episodes: must be a positive integer, got -5"),
    (["analyze", "RUN", "--value-states", "-1"],
     "argument --value-states: must be a positive integer, got -1"),
    (["analyze", "RUN", "--seed", "-1"], "argument --seed: must be a non-negative integer, got -1"),
    (["analyze", "RUN", "--out", ""], "argument --out: must be a path, got an empty string"),
    (["sweep", "SPEC", "--cpus-per-trial", "nan"],
     "argument --cpus-per-trial: must be a number > 0, got nan"),
    (["runs", ""], "argument ROOT: must be a path, got an empty string"),
])
def test_the_fresh_pass_options_name_the_option(argv, message, capsys):
    with pytest.raises(SystemExit):
        main(argv)
    assert message in capsys.readouterr().err


@pytest.mark.parametrize("changes, argv, message", [
    ({}, ["--params", "gamma=[1]"], "[default]: gamma must be a number (its default is 0.99), got [1]"),
    ({}, ["--params", "tau=fast"], "tau must be a number (its default is 0.005), got 'fast'"),
    ({}, ["--params", "learning_rate=1e-3", "learning_rate=1e-4"],
     "--params gives learning_rate twice ('learning_rate=1e-3' and 'learning_rate=1e-4'); give it once"),
    ({"monitor_kwargs": 5}, [],
     "monitor_kwargs must be a mapping, e.g. {info_keywords: [is_success]} (or a string rl-zoo evaluates to "
     "one), got 5"),
    ({}, ["--device", "tpu"], "--device tpu is not a torch device: use auto, cpu, cuda or cuda:N"),
])
def test_the_fresh_pass_configs_are_refused_before_training(changes, argv, message, tmp_path, capsys):
    assert main(["train", "--conf", tiny_conf(tmp_path, **changes), "--run-dir", str(tmp_path / "runs"),
                 *argv]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()


def test_eval_names_a_device_that_is_no_torch_device(finished_run, capsys):
    assert main(["eval", str(finished_run), "--device", "tpu"]) == 2
    assert "--device tpu is not a torch device: use auto, cpu, cuda or cuda:N" in capsys.readouterr().err


def test_play_refuses_a_negative_seed(capsys):
    from envs.play import main as play_main

    with pytest.raises(SystemExit):
        play_main(["--seed", "-1"])
    assert "argument --seed: must be a non-negative integer, got '-1'" in capsys.readouterr().err


def _vec3() -> BoxMovingVecEnv:
    return BoxMovingVecEnv(2, grid_size=3, n_boxes=1, seed=0)


@pytest.mark.parametrize("call, error, message", [
    (lambda: envs_module().BoxMovingEnv(grid_size=4).reset(seed=-1), ValueError,
     "seed must be None or a non-negative integer, got -1"),
    (lambda: _vec3().seed(1.5), ValueError, "seed must be None or a non-negative integer, got 1.5"),
    (lambda: _vec3().compute_reward(np.zeros((2, 9), np.uint8), np.zeros((3, 9), np.uint8), None), ValueError,
     r"achieved_goal and desired_goal must have the same \(or broadcastable\) batch shape, got shapes "
     r"\(2, 9\) and \(3, 9\)"),
    (lambda: envs_module().grid_to_text(np.full((4, 4), 99)), ValueError,
     r"grid must hold cell codes 0..11, got values 99..99"),
    (lambda: envs_module().grid_to_rgb(np.zeros((4, 4), np.int8), cell_pixels=0), ValueError,
     r"cell_pixels must be an integer >= 2 \(a cell's side in pixels"),
    (lambda: envs_module().save_gif([np.zeros((4, 4), np.int8), np.zeros((5, 5), np.int8)], "x.gif"),
     ValueError,
     r"grids must all have one shape \(one episode's frames\), got shapes \[\(4, 4\), \(5, 5\)\]"),
    (lambda: envs_module().save_gif([np.zeros((4, 4), np.int8)], "x.gif", fps=60), ValueError,
     r"fps must be in \(0, 50\]"),
    (lambda: GCDQN("MlpPolicy", _vec3()), ValueError,
     r"policy must be one of \['MultiInputPolicy'\] \(goal-conditioned dict observations\) or a policy "
     r"class, got 'MlpPolicy'"),
    (lambda: GCDQN("MultiInputPolicy", _vec3(), batch_size=0), ValueError,
     "batch_size must be an integer > 0"),
    (lambda: GCDQN("MultiInputPolicy", _vec3(), train_freq=0), ValueError,
     "train_freq must be an integer > 0"),
    (lambda: GCDQN("MultiInputPolicy", _vec3(), gamma=[1]), ValueError, r"gamma must be a number, got \[1\]"),
    (lambda: replay_buffer(n_envs=0), ValueError, "n_envs must be a positive integer, got 0"),
    (lambda: GCDQN.load("no_such_model.zip"), FileNotFoundError,
     r"GCDQN.load: no model file no_such_model.zip \(nor no_such_model.zip.zip\)"),
])
def test_the_fresh_pass_api_errors_name_the_argument(call, error, message, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(error, match=message):
        call()
    assert not (tmp_path / "x.gif").exists()


def envs_module():
    import envs

    return envs


def replay_buffer(**kwargs):
    from sb3_stitch import GoalRelabelingReplayBuffer

    vec = _vec3()
    return GoalRelabelingReplayBuffer(100, vec.observation_space, vec.action_space,
                                      compute_reward=vec.compute_reward, **kwargs)
