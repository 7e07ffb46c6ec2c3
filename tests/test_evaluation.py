"""Tests of the stitching evaluation: per-split metrics against scripted policies with known answers
(the exact planner, an idle agent, one that solves only the train split), their invariants, seeding, and
the callback's logging, CSV rows and best-model keeping."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from stable_baselines3.common.logger import Logger

from algo_fixtures import BRIEF_TRAINING, SMALL, tiny_task
from analysis.planner import optimal_lengths, optimal_plans_from
from envs import make_task
from envs.codes import HAS_BOX, Action
from sb3_stitch import GCDQN, StitchingEvalCallback, evaluate_stitching
from sb3_stitch.common import evaluation
from sb3_stitch.common.evaluation import METRICS, SplitResult, evaluation_rows, rollout_split, split_seed
from sb3_stitch.common.rollouts import rollout

pytestmark = pytest.mark.usefixtures("one_torch_thread")

# Few-to-Many on 4x4 with 3 boxes: train starts with 1 box on its target (2 to move), test with none.
FEW_TO_MANY = make_task("few_to_many", 4, 3, 1)
QUARTERS = make_task("quarters", 4, 1)


class Planner:
    """Plays the first action of an optimal plan, then idles (PUT_DOWN without a box does nothing).

    ``max_moves`` makes it idle instead on goals with more empty targets than that at the start.
    """

    def __init__(self, max_moves: int | None = None) -> None:
        self.max_moves = max_moves

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        obs, goals = observation["observation"], observation["desired_goal"]
        plans = optimal_plans_from(obs, goals)
        actions = np.full(len(obs), int(Action.PUT_DOWN))
        acting = plans.lengths > 0
        if self.max_moves is not None:
            acting &= (HAS_BOX[goals] & ~HAS_BOX[obs]).sum(axis=1) <= self.max_moves
        if acting.any():
            actions[acting] = plans.actions[acting, 0]
        return actions, state


class Idle:
    """Walks up forever: never touches a box. Records the ``deterministic`` flags it is called with."""

    def __init__(self) -> None:
        self.flags: list[bool] = []

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        self.flags.append(deterministic)
        return np.full(len(observation["observation"]), int(Action.UP)), state


class Uniform:
    """Uniform random actions from its own seeded generator."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        return self.rng.integers(0, 6, len(observation["observation"])), state


def assert_consistent(results: dict, n_boxes: int, n_episodes: int, horizon: int = 100) -> None:
    for split in ("train", "test"):
        result = results[split]
        assert isinstance(result, SplitResult) and result.n_episodes == n_episodes
        # Solved at the end implies solved at some step; every box is on a target when solved.
        assert 0.0 <= result.success <= result.success_any <= 1.0
        assert n_boxes * result.success <= result.boxes_on_target <= n_boxes
        if result.success_any == 0:
            assert math.isnan(result.first_success_step)
        else:
            assert 1 <= result.first_success_step <= horizon
        assert set(result.as_dict()) == set(METRICS)
        # Fractions of n_episodes episodes.
        for value in (result.success, result.success_any):
            assert value * n_episodes == pytest.approx(round(value * n_episodes))
    assert results["gap"] == results["train"].success - results["test"].success


@pytest.mark.parametrize("task, n_boxes", [(FEW_TO_MANY, 3), (QUARTERS, 1), (tiny_task(), 1)])
def test_the_planner_solves_every_episode(task, n_boxes):
    results = evaluate_stitching(Planner(), task, n_episodes=20, seed=0)
    assert_consistent(results, n_boxes, 20)
    for split in ("train", "test"):
        assert results[split].as_dict() | {"first_success_step": 0} == {
            "success": 1.0, "success_any": 1.0, "boxes_on_target": n_boxes, "first_success_step": 0}
    assert results["gap"] == 0.0


@pytest.mark.parametrize("split", ["train", "test"])
def test_first_success_step_is_the_mean_optimal_length_for_the_planner(split):
    config = FEW_TO_MANY.config(split)
    result = rollout_split(Planner(), config, n_episodes=20, seed=3)
    init_grids = rollout(Idle(), config, 20, seed=3).init_grids  # same seed: same start layouts
    assert result.first_success_step == pytest.approx(optimal_lengths(init_grids).mean())


def test_an_idle_agent_keeps_the_boxes_it_starts_with_on_targets():
    results = evaluate_stitching(Idle(), FEW_TO_MANY, n_episodes=20, seed=0)
    assert_consistent(results, 3, 20)
    for split, on_target in (("train", 1.0), ("test", 0.0)):
        assert (results[split].success, results[split].success_any) == (0.0, 0.0)
        assert results[split].boxes_on_target == on_target
        assert math.isnan(results[split].first_success_step)
    assert results["gap"] == 0.0


def test_an_agent_solving_only_the_train_split_has_a_gap_of_one():
    results = evaluate_stitching(Planner(max_moves=2), FEW_TO_MANY, n_episodes=20, seed=0)
    assert_consistent(results, 3, 20)
    assert (results["train"].success, results["test"].success, results["gap"]) == (1.0, 0.0, 1.0)
    assert results["test"].boxes_on_target == 0.0


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**16), n_episodes=st.integers(1, 24))
def test_metrics_of_a_random_agent_are_consistent(seed, n_episodes):
    results = evaluate_stitching(Uniform(seed), tiny_task(), n_episodes=n_episodes, seed=seed)
    assert_consistent(results, 1, n_episodes)


def test_a_random_agent_can_succeed_and_then_undo_it(env):
    """An untrained GCDQN acts almost uniformly: it solves some episodes and leaves some solved ones."""
    model = GCDQN("MultiInputPolicy", env, **SMALL)
    results = evaluate_stitching(model, tiny_task(), n_episodes=200, seed=0)
    assert_consistent(results, 1, 200)
    for split in ("train", "test"):
        assert 0.0 < results[split].success < results[split].success_any < 0.5


def test_results_are_reproducible_and_leave_the_global_torch_rng_alone(env):
    model = GCDQN("MultiInputPolicy", env, **SMALL)
    task = tiny_task()
    torch.manual_seed(123)
    state = torch.get_rng_state()
    first = evaluate_stitching(model, task, n_episodes=50, seed=7)
    assert torch.equal(torch.get_rng_state(), state)
    torch.manual_seed(456)  # the policy's own sampling is seeded by the evaluation seed
    second = evaluate_stitching(model, task, n_episodes=50, seed=7)
    for split in ("train", "test"):
        np.testing.assert_equal(first[split].as_dict(), second[split].as_dict())
    assert first["gap"] == second["gap"]
    other = evaluate_stitching(model, task, n_episodes=50, seed=8)
    assert any(first[split] != other[split] for split in ("train", "test"))


def test_rollout_seeds_the_policys_torch_sampling_and_leaves_the_callers_stream(env):
    model = GCDQN("MultiInputPolicy", env, **SMALL)
    config = tiny_task().config("test")
    torch.manual_seed(123)
    state = torch.get_rng_state()
    first = rollout(model, config, 20, seed=3)
    assert torch.equal(torch.get_rng_state(), state)
    torch.manual_seed(456)
    second = rollout(model, config, 20, seed=3)
    np.testing.assert_array_equal(first.actions, second.actions)
    assert not np.array_equal(first.actions, rollout(model, config, 20, seed=4).actions)


@pytest.mark.parametrize("deterministic", [False, True])
def test_deterministic_is_passed_to_predict(deterministic):
    idle = Idle()
    evaluate_stitching(idle, tiny_task(), n_episodes=2, seed=0, deterministic=deterministic)
    assert len(idle.flags) == 2 * 100 and set(idle.flags) == {deterministic}


def test_evaluation_rows_are_tidy():
    results = evaluate_stitching(Planner(max_moves=2), FEW_TO_MANY, n_episodes=4, seed=0)
    rows = evaluation_rows(results, timesteps=500)
    assert len(rows) == 2 * len(METRICS) + 1
    assert all(row["timesteps"] == 500 for row in rows)
    by_key = {(row["split"], row["metric"]): row["value"] for row in rows}
    for split in ("train", "test"):
        for metric in METRICS:
            np.testing.assert_equal(by_key[split, metric], getattr(results[split], metric))
    assert by_key["gap", "success"] == 1.0


@pytest.mark.parametrize("split", ["train", "test"])
def test_one_split_draws_the_episodes_it_draws_next_to_the_other(split):
    """The planner acts on the layouts alone, so equal results mean equal episodes."""
    both = evaluate_stitching(Planner(max_moves=2), FEW_TO_MANY, n_episodes=6, seed=5)
    alone = evaluate_stitching(Planner(max_moves=2), FEW_TO_MANY, n_episodes=6, seed=5, splits=[split])
    assert set(alone) == {split}  # no gap without both splits
    np.testing.assert_equal(alone[split].as_dict(), both[split].as_dict())  # nan == nan here
    rows = evaluation_rows(alone, timesteps=7)
    assert {row["split"] for row in rows} == {split} and len(rows) == len(METRICS)


def test_each_split_has_its_own_seed_and_an_unknown_split_is_refused():
    assert [split_seed(5, split) for split in ("train", "test")] == [5, 6]
    with pytest.raises(ValueError, match="split must be one of"):
        split_seed(5, "validation")


@pytest.mark.parametrize("splits", [[], ["validation"], ["train", "dev"]])
def test_unknown_or_no_splits_raise_naming_the_splits(splits):
    with pytest.raises(ValueError, match=r"splits must be a non-empty subset of \('train', 'test'\)"):
        evaluate_stitching(Idle(), tiny_task(), n_episodes=2, splits=splits)
    with pytest.raises(ValueError, match="splits"):
        StitchingEvalCallback(tiny_task(), splits=splits)


def test_a_train_only_callback_never_touches_the_test_split(env, tmp_path, monkeypatch):
    """Tuning runs evaluate the train split alone: no test rows, no gap, no best model by test success."""
    seen = []
    original = evaluation.rollout_split

    def spy(model, config, *args, **kwargs):
        seen.append(config)
        return original(model, config, *args, **kwargs)

    monkeypatch.setattr(evaluation, "rollout_split", spy)
    model = GCDQN("MultiInputPolicy", env, **BRIEF_TRAINING)
    logger = RecordingLogger()
    model.set_logger(logger)
    log_path = tmp_path / "evaluations.csv"
    callback = StitchingEvalCallback(tiny_task(), eval_freq=20, n_eval_episodes=4, seed=0, log_path=log_path,
                                     best_model_save_path=tmp_path / "best", splits=["train"])
    model.learn(100, callback=callback)
    rows = read_rows(log_path)
    assert {row["split"] for row in rows} == {"train"} and len(rows) == 3 * len(METRICS)
    assert seen == [tiny_task().config("train")] * 3
    assert all(not key.startswith(("eval/test", "eval/gap")) for key, _ in logger.records)
    assert not (tmp_path / "best").exists()


@pytest.mark.parametrize("kwargs", [{"n_episodes": 0}, {"n_episodes": -3}])
def test_bad_episode_counts_raise(kwargs):
    with pytest.raises(ValueError, match="n_episodes"):
        evaluate_stitching(Idle(), tiny_task(), seed=0, **kwargs)


@pytest.mark.parametrize("eval_freq", [0, -10])
def test_callback_rejects_a_non_positive_eval_freq(eval_freq):
    with pytest.raises(ValueError, match="eval_freq"):
        StitchingEvalCallback(tiny_task(), eval_freq=eval_freq)


class RecordingLogger(Logger):
    """SB3 logger that keeps every recorded (key, value) in memory and writes nothing."""

    def __init__(self) -> None:
        super().__init__(folder=None, output_formats=[])
        self.records: list[tuple[str, object]] = []

    def record(self, key, value, exclude=None) -> None:
        self.records.append((key, value))
        super().record(key, value, exclude)


def read_rows(path) -> list[dict[str, str]]:
    with open(path, newline="") as handle:
        reader = csv.DictReader(handle)
        assert reader.fieldnames == ["timesteps", "split", "metric", "value"]
        return list(reader)


@pytest.mark.parametrize("eval_freq, timesteps", [
    (25, [60, 100]),  # due at 50 env steps: evaluated at the next rollout boundary, 60
    (20, [40, 80, 100]),  # the end of training is evaluated too
    (10, [20, 60, 80, 100]),  # no update between 20 and 40 (learning starts after 40): 40 is skipped
    (1000, [100]),
])
def test_callback_logs_writes_rows_and_saves_the_best_model(env, tmp_path, eval_freq, timesteps):
    """``learn(100)`` on two envs is 5 rollouts of 20 env steps; eval_freq counts steps per env.

    Evaluations come at rollout boundaries (the weights change only between rollouts), the first one
    at or after every ``eval_freq`` steps per env, and only if an update happened since the last one.
    """
    task = tiny_task()
    model = GCDQN("MultiInputPolicy", env, **BRIEF_TRAINING)
    logger = RecordingLogger()
    model.set_logger(logger)
    log_path, best = tmp_path / "logs" / "evaluations.csv", tmp_path / "best"
    callback = StitchingEvalCallback(task, eval_freq=eval_freq, n_eval_episodes=8, seed=0,
                                     log_path=log_path, best_model_save_path=best)
    model.learn(100, callback=callback)

    rows = read_rows(log_path)
    assert [int(t) for t in dict.fromkeys(row["timesteps"] for row in rows)] == timesteps
    assert len(rows) == len(timesteps) * (2 * len(METRICS) + 1)
    last = callback.last_results
    assert last["timesteps"] == 100
    expected = evaluation_rows(last, 100)
    np.testing.assert_equal([float(row["value"]) for row in rows[-len(expected):]],
                            [row["value"] for row in expected])

    logged = [key for key, _ in logger.records if key.startswith("eval/")]
    keys = [f"eval/{split}/{metric}" for split in ("train", "test") for metric in METRICS] + ["eval/gap"]
    assert logged == keys * len(timesteps)
    final = {key: value for key, value in logger.records if key.startswith("eval/")}  # the last of each
    expected_values = [*last["train"].as_dict().values(), *last["test"].as_dict().values(), last["gap"]]
    np.testing.assert_equal([final[key] for key in keys], expected_values)

    assert callback.best_test_success >= last["test"].success
    saved = GCDQN.load(best / "best_model.zip", env=env)
    assert saved.policy.temperature.alpha.item() > 0


def scripted_results(test_successes: list[float]):
    """Stand-in for evaluate_stitching: fixed results with the given test successes, in order."""
    queue = list(test_successes)

    def fake(model, task, n_episodes, seed, deterministic, splits):
        split = SplitResult(success=queue.pop(0), success_any=1.0, boxes_on_target=1.0,
                            first_success_step=3.0, n_episodes=n_episodes)
        train = SplitResult(1.0, 1.0, 1.0, 2.0, n_episodes)
        return {"train": train, "test": split, "gap": train.success - split.success}

    return fake


def test_callback_keeps_the_model_with_the_best_test_success(env, tmp_path, monkeypatch, capsys):
    model = GCDQN("MultiInputPolicy", env, **SMALL)
    model.set_logger(RecordingLogger())
    monkeypatch.setattr(evaluation, "evaluate_stitching", scripted_results([0.2, 0.5, 0.3, 0.5, 0.7]))
    saves: list[int] = []
    monkeypatch.setattr(model, "save", lambda path: saves.append(model.num_timesteps))
    callback = StitchingEvalCallback(tiny_task(), eval_freq=1, best_model_save_path=tmp_path / "best",
                                     verbose=1)
    callback.init_callback(model)
    for step in range(5):
        model.num_timesteps = 10 * step
        callback.evaluate()
    assert saves == [0, 10, 40]  # improvements only: a tie (0.5 again) keeps the earlier model
    assert callback.best_test_success == 0.7
    assert "test success 0.300" in capsys.readouterr().out


def test_callback_without_paths_only_logs(env, tmp_path, monkeypatch):
    model = GCDQN("MultiInputPolicy", env, **SMALL)
    model.set_logger(RecordingLogger())
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(model, "save", lambda path: pytest.fail("saved without best_model_save_path"))
    callback = StitchingEvalCallback(tiny_task(), eval_freq=1, n_eval_episodes=2)
    callback.init_callback(model)
    callback.evaluate()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("n_eval_episodes", [0, -3])
def test_callback_rejects_a_non_positive_episode_count_before_training(n_eval_episodes):
    with pytest.raises(ValueError, match="n_eval_episodes"):
        StitchingEvalCallback(tiny_task(), n_eval_episodes=n_eval_episodes)
