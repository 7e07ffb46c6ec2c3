"""The env's fronts: gymnasium and SB3 contracts, their agreement, rendering, errors and the play CLI.

All fronts run on one batched core, so most tests here compare fronts with each other on the same
seeds and actions: any difference is a bug in a front's bookkeeping (auto-reset, infos, seeding).
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from gymnasium.utils.env_checker import check_env as gym_check_env
from PIL import Image
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

import envs
from envs import (PAPER_TASKS, SPLITS, BoxMovingEnv, BoxMovingVecEnv, BoxMovingVectorEnv, EnvConfig,
                  grid_to_rgb, grid_to_text, make_task, save_gif, task_from_id)
from envs.codes import remove_targets
from envs.play import main as play_main
from envs.play import play

CONFIGS = {
    # Short episodes that terminate on success and truncate on time: both kinds of auto-reset.
    "default": {"grid_size": 2, "n_boxes": 1, "episode_length": 10, "terminate_on_success": True},
    "few_to_many": {"grid_size": 4, "n_boxes": 3, "n_moving_max": 1, "episode_length": 8},
    # Truncation by the allowed-region filter.
    "quarters": {"grid_size": 4, "generator": "quarters", "episode_length": 9},
}


def same_obs(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


def same_info(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Info dicts equal: terminal observations by value, Monitor episode stats but their wall time."""
    if a.keys() != b.keys():
        return False
    for key in a:
        if key == "terminal_observation":
            equal = same_obs(a[key], b[key])
        elif key == "episode":
            equal = (a[key]["r"], a[key]["l"]) == (b[key]["r"], b[key]["l"]) and a[key]["t"] >= 0
        else:
            equal = a[key] == b[key]
        if not equal:
            return False
    return True


def random_actions(n_steps: int, n_envs: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 6, size=(n_steps, n_envs))


# --------------------------------------------------------------------------------- env checkers
@pytest.mark.parametrize("render_mode", [None, "ansi", "rgb_array"])
@pytest.mark.parametrize("config", sorted(CONFIGS))
def test_gymnasium_env_checker(config: str, render_mode: str | None) -> None:
    env = gym.make("BoxMoving-v0", render_mode=render_mode, **CONFIGS[config]).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env)


@pytest.mark.parametrize("config", sorted(CONFIGS))
def test_sb3_env_checker(config: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(BoxMovingEnv(**CONFIGS[config]), warn=True)


# ------------------------------------------------------------------------------ registration
PRESET_IDS = [envs.env_id(task, split) for task in PAPER_TASKS.values() for split in SPLITS]


def test_every_paper_task_split_is_registered() -> None:
    assert len(PRESET_IDS) == 2 * len(PAPER_TASKS)
    assert all(name in gym.registry for name in ["BoxMoving-v0", *PRESET_IDS])


@pytest.mark.parametrize("task_id", ["quarters-g4-b1", "few_to_many-g4-b3-m1"])
def test_a_task_with_another_episode_length_keeps_its_splits_and_start_states(task_id: str) -> None:
    task = task_from_id(task_id)
    longer = task.with_episode_length(300)
    assert longer.task_id == f"{task_id}-T300" and task_from_id(longer.task_id) == longer
    assert longer.params == tuple({**dict(task.params), "episode_length": 300}.items())
    for split in SPLITS:
        assert longer.config(split) == dataclasses.replace(task.config(split), episode_length=300)
        starts = [candidate.make_vec_env(split, 8, seed=3).reset() for candidate in (task, longer)]
        for key in starts[0]:
            np.testing.assert_array_equal(starts[0][key], starts[1][key])
    with pytest.raises(ValueError, match="episode_length must be a positive integer"):
        task.with_episode_length(0)


def test_the_quarters_filter_is_off_by_default_and_named_in_the_id() -> None:
    """The paper's authors trained Quarters without the filter; the filtered task is the ablation."""
    plain, filtered = make_task("quarters", 6, 4), make_task("quarters", 6, 4, quarter_filter=True)
    assert (plain.task_id, filtered.task_id) == ("quarters-g6-b4", "quarters-g6-b4-filtered")
    assert not plain.train.level.filter_region and filtered.train.level.filter_region
    assert plain.test == filtered.test and not filtered.test.level.filter_region
    assert gym.make("BoxMoving-quarters-g6-b4-train-v0").unwrapped.config == plain.train
    assert gym.make("BoxMoving-quarters-g6-b4-filtered-train-v0").unwrapped.config == filtered.train


@pytest.mark.parametrize("task", [make_task("quarters", 4, 1, quarter_filter=True),
                                  make_task("quarters", 8, 2, quarter_size=2, episode_length=50,
                                            quarter_filter=True),
                                  *PAPER_TASKS.values()], ids=lambda task: task.task_id)
def test_task_ids_round_trip(task) -> None:
    assert task_from_id(task.task_id) == task


@pytest.mark.parametrize("name", PRESET_IDS)
def test_gymnasium_make_preset(name: str) -> None:
    task_id, split = name.removeprefix("BoxMoving-").removesuffix("-v0").rsplit("-", 1)
    env = gym.make(name)
    assert env.unwrapped.config == task_from_id(task_id).config(split)
    obs, _ = env.reset(seed=0)
    assert obs in env.observation_space
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert obs in env.observation_space and reward in (0.0, 1.0) and "is_success" in info


def test_gymnasium_make_generic_id_takes_kwargs() -> None:
    env = gym.make("BoxMoving-v0", grid_size=5, n_boxes=2)
    assert env.unwrapped.config == EnvConfig(grid_size=5, n_boxes=2)
    assert env.observation_space["observation"].shape == (25,)


@pytest.mark.parametrize("name", ["BoxMoving-v0", "BoxMoving-quarters-g4-b1-train-v0"])
def test_make_vec_uses_the_vector_entry_point(name: str) -> None:
    env = gym.make_vec(name, num_envs=5)
    assert isinstance(env.unwrapped, BoxMovingVectorEnv)
    assert env.num_envs == 5
    obs, info = env.reset(seed=0)
    assert obs["observation"].shape == (5, 16) and info["is_success"].shape == (5,)
    obs, reward, terminated, truncated, info = env.step(np.zeros(5, dtype=np.int64))
    assert reward.shape == terminated.shape == truncated.shape == (5,)
    assert obs in env.observation_space


# ------------------------------------------------------------------------- fronts agree
@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("config", sorted(CONFIGS))
def test_single_vec_and_vector_envs_agree(config: str, seed: int) -> None:
    """BoxMovingEnv (reset by hand), BoxMovingVecEnv(1), DummyVecEnv(1) and the gymnasium vector env."""
    kwargs = CONFIGS[config]
    single = BoxMovingEnv(**kwargs)
    vec = BoxMovingVecEnv(1, seed=seed, **kwargs)
    dummy = DummyVecEnv([lambda: Monitor(BoxMovingEnv(**kwargs))])
    dummy.seed(seed)
    vector = gym.make_vec("BoxMoving-v0", num_envs=1, **kwargs)

    obs, _ = single.reset(seed=seed)
    vec_obs, dummy_obs = vec.reset(), dummy.reset()
    vector_obs, _ = vector.reset(seed=seed)
    ends = {"terminated": 0, "truncated": 0}
    for action in random_actions(800, 1, seed):
        obs, reward, terminated, truncated, info = single.step(action[0])
        done = terminated or truncated
        last_obs = obs
        if done:
            ends["terminated" if terminated else "truncated"] += 1
            obs, _ = single.reset()
        vec_obs, vec_reward, vec_done, vec_infos = vec.step(action)
        dummy_obs, dummy_reward, dummy_done, dummy_infos = dummy.step(action)
        vector_obs, vector_reward, vector_term, vector_trunc, vector_info = vector.step(action)
        for batch in (vec_obs, dummy_obs, vector_obs):
            assert same_obs({k: v[0] for k, v in batch.items()}, obs)
        assert vec_reward[0] == dummy_reward[0] == vector_reward[0] == reward
        assert vec_done[0] == dummy_done[0] == (vector_term[0] or vector_trunc[0]) == done
        assert (vector_term[0], vector_trunc[0]) == (terminated, truncated)
        assert same_info(vec_infos[0], dummy_infos[0])
        assert vec_infos[0]["is_success"] == vector_info["is_success"][0] == info["is_success"]
        if done:
            assert same_obs(vec_infos[0]["terminal_observation"], last_obs)
            assert same_obs(vector_info["final_obs"][0], last_obs)
        else:
            assert "terminal_observation" not in vec_infos[0] and "final_obs" not in vector_info
    assert ends["truncated"] > 0
    assert ends["terminated"] > 0 or not kwargs.get("terminate_on_success")


@st.composite
def short_episode_configs(draw) -> dict[str, Any]:
    """Kwargs of either generator with episodes short enough that random play hits every kind of end."""
    ends = {"episode_length": draw(st.integers(1, 40)), "terminate_on_success": draw(st.booleans())}
    if draw(st.booleans()):
        n = draw(st.integers(2, 5))
        high = draw(st.integers(1, min(4, n * n - 1)))
        return {"grid_size": n, "n_boxes_min": draw(st.integers(1, high)), "n_boxes_max": high,
                "n_moving_max": draw(st.integers(1, min(high, n * n - high))), **ends}
    n = draw(st.sampled_from([2, 4]))
    q = draw(st.integers(1, n // 2))
    return {"grid_size": n, "generator": "quarters", "quarter_size": q,
            "n_boxes": draw(st.integers(1, q * q)),
            "quarter_pairs": draw(st.sampled_from(["adjacent", "diagonal"])),
            "quarter_filter": draw(st.booleans()), **ends}


@settings(max_examples=80, deadline=None)
@given(kwargs=short_episode_configs(), seed=st.integers(0, 2**32 - 1),
       actions=st.lists(st.integers(0, 5), min_size=1, max_size=300))
def test_single_env_fast_path_equals_the_core_step(kwargs: dict[str, Any], seed: int,
                                                   actions: list[int]) -> None:
    """BoxMovingEnv's scalar step against the batched core's step on one row, state compared every step.

    Both reset from the same seeded stream, so their episodes coincide as long as their steps do.
    Actions alternate between Python and numpy integers, the two types callers pass.
    """
    env = BoxMovingEnv(**kwargs)
    core = EnvConfig(**kwargs).make_core(1, seed=seed)
    env.reset(seed=seed)
    core.reset()
    for i, action in enumerate(actions):
        obs, reward, terminated, truncated, info = env.step(np.int64(action) if i % 2 else action)
        result = core.step(np.array([action]))
        assert (reward, terminated, truncated, info) == (
            float(result.reward[0]), bool(result.terminated[0]), bool(result.truncated[0]),
            {"is_success": bool(result.success[0])})
        assert type(reward) is float and type(terminated) is bool and type(truncated) is bool
        np.testing.assert_array_equal(obs["observation"], core.observation()[0])
        np.testing.assert_array_equal(obs["achieved_goal"], core.observation()[0])
        np.testing.assert_array_equal(obs["desired_goal"], core.goal[0])
        for name in ("box", "carrying", "agent", "mismatch", "elapsed"):
            np.testing.assert_array_equal(getattr(env.core, name), getattr(core, name), err_msg=name)
        if terminated or truncated:
            env.reset()
            core.reset()


def test_single_env_observations_are_fresh_arrays() -> None:
    """The fast path updates one observation buffer in place; what it returns must not alias it."""
    env = BoxMovingEnv(grid_size=3)
    first, _ = env.reset(seed=0)
    kept = {key: value.copy() for key, value in first.items()}
    second = env.step(3)[0]
    assert not np.shares_memory(second["observation"], second["achieved_goal"])
    assert same_obs(first, kept)


def layout_options(vec: BoxMovingVecEnv, i: int) -> dict[str, np.ndarray | None]:
    """Reset options reproducing env ``i``'s current episode start (grid and allowed region)."""
    n = vec.config.grid_size
    region = vec.core.allowed[i].reshape(n, n)
    return {"grid": vec.core.grids()[i], "allowed_region": None if region.all() else region}


@pytest.mark.parametrize("config", sorted(CONFIGS))
def test_vec_env_infos_match_dummy_vec_env(config: str) -> None:
    """Same episodes in both: DummyVecEnv's single envs are restarted from the VecEnv's layouts.

    The single envs are Monitor-wrapped, as SB3's ``make_vec_env`` builds them, so the VecEnv's
    episode statistics are compared too.
    """
    kwargs, n_envs = CONFIGS[config], 6
    vec = BoxMovingVecEnv(n_envs, seed=3, **kwargs)
    dummy = DummyVecEnv([lambda: Monitor(BoxMovingEnv(**kwargs))] * n_envs)
    vec_obs = vec.reset()
    dummy.set_options([layout_options(vec, i) for i in range(n_envs)])
    assert same_obs(dummy.reset(), vec_obs)
    n_done = 0
    for action in random_actions(150, n_envs, seed=3):
        vec_obs, vec_reward, vec_done, vec_infos = vec.step(action)
        dummy_obs, dummy_reward, dummy_done, dummy_infos = dummy.step(action)
        np.testing.assert_array_equal(vec_reward, dummy_reward)
        np.testing.assert_array_equal(vec_done, dummy_done)
        assert vec_reward.dtype == np.float32 and vec_done.dtype == bool
        for i in range(n_envs):
            assert same_info(vec_infos[i], dummy_infos[i]), (i, vec_infos[i], dummy_infos[i])
        running = ~vec_done
        for key in vec_obs:
            np.testing.assert_array_equal(vec_obs[key][running], dummy_obs[key][running])
        for i in np.flatnonzero(vec_done):
            dummy.envs[i].reset(options=layout_options(vec, i))
        n_done += int(vec_done.sum())
    assert n_done > 10


# ---------------------------------------------------------------------------------- seeding
def rollout(vec: BoxMovingVecEnv, actions: np.ndarray) -> list[np.ndarray]:
    frames = [vec.reset()["observation"]]
    frames += [vec.step(a)[0]["observation"] for a in actions]
    return frames


def test_seeding_is_reproducible() -> None:
    kwargs = CONFIGS["few_to_many"]
    actions = random_actions(40, 8)
    first = rollout(BoxMovingVecEnv(8, seed=7, **kwargs), actions)
    np.testing.assert_array_equal(first, rollout(BoxMovingVecEnv(8, seed=7, **kwargs), actions))
    reseeded = BoxMovingVecEnv(8, seed=0, **kwargs)
    reseeded.seed(7)  # SB3 semantics: applies at the next reset
    np.testing.assert_array_equal(first, rollout(reseeded, actions))
    assert not np.array_equal(first[0], rollout(BoxMovingVecEnv(8, seed=8, **kwargs), actions)[0])

    single = BoxMovingEnv(**kwargs)
    starts = [single.reset(seed=11)[0]["observation"] for _ in range(2)]
    np.testing.assert_array_equal(*starts)
    vector = BoxMovingVectorEnv(4, **kwargs)
    starts = [vector.reset(seed=11)[0]["observation"] for _ in range(2)]
    np.testing.assert_array_equal(*starts)


def test_make_vec_env_seed_reaches_the_layout_stream() -> None:
    """rl-zoo/SB3's make_vec_env seeds after construction; the first reset must honour it."""
    def build() -> list[np.ndarray]:
        vec = make_vec_env(BoxMovingEnv, n_envs=3, seed=5, env_kwargs=CONFIGS["default"],
                           vec_env_cls=BoxMovingVecEnv)
        return rollout(vec, random_actions(10, 3))

    np.testing.assert_array_equal(build(), build())


# ------------------------------------------------------------------------------ SB3 VecEnv
def test_vec_env_auto_reset_and_step_infos() -> None:
    vec = BoxMovingVecEnv(4, seed=0, grid_size=4, n_boxes=2, episode_length=2)
    vec.reset()
    obs, _, dones, infos = vec.step(np.zeros(4, dtype=np.int64))
    assert not dones.any()
    assert isinstance(infos, Sequence) and len(infos) == 4
    assert all(set(info) == {"is_success", "TimeLimit.truncated"} for info in infos)
    goals = obs["desired_goal"]
    obs, _, dones, infos = vec.step(np.zeros(4, dtype=np.int64))
    assert dones.all()
    for i, info in enumerate(infos):
        assert info["TimeLimit.truncated"] is True
        terminal = info["terminal_observation"]
        assert set(terminal) == {"observation", "achieved_goal", "desired_goal"}
        np.testing.assert_array_equal(terminal["achieved_goal"], terminal["observation"])
        np.testing.assert_array_equal(terminal["desired_goal"], goals[i])
    # The returned observations are already those of the new episodes.
    np.testing.assert_array_equal(obs["observation"], remove_targets(vec.core.grids().reshape(4, -1)))
    assert (vec.core.elapsed == 0).all()
    # Sequence protocol: slicing, negative indices, iteration, caching, bounds.
    assert infos[1:3] == [infos[1], infos[2]] and len(infos[::2]) == 2
    assert infos[-1] is infos[3]
    assert list(infos) == [infos[i] for i in range(4)]
    with pytest.raises(IndexError, match="out of range"):
        infos[4]


def test_vec_env_terminal_observation_is_the_last_grid() -> None:
    vec = BoxMovingVecEnv(2, grid_size=3, episode_length=1)
    grid = np.array([[[1, 0, 0], [0, 3, 0], [0, 0, 2]]] * 2, dtype=np.int8)
    vec.reset_to(grid)
    _, reward, dones, infos = vec.step(np.array([3, 5]))  # right; put down (no-op)
    assert dones.all() and not reward.any()
    terminal = [info["terminal_observation"] for info in infos]
    np.testing.assert_array_equal(terminal[0]["observation"], [1, 0, 0, 0, 0, 3, 0, 0, 0])
    np.testing.assert_array_equal(terminal[1]["observation"], [1, 0, 0, 0, 3, 0, 0, 0, 0])
    np.testing.assert_array_equal(terminal[0]["desired_goal"], [0, 0, 0, 0, 3, 0, 0, 0, 1])


def test_vec_env_accepts_env_constructors() -> None:
    kwargs = CONFIGS["few_to_many"]
    vec = BoxMovingVecEnv([lambda: BoxMovingEnv(**kwargs)] * 3)
    assert vec.num_envs == 3 and vec.config == EnvConfig(**kwargs)
    name = "BoxMoving-quarters-g4-b1-train-v0"
    vec = BoxMovingVecEnv([lambda: gym.make(name)] * 2)  # wrapped envs, as rl-zoo builds them
    assert vec.num_envs == 2 and vec.config == make_task("quarters", 4, 1).train
    assert vec.reset()["observation"].shape == (2, 16)
    zoo = make_vec_env(name, n_envs=4, vec_env_cls=BoxMovingVecEnv)
    assert zoo.num_envs == 4 and zoo.config == make_task("quarters", 4, 1).train


def test_vec_env_contract_helpers() -> None:
    vec = BoxMovingVecEnv(3, grid_size=4)
    vec.reset()
    assert vec.get_attr("grid_size") == [4, 4, 4]
    assert vec.get_attr("num_envs", indices=[0]) == [3]
    assert vec.env_is_wrapped(gym.Wrapper) == [False] * 3
    with pytest.raises(AttributeError, match="share one configuration"):
        vec.set_attr("grid_size", 5)
    obs = vec.reset()
    np.testing.assert_array_equal(vec.compute_reward(obs["achieved_goal"], obs["desired_goal"], None),
                                  [0.0, 0.0, 0.0])
    with pytest.raises(RuntimeError, match="step_async"):
        vec.step_wait()


# --------------------------------------------------------------------------------- reset options
GRIDS = np.array([
    [[1, 0, 0, 0], [0, 3, 0, 0], [0, 0, 2, 0], [0, 0, 0, 0]],
    [[0, 0, 0, 10], [0, 0, 0, 0], [0, 0, 6, 0], [1, 0, 0, 0]],
], dtype=np.int8)
REGIONS = np.zeros((2, 4, 4), dtype=bool)
REGIONS[:, :, :2] = True
REGIONS[1] = True


def test_single_env_reset_options() -> None:
    env = BoxMovingEnv(grid_size=4)
    obs, info = env.reset(options={"grid": GRIDS[0]})
    np.testing.assert_array_equal(env.grid(), GRIDS[0])
    np.testing.assert_array_equal(obs["observation"], remove_targets(GRIDS[0].reshape(-1)))
    assert info == {"is_success": False}
    env.reset(options={"grid": GRIDS[0], "allowed_region": REGIONS[0]})
    assert env.step(3)[3] is True  # right leaves the two left columns
    env.reset(options={"grid": GRIDS[0]})
    assert env.step(3)[3] is False  # a later plain grid option drops the region


@pytest.mark.parametrize("how", ["set_options batch", "set_options list", "reset_to"])
def test_vec_env_reset_options(how: str) -> None:
    vec = BoxMovingVecEnv(2, grid_size=4)
    if how == "reset_to":
        obs = vec.reset_to(GRIDS, REGIONS)
    else:
        options = ({"grid": GRIDS, "allowed_region": REGIONS} if how == "set_options batch"
                   else [{"grid": g, "allowed_region": r} for g, r in zip(GRIDS, REGIONS)])
        vec.set_options(options)
        obs = vec.reset()
    np.testing.assert_array_equal(vec.core.grids(), GRIDS)
    np.testing.assert_array_equal(obs["observation"], remove_targets(GRIDS.reshape(2, -1)))
    _, _, dones, infos = vec.step(np.array([3, 3]))
    np.testing.assert_array_equal(dones, [True, False])  # only env 0 left its region
    assert infos[0]["TimeLimit.truncated"] is True
    if how != "reset_to":
        vec.reset()  # options are used once
        assert not np.array_equal(vec.core.grids(), GRIDS)


def test_vector_env_reset_options() -> None:
    vector = BoxMovingVectorEnv(2, grid_size=4)
    obs, info = vector.reset(options={"grid": GRIDS, "allowed_region": REGIONS})
    np.testing.assert_array_equal(vector.core.grids(), GRIDS)
    np.testing.assert_array_equal(info["is_success"], [False, False])
    _, _, terminated, truncated, info = vector.step(np.array([3, 3]))
    np.testing.assert_array_equal(truncated, [True, False])
    np.testing.assert_array_equal(info["_final_obs"], [True, False])


@pytest.mark.parametrize(("options", "match"), [
    ({"grid": GRIDS[0], "seed": 1}, "unknown reset options"),
    ({"allowed_region": REGIONS[0]}, "allowed_region needs a grid"),
    ({"grid": GRIDS[0][:3]}, "grid must have shape"),
    ({"grid": np.full((4, 4), 3, dtype=np.int8)}, "exactly one agent"),
    ({"grid": np.where(GRIDS[0] == 2, 0, GRIDS[0])}, "as many boxes"),
    ({"grid": GRIDS[0] + 12}, "codes outside"),
    ({"grid": GRIDS[0].astype(float)}, "integer cell codes"),
    ({"grid": GRIDS[0], "allowed_region": ~REGIONS[0]}, "allowed_region must contain the agent"),
    ({"grid": GRIDS[0], "allowed_region": REGIONS[0].astype(int)}, "allowed_region must be a bool"),
])
def test_bad_reset_options(options: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        BoxMovingEnv(grid_size=4).reset(options=options)


def test_vec_env_options_for_some_envs_only() -> None:
    vec = BoxMovingVecEnv(2, grid_size=4)
    vec.set_options([{"grid": GRIDS[0]}, {}])
    with pytest.raises(ValueError, match="every env or none"):
        vec.reset()


# ------------------------------------------------------------------------------------ rendering
def test_text_rendering_of_every_code() -> None:
    grid = np.array([[0, 1, 2, 10], [3, 4, 5, 6], [7, 8, 9, 11]])
    assert grid_to_text(grid) == ". # o *\nA a B T\nt X x b"


def test_ansi_render_of_the_envs() -> None:
    grid = np.array([[1, 0, 2], [0, 3, 0], [0, 0, 0]], dtype=np.int8)
    env = BoxMovingEnv(render_mode="ansi", grid_size=3)
    env.reset(options={"grid": grid})
    assert env.render() == "# . o\n. A .\n. . .\n"
    for action in (2, 0, 4):  # left, up onto the box, pick it up
        env.step(action)
    assert env.render() == "a . o\n. . .\n. . .\n"
    for action in (3, 3):  # carry it onto the target
        env.step(action)
    assert env.render() == ". . t\n. . .\n. . .\n"
    assert "A" in BoxMovingEnv.legend() and "carrying" in BoxMovingEnv.legend()
    vec = BoxMovingVecEnv(2, render_mode="ansi", grid_size=3)
    vec.reset_to(np.stack([grid, grid[::-1]]))
    assert vec.render() == "# . o\n. A .\n. . .\n\n. . .\n. A .\n# . o"


def test_rgb_rendering_colours() -> None:
    grid = np.array([[1, 0, 2], [0, 3, 0], [0, 0, 0]], dtype=np.int8)
    env = BoxMovingEnv(render_mode="rgb_array", grid_size=3)
    env.reset(options={"grid": grid})
    frame = env.render()
    assert frame.shape == (96, 96, 3) and frame.dtype == np.uint8
    centre = {name: tuple(frame[32 * r + 16, 32 * c + 16]) for name, (r, c) in
              {"box": (0, 0), "empty": (0, 1), "target": (0, 2), "agent": (1, 1)}.items()}
    assert len(set(centre.values())) == 4, centre
    # A target fills its whole cell (inside the grid lines); an empty cell is background throughout.
    assert (frame[1:32, 65:96] == centre["target"]).all()
    assert (frame[1:32, 33:64] == centre["empty"]).all()
    assert grid_to_rgb(grid, cell_pixels=10).shape == (30, 30, 3)
    vec = BoxMovingVecEnv(2, grid_size=3)
    vec.reset()
    assert [image.shape for image in vec.get_images()] == [(96, 96, 3)] * 2
    vector = BoxMovingVectorEnv(2, render_mode="rgb_array", grid_size=3)
    vector.reset(seed=0)
    assert [image.shape for image in vector.render()] == [(96, 96, 3)] * 2


def test_save_gif(tmp_path) -> None:
    env = BoxMovingEnv(grid_size=4)
    env.reset(options={"grid": GRIDS[0]})
    frames = [env.grid()]
    for action in (3, 3, 1, 2, 0):  # every move changes the picture
        env.step(action)
        frames.append(env.grid())
    path = save_gif(frames, tmp_path / "sub" / "episode.gif", fps=5)
    with Image.open(path) as gif:
        assert gif.format == "GIF" and gif.n_frames == len(frames)
        assert gif.size == (128, 128)
    with pytest.raises(ValueError, match="grids"):
        save_gif([], tmp_path / "empty.gif")
    with pytest.raises(ValueError, match="fps"):
        save_gif(frames, tmp_path / "x.gif", fps=0)


# ----------------------------------------------------------------------------------- bad inputs
@pytest.mark.parametrize(("kwargs", "match"), [
    ({"grid_size": 4, "n_boxes": 17}, r"n_boxes must be in \[1, 16\]"),
    ({"grid_size": 4, "n_boxes_max": 17}, r"n_boxes_max must be in \[1, 16\]"),
    ({"grid_size": 4, "n_boxes": 9}, r"n_boxes_max=9 .* needs 18 distinct cells"),
    ({"grid_size": 4, "n_boxes_min": 3, "n_boxes_max": 2}, r"n_boxes_max must be in \[3, 16\]"),
    ({"grid_size": 4, "n_boxes": 2, "n_moving_max": 3}, r"n_moving_max must be in \[1, 2\]"),
    ({"grid_size": 4, "n_boxes": 2, "n_moving_max": 0}, r"n_moving_max must be in \[1, 2\]"),
    ({"grid_size": 1}, r"grid_size must be >= 2"),
    ({"grid_size": 4.0}, r"grid_size must be an integer"),
    ({"grid_size": 5, "generator": "quarters"}, r"grid_size must be even"),
    ({"grid_size": 4, "generator": "quarters", "quarter_size": 3}, r"quarter_size must be in \[1, 2\]"),
    ({"grid_size": 4, "generator": "quarters", "n_boxes": 5}, r"n_boxes must be in \[1, 4\]"),
    ({"grid_size": 6, "generator": "quarters", "quarter_size": 2, "n_boxes": 5},
     r"n_boxes must be in \[1, 4\]"),
    ({"grid_size": 4, "generator": "quarters", "quarter_pairs": "all"}, r"quarter_pairs must be one of"),
    ({"grid_size": 4, "generator": "sokoban"}, r"generator must be one of \['default', 'quarters'\]"),
    ({"grid_size": 4, "quarter_size": 2}, r"quarter_size do not apply"),
    ({"grid_size": 4, "generator": "quarters", "n_moving_max": 1}, r"n_moving_max do not apply"),
    ({"grid_size": 4, "n_boxes": 2, "n_boxes_min": 1}, r"either n_boxes or n_boxes_min"),
    ({"grid_size": 4, "episode_length": 0}, r"episode_length must be a positive integer"),
    ({"grid_size": 4, "n_box": 2}, r"unknown env kwargs \['n_box'\]"),
])
def test_impossible_configurations(kwargs: dict[str, Any], match: str) -> None:
    for build in (lambda: BoxMovingEnv(**kwargs), lambda: BoxMovingVecEnv(2, **kwargs),
                  lambda: gym.make("BoxMoving-v0", **kwargs)):
        with pytest.raises(ValueError, match=match):
            build()


@pytest.mark.parametrize(("call", "match"), [
    (lambda: make_task("sokoban"), r"regime must be one of"),
    (lambda: make_task("quarters", 5), r"grid_size must be even"),
    (lambda: make_task("quarters", 4, 5), r"n_boxes must be in \[1, 4\]"),
    (lambda: make_task("few_to_many", 4, 3, 3), r"n_on_target must be in \[1, n_boxes - 1\] = \[1, 2\]"),
    (lambda: make_task("few_to_many", 4, 1), r"n_on_target must be in"),
    (lambda: make_task("quarters", 4, 1, n_on_target=1), r"n_on_target applies to regime='few_to_many'"),
    (lambda: make_task("few_to_many", 4, 3, quarter_size=2), r"quarter_size applies to regime='quarters'"),
    (lambda: task_from_id("quarters-x4-b1"), r"cannot parse task id"),
    (lambda: task_from_id("quarters-filtered-g4-b1"), r"then 'filtered' for a filtered Quarters task"),
    (lambda: task_from_id("few_to_many-g4-b3-m1-filtered"), r"quarter_filter applies to regime='quarters'"),
    (lambda: make_task("quarters", 4, 1, quarter_filter="yes"), r"quarter_filter must be True or False"),
    (lambda: make_task("quarters").config("validation"), r"split must be one of"),
    (lambda: BoxMovingVecEnv(0), r"n_envs must be a positive integer"),
    (lambda: BoxMovingVecEnv([]), r"n_envs must be a positive int or a non-empty list"),
    (lambda: BoxMovingVecEnv([lambda: gym.make("CartPole-v1")]), r"box-moving env constructors"),
    (lambda: BoxMovingVecEnv([lambda: BoxMovingEnv()], grid_size=4), r"either directly or through"),
    (lambda: BoxMovingEnv(render_mode="human"), r"render_mode must be one of"),
])
def test_bad_task_and_front_arguments(call, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        call()


@pytest.mark.parametrize(("action", "match"), [
    (6, r"actions must be in 0\.\.5"),
    (-1, r"actions must be in 0\.\.5"),
    (np.int8(100), r"actions must be in 0\.\.5"),
    (1.0, r"dtype float"),
    (True, r"dtype bool"),
    (np.array([0, 1]), r"action must be a scalar"),
    (np.array([[2]]), r"action must be a scalar"),
])
def test_invalid_single_env_actions(action, match: str) -> None:
    env = BoxMovingEnv(grid_size=3)
    env.reset(seed=0)
    before = env.grid().copy()
    with pytest.raises(ValueError, match=match):
        env.step(action)
    np.testing.assert_array_equal(env.grid(), before)  # nothing happened, nothing wrapped


@pytest.mark.parametrize(("actions", "match"), [
    (np.array([0, 1, 6]), r"actions must be in 0\.\.5"),
    (np.array([0, -1, 2]), r"actions must be in 0\.\.5"),
    (np.array([0, 1]), r"shape \(3,\)"),
    (np.zeros((3, 2), dtype=np.int64), r"shape \(3,\)"),
    (np.array([0.0, 1.0, 2.0]), r"dtype float64"),
])
def test_invalid_batched_actions(actions: np.ndarray, match: str) -> None:
    vec = BoxMovingVecEnv(3, grid_size=3)
    vec.reset()
    with pytest.raises(ValueError, match=match):
        vec.step(actions)
    vector = BoxMovingVectorEnv(3, grid_size=3)
    vector.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        vector.step(actions)


def test_batched_actions_as_a_column_are_accepted() -> None:
    vec = BoxMovingVecEnv(3, grid_size=3)
    vec.reset()
    vec.step(np.array([[0], [1], [2]]))


def test_step_before_reset() -> None:
    with pytest.raises(RuntimeError, match="reset"):
        BoxMovingEnv().step(0)


# ------------------------------------------------------------------------------------- play CLI
def test_play_command_loop() -> None:
    env = BoxMovingEnv(grid_size=3)
    out: list[str] = []
    n_actions = play(env, iter(["d d", "x", "P", "r", "q", "s"]), out.append, seed=0)
    assert n_actions == 3  # 'x' is rejected, 'r' resets, 'q' quits before the last line
    twin = BoxMovingEnv(render_mode="ansi", grid_size=3)
    twin.reset(seed=0)
    assert out[0] == twin.render() + "new episode"
    twin.step(3)
    assert out[1] == twin.render() + "right: reward 0  success False"
    assert out[3].startswith("unknown key 'x'") and "w up" in out[3]
    assert out[4].endswith("pick_up: reward 0  success False")
    twin.reset()
    assert out[5] == twin.render() + "new episode"
    assert out[-1] == "bye after 3 actions"


def test_play_reports_success_and_episode_ends() -> None:
    env = BoxMovingEnv(render_mode="ansi", grid_size=2, episode_length=5, terminate_on_success=True)
    keys = "".join(np.random.default_rng(0).choice(list("wasdpo"), size=2000))
    out: list[str] = []
    assert play(env, [keys], out.append, seed=1) == 2000
    text = "\n".join(out)
    assert "reward 1  success True" in text
    assert "episode solved; new episode" in text and "episode truncated; new episode" in text


def test_play_main(monkeypatch, capsys) -> None:
    lines = iter(["ddsp", "q"])

    def fake_input(prompt: str = "") -> str:
        try:
            return next(lines)
        except StopIteration:
            raise EOFError from None

    monkeypatch.setattr("builtins.input", fake_input)
    assert play_main(["--grid-size", "3", "--n-boxes", "2", "--seed", "4"]) == 0
    text = capsys.readouterr().out
    assert BoxMovingEnv.legend() in text and "bye after 4 actions" in text
    lines = iter(["w"])  # ends at end of input without q
    assert play_main(["--task", "quarters-g4-b1", "--split", "test", "--seed", "0"]) == 0
    assert "up: reward" in capsys.readouterr().out
    lines = iter([])
    assert play_main(["--task", "few_to_many", "--grid-size", "4", "--n-boxes", "3"]) == 0
    assert play_main(["--generator", "quarters", "--grid-size", "5"]) == 2
    assert "grid_size must be even" in capsys.readouterr().out


def test_vec_env_episode_statistics_restart_with_reset_to() -> None:
    """Monitor-style ``episode`` stats count from the episode start, however it was started."""
    solved = np.array([[[10, 0], [0, 3]]], dtype=np.int8)  # reward 1 on every step
    vec = BoxMovingVecEnv(1, grid_size=2, episode_length=3)
    vec.reset_to(solved)
    vec.step(np.array([0]))
    vec.reset_to(solved)  # abandon that episode after one step
    infos = [vec.step(np.array([0]))[3][0] for _ in range(3)]
    assert "episode" not in infos[0] and "episode" not in infos[1]
    assert (infos[2]["episode"]["r"], infos[2]["episode"]["l"]) == (3.0, 3)
