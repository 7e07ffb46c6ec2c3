"""The experiment layer from Python: options checked like the command line's, a run that is stopped
and resumed from a script, and the notices it gives instead of printing."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest
import yaml

from sb3_stitch.common.run_state import COMPLETE, INTERRUPTED, read_run_state
from sb3_stitch.errors import ConfigError
from sb3_stitch.experiment import Experiment, TrainOptions, check_options

from algo_fixtures import TINY_CONFIG


@pytest.fixture
def options(tmp_path) -> TrainOptions:
    conf = tmp_path / "tiny.yml"
    conf.write_text(yaml.safe_dump({"default": TINY_CONFIG}))
    return TrainOptions(conf=conf, run_dir=tmp_path / "runs", eval_freq=200, eval_episodes=4,
                        checkpoint_freq=200, device="cpu", no_progress_bar=True)


@pytest.mark.parametrize("change, message", [
    ({"seed": -1}, "seed must be a non-negative integer"),
    ({"timesteps": 0}, "timesteps must be a positive integer or None"),
    ({"eval_freq": "200"}, "eval_freq must be a positive integer"),
    ({"algo": "dqn"}, r"algo must be one of \['clearning'"),
    ({"critic": "huge"}, r"critic must be one of \['big', 'small'\] or None"),
    ({"track_pairs": 1}, "track_pairs is a flag"),
    ({"params": "learning_rate=1e-3"}, "params must be a sequence of KEY=VALUE strings"),
    ({"eval_splits": ("valid",)}, "eval_splits: splits must be a non-empty subset"),
    ({"variant": "a/b"}, "the variant must be a plain directory name"),
])
def test_options_built_in_python_are_checked_naming_the_option(change, message):
    with pytest.raises(ConfigError, match=message):
        check_options(replace(TrainOptions(), **change))


def test_a_script_runs_stops_and_resumes_an_experiment(options, one_torch_thread, monkeypatch):
    notices: list[str] = []
    experiment = Experiment.prepare(replace(options, timesteps=390), notices.append)
    assert notices == ["--timesteps 390 is rounded up to 400 env steps (whole rollouts of 200 = train_freq x "
                       "n_envs steps)"]
    assert experiment.run_dir == options.run_dir / "gcdqn_td" / "quarters-g4-b1" / "seed_0"
    algo_class = type(experiment.model)
    original = algo_class.collect_rollouts

    def stop_after_one(self, *args, **kwargs):  # a stop request, as SIGINT would make it, after one rollout
        result = original(self, *args, **kwargs)
        self.request_stop()
        return result

    monkeypatch.setattr(algo_class, "collect_rollouts", stop_after_one)
    stopped = experiment.run()
    monkeypatch.undo()
    assert (stopped.state, stopped.num_timesteps) == (INTERRUPTED, 200)
    assert read_run_state(experiment.run_dir).state == INTERRUPTED
    with pytest.raises(ConfigError, match="--seed would change the experiment"):
        Experiment.prepare(TrainOptions(resume=experiment.run_dir, seed=1))
    resumed = Experiment.prepare(TrainOptions(resume=experiment.run_dir, device="cpu",
                                              no_progress_bar=True))
    assert resumed.resumed_from is not None and resumed.model.num_timesteps == 200
    outcome = resumed.run()
    assert (outcome.state, outcome.num_timesteps) == (COMPLETE, 400)
    assert outcome.results["timesteps"] == 400 and {"train", "test", "gap"} <= set(outcome.results)
    assert (Path(experiment.run_dir) / "model.zip").is_file()
