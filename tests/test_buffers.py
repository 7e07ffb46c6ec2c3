"""Tests of the goal-relabeling replay buffer.

The buffer is fed by ``Rollout``, a fake vec env that drives ``add`` exactly as SB3's
``OffPolicyAlgorithm`` does (terminal observations substituted into ``next_obs``, truncation in the
infos) and records every episode. Each state's ``"observation"`` encodes (column, episode, step), so a
sampled transition, and in ``"id"`` mode also the state a goal was taken from, can be traced back to
the ground truth and checked against a brute-force computation.
"""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from sb3_stitch.common.buffers import (
    GOAL_SOURCES,
    GoalRelabelingReplayBuffer,
    GoalReplaySamples,
    truncated_geometric_offsets,
)

N_CELLS = 12
BOX_CODES = (1, 5, 11)
NON_BOX_CODES = (0, 2, 3, 4, 6, 7, 8, 9, 10)
ID_DIGITS = 3  # base-12 digits per encoded number (column, episode, step)
GOAL_KEYS = ("observation", "achieved_goal", "desired_goal")


def box_mask(goals: np.ndarray) -> np.ndarray:
    return np.isin(goals, BOX_CODES)


def compute_reward(achieved_goal: np.ndarray, desired_goal: np.ndarray, info=None) -> np.ndarray:
    return np.all(box_mask(achieved_goal) == box_mask(desired_goal), axis=-1).astype(np.float32)


def goal_key(goals: np.ndarray) -> np.ndarray:
    bits = np.uint64(1) << np.arange(goals.shape[-1], dtype=np.uint64)
    return np.where(box_mask(goals), bits, np.uint64(0)).sum(axis=-1, dtype=np.uint64)


def goal_space(n_cells: int = N_CELLS) -> spaces.Dict:
    cell = spaces.Box(0, 11, (n_cells,), np.uint8)
    return spaces.Dict({"observation": cell, "achieved_goal": cell, "desired_goal": cell})


def make_buffer(n_envs: int, n_slots: int, **kwargs) -> GoalRelabelingReplayBuffer:
    kwargs.setdefault("compute_reward", compute_reward)
    return GoalRelabelingReplayBuffer(n_envs * n_slots, goal_space(), spaces.Discrete(6), device="cpu",
                                      n_envs=n_envs, **kwargs)


def encode(*numbers: int) -> np.ndarray:
    """Cells whose first digits spell ``numbers`` in base 12 (the remaining cells are 0)."""
    cells = np.zeros(N_CELLS, dtype=np.uint8)
    for i, number in enumerate(numbers):
        for d in range(ID_DIGITS):
            cells[i * ID_DIGITS + d] = number // 12**d % 12
    return cells


def decode(cells: np.ndarray) -> tuple[int, int, int]:
    digits = np.asarray(cells[: 3 * ID_DIGITS], dtype=np.int64).reshape(3, ID_DIGITS)
    return tuple(int(x) for x in digits @ 12 ** np.arange(ID_DIGITS))


class Episode:
    """Ground truth of one episode: its states (as passed to ``add``), actions and termination."""

    def __init__(self, column: int, ordinal: int, length: int, terminated: bool, goals: str,
                 rng: np.random.Generator) -> None:
        self.column, self.ordinal, self.length, self.terminated = column, ordinal, length, terminated
        self.goals, self.rng = goals, rng
        self.desired = self.layout()
        self.states: list[dict[str, np.ndarray]] = []
        self.actions: list[int] = []
        self.first_slot = -1  # absolute slot of state 0 in its column, set when first added
        self.new_state()

    def layout(self) -> np.ndarray:
        """Low-entropy box layout (two boxes among three cells), so that relabeled successes are common."""
        cells = self.rng.choice(NON_BOX_CODES, N_CELLS).astype(np.uint8)
        cells[self.rng.choice(3, 2, replace=False)] = self.rng.choice(BOX_CODES, 2)
        return cells

    def new_state(self) -> dict[str, np.ndarray]:
        observation = encode(self.column, self.ordinal, len(self.states))
        achieved = observation.copy() if self.goals == "id" else self.layout()
        self.states.append({"observation": observation, "achieved_goal": achieved,
                            "desired_goal": self.desired.copy()})
        return self.states[-1]

    @property
    def done(self) -> bool:
        return len(self.actions) == self.length


class Rollout:
    """Fake vec env feeding a buffer like SB3's ``collect_rollouts`` + ``_store_transition``.

    ``lengths[c]`` lists the episode lengths of column ``c``, used cyclically; ``goals="id"`` makes
    achieved goals equal to the (traceable) observations, ``"layout"`` makes them box layouts.
    """

    def __init__(self, buffer: GoalRelabelingReplayBuffer, lengths: list[list[int]], goals: str = "id",
                 seed: int = 0) -> None:
        self.buffer, self.lengths, self.goals = buffer, lengths, goals
        self.rng = np.random.default_rng(seed)
        self.n_envs = buffer.n_envs
        self.episodes: dict[tuple[int, int], Episode] = {}
        self.n_episodes = [0] * self.n_envs
        self.slots_written = [0] * self.n_envs
        self.current = [self.start_episode(c) for c in range(self.n_envs)]

    def start_episode(self, column: int) -> Episode:
        ordinal = self.n_episodes[column]
        self.n_episodes[column] += 1
        length = self.lengths[column][ordinal % len(self.lengths[column])]
        episode = Episode(column, ordinal, length, bool(self.rng.random() < 0.5), self.goals, self.rng)
        self.episodes[column, ordinal] = episode
        return episode

    def step(self) -> None:
        obs = {key: np.stack([ep.states[-1][key] for ep in self.current]) for key in GOAL_KEYS}
        actions = self.rng.integers(0, 6, self.n_envs)
        next_states, dones, infos = [], [], []
        for c, episode in enumerate(self.current):
            if not episode.actions:  # the buffer writes the first state, then one state per step
                episode.first_slot = self.slots_written[c]
                self.slots_written[c] += 1
            episode.actions.append(int(actions[c]))
            next_states.append(episode.new_state())
            self.slots_written[c] += 1
            dones.append(episode.done)
            infos.append({"TimeLimit.truncated": not episode.terminated} if episode.done else {})
            if episode.done:
                infos[-1]["terminal_observation"] = next_states[-1]
                self.current[c] = self.start_episode(c)
        next_obs = {key: np.stack([state[key] for state in next_states]) for key in GOAL_KEYS}
        self.buffer.add(obs, next_obs, actions, np.zeros(self.n_envs, np.float32), np.array(dones), infos)

    def run(self, n_steps: int) -> Rollout:
        for _ in range(n_steps):
            self.step()
        return self

    def reset_envs(self) -> None:
        """Reset every env behind the buffer's back (as a new ``learn`` call does): episodes are cut."""
        self.current = [self.start_episode(c) for c in range(self.n_envs)]

    def is_stored(self, episode: Episode, t: int) -> bool:
        """Whether state ``t`` was added and not yet overwritten (the ring keeps the last T slots)."""
        written = self.slots_written[episode.column]
        slot = episode.first_slot + t
        return episode.first_slot >= 0 and written - self.buffer.buffer_size <= slot < written

    def trace(self, cells: np.ndarray) -> tuple[Episode, int]:
        column, ordinal, t = decode(cells)
        return self.episodes[column, ordinal], t


def as_numpy(samples: GoalReplaySamples) -> dict[str, np.ndarray]:
    flat = {f"obs/{k}": v.numpy() for k, v in samples.observations.items()}
    flat.update({f"next/{k}": v.numpy() for k, v in samples.next_observations.items()})
    for name in ("actions", "dones", "rewards", "mc_returns", "goal_sources"):
        value = getattr(samples, name)
        if value is not None:
            flat[name] = value.numpy()
    return flat


def check_batch(rollout: Rollout, samples: GoalReplaySamples, gamma: float) -> None:
    """Every row against the ground truth: transition, goal provenance, reward and MC return."""
    batch = as_numpy(samples)
    for row in range(len(batch["actions"])):
        episode, t = rollout.trace(batch["obs/observation"][row])
        next_episode, next_t = rollout.trace(batch["next/observation"][row])
        assert next_episode is episode and next_t == t + 1, "next state must be the following state"
        assert rollout.is_stored(episode, t) and rollout.is_stored(episode, t + 1), "overwritten data"
        assert batch["actions"][row, 0] == episode.actions[t]
        for key in ("observation", "achieved_goal"):
            np.testing.assert_array_equal(batch[f"obs/{key}"][row], episode.states[t][key])
            np.testing.assert_array_equal(batch[f"next/{key}"][row], episode.states[t + 1][key])
        assert batch["dones"][row, 0] == float(episode.terminated and t + 1 == episode.length)
        goal = batch["obs/desired_goal"][row]
        np.testing.assert_array_equal(batch["next/desired_goal"][row], goal)
        source = GOAL_SOURCES[batch["goal_sources"][row]]
        last = len(episode.states) - 1  # last stored state of the episode (it may still run)
        if source == "next":
            np.testing.assert_array_equal(goal, episode.states[t + 1]["achieved_goal"])
        elif source == "env":
            np.testing.assert_array_equal(goal, episode.desired)
        elif rollout.goals == "id":
            goal_episode, goal_t = rollout.trace(goal)
            assert rollout.is_stored(goal_episode, goal_t), "goal from overwritten data"
            np.testing.assert_array_equal(goal, goal_episode.states[goal_t]["achieved_goal"])
            if source == "future":
                assert goal_episode is episode and t < goal_t <= last, "future goal crossed its episode"
        achieved = [state["achieved_goal"] for state in episode.states[t + 1: last + 1]]
        step_rewards = [float(compute_reward(a, goal)) for a in achieved]
        assert batch["rewards"][row, 0] == step_rewards[0]
        if "mc_returns" in batch:
            expected = sum(gamma**h * r for h, r in enumerate(step_rewards))
            assert batch["mc_returns"][row, 0] == pytest.approx(expected, rel=1e-5, abs=1e-6)


ALL_SOURCES = {"future": 0.25, "random": 0.25, "next": 0.25, "env": 0.25}


# ------------------------------------------------------------------------------- future-goal law
@pytest.mark.parametrize("lengths, n_steps, gamma", [
    ([4], 400, 0.7),       # short finished episodes
    ([25], 400, 0.9),      # long finished episodes
    ([10**6], 30, 0.85),   # one episode still running: the law truncates at the last stored state
    ([12], 240, 1.0),      # gamma = 1: uniform over the later states
])
def test_future_offsets_follow_renormalised_truncated_geometric(lengths, n_steps, gamma):
    np.random.seed(0)
    buffer = make_buffer(1, 2000, goal_mixture={"future": 1.0}, gamma=gamma)
    rollout = Rollout(buffer, [lengths]).run(n_steps)
    offsets, n_later = [], []
    for _ in range(10):
        batch = as_numpy(buffer.sample(2000))
        for obs, goal in zip(batch["obs/observation"], batch["obs/desired_goal"]):
            episode, t = rollout.trace(obs)
            goal_episode, goal_t = rollout.trace(goal)
            assert goal_episode is episode
            offsets.append(goal_t - t)
            n_later.append(len(episode.states) - 1 - t)
    offsets, n_later = np.array(offsets), np.array(n_later)
    checked = 0
    for horizon in np.unique(n_later):
        observed = np.bincount(offsets[n_later == horizon] - 1, minlength=horizon)
        if horizon < 2 or observed.sum() < 20 * horizon:
            continue
        assert len(observed) == horizon, "offset beyond the last stored state"
        law = gamma ** np.arange(1, horizon + 1)
        expected = observed.sum() * law / law.sum()
        # Merge the thin tail so that every chi-square cell expects at least 5 draws.
        keep = max(int(np.searchsorted(-np.cumsum(expected[::-1])[::-1], -5, side="right")), 2)
        keep = min(keep, horizon)
        observed_cells = np.append(observed[: keep - 1], observed[keep - 1:].sum())
        expected_cells = np.append(expected[: keep - 1], expected[keep - 1:].sum())
        assert stats.chisquare(observed_cells, expected_cells).pvalue > 1e-4, (horizon, observed, expected)
        checked += 1
    assert checked >= 2


def test_truncated_geometric_offsets_is_the_inverse_cdf():
    n_later = 6
    gamma = 0.5
    cdf = np.cumsum(gamma ** np.arange(1, n_later + 1)) / np.sum(gamma ** np.arange(1, n_later + 1))
    u = np.concatenate([[0.0], cdf[:-1] - 1e-9, cdf[:-1] + 1e-9, [1 - 1e-12]])
    expected = np.concatenate([[1], np.arange(1, n_later), np.arange(2, n_later + 1), [n_later]])
    np.testing.assert_array_equal(truncated_geometric_offsets(u, np.full(len(u), n_later), gamma), expected)


# ---------------------------------------------------------------------------- episode boundaries
@settings(max_examples=40, deadline=None)
@given(
    n_envs=st.integers(1, 3),
    n_slots=st.integers(2, 12),
    lengths=st.lists(st.lists(st.integers(1, 6), min_size=1, max_size=6), min_size=3, max_size=3),
    n_steps=st.integers(1, 40),
    reset_at=st.one_of(st.none(), st.integers(1, 39)),
    seed=st.integers(0, 2**16),
)
def test_samples_never_cross_episodes_or_use_overwritten_data(n_envs, n_slots, lengths, n_steps, reset_at,
                                                               seed):
    np.random.seed(seed)
    buffer = make_buffer(n_envs, n_slots, goal_mixture=ALL_SOURCES, gamma=0.9, compute_mc_returns=True,
                         goal_key=goal_key)
    rollout = Rollout(buffer, lengths[:n_envs], seed=seed)
    for step in range(n_steps):
        if step == reset_at:
            rollout.reset_envs()
        rollout.step()
    check_batch(rollout, buffer.sample(48), gamma=0.9)


def test_wrap_around_with_short_episodes_and_staggered_columns():
    np.random.seed(1)
    buffer = make_buffer(3, 17, goal_mixture=ALL_SOURCES, gamma=0.8, compute_mc_returns=True)
    # Column 0: episodes truncated early (lengths 1 and 2); column 1: long running episodes;
    # column 2: lengths that end at other times than the other columns.
    rollout = Rollout(buffer, [[1, 2, 1], [50], [3, 7, 5]]).run(200)
    assert buffer.full
    for _ in range(3):
        check_batch(rollout, buffer.sample(256), gamma=0.8)


def test_running_episode_transitions_are_sampled_before_it_ends():
    np.random.seed(2)
    buffer = make_buffer(1, 100, goal_mixture={"next": 1.0})
    rollout = Rollout(buffer, [[1000]]).run(3)
    steps = {rollout.trace(obs)[1] for obs in as_numpy(buffer.sample(200))["obs/observation"]}
    assert steps == {0, 1, 2}


def test_env_reset_behind_the_buffer_cuts_the_episode():
    np.random.seed(3)
    buffer = make_buffer(2, 50, goal_mixture={"future": 1.0}, compute_mc_returns=True)
    rollout = Rollout(buffer, [[1000], [1000]]).run(5)
    rollout.reset_envs()
    rollout.run(5)
    batch = buffer.sample(500)
    check_batch(rollout, batch, gamma=0.99)
    ordinals = {rollout.trace(obs)[0].ordinal for obs in as_numpy(batch)["obs/observation"]}
    assert ordinals == {0, 1}


def test_exact_fallback_of_rejection_sampling_gives_valid_transitions():
    np.random.seed(4)
    buffer = make_buffer(2, 9, goal_mixture=ALL_SOURCES, compute_mc_returns=True)
    rollout = Rollout(buffer, [[1, 3], [2]]).run(30)
    buffer.max_rejection_rounds = 0
    check_batch(rollout, buffer.sample(300), gamma=0.99)


# ------------------------------------------------------------------------- goals, rewards, returns
@pytest.mark.parametrize("use_key", [True, False])
def test_rewards_and_mc_returns_match_brute_force(use_key):
    np.random.seed(5)
    buffer = make_buffer(2, 40, goal_key=goal_key if use_key else None, goal_mixture=ALL_SOURCES,
                         gamma=0.7, compute_mc_returns=True)
    rollout = Rollout(buffer, [[3, 6, 2], [5, 9]], goals="layout").run(60)
    samples = buffer.sample(400)
    check_batch(rollout, samples, gamma=0.7)
    rewards = samples.rewards.numpy()
    assert 0.05 < rewards.mean() < 0.95, "the test episodes should contain both outcomes"


def test_goal_key_and_compute_reward_paths_agree():
    batches = []
    for key in (goal_key, None):
        np.random.seed(6)
        buffer = make_buffer(3, 30, goal_key=key, goal_mixture=ALL_SOURCES, compute_mc_returns=True)
        Rollout(buffer, [[4], [7, 2], [11]], goals="layout").run(70)
        batches.append(as_numpy(buffer.sample(512)))
    assert batches[0].keys() == batches[1].keys()
    for name in batches[0]:
        np.testing.assert_array_equal(batches[0][name], batches[1][name], err_msg=name)


@pytest.mark.parametrize("draw", ["sample", "sample_goals"])
def test_random_goals_are_stored_achieved_goals(draw):
    np.random.seed(7)
    buffer = make_buffer(2, 10, goal_mixture={"random": 1.0})
    rollout = Rollout(buffer, [[3], [4]]).run(40)
    if draw == "sample":
        goals = as_numpy(buffer.sample(512))["obs/desired_goal"]
    else:
        goals = buffer.sample_goals(512).numpy()
    traced = {(ep.column, ep.ordinal, t) for ep, t in map(rollout.trace, goals)}
    assert all(rollout.is_stored(rollout.episodes[c, e], t) for c, e, t in traced)
    stored = sum(rollout.is_stored(ep, t) for ep in rollout.episodes.values() for t in range(len(ep.states)))
    assert len(traced) == stored, "random goals should cover every stored state"
    assert any(t == rollout.episodes[c, e].length for c, e, t in traced), "terminal states are stored too"


def test_goal_sources_have_exact_counts_in_random_order():
    np.random.seed(8)
    buffer = make_buffer(1, 50, goal_mixture={"future": 0.5, "random": 0.3, "env": 0.2})
    Rollout(buffer, [[5]]).run(40)
    sources = buffer.sample(255).goal_sources
    assert sources.dtype == th.int8
    np.testing.assert_array_equal(np.bincount(sources.numpy(), minlength=4), [128, 76, 0, 51])
    assert np.any(np.diff(sources.numpy()) < 0), "sources must be permuted, not blocked"
    buffer.goal_mixture = {"next": 1.0}
    assert buffer.goal_mixture == {"future": 0.0, "random": 0.0, "next": 1.0, "env": 0.0}
    assert (buffer.sample(16).goal_sources == GOAL_SOURCES.index("next")).all()
    with pytest.raises(ValueError, match="goal_mixture"):
        buffer.goal_mixture = {"next": 0.5}


def test_next_observations_are_what_was_added_including_terminal_ones():
    np.random.seed(9)
    buffer = make_buffer(2, 200, goal_mixture={"env": 1.0})
    rollout = Rollout(buffer, [[2, 3], [4]]).run(30)
    batch = as_numpy(buffer.sample(400))
    n_terminal = 0
    for row, obs in enumerate(batch["obs/observation"]):
        episode, t = rollout.trace(obs)
        for key in GOAL_KEYS:
            np.testing.assert_array_equal(batch[f"next/{key}"][row], episode.states[t + 1][key])
        n_terminal += t + 1 == episode.length
    assert n_terminal > 20


def test_sample_output_types():
    np.random.seed(10)
    buffer = make_buffer(2, 20, goal_mixture={"future": 0.5, "random": 0.5}, compute_mc_returns=True)
    Rollout(buffer, [[3], [5]]).run(10)
    samples = buffer.sample(32)
    assert set(samples.observations) == set(samples.next_observations) == set(GOAL_KEYS)
    assert all(v.dtype == th.uint8 and v.shape == (32, N_CELLS) for v in samples.observations.values())
    assert samples.actions.dtype == th.int64 and samples.actions.shape == (32, 1)
    for name in ("dones", "rewards", "mc_returns"):
        tensor = getattr(samples, name)
        assert tensor.dtype == th.float32 and tensor.shape == (32, 1), name
    assert buffer.sample(8).discounts is None
    buffer.compute_mc_returns = False
    assert buffer.sample(8).mc_returns is None


# ------------------------------------------------------------------------------ buffer state
def test_sampling_an_empty_buffer_raises():
    buffer = make_buffer(2, 10)
    with pytest.raises(RuntimeError, match="add"):
        buffer.sample(4)
    with pytest.raises(RuntimeError, match="add"):
        buffer.sample_goals(4)
    Rollout(buffer, [[3], [3]]).run(4)
    buffer.sample(4)
    buffer.reset()
    assert buffer.size() == 0 and not buffer.full
    with pytest.raises(RuntimeError, match="add"):
        buffer.sample(4)


def test_size_and_full_follow_sb3_semantics():
    buffer = make_buffer(2, 10)
    rollout = Rollout(buffer, [[1000], [1000]])
    rollout.run(1)
    assert buffer.size() == 2 and not buffer.full  # the first step stores two states per column
    rollout.run(7)
    assert buffer.size() == 9 and not buffer.full
    rollout.run(1)
    assert buffer.size() == buffer.buffer_size == 10 and buffer.full


def test_pickle_round_trip_keeps_data_and_requires_reward_fn():
    np.random.seed(11)
    buffer = make_buffer(2, 25, goal_key=goal_key, goal_mixture=ALL_SOURCES, compute_mc_returns=True)
    Rollout(buffer, [[3, 8], [5]], goals="layout").run(40)
    restored = pickle.loads(pickle.dumps(buffer))
    with pytest.raises(RuntimeError, match="set_reward_fn"):
        restored.sample(8)
    restored.set_reward_fn(compute_reward, goal_key=goal_key)
    expected, actual = as_numpy(buffer.sample(128)), as_numpy(restored.sample(128))
    for name in expected:
        np.testing.assert_array_equal(actual[name], expected[name], err_msg=name)


# ---------------------------------------------------------------------------------- validation
@pytest.mark.parametrize("mixture", [
    {"future": 0.5, "random": 0.6},
    {"future": 1.5, "random": -0.5},
    {"future": 0.5, "hindsight": 0.5},
    {},
    [("future", 1.0)],
])
def test_bad_goal_mixture_raises(mixture):
    with pytest.raises(ValueError, match="goal_mixture.*future"):
        make_buffer(1, 10, goal_mixture=mixture)


@pytest.mark.parametrize("observation_space, action_space, name", [
    (spaces.Box(0, 11, (N_CELLS,), np.uint8), spaces.Discrete(6), "observation_space"),
    (spaces.Dict({k: goal_space()[k] for k in ("observation", "desired_goal")}), spaces.Discrete(6),
     "achieved_goal"),
    (goal_space(), spaces.Box(-1, 1, (2,), np.float32), "action_space"),
    (goal_space(), spaces.MultiDiscrete([3, 3]), "action_space"),
])
def test_bad_spaces_raise(observation_space, action_space, name):
    with pytest.raises(ValueError, match=name):
        GoalRelabelingReplayBuffer(100, observation_space, action_space, compute_reward=compute_reward)


@pytest.mark.parametrize("kwargs, name", [
    ({"gamma": 0.0}, "gamma"),
    ({"gamma": 1.5}, "gamma"),
    ({"optimize_memory_usage": True}, "optimize_memory_usage"),
    ({"n_envs": 8}, "buffer_size"),
    ({"compute_reward": None}, "compute_reward"),
    ({"goal_key": "box"}, "goal_key"),
])
def test_bad_arguments_raise(kwargs, name):
    kwargs = {"compute_reward": compute_reward, **kwargs}
    with pytest.raises(ValueError, match=name):
        GoalRelabelingReplayBuffer(10, goal_space(), spaces.Discrete(6), **kwargs)


def test_vec_normalize_is_rejected():
    buffer = make_buffer(1, 10)
    Rollout(buffer, [[3]]).run(3)
    with pytest.raises(ValueError, match="env"):
        buffer.sample(4, env=object())


# ------------------------------------------------------------------------------ SB3 integration
class LineGoalEnv(gym.Env):
    """Agent (a box code) walking on a line of cells towards a goal cell; ends on success or time out."""

    def __init__(self) -> None:
        self.observation_space = goal_space()
        self.action_space = spaces.Discrete(2)
        self.position = self.target = 0

    def cells(self, position: int) -> np.ndarray:
        cells = np.zeros(N_CELLS, dtype=np.uint8)
        cells[position] = 1
        return cells

    def observe(self) -> dict[str, np.ndarray]:
        cells = self.cells(self.position)
        return {"observation": cells, "achieved_goal": cells.copy(), "desired_goal": self.cells(self.target)}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.position, self.target = self.np_random.choice(N_CELLS, 2, replace=False)
        return self.observe(), {}

    def step(self, action):
        self.position = int(np.clip(self.position + (1 if action == 1 else -1), 0, N_CELLS - 1))
        success = self.position == self.target
        return self.observe(), float(success), success, False, {}


def test_sb3_off_policy_algorithm_fills_trains_and_reloads(tmp_path):
    from stable_baselines3 import DQN
    from stable_baselines3.common.env_util import make_vec_env

    env = make_vec_env(lambda: gym.wrappers.TimeLimit(LineGoalEnv(), 6), n_envs=3, seed=0)
    kwargs = {"compute_reward": compute_reward, "goal_key": goal_key,
              "goal_mixture": {"future": 0.6, "env": 0.4}, "compute_mc_returns": True}
    model = DQN("MultiInputPolicy", env, buffer_size=90, learning_starts=30, batch_size=32, train_freq=4,
                replay_buffer_class=GoalRelabelingReplayBuffer, replay_buffer_kwargs=kwargs,
                policy_kwargs={"net_arch": [16]}, seed=0, device="cpu")
    model.learn(150)
    buffer = model.replay_buffer
    assert isinstance(buffer, GoalRelabelingReplayBuffer) and buffer.n_envs == 3 and buffer.full
    batch = as_numpy(buffer.sample(256))
    positions = batch["obs/observation"].argmax(axis=1)
    next_positions = batch["next/observation"].argmax(axis=1)
    moves = np.where(batch["actions"][:, 0] == 1, 1, -1)
    np.testing.assert_array_equal(next_positions, np.clip(positions + moves, 0, N_CELLS - 1))
    np.testing.assert_array_equal(batch["rewards"][:, 0],
                                  compute_reward(batch["next/achieved_goal"], batch["obs/desired_goal"]))
    assert batch["dones"].sum() > 0, "successful episodes end with a stored termination"

    model.save_replay_buffer(tmp_path / "buffer.pkl")
    model.load_replay_buffer(tmp_path / "buffer.pkl")
    with pytest.raises(RuntimeError, match="set_reward_fn"):
        model.replay_buffer.sample(4)
    model.replay_buffer.set_reward_fn(compute_reward, goal_key)
    assert model.replay_buffer.sample(4).rewards.shape == (4, 1)
