"""rl-zoo integration (``python -m sb3_stitch.zoo``) and the shipped ``zoo_configs/``.

The launcher tests run rl-zoo's own ``train()`` in-process for a few hundred env steps; the config
tests check every YAML section's values against the paper's table and build each section's model
(with 2 envs, keeping the replay capacity per env) without training it.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import optuna
import pandas as pd
import pytest
import rl_zoo3.exp_manager
import yaml
from rl_zoo3.exp_manager import ExperimentManager
from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER
from rl_zoo3.utils import ALGOS
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.save_util import load_from_pkl

from envs import PAPER_TASKS, BoxMovingVecEnv, env_id
from sb3_stitch import ALGORITHMS, GoalRelabelingReplayBuffer
from sb3_stitch.config import CONFIG_DIR, check_section, load_config_file, model_kwargs
from sb3_stitch.zoo import EpisodeMonitor, make_box_moving_vec_env, register
import sb3_stitch.zoo.__main__ as zoo_main

from algo_fixtures import TINY_CONFIG

ENV = "BoxMoving-quarters-g4-b1-train-v0"
TINY = {
    **TINY_CONFIG,
    "monitor_kwargs": "dict(info_keywords=('is_success',))",
}
CONFIGS = sorted(p for p in CONFIG_DIR.rglob("*.yml")
                 if "sweeps" not in p.parts)  # sweeps: tests/test_sweep.py
SECTION_ENV = re.compile(r"BoxMoving-(?P<task>.+)-train-v0")


@pytest.fixture
def zoo(monkeypatch):
    """Run the launcher in-process, undoing its process-wide settings afterwards."""
    monkeypatch.setattr(ExperimentManager, "default_vec_env_cls", None)
    monkeypatch.setattr(sys, "argv", list(sys.argv))
    calls = []

    def spy(env_fns, **kwargs):
        calls.append(len(env_fns))
        return make_box_moving_vec_env(env_fns, **kwargs)

    monkeypatch.setattr(zoo_main, "make_box_moving_vec_env", spy)

    def run(*argv: str) -> int:
        return zoo_main.main(list(argv))

    run.vec_env_calls = calls
    return run


def write_config(path: Path, section: dict, name: str = ENV) -> Path:
    path.write_text(yaml.safe_dump({name: section}))
    return path


def test_zoo_trains_our_algorithm_on_our_vec_env(zoo, tmp_path):
    # rl-zoo's own string forms: Python policy kwargs and a linear learning-rate schedule.
    strings = {"learning_rate": "lin_0.001",
               "policy_kwargs": "dict(net_arch=dict(arch='mlp', hidden_sizes=[16]))"}
    conf = write_config(tmp_path / "tiny.yml", {**TINY, **strings})
    assert zoo("train", "--algo", "gcdqn", "--env", ENV, "-conf", str(conf), "-f", str(tmp_path / "logs"),
               "--seed", "0", "--eval-freq", "200", "--eval-episodes", "2", "-params", "target:'mc'") == 0
    assert zoo.vec_env_calls == [1, 4]  # rl-zoo's evaluation env (built first), then the training envs
    run = tmp_path / "logs" / "gcdqn" / f"{ENV}_1"
    model = ALGORITHMS["gcdqn"].load(run / f"{ENV}.zip")
    assert model.target == "mc" and model.num_timesteps == 400
    saved = yaml.load((run / ENV / "config.yml").read_text(), Loader=yaml.UnsafeLoader)
    assert dict(saved)["target"] == "mc"
    monitor = pd.read_csv(run / "0.monitor.csv", skiprows=1)
    assert list(monitor.columns) == ["r", "l", "t", "is_success"] and len(monitor) > 0
    assert (run / "evaluations.npz").is_file()


def test_zoo_resolves_our_buffer_from_yaml_for_sb3_algorithms(zoo, tmp_path):
    section = {key: TINY[key] for key in ("n_envs", "n_timesteps", "policy", "buffer_size", "learning_starts",
                                          "batch_size", "train_freq", "gradient_steps")}
    section.update(replay_buffer_class="GoalRelabelingReplayBuffer",
                   replay_buffer_kwargs="dict(compute_reward=envs.compute_reward, "
                                        "goal_mixture={'future': 1.0})")
    conf = write_config(tmp_path / "dqn.yml", section)
    assert zoo("train", "--algo", "dqn", "--env", ENV, "-conf", str(conf), "-f", str(tmp_path / "logs"),
               "--eval-freq", "-1", "--seed", "0") == 0
    assert (tmp_path / "logs" / "dqn" / f"{ENV}_1" / f"{ENV}.zip").is_file()


def test_zoo_rejects_a_bad_section_before_building(zoo, tmp_path, capsys):
    conf = write_config(tmp_path / "bad.yml", {**TINY, "lr": 0.1})
    assert zoo("train", "--algo", "crl", "--env", ENV, "-conf", str(conf), "-f", str(tmp_path / "logs")) == 2
    assert f"bad.yml [{ENV}]: unknown keys ['lr'] for CRL" in capsys.readouterr().err
    assert not (tmp_path / "logs").exists() and zoo.vec_env_calls == []


def test_zoo_defaults_to_the_cpu_scale_config():
    args = zoo_main.prepare("train", ["--algo", "crl", "--env", ENV])
    assert args[-2:] == ["--conf-file", str(CONFIG_DIR / "cpu" / "crl.yml")]
    assert zoo_main.prepare("train", ["--algo", "ppo", "--env", "CartPole-v1"]) == ["--algo", "ppo", "--env",
                                                                                  "CartPole-v1"]
    assert zoo_main.prepare("enjoy", ["--algo", "crl", "--env", ENV])[-1] == "--no-render"


def test_enjoy_plays_a_trained_model(zoo, tmp_path, capsys):
    pytest.importorskip("requests", reason="rl-zoo's enjoy imports requests")
    conf = write_config(tmp_path / "tiny.yml", TINY)
    logs = str(tmp_path / "logs")
    assert zoo("train", "--algo", "crl", "--env", ENV, "-conf", str(conf), "-f", logs,
               "--eval-freq", "-1") == 0
    assert zoo("enjoy", "--algo", "crl", "--env", ENV, "-f", logs, "-n", "150") == 0
    assert "Success rate" in capsys.readouterr().out


def test_register_adds_algorithms_samplers_and_names():
    register()
    for name, algo_class in ALGORITHMS.items():
        assert ALGOS[name] is algo_class
        assert name in HYPERPARAMS_SAMPLER and name in HYPERPARAMS_CONVERTER
    assert vars(rl_zoo3.exp_manager)["GoalRelabelingReplayBuffer"] is GoalRelabelingReplayBuffer


@pytest.mark.parametrize("algo", sorted(ALGORITHMS))
def test_sampled_hyperparameters_build_every_algorithm(algo):
    register()
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    trial = study.ask()
    sampled = HYPERPARAMS_SAMPLER[algo](trial, 6, 4, {})
    assert HYPERPARAMS_CONVERTER[algo](trial.params) == sampled
    env = PAPER_TASKS["quarters-g4-b1"].make_vec_env("train", n_envs=4)
    model = ALGORITHMS[algo]("MultiInputPolicy", env, buffer_size=800, **sampled)
    assert model.gradient_steps == sampled["gradient_steps"] >= 1


def test_optimize_runs_a_trial(zoo, tmp_path, capsys):
    conf = write_config(tmp_path / "tiny.yml", {**TINY, "n_timesteps": 200})
    assert zoo("train", "--algo", "gcdqn", "--env", ENV, "-conf", str(conf), "-f", str(tmp_path / "logs"),
               "-optimize", "--n-trials", "1", "--n-evaluations", "1", "--eval-episodes", "1",
               "--no-optim-plots", "--seed", "0") == 0
    assert "Number of finished trials:  1" in capsys.readouterr().out
    assert list((tmp_path / "logs" / "gcdqn").glob("report_*.csv"))


def test_vec_env_factory_writes_success_to_the_monitor_file(tmp_path):
    env = make_vec_env(ENV, n_envs=3, seed=0, vec_env_cls=make_box_moving_vec_env, monitor_dir=str(tmp_path),
                       monitor_kwargs={"info_keywords": ("is_success",)})
    assert isinstance(env, EpisodeMonitor) and isinstance(env.venv, BoxMovingVecEnv) and env.num_envs == 3
    env.reset()
    for _ in range(100):
        env.step(np.random.randint(env.action_space.n, size=3))
    monitor = pd.read_csv(tmp_path / "0.monitor.csv", skiprows=1)
    assert list(monitor.columns) == ["r", "l", "t", "is_success"]
    assert len(monitor) == env.episode_count >= 3


# ----------------------------------------------------------------------------------- zoo_configs/
def test_every_algorithm_has_cpu_and_full_scale_configs():
    for algo in ALGORITHMS:
        assert (CONFIG_DIR / f"{algo}.yml").is_file() and (CONFIG_DIR / "cpu" / f"{algo}.yml").is_file()
    for algo in ("gcdqn", "clearning", "crl"):
        assert (CONFIG_DIR / "big" / f"{algo}.yml").is_file()
        assert (CONFIG_DIR / "cpu" / "big" / f"{algo}.yml").is_file()


PAPER_EXPERIMENTS = {
    # (folder, algo): task ids of the paper's experiments that must have a section.
    ("", "gcdqn"): {"quarters-g6-b1", "quarters-g6-b2", "quarters-g6-b3", "quarters-g6-b4",
                    "few_to_many-g5-b3-m1", "few_to_many-g4-b3-m1"},
    ("", "clearning"): {"quarters-g6-b1", "quarters-g6-b4", "few_to_many-g5-b3-m1"},
    ("", "crl"): {"quarters-g6-b1", "quarters-g6-b4", "few_to_many-g5-b3-m1", "few_to_many-g6-b3-m1"},
    ("", "cmd"): {"few_to_many-g5-b3-m1", "few_to_many-g6-b3-m1"},
    ("big", "gcdqn"): {"few_to_many-g4-b3-m1", "few_to_many-g5-b3-m1"},
    ("big", "clearning"): {"few_to_many-g4-b3-m1", "few_to_many-g5-b3-m1"},
    ("big", "crl"): {"few_to_many-g4-b3-m1", "few_to_many-g5-b3-m1"},
}


@pytest.mark.parametrize("folder, algo", sorted(PAPER_EXPERIMENTS))
def test_configs_cover_the_papers_experiments_at_both_scales(folder, algo):
    for scale in ("", "cpu"):
        sections = load_config_file(CONFIG_DIR / scale / folder / f"{algo}.yml")
        tasks = {SECTION_ENV.fullmatch(name)["task"] for name in sections if name != "default"}
        assert PAPER_EXPERIMENTS[folder, algo] <= tasks


SCALE_FOLDERS = {(): "full", ("big",): "full", ("cpu",): "cpu", ("cpu", "big"): "cpu"}


def check_paper_values(path: Path, section: dict) -> None:
    """The values of the paper's table (full scale) or of the CPU scale, per the file's folder."""
    folder = path.parent.relative_to(CONFIG_DIR).parts
    n_envs = section["n_envs"]
    policy_kwargs = section["policy_kwargs"]
    transitions_per_update = section["train_freq"] * n_envs / section["gradient_steps"]
    assert (section["batch_size"], section["gamma"], section["train_freq"]) == (256, 0.99, 100)
    assert policy_kwargs["target_entropy"] == 1.1
    assert policy_kwargs["net_arch"] == ("big" if "big" in folder else "small")
    if SCALE_FOLDERS[folder] == "cpu":
        assert n_envs == 64 and section["buffer_size"] == 1000 * n_envs and transitions_per_update == 64
        assert section["n_timesteps"] == (25_600 if "big" in folder else 400_000)
        # The CPU tuning of the files' header (the paper's values learn nothing in this budget).
        assert section["learning_rate"] == 1e-3 and section.get("tau", 0.05) == 0.05
        # (GCBC's temperature is fixed: it refuses a temperature learning rate.)
        temperature_lr = 0.003 if ALGORITHMS[path.stem].learns_temperature else None
        assert (policy_kwargs["encoding"], policy_kwargs.get("temperature_lr")) == ("onehot", temperature_lr)
    else:
        assert n_envs == 1024 and section["n_timesteps"] == 500_000_000 and section["learning_rate"] == 3e-4
        assert section["buffer_size"] == 10_000 * n_envs and section["learning_starts"] == 1000 * n_envs
        # The authors' update count: 1,000 updates per rollout, ~5M in 500M env steps (their code and the
        # paper's text; its table says 1M).
        assert section["gradient_steps"] == 1000 and transitions_per_update == 102.4
        assert section["n_timesteps"] / transitions_per_update == pytest.approx(5e6, rel=0.03)
        assert section.get("tau", 0.005) == 0.005 and policy_kwargs.get("encoding", "raw") == "raw"
    if path.stem in ("crl", "cmd"):
        assert section["loss"] == "sigmoid_bce" and policy_kwargs["repr_dim"] == 64
        assert policy_kwargs.get("energy", "dot") == ("mrn" if path.stem == "cmd" else "dot")


@pytest.mark.parametrize("path", CONFIGS, ids=[str(p.relative_to(CONFIG_DIR)) for p in CONFIGS])
def test_every_config_section_is_valid_and_builds_its_model(path):
    # Files are named by algorithm (gcdqn.yml) or, in cpu/tuned/, by agent label (gcdqn_td.yml).
    algo, _, target = path.stem.rpartition("_") if path.stem not in ALGORITHMS else (path.stem, "", "")
    algo_class = ALGORITHMS[algo]
    for name, section in load_config_file(path).items():
        check_section(algo_class, section, f"{path} [{name}]")
        if target:
            assert section["target"] == target
        if path.parent.relative_to(CONFIG_DIR).parts in SCALE_FOLDERS:
            check_paper_values(path, section)
        task_id = "quarters-g4-b1" if name == "default" else SECTION_ENV.fullmatch(name)["task"]
        task = PAPER_TASKS[task_id]
        assert name == "default" or name == env_id(task, "train")
        kwargs = model_kwargs(section)
        kwargs["buffer_size"] = section["buffer_size"] // section["n_envs"] * 2
        model = algo_class(section["policy"], task.make_vec_env("train", n_envs=2), device="cpu", **kwargs)
        assert model.gradient_steps == section["gradient_steps"]


def test_zoo_continues_training_from_a_model_and_its_replay_buffer(zoo, tmp_path, capsys):
    """rl-zoo's ``-i model.zip`` with ``--save-replay-buffer``: the weights and the buffer carry over."""
    conf = write_config(tmp_path / "tiny.yml", {**TINY, "buffer_size": 2000})  # no wrap-around in 2 runs
    common = ["--algo", "gcdqn", "--env", ENV, "-conf", str(conf), "-f", str(tmp_path / "logs"),
              "--seed", "0", "--eval-freq", "-1", "--save-replay-buffer"]
    assert zoo("train", *common) == 0
    first = tmp_path / "logs" / "gcdqn" / f"{ENV}_1"
    assert zoo("train", *common, "-i", str(first / f"{ENV}.zip")) == 0
    assert "Loading replay buffer" in capsys.readouterr().out
    second = tmp_path / "logs" / "gcdqn" / f"{ENV}_2"
    before = load_from_pkl(first / "replay_buffer.pkl")
    after = load_from_pkl(second / "replay_buffer.pkl")
    # 100 env steps per column in each run (plus the terminal states' own slots); the first run's
    # slots are kept as they were.
    assert before.size() >= 100 and after.size() >= before.size() + 100
    assert np.array_equal(after._rows[:100], before._rows[:100])  # the start of env 0's column
    trained = ALGORITHMS["gcdqn"].load(second / f"{ENV}.zip")
    assert trained._n_updates == 2 * ALGORITHMS["gcdqn"].load(first / f"{ENV}.zip")._n_updates


def test_zoo_params_are_checked_before_anything_is_built(monkeypatch):
    """``-params`` is checked with the config, and the docstring's own example passes."""
    from sb3_stitch.config import ConfigError

    monkeypatch.setattr(ExperimentManager, "default_vec_env_cls", None)
    env = "BoxMoving-few_to_many-g5-b3-m1-train-v0"
    with pytest.raises(ConfigError, match=r"with -params: unknown keys \['target_entropy'\]"):
        zoo_main.prepare("train", ["--algo", "crl", "--env", env, "-params", "target_entropy:1.0"])
    example = "policy_kwargs:dict(net_arch='small', repr_dim=64, energy='dot', target_entropy=1.0)"
    assert example in zoo_main.__doc__
    zoo_main.prepare("train", ["--algo", "crl", "--env", env, "-conf", str(CONFIG_DIR / "crl.yml"),
                               "-params", example])
