"""State keys, the support index and the training-time tracker.

Keys are checked against observations built by hand from the cell-code rules and against Python
integers computed from the documented bit layout; the tracker is checked against a wrapper that
records, independently, every observation the training env hands to SB3.
"""

from __future__ import annotations

from itertools import combinations

import numpy as np
import pytest
from stable_baselines3 import DQN
from stable_baselines3.common.vec_env import VecEnvWrapper

from envs import BoxMovingVecEnv, EnvConfig, make_task
from envs.codes import box_key
from envs.keys import (box_counts, decode_keys, goal_keys, key_layout, pair_keys, sorted_contains,
                           state_keys, tagged_keys)
from sb3_stitch.common.support import KeyCounts, SupportIndex
from sb3_stitch.common.tracker import SupportTracker
from sb3_stitch.layout import SUPPORT_FILE

# Observation code of the agent's cell, by (box under the agent, carrying).
AGENT_CODE = {(False, False): 3, (False, True): 4, (True, False): 5, (True, True): 11}


def all_observations(grid_size: int, n_boxes: int) -> np.ndarray:
    """Every observation with ``n_boxes`` boxes (one possibly carried), written out from the code rules."""
    cells = grid_size**2
    rows = []
    for carrying in (False, True):
        for boxes in combinations(range(cells), n_boxes - carrying):
            for agent in range(cells):
                obs = np.zeros(cells, dtype=np.uint8)
                obs[list(boxes)] = 1
                obs[agent] = AGENT_CODE[(agent in boxes, carrying)]
                rows.append(obs)
    return np.array(rows)


def key_as_int(obs: np.ndarray) -> int:
    """The documented integer key: box mask << (agent_bits + 1) | agent << 1 | carrying."""
    cells = len(obs)
    agent_bits = max(1, (cells - 1).bit_length())
    agent = int(np.flatnonzero(obs >= 3)[0])
    mask = sum(1 << i for i in range(cells) if obs[i] in (1, 5, 11))
    return mask << (agent_bits + 1) | agent << 1 | int(obs[agent] in (4, 11))


def as_int(key: np.generic) -> int:
    return int(key) if isinstance(key, np.integer) else int.from_bytes(key.tobytes(), "big")


def random_observations(grid_size: int, n_steps: int, n_envs: int = 32, seed: int = 0):
    config = EnvConfig(grid_size=grid_size, n_boxes_min=1, n_boxes_max=3, episode_length=20)
    core = config.make_core(n_envs, seed)
    core.reset()
    rng = np.random.default_rng(seed)
    obs, goals = [], []
    for _ in range(n_steps):
        out = core.step_autoreset(rng.integers(0, 6, n_envs))
        obs.append(out.observation)
        goals.append(core.goal.copy())
    return np.stack(obs), np.stack(goals)


# --------------------------------------------------------------------------------------- keys
@pytest.mark.parametrize("n_boxes", [1, 2])
def test_keys_are_injective_and_decodable_on_every_3x3_state(n_boxes: int) -> None:
    obs = all_observations(3, n_boxes)
    keys = state_keys(obs)
    assert keys.dtype == np.uint64
    assert len(np.unique(keys)) == len(obs)
    np.testing.assert_array_equal(decode_keys(keys, 3), obs)
    assert [int(k) for k in keys] == [key_as_int(o) for o in obs]
    np.testing.assert_array_equal(box_counts(keys, 3), n_boxes)


@pytest.mark.parametrize("grid_size", [5, 7, 8, 11])
def test_keys_follow_the_integer_layout_narrow_and_wide(grid_size: int) -> None:
    obs, goals = random_observations(grid_size, 40)
    flat = obs.reshape(-1, grid_size**2)
    keys = state_keys(flat)
    layout = key_layout(grid_size)
    assert keys.dtype == layout.state_dtype
    assert keys.dtype == (np.uint64 if grid_size <= 7 else np.dtype(f"V{8 * layout.state_words}"))
    integers = [key_as_int(o) for o in flat]
    assert [as_int(k) for k in keys] == integers
    # numpy's order of the keys (void keys included) is the integer order.
    assert [as_int(k) for k in np.sort(keys)] == sorted(integers)
    np.testing.assert_array_equal(decode_keys(keys, grid_size), flat)
    assert len(np.unique(keys)) == len(np.unique(flat, axis=0))
    assert state_keys(obs).shape == obs.shape[:-1]


def test_wide_keys_of_8x8_separate_states_differing_only_in_high_cells() -> None:
    obs = np.zeros((3, 64), dtype=np.uint8)
    obs[:, 0] = 3
    obs[1, 63] = 1  # a box on the last cell: beyond a 57-bit key
    obs[2, 62] = 1
    keys = state_keys(obs)
    assert len(np.unique(keys)) == 3
    np.testing.assert_array_equal(decode_keys(keys, 8), obs)


def test_goal_and_pair_keys() -> None:
    obs, goals = random_observations(4, 30)
    flat_obs, flat_goals = obs.reshape(-1, 16), goals.reshape(-1, 16)
    np.testing.assert_array_equal(goal_keys(flat_goals), box_key(flat_goals))
    states, goal = state_keys(flat_obs), goal_keys(flat_goals)
    pairs = pair_keys(states, goal, 4)
    assert len(np.unique(pairs)) == len(set(zip(states.tolist(), goal.tolist())))
    order = np.argsort(pairs, kind="stable")
    expected = np.lexsort((goal, states))
    np.testing.assert_array_equal(states[order], states[expected])
    np.testing.assert_array_equal(goal[order], goal[expected])


def test_tagged_keys_keep_one_dtype_per_search() -> None:
    obs = all_observations(3, 1)
    keys = state_keys(obs)
    narrow = tagged_keys(np.zeros(len(keys), dtype=int), keys, 3, n_tags=4)
    assert narrow.dtype == np.uint64 and len(np.unique(narrow)) == len(keys)
    wide = tagged_keys(np.arange(len(keys)) % 3, keys, 3, n_tags=1 << 60)
    assert wide.dtype.kind == "V" and len(np.unique(wide)) == len(keys)
    assert sorted_contains(np.sort(narrow), narrow).all()


@pytest.mark.parametrize("bad, message", [
    (2, "codes"),  # a target
    (7, "codes"),  # agent on target carrying
    (12, "codes"),
])
def test_state_keys_reject_codes_an_observation_cannot_hold(bad: int, message: str) -> None:
    obs = np.zeros((2, 9), dtype=np.uint8)
    obs[:, 0] = 3
    obs[1, 4] = bad
    with pytest.raises(ValueError, match=message):
        state_keys(obs)


def test_state_keys_reject_agent_counts_and_shapes() -> None:
    with pytest.raises(ValueError, match="exactly one agent"):
        state_keys(np.zeros((1, 9), dtype=np.uint8))
    two = np.zeros((1, 9), dtype=np.uint8)
    two[0, :2] = 3
    with pytest.raises(ValueError, match="exactly one agent"):
        state_keys(two)
    with pytest.raises(ValueError, match="N \\* N cells"):
        state_keys(np.zeros((1, 10), dtype=np.uint8))
    with pytest.raises(ValueError, match="grid_size=4"):
        state_keys(all_observations(3, 1), grid_size=4)
    with pytest.raises(ValueError, match="outside the state key layout"):
        decode_keys(np.array([np.uint64(1) << np.uint64(60)]), 3)


# ------------------------------------------------------------------------------ support index
def test_incremental_index_equals_batch_build_and_counts_visits() -> None:
    obs, goals = random_observations(4, 120)
    incremental = SupportIndex(4, track_pairs=True, stage_size=100)
    for t in range(len(obs)):
        incremental.add(obs[t], goals[t])
    batch = SupportIndex(4, track_pairs=True)
    batch.add(obs, goals)
    for name in ("states", "goals", "pairs"):
        np.testing.assert_array_equal(getattr(incremental, name).keys, getattr(batch, name).keys)
        np.testing.assert_array_equal(getattr(incremental, name).counts, getattr(batch, name).counts)
    unique, counts = np.unique(obs.reshape(-1, 16), axis=0, return_counts=True)
    assert len(batch) == len(unique)
    np.testing.assert_array_equal(batch.counts(unique), counts)
    assert batch.contains(unique).all() and batch.states.total == obs.shape[0] * obs.shape[1]
    unseen = all_observations(4, 4)[:50]  # 4 boxes never occur in the data
    assert not batch.contains(unseen).any() and not batch.counts(unseen).any()
    assert batch.contains_pairs(obs[5], goals[5]).all() and batch.contains_goals(goals[7]).all()


def test_key_counts_merge_with_counts_and_large_batches() -> None:
    counter = KeyCounts(np.uint64, stage_size=4)
    counter.add(np.array([5, 1, 5], dtype=np.uint64))
    counter.add(np.arange(10, dtype=np.uint64))  # larger than the stage: merged directly
    counter.add(np.array([1, 99], dtype=np.uint64), counts=np.array([3, 2]))
    np.testing.assert_array_equal(counter.keys, [*range(10), 99])
    np.testing.assert_array_equal(counter.count(np.array([1, 5, 99, 50], dtype=np.uint64)), [5, 3, 2, 0])
    with pytest.raises(ValueError, match="dtype"):
        counter.add(np.array([1], dtype=np.int64))


def test_pairs_need_an_index_that_tracks_them() -> None:
    obs, goals = random_observations(3, 5)
    index = SupportIndex(3)
    with pytest.raises(ValueError, match="track_pairs"):
        index.add(obs, goals)
    index.add(obs)
    with pytest.raises(ValueError, match="track_pairs=True"):
        index.contains_pairs(obs, goals)


@pytest.mark.parametrize("grid_size", [4, 8])
def test_save_load_round_trip(tmp_path, grid_size: int) -> None:
    obs, goals = random_observations(grid_size, 20)
    index = SupportIndex(grid_size, track_pairs=True)
    index.add(obs, goals)
    path = index.save(tmp_path)
    assert path == tmp_path / SUPPORT_FILE
    loaded = SupportIndex.load(tmp_path, grid_size=grid_size)
    assert loaded.track_pairs and loaded.grid_size == grid_size
    for name in ("states", "goals", "pairs"):
        np.testing.assert_array_equal(getattr(loaded, name).keys, getattr(index, name).keys)
        np.testing.assert_array_equal(getattr(loaded, name).counts, getattr(index, name).counts)
    assert loaded.contains(obs).all()


def test_corrupt_or_mismatched_files_raise_clear_errors(tmp_path) -> None:
    obs, _ = random_observations(4, 5)
    index = SupportIndex(4)
    index.add(obs)
    good = index.save(tmp_path / "good.npz")
    with pytest.raises(ValueError, match="grid_size=4, expected grid_size=5"):
        SupportIndex.load(good, grid_size=5)
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"not an npz file")
    with pytest.raises(ValueError, match="not a readable support index"):
        SupportIndex.load(garbage)
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good.read_bytes()[:200])
    with pytest.raises(ValueError, match="support index"):
        SupportIndex.load(truncated)
    with np.load(good) as data:
        fields = dict(data)
    for change, message in [({"format": np.array("other")}, "format"),
                            ({"states_keys": fields["states_keys"][::-1].copy()}, "sorted distinct"),
                            ({"states_counts": fields["states_counts"][:-1]}, "counts"),
                            ({"states_keys": fields["states_keys"].astype(np.int64)}, "dtype")]:
        bad = tmp_path / "bad.npz"
        np.savez(bad, **{**fields, **change})
        with pytest.raises(ValueError, match=message):
            SupportIndex.load(bad)
    missing = tmp_path / "missing.npz"
    np.savez(missing, **{k: v for k, v in fields.items() if k != "grid_size"})
    with pytest.raises(ValueError, match="missing fields"):
        SupportIndex.load(missing)


# ------------------------------------------------------------------------------------ tracker
class Recorder(VecEnvWrapper):
    """Records every observation handed to SB3, terminal observations included."""

    def __init__(self, venv) -> None:
        super().__init__(venv)
        self.seen: list[np.ndarray] = []

    def reset(self):
        obs = self.venv.reset()
        self.seen.append(obs["observation"].copy())
        return obs

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        self.seen.append(obs["observation"].copy())
        for i in np.flatnonzero(dones):
            self.seen.append(infos[i]["terminal_observation"]["observation"][None])
        return obs, rewards, dones, infos


def test_tracker_records_exactly_the_visited_states(tmp_path) -> None:
    # Quarters with the region filter and a short horizon: episodes end by truncation of both kinds.
    task = make_task("quarters", 4, 1, episode_length=6, quarter_filter=True)
    env = Recorder(task.make_vec_env("train", n_envs=4, seed=0))
    tracker = SupportTracker(run_dir=tmp_path, track_pairs=True, buffer_size=37)
    model = DQN("MultiInputPolicy", env, buffer_size=500, learning_starts=10_000, seed=0)
    model.learn(400, callback=tracker)
    model.learn(100, callback=tracker, reset_num_timesteps=False)  # keeps counting, no double start
    seen = np.concatenate(env.seen)
    unique, counts = np.unique(seen, axis=0, return_counts=True)
    support = SupportIndex.load(tmp_path, grid_size=4)
    assert len(support) == len(unique)
    np.testing.assert_array_equal(support.counts(unique), counts)
    assert support.states.total == len(seen)
    assert support.pairs.total == len(seen)


def test_tracker_rejects_pairs_without_goals() -> None:
    class Flat(VecEnvWrapper):
        def __init__(self, venv) -> None:
            super().__init__(venv, observation_space=venv.observation_space["observation"])

        def reset(self):
            return self.venv.reset()["observation"]

        def step_wait(self):
            obs, rewards, dones, infos = self.venv.step_wait()
            return obs["observation"], rewards, dones, infos

    env = Flat(BoxMovingVecEnv(2, grid_size=3, n_boxes=1))
    model = DQN("MlpPolicy", env, buffer_size=100, learning_starts=1000)
    with pytest.raises(ValueError, match="desired_goal"):
        model.learn(10, callback=SupportTracker(track_pairs=True))
    tracker = SupportTracker()
    model.learn(20, callback=tracker)
    assert tracker.support_index().states.total == env.num_envs + model.num_timesteps  # starts + steps
