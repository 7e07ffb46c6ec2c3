"""Runs that survive: a stopped or killed run, resumed, ends bitwise identical to the uninterrupted run.

Each case trains a tiny run through ``sb3-stitch train`` three ways: uninterrupted (the reference,
once per algorithm), stopped by SIGINT / SIGTERM at an arbitrary env step then resumed, and killed
with SIGKILL in a subprocess then resumed from its last checkpoint. The buffer is small enough to wrap
around, and evaluations and checkpoints fall mid-run, so every piece of state a checkpoint carries
is exercised.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import yaml

from algo_fixtures import assert_same_model
from envs import BoxMovingVecEnv
from sb3_stitch.cli import main
from sb3_stitch.common.checkpoints import (CheckpointError, latest_checkpoint, read_checkpoint,
                                           write_checkpoint)
from sb3_stitch.common.run_state import read_run_state

RESUME_CONFIG = {
    "n_envs": 4, "n_timesteps": 800, "policy": "MultiInputPolicy", "buffer_size": 400, "learning_starts": 100,
    "batch_size": 16, "train_freq": 10, "gradient_steps": 4,
    "policy_kwargs": {"net_arch": {"arch": "mlp", "hidden_sizes": [16]}},
}
ROLLOUT = 40  # train_freq x n_envs env steps
TASK_ARGS = ["--task", "no_stitching", "--grid-size", "3", "--n-boxes", "1", "--seed", "1",
             "--eval-freq", "200", "--eval-episodes", "4", "--checkpoint-freq", "120"]
ALGOS = {"gcdqn": "gcdqn_td", "crl": "crl", "gcqrdqn": "gcqrdqn", "gcbc": "gcbc"}


def train_argv(algo: str, conf: Path, root: Path) -> list[str]:
    return ["train", "--algo", algo, "--conf", str(conf), "--run-dir", str(root), *TASK_ARGS]


def run_dir_of(root: Path, algo: str) -> Path:
    return root / ALGOS[algo] / "no_stitching-g3-b1" / "seed_1"


def assert_same_run(reference: Path, resumed: Path) -> None:
    assert_same_model(reference / "model.zip", resumed / "model.zip")
    assert (reference / "evaluations.csv").read_bytes() == (resumed / "evaluations.csv").read_bytes()
    progress = pd.read_csv(resumed / "progress.csv")
    # One row per rollout (they have time/fps), then the closing update and evaluation at the last step.
    rollout_rows = progress.dropna(subset=["time/fps"])["time/total_timesteps"]
    assert rollout_rows.is_unique, "progress.csv repeats a row"
    logged = progress["time/total_timesteps"]
    assert logged.equals(pd.read_csv(reference / "progress.csv")["time/total_timesteps"])
    assert logged.iloc[-1] == 800  # the closing row says its step too
    state = read_run_state(resumed)
    assert state.state == "complete" and state.num_timesteps == 800


@pytest.fixture(scope="module")
def conf(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("conf") / "resume.yml"
    path.write_text(yaml.safe_dump({"default": RESUME_CONFIG}))
    return path


@pytest.fixture(scope="module")
def reference(conf, tmp_path_factory) -> dict[str, Path]:
    """The uninterrupted run of each algorithm."""
    root = tmp_path_factory.mktemp("reference")
    for algo in ALGOS:
        assert main(train_argv(algo, conf, root)) == 0
    return {algo: run_dir_of(root, algo) for algo in ALGOS}


@pytest.fixture
def signal_at_step(monkeypatch):
    """Send ``signum`` to this process from inside the env's ``step_wait`` at its ``n``-th call."""
    def arm(n: int, signum: int) -> None:
        original = BoxMovingVecEnv.step_wait
        calls = {"n": 0}

        def step_wait(self):
            calls["n"] += 1
            if calls["n"] == n:
                os.kill(os.getpid(), signum)
            return original(self)

        monkeypatch.setattr(BoxMovingVecEnv, "step_wait", step_wait)
    return arm


@pytest.mark.parametrize("algo", sorted(ALGOS))
@pytest.mark.parametrize("step, signum", [(7, signal.SIGINT), (63, signal.SIGTERM), (118, signal.SIGINT)])
def test_a_stopped_run_resumes_exactly(algo, step, signum, conf, reference, tmp_path, signal_at_step,
                                       monkeypatch, capsys, one_torch_thread):
    """Steps 7 (warm-up, before any checkpoint), 63 (mid-rollout) and 118 (after an evaluation)."""
    signal_at_step(step, signum)
    assert main(train_argv(algo, conf, tmp_path)) == 128 + signum
    run_dir = run_dir_of(tmp_path, algo)
    stopped = read_run_state(run_dir)
    assert stopped.state == "interrupted"
    assert stopped.num_timesteps % ROLLOUT == 0 and stopped.num_timesteps >= step * 4
    assert (run_dir / "model.zip").is_file()
    out = capsys.readouterr().out
    assert f"sb3-stitch train --resume {run_dir}" in out and "Traceback" not in out
    monkeypatch.undo()
    assert main(["train", "--resume", str(run_dir)]) == 0
    assert_same_run(reference[algo], run_dir)


@pytest.mark.parametrize("algo", sorted(ALGOS))
def test_a_killed_run_resumes_from_its_last_checkpoint(algo, conf, reference, tmp_path, one_torch_thread):
    """SIGKILL mid-rollout (no chance to write anything), then resume from the last checkpoint."""
    argv = train_argv(algo, conf, tmp_path)
    run_dir = run_dir_of(tmp_path, algo)
    checkpoint_dir = run_dir / "checkpoint"
    process = subprocess.Popen([sys.executable, "-c", "import sys; from sb3_stitch.cli import main; "
                                "sys.exit(main(sys.argv[1:]))", *argv],
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and process.poll() is None:
        checkpoint = latest_checkpoint(checkpoint_dir, verify_hashes=False)
        if checkpoint is not None and checkpoint.num_timesteps >= 240:
            break
        time.sleep(0.01)
    assert process.poll() is None, f"the run ended before it could be killed: {process.stderr.read()}"
    process.kill()
    process.wait()
    killed = read_run_state(run_dir)
    assert killed.state == "interrupted" and killed.stale  # recorded as running, its process is gone
    resumed_from = latest_checkpoint(checkpoint_dir).num_timesteps
    assert main(["train", "--resume", str(run_dir)]) == 0
    assert_same_run(reference[algo], run_dir)
    # Each row says which process wrote it: the log's kept rows are the first process's, then the resume's.
    starts = pd.read_csv(run_dir / "progress.csv")["time/process_start"].dropna()
    assert starts.unique().tolist() == [0, resumed_from] and starts.is_monotonic_increasing


def test_resume_extends_a_finished_run_and_refuses_other_options(conf, reference, tmp_path, capsys):
    run_dir = tmp_path / "run"
    shutil.copytree(reference["gcdqn"], run_dir)
    assert main(["train", "--resume", str(run_dir)]) == 2
    assert "pass --timesteps" in capsys.readouterr().err
    assert main(["train", "--resume", str(run_dir), "--seed", "4"]) == 2
    assert "--seed would change the experiment" in capsys.readouterr().err
    assert main(["train", "--resume", str(run_dir), "--timesteps", "1010"]) == 0
    assert "rounded up to 1,040" in capsys.readouterr().out
    state = read_run_state(run_dir)
    assert state.state == "complete" and state.num_timesteps == 1040
    assert yaml.safe_load((run_dir / "config.yml").read_text())["n_timesteps"] == 1040


def test_an_interrupted_run_can_be_evaluated_and_train_suggests_resume(conf, tmp_path, signal_at_step,
                                                                        monkeypatch, capsys):
    signal_at_step(30, signal.SIGINT)
    assert main(train_argv("gcdqn", conf, tmp_path)) == 130
    monkeypatch.undo()
    run_dir = run_dir_of(tmp_path, "gcdqn")
    capsys.readouterr()
    assert main(train_argv("gcdqn", conf, tmp_path)) == 2
    assert f"sb3-stitch train --resume {run_dir}" in capsys.readouterr().err
    (run_dir / "model.zip").unlink()  # as after SIGKILL: only the checkpoint holds a model
    assert main(["eval", str(run_dir), "--episodes", "4"]) == 0
    assert "model at 120 env steps (checkpoint) of a run that is interrupted" in capsys.readouterr().out
    assert main(["record", str(run_dir), "--out", str(tmp_path / "episode.gif")]) == 0
    assert (tmp_path / "episode.gif").is_file()


def test_a_checkpoint_is_never_read_half_written(conf, reference, tmp_path):
    """A missing or wrong manifest makes a checkpoint unreadable; the previous one is used instead."""
    source = reference["gcdqn"] / "checkpoint"
    good = read_checkpoint(source)
    assert good.num_timesteps == 800
    directory = tmp_path / "checkpoint"
    shutil.copytree(source, directory.with_name("checkpoint.old"))
    shutil.copytree(source, directory)
    (directory / "manifest.json").unlink()  # a crash before the manifest was written
    with pytest.raises(CheckpointError, match="manifest"):
        read_checkpoint(directory)
    assert latest_checkpoint(directory).path == directory.with_name("checkpoint.old")
    shutil.copytree(source, tmp_path / "flipped")
    with (tmp_path / "flipped" / "state.pkl").open("r+b") as handle:
        handle.seek(100)
        byte = handle.read(1)
        handle.seek(100)
        handle.write(bytes([byte[0] ^ 0xFF]))
    with pytest.raises(CheckpointError, match="SHA-256"):
        read_checkpoint(tmp_path / "flipped")
    manifest = json.loads((source / "manifest.json").read_text())
    assert set(manifest["files"]) == {"model.zip", "replay_buffer.pkl", "state.pkl"}


def test_write_checkpoint_replaces_the_previous_one_atomically(reference, tmp_path):
    from sb3_stitch import GCDQN

    checkpoint = read_checkpoint(reference["gcdqn"] / "checkpoint")
    model = checkpoint.load_model(GCDQN, "cpu")
    first = write_checkpoint(tmp_path / "checkpoint", model)
    second = write_checkpoint(tmp_path / "checkpoint", model)
    assert first.path == second.path and read_checkpoint(second.path).num_timesteps == 800
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint"]  # no temporary or .old left


def test_signals_while_a_checkpoint_is_written_change_nothing(conf, reference, tmp_path, monkeypatch):
    """Ctrl-C in the middle of a periodic checkpoint, and again in the middle of the stop's checkpoint."""
    import sb3_stitch.common.checkpoints as checkpoints

    original = checkpoints._fsync
    calls = {"n": 0}
    per_write = len(checkpoints.CHECKPOINT_FILES) + 3  # the files, the manifest, the directory, its parent

    def fsync_then_signal(path):
        calls["n"] += 1
        if calls["n"] in (2, per_write + 2):  # the second fsync of the first and of the second write
            os.kill(os.getpid(), signal.SIGINT)
        return original(path)

    monkeypatch.setattr(checkpoints, "_fsync", fsync_then_signal)
    assert main(train_argv("gcdqn", conf, tmp_path)) == 130
    assert calls["n"] == 2 * per_write  # the periodic checkpoint at 120 steps, then the stop's
    monkeypatch.undo()
    run_dir = run_dir_of(tmp_path, "gcdqn")
    read_checkpoint(run_dir / "checkpoint")  # complete and matching its manifest
    assert main(["train", "--resume", str(run_dir)]) == 0
    assert_same_run(reference["gcdqn"], run_dir)
