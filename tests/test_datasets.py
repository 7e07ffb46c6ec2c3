"""Offline datasets: planner-made episodes that obey the env and the train split, in Minari's format.

Each property is checked on every kind and on each regime with rules (Quarters with and without the
training filter, Few-to-Many), on a small batch generated through :func:`analysis.datasets.generate`.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from analysis.datasets import NOISY_EPSILON, generate, make_dataset
from analysis.planner import PLANNER_VERSION, optimal_lengths_from, problem_from_observations
from envs import make_task, task_from_id
from envs.core import BoxMovingCore
from envs.generators import DefaultGenerator, Layout, QuartersGenerator
from sb3_stitch.cli import main
from sb3_stitch.common.buffers import GoalRelabelingReplayBuffer, buffer_size_for
from sb3_stitch.common.datasets import KINDS, DatasetInfo, fill_buffer, read_dataset, write_dataset
from sb3_stitch.errors import DatasetError

TASKS = ("quarters-g4-b1", "quarters-g6-b2-filtered", "few_to_many-g4-b3-m1")


def episodes_of(task_id: str, kind: str, n: int = 300, seed: int = 3):
    return next(generate(task_from_id(task_id), kind, n, seed=seed))


def episode_rows(episodes) -> np.ndarray:
    """The episode of every state."""
    return np.repeat(np.arange(len(episodes.lengths)), episodes.lengths + 1)


def transitions(episodes) -> tuple[np.ndarray, np.ndarray]:
    """Index of each transition's state and of its next state among the stored states."""
    is_last = np.zeros(len(episode_rows(episodes)), dtype=bool)
    is_last[np.cumsum(episodes.lengths + 1) - 1] = True
    starts = np.flatnonzero(~is_last)
    return starts, starts + 1


@pytest.mark.parametrize("task_id", TASKS)
def test_an_expert_episode_is_as_long_as_the_planners_optimum_and_ends_at_the_goal(task_id):
    episodes = episodes_of(task_id, "expert")
    firsts = np.cumsum(episodes.lengths + 1) - episodes.lengths - 1
    optimum = optimal_lengths_from(episodes.observations["observation"][firsts],
                                   episodes.observations["desired_goal"][firsts])
    np.testing.assert_array_equal(episodes.lengths, optimum)
    last_rewards = episodes.rewards[np.cumsum(episodes.lengths) - 1]
    assert np.all(last_rewards == 1.0)
    assert episodes.rewards.sum() == len(episodes.lengths)  # the goal is reached at the last step only


@pytest.mark.parametrize("task_id", TASKS)
@pytest.mark.parametrize("kind", KINDS)
def test_every_transition_is_one_the_env_produces_from_its_state_and_action(task_id, kind):
    episodes = episodes_of(task_id, kind)
    observations = episodes.observations
    state, following = transitions(episodes)
    problem = problem_from_observations(observations["observation"][state],
                                        observations["desired_goal"][state])
    size = problem.grid_size
    core = BoxMovingCore(len(state), DefaultGenerator(size))
    core.load(np.arange(len(state)), Layout(problem.box, problem.target, problem.agent, None),
              problem.carrying)
    result = core.step(episodes.actions)
    np.testing.assert_array_equal(core.observation(), observations["observation"][following])
    np.testing.assert_array_equal(result.reward, episodes.rewards)
    np.testing.assert_array_equal(observations["achieved_goal"], observations["observation"])
    goals = observations["desired_goal"]
    rows = episode_rows(episodes)
    assert np.all(goals == goals[np.cumsum(episodes.lengths + 1) - 1][rows])  # one goal per episode
    assert episodes.lengths.max() <= task_from_id(task_id).train.episode_length
    assert not episodes.terminated.any()


BOX_CODES = (1, 5, 11)  # a box on the cell: alone, under the agent, under the agent carrying another


def quarter_masks(size: int) -> np.ndarray:
    cells = QuartersGenerator(size).quarter_cells()
    masks = np.zeros((4, size * size), dtype=bool)
    masks[np.arange(4)[:, None], cells] = True
    return masks


@pytest.mark.parametrize("task_id", ["quarters-g4-b1", "quarters-g6-b2", "quarters-g6-b2-filtered"])
@pytest.mark.parametrize("kind", KINDS)
def test_a_quarters_dataset_never_holds_a_test_pair_whole(task_id, kind):
    """No episode holds a state with every box in one quarter and one with every box in the diagonal
    quarter (in either order), which is what a test (start, goal) pair is."""
    task = task_from_id(task_id)
    n_boxes = dict(task.params)["n_boxes"]

    def holds_diagonal_pair(episodes) -> np.ndarray:
        obs = episodes.observations["observation"]
        box = np.isin(obs, BOX_CODES)
        masks = quarter_masks(int(round(obs.shape[1] ** 0.5)))
        all_in = np.stack([(box & mask).sum(axis=1) == n_boxes for mask in masks], axis=1)
        starts = np.cumsum(episodes.lengths + 1) - episodes.lengths - 1
        per_episode = np.logical_or.reduceat(all_in, starts, axis=0)  # (E, 4): some state has all in q
        return np.any(per_episode[:, [0, 3, 1, 2]] & per_episode[:, [3, 0, 2, 1]], axis=1)

    assert not holds_diagonal_pair(episodes_of(task_id, kind, n=400)).any()
    # The same check finds the pair in every expert episode of the test split.
    test_as_train = next(generate(dataclasses.replace(task, train=task.test), "expert", 50))
    assert holds_diagonal_pair(test_as_train).all()


@pytest.mark.parametrize("kind", KINDS)
def test_a_few_to_many_dataset_never_moves_a_box_off_its_target(kind):
    """Boxes that start on their targets stay: every relabeled (state, later state) pair keeps one box
    on target, so none is a test pair (where no box starts on its target)."""
    episodes = episodes_of("few_to_many-g4-b3-m1", kind, n=400)
    obs, goals = episodes.observations["observation"], episodes.observations["desired_goal"]
    box, target = np.isin(obs, BOX_CODES), np.isin(goals, BOX_CODES)
    starts = np.cumsum(episodes.lengths + 1) - episodes.lengths - 1
    placed = (box & target)[starts][episode_rows(episodes)]  # per state, its episode's boxes placed at start
    assert np.all(placed.sum(axis=1) == 1)
    assert np.all(box | ~placed)
    assert np.any(box & ~target)  # the other boxes do move


def test_a_dataset_round_trips_through_minaris_loader(tmp_path, monkeypatch):
    import minari

    task = make_task("quarters", 4, 1)
    info = DatasetInfo(task.task_id, "noisy", NOISY_EPSILON, 5, PLANNER_VERSION)
    out = tmp_path / info.dataset_id
    assert make_dataset(task, "noisy", 40, out, seed=5) == out.absolute()
    expected = next(generate(task, "noisy", 40, seed=5))
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    dataset = minari.load_dataset(info.dataset_id)
    assert (dataset.total_episodes, dataset.total_steps) == (40, expected.n_transitions)
    episodes = list(dataset.iterate_episodes())
    assert [len(episode) for episode in episodes] == expected.lengths.tolist()
    np.testing.assert_array_equal(np.concatenate([e.observations["desired_goal"] for e in episodes]),
                                  expected.observations["desired_goal"])
    np.testing.assert_array_equal(np.concatenate([e.actions for e in episodes]), expected.actions)
    assert all(e.truncations[-1] and not e.terminations.any() for e in episodes)
    metadata = json.loads((out / "data" / "metadata.json").read_text())
    assert metadata["box_moving"] == {"task_id": "quarters-g4-b1", "kind": "noisy", "epsilon": NOISY_EPSILON,
                                      "seed": 5, "planner_version": PLANNER_VERSION, "split": "train"}
    assert dataset.recover_environment().unwrapped.config == task.train
    assert dataset.recover_environment(eval_env=True).unwrapped.config == task.test
    read = read_dataset(out)
    assert read.info == info
    for key, value in expected.observations.items():
        np.testing.assert_array_equal(read.episodes.observations[key], value)


@pytest.mark.parametrize("call, message", [
    (dict(kind="random"), r"--kind must be one of \['expert', 'noisy', 'explore'\], got 'random'"),
    (dict(kind="noisy", epsilon=1.5), r"--epsilon must be a probability in \[0, 1\], got 1.5"),
    (dict(kind="noisy", epsilon=-0.1), r"--epsilon must be a probability in \[0, 1\], got -0.1"),
    (dict(kind="expert", epsilon=0.1), "--epsilon applies to --kind noisy only"),
    (dict(n_episodes=0), "--episodes must be a positive integer, got 0"),
    (dict(n_episodes=-3), "--episodes must be a positive integer, got -3"),
    (dict(seed=-1), "--seed must be a non-negative integer, got -1"),
])
def test_bad_dataset_requests_are_refused_naming_the_option(call, message, tmp_path):
    arguments = {"kind": "expert", "n_episodes": 5, "epsilon": None, "seed": 0, **call}
    with pytest.raises(DatasetError, match=message):
        make_dataset(make_task("quarters", 4, 1), out=tmp_path / "ds", **arguments)
    assert not (tmp_path / "ds").exists()


def test_an_existing_out_dir_is_never_written_over(tmp_path, capsys):
    (tmp_path / "ds").mkdir()
    assert main(["dataset", "quarters-g4-b1", "--kind", "expert", "--episodes", "3", "--out",
                 str(tmp_path / "ds")]) == 2
    assert "--out" in capsys.readouterr().err and not any((tmp_path / "ds").iterdir())


def test_the_buffer_takes_a_dataset_in_one_write_and_samples_only_its_transitions():
    episodes = episodes_of("quarters-g4-b1", "explore", n=60)
    env = make_task("quarters", 4, 1).make_vec_env("train", n_envs=3)
    buffer = GoalRelabelingReplayBuffer(buffer_size_for(episodes.lengths, 3), env.observation_space,
                                        env.action_space, device="cpu", n_envs=3,
                                        compute_reward=env.compute_reward, goal_key=env.goal_key,
                                        goal_mixture={"future": 1.0}, compute_mc_returns=True)
    fill_buffer(buffer, episodes)
    assert len(buffer.stored_states()["observation"]) == len(episode_rows(episodes))
    state, following = transitions(episodes)
    obs = episodes.observations["observation"]
    known = {(obs[i].tobytes(), int(a), obs[j].tobytes())
             for i, a, j in zip(state, episodes.actions, following)}
    batch = buffer.sample(500)
    sampled = zip(batch.observations["observation"].numpy(), batch.actions.numpy()[:, 0],
                  batch.next_observations["observation"].numpy())
    assert all((o.tobytes(), int(a), n.tobytes()) in known for o, a, n in sampled)
    assert np.all(batch.mc_returns.numpy() > 0)  # a future goal of the episode is always reached
    with pytest.raises(ValueError, match="add_episodes fills an empty buffer"):
        buffer.add_episodes(episodes.observations, episodes.actions, episodes.lengths, episodes.terminated)
    small = GoalRelabelingReplayBuffer(30, env.observation_space, env.action_space, n_envs=3,
                                       compute_reward=env.compute_reward)
    with pytest.raises(ValueError, match="build it with buffer_size >="):
        fill_buffer(small, episodes)


def test_an_interrupted_write_leaves_no_dataset(tmp_path):
    task = make_task("quarters", 4, 1)

    def batches():
        yield next(generate(task, "expert", 5))
        raise KeyboardInterrupt

    info = DatasetInfo(task.task_id, "expert", 0.0, 0, PLANNER_VERSION)
    with pytest.raises(KeyboardInterrupt):
        write_dataset(tmp_path / "ds", info, batches())
    assert not any(tmp_path.iterdir())  # neither the dataset nor its half-built sibling
    with pytest.raises(DatasetError, match="does not exist"):
        read_dataset(tmp_path / "ds")
