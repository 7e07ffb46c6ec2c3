"""Offline training: every agent learns from a fixed dataset with no env step, through the experiment
layer (checkpointed, resumable exactly) and ``sb3-stitch train --dataset``."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
import yaml

from algo_fixtures import TINY_CONFIG, assert_same_model
from analysis.datasets import generate, make_dataset
from envs import BoxMovingVecEnv, make_task
from sb3_stitch import ALGORITHMS, GCDQN, evaluate_stitching
from sb3_stitch.cli import main
from sb3_stitch.common.datasets import read_dataset
from sb3_stitch.common.run_state import COMPLETE, INTERRUPTED, read_run_state
from sb3_stitch.common.support import SupportIndex
from sb3_stitch.errors import DatasetError
from sb3_stitch.experiment import Experiment, TrainOptions

TASK = make_task("no_stitching", grid_size=3, n_boxes=1)
AGENTS = [("gcdqn", {"target": "td"}), ("gcdqn", {"target": "mc"}), ("clearning", {"target": "td"}),
          ("clearning", {"target": "mc"}), ("crl", {}), ("cmd", {}), ("gcqrdqn", {}), ("gcbc", {})]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    return make_dataset(TASK, "noisy", 40, tmp_path_factory.mktemp("datasets") / "noisy", epsilon=0.5, seed=2)


@pytest.fixture(scope="module")
def conf(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("conf") / "tiny.yml"
    path.write_text(yaml.safe_dump({"default": TINY_CONFIG}))
    return path


@pytest.mark.parametrize("algo, kwargs", AGENTS)
def test_every_agent_trains_offline_without_an_env_step(algo, kwargs, dataset, one_torch_thread, monkeypatch):
    env = TASK.make_vec_env("train", n_envs=1, seed=0)
    model = ALGORITHMS[algo]("MultiInputPolicy", env, seed=0, batch_size=16, gradient_steps=3,
                             policy_kwargs={"net_arch": {"arch": "mlp", "hidden_sizes": [16]}}, **kwargs)

    def no_step(self):
        raise AssertionError("an offline update stepped the env")

    monkeypatch.setattr(BoxMovingVecEnv, "step_wait", no_step)
    before = [parameter.detach().clone() for parameter in model.policy.parameters()]
    model.learn_offline(7, dataset=dataset)
    assert (model.num_timesteps, model._n_updates) == (7, 7)  # phases of 3, 3 and 1 updates
    assert model.replay_buffer.compute_mc_returns == model.needs_mc_returns
    assert model.replay_buffer.size() > 0 and model.buffer_size == model.replay_buffer.buffer_size
    assert any(not torch.equal(a, b) for a, b in zip(before, model.policy.parameters()))


@pytest.mark.slow
def test_offline_gcdqn_learns_the_train_split_from_a_fixed_dataset(one_torch_thread):
    """GCDQN-TD on 1,000 uniformly random episodes of Quarters 4x4 (1 box): 1,250 updates solve most
    train episodes (0.48 at 750 updates, 0.97 at 1,000 when measured). On expert episodes alone such
    budgets learn nothing: the critic never sees the actions the planner does not take, the offline-RL
    problem the datasets are there to study."""
    task = make_task("quarters", 4, 1)
    episodes = next(generate(task, "explore", 1000, seed=0))
    model = GCDQN("MultiInputPolicy", task.make_vec_env("train", n_envs=1, seed=0), target="td",
                  learning_rate=1e-3, tau=0.05, gradient_steps=250, seed=0,
                  policy_kwargs={"encoding": "onehot", "temperature_lr": 3e-3})
    untrained = evaluate_stitching(model, task, n_episodes=100, seed=1, splits=("train",))["train"].success
    model.learn_offline(1250, dataset=episodes)
    trained = evaluate_stitching(model, task, n_episodes=100, seed=1, splits=("train",))["train"].success
    assert untrained < 0.2 and trained >= 0.6


def test_a_stopped_offline_run_resumes_to_the_same_result(dataset, conf, tmp_path, one_torch_thread,
                                                          monkeypatch):
    options = TrainOptions(task="no_stitching", grid_size=3, n_boxes=1, conf=conf, dataset=dataset,
                           timesteps=40, eval_freq=10, eval_episodes=4, checkpoint_freq=10, device="cpu",
                           no_progress_bar=True)
    reference = Experiment.prepare(replace(options, run_dir=tmp_path / "reference"))
    assert reference.run().state == COMPLETE
    experiment = Experiment.prepare(replace(options, run_dir=tmp_path / "stopped"))
    algo_class, original = type(experiment.model), type(experiment.model).train
    calls = {"n": 0}

    def stop_after_seven_phases(self, *args, **kwargs):  # a stop request, as SIGINT makes it
        original(self, *args, **kwargs)
        calls["n"] += 1
        if calls["n"] == 7:
            self.request_stop()

    monkeypatch.setattr(algo_class, "train", stop_after_seven_phases)
    stopped = experiment.run()
    monkeypatch.undo()
    assert (stopped.state, stopped.num_timesteps) == (INTERRUPTED, 14)  # phases of gradient_steps = 2
    resumed = Experiment.prepare(TrainOptions(resume=experiment.run_dir, device="cpu", no_progress_bar=True))
    assert resumed.model.num_timesteps == 14 and resumed.model.replay_buffer.size() > 0
    assert resumed.run().state == COMPLETE
    assert_same_model(reference.run_dir / "model.zip", experiment.run_dir / "model.zip")
    assert ((reference.run_dir / "evaluations.csv").read_bytes()
            == (experiment.run_dir / "evaluations.csv").read_bytes())
    logged = pd.read_csv(experiment.run_dir / "progress.csv")["time/total_timesteps"]
    assert logged.equals(pd.read_csv(reference.run_dir / "progress.csv")["time/total_timesteps"])


@pytest.mark.parametrize("algo, kwargs", AGENTS)
def test_an_extended_offline_run_is_the_run_of_the_longer_budget(algo, kwargs, dataset, conf, tmp_path,
                                                                  one_torch_thread):
    """``--resume --timesteps`` on a finished offline run (a sweep whose budget was raised) ends bitwise
    as the run trained to that budget from the start: no update depends on the total. Its evaluations
    are the longer run's, and the shorter run's closing one (16 is no multiple of the interval 6)."""
    options = TrainOptions(algo=algo, task="no_stitching", grid_size=3, n_boxes=1, conf=conf, dataset=dataset,
                           timesteps=16, eval_freq=6, eval_episodes=4, device="cpu", no_progress_bar=True,
                           **kwargs)
    short = Experiment.prepare(replace(options, run_dir=tmp_path / "short"))
    assert short.run().state == COMPLETE
    extended = Experiment.prepare(TrainOptions(resume=short.run_dir, timesteps=30, device="cpu",
                                               no_progress_bar=True))
    assert extended.run().num_timesteps == 30
    longer = Experiment.prepare(replace(options, timesteps=30, run_dir=tmp_path / "long"))
    assert longer.run().state == COMPLETE
    assert_same_model(longer.run_dir / "model.zip", short.run_dir / "model.zip")
    evaluations = pd.read_csv(short.run_dir / "evaluations.csv")
    assert 16 in set(evaluations["timesteps"])
    pd.testing.assert_frame_equal(evaluations[evaluations["timesteps"] != 16].reset_index(drop=True),
                                  pd.read_csv(longer.run_dir / "evaluations.csv"))


def test_train_dataset_runs_end_to_end_from_the_command_line(conf, tmp_path, one_torch_thread, capsys):
    data = tmp_path / "expert"
    assert main(["dataset", "no_stitching-g3-b1", "--kind", "expert", "--episodes", "30", "--out", str(data),
                 "--seed", "4"]) == 0
    assert "Wrote 30 expert episodes of no_stitching-g3-b1" in capsys.readouterr().out
    argv = ["train", "--task", "no_stitching", "--grid-size", "3", "--n-boxes", "1", "--conf", str(conf),
            "--dataset", str(data), "--timesteps", "20", "--eval-freq", "10", "--eval-episodes", "4",
            "--run-dir", str(tmp_path / "runs"), "--device", "cpu"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "for 20 updates (on dataset" in out and "20 updates in" in out
    run_dir = tmp_path / "runs" / "gcdqn_td" / "no_stitching-g3-b1" / "offline_expert" / "seed_0"
    config = yaml.safe_load((run_dir / "config.yml").read_text())
    assert config["clock"] == "updates" and config["n_envs"] == 1
    assert config["dataset"]["kind"] == "expert" and config["dataset"]["seed"] == 4
    evaluations = pd.read_csv(run_dir / "evaluations.csv")
    assert sorted(evaluations["timesteps"].unique()) == [10, 20]
    state = read_run_state(run_dir)
    assert (state.state, state.num_timesteps) == (COMPLETE, 20)
    support = SupportIndex.load(run_dir / "train_support.npz")  # the dataset's states, every one
    assert len(support) == len(np.unique(read_dataset(data).episodes.observations["observation"], axis=0))


def test_train_dataset_refuses_a_dataset_of_another_task_or_a_missing_one(dataset, conf, tmp_path, capsys):
    base = ["train", "--conf", str(conf), "--run-dir", str(tmp_path), "--device", "cpu", "--timesteps", "4"]
    assert main([*base, "--dataset", str(dataset)]) == 2  # the default task, Quarters 4x4
    error = capsys.readouterr().err
    assert ("holds episodes of no_stitching-g3-b1, not of the run's task quarters-g4-b1 (4x4 grid, "
            "1 boxes)") in error
    assert main([*base, "--dataset", str(tmp_path / "missing")]) == 2
    assert "does not exist" in capsys.readouterr().err
    with pytest.raises(DatasetError, match="not of the run's task"):
        Experiment.prepare(TrainOptions(conf=conf, dataset=dataset, run_dir=tmp_path, device="cpu"))
    assert not any(tmp_path.glob("gcdqn_td"))
