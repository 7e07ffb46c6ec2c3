"""Goal-relabeling replay buffer: HER-style hindsight goals, rewards and Monte-Carlo returns.

Experience stitching needs the critic to see goals the behaviour policy was not pursuing. The buffer
therefore keeps whole trajectories and, at sample time, replaces each transition's desired goal with a
goal drawn from a configurable mixture of sources (a discounted future state of the same episode, a
random stored state, the next state, or the episode's own goal) and recomputes the reward, and
optionally the Monte-Carlo return, for that goal.

Layout. Every env column owns a ring of ``T = buffer_size // n_envs`` state slots. A trajectory is
written as consecutive states, so the next observation of the transition in slot ``i`` is always the
state in slot ``i + 1`` of the same column: observations are stored once, not twice. When an episode
ends, its terminal observation takes the slot after the last transition (a state with no action) and the
next episode starts in the slot after that.

A slot holds an action only if its next state was written in the same ``add``, and a column's ring
overwrites slot ``i`` no later than slot ``i + 1``. "The slot holds an action" therefore certifies a
valid transition on its own: it never pairs states of two episodes (terminal states hold no action),
never reads data overwritten after wrap-around, and admits transitions of running episodes as soon as
their next state is written. Each slot also records the absolute (unwrapped) step of its column and its
episode ordinal, which locate it within its episode, whose last stored step is kept in a small table:
that bounds future goals and Monte-Carlo returns without scanning episodes. Both stop at the last
stored state, which for a running episode is its current state.

If an env is reset behind the buffer's back (a new ``learn`` call resets the vec env), the next ``obs``
differs from the state the column stored last; ``add`` detects this and starts a new episode instead of
appending to the interrupted one.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import BaseBuffer, DictReplayBuffer
from stable_baselines3.common.type_aliases import TensorDict
from stable_baselines3.common.vec_env import VecNormalize

from envs.validation import check_positive_int
from sb3_stitch.common.spaces import check_cell_codes, check_goal_spaces
from sb3_stitch.errors import ConfigError

# Canonical order of the relabeling sources: ``GoalReplaySamples.goal_sources`` indexes into it.
GOAL_SOURCES = ("future", "random", "next", "env")
# Read-only, so that a caller editing "its" default cannot change every later buffer.
DEFAULT_GOAL_MIXTURE: Mapping[str, float] = MappingProxyType({"future": 1.0})

RewardFn = Callable[[np.ndarray, np.ndarray, Any], np.ndarray]
GoalKeyFn = Callable[[np.ndarray], np.ndarray]

_FUTURE, _RANDOM, _ENV = (GOAL_SOURCES.index(name) for name in ("future", "random", "env"))


class GoalReplaySamples(NamedTuple):
    """A relabeled batch; ``desired_goal`` of both observation dicts holds the relabeled goal.

    ``goal_sources`` (B,) int8 stays on the CPU whatever the device: it is bookkeeping about the batch,
    not model input, so reading it (which rows to pick for the temperature, whether there are any) never
    waits for the device. ``discounts`` is always ``None``: it only exists so that SB3's own ``train``
    loops (DQN, SAC), which read it, accept these samples unchanged.
    """

    observations: TensorDict
    actions: th.Tensor
    next_observations: TensorDict
    dones: th.Tensor
    rewards: th.Tensor
    mc_returns: th.Tensor | None
    goal_sources: th.Tensor
    discounts: th.Tensor | None = None

    def goal_rows(self, source: str) -> th.Tensor:
        """Indices (int64, on the CPU) of the rows whose goal was drawn from ``source`` (one of
        ``GOAL_SOURCES``), in row order; their count is known without a device sync."""
        if source not in GOAL_SOURCES:
            raise ValueError(f"source must be one of {GOAL_SOURCES}, got {source!r}")
        return th.nonzero(self.goal_sources.cpu() == GOAL_SOURCES.index(source)).view(-1)


def truncated_geometric_offsets(u: np.ndarray, n_later: np.ndarray, gamma: float) -> np.ndarray:
    """Offsets ``k`` in ``[1, n_later]`` with ``P(k) ∝ gamma**k``, by inverting the truncated CDF.

    The law is renormalised over the states that exist rather than clipping the tail mass onto the last
    one, so short (or still running) episodes do not over-weight their final state.

    Parameters
    ----------
    u : np.ndarray
        Uniform draws in ``[0, 1)``.
    n_later : np.ndarray
        Number of later states available (>= 1), broadcastable with ``u``.
    gamma : float
        Discount in ``(0, 1]``; ``1`` gives the uniform law.
    """
    n_later = np.asarray(n_later)
    if gamma == 1.0:
        offsets = 1 + np.floor(u * n_later)
    else:
        log_gamma = np.log(gamma)
        # CDF F(k) = (1 - gamma**k) / (1 - gamma**L); expm1/log1p keep precision for gamma near 1.
        total_mass = -np.expm1(n_later * log_gamma)
        offsets = 1 + np.floor(np.log1p(-u * total_mass) / log_gamma)
    # Offsets are >= 1 by construction; the minimum only absorbs floating-point rounding at the top.
    return np.minimum(offsets.astype(np.int64), n_later)


def _check_goal_mixture(goal_mixture: Mapping[str, float]) -> np.ndarray:
    """Fractions of the mixture in ``GOAL_SOURCES`` order; ValueError naming the allowed keys."""
    if not isinstance(goal_mixture, Mapping):
        raise ValueError(f"goal_mixture must be a dict over {GOAL_SOURCES}, "
                         f"got {type(goal_mixture).__name__}")
    unknown = sorted(set(goal_mixture) - set(GOAL_SOURCES))
    if unknown:
        raise ValueError(f"goal_mixture keys must be among {GOAL_SOURCES}, got unknown keys {unknown}")
    fractions = np.array([float(goal_mixture.get(key, 0.0)) for key in GOAL_SOURCES])
    if not np.all(np.isfinite(fractions)) or np.any(fractions < 0) or not np.isclose(fractions.sum(), 1.0):
        raise ValueError(f"goal_mixture fractions over {GOAL_SOURCES} must be non-negative and sum to 1, "
                         f"got {dict(goal_mixture)}")
    return fractions


def _exact_counts(fractions: np.ndarray, n: int) -> np.ndarray:
    """Split ``n`` into integer counts closest to ``fractions * n`` (largest remainder method)."""
    raw = fractions * n
    counts = np.floor(raw).astype(np.int64)
    shortfall = n - int(counts.sum())
    counts[np.argsort(counts - raw, kind="stable")[:shortfall]] += 1
    return counts


class _StateLayout:
    """Byte layout that stores every observation key of a state side by side in one uint8 row.

    One row per state turns ``add`` into one scatter per call (and the check that a running column
    continues into one comparison) instead of one per key, which dominated ``add`` for small grids.
    Each key keeps its space's dtype: its bytes start at a multiple of its itemsize, so views are aligned.
    """

    def __init__(self, observation_space: spaces.Dict) -> None:
        self.fields: dict[str, tuple[slice, np.dtype, tuple[int, ...]]] = {}
        offset, alignment = 0, 1
        for key, space in observation_space.spaces.items():
            dtype = np.dtype(space.dtype)
            start = -(-offset // dtype.itemsize) * dtype.itemsize
            offset = start + dtype.itemsize * int(np.prod(space.shape))
            self.fields[key] = (slice(start, offset), dtype, tuple(space.shape))
            alignment = max(alignment, dtype.itemsize)
        self.width = -(-offset // alignment) * alignment

    def pack(self, obs: Mapping[str, np.ndarray], n: int) -> np.ndarray:
        """Rows ``(n, width)`` holding the states of the dict ``obs`` (padding bytes are zero)."""
        rows = np.zeros((n, self.width), dtype=np.uint8)
        for key, (where, dtype, _) in self.fields.items():
            rows[:, where] = np.ascontiguousarray(obs[key], dtype=dtype).reshape(n, -1).view(np.uint8)
        return rows

    def field(self, rows: np.ndarray, key: str) -> np.ndarray:
        """View of the ``key`` entries ``(len(rows), *shape)`` of packed ``rows``."""
        where, dtype, shape = self.fields[key]
        return rows[:, where].view(dtype).reshape(len(rows), *shape)


# Bytes a slot holds besides its packed state: the action and the step and episode ordinals (int64),
# the terminated flag (float32) and its share of the per-episode table (one int64 per two slots).
SLOT_OVERHEAD_BYTES = 8 + 8 + 8 + 4 + 4
GIB = 1 << 30


def buffer_bytes(observation_space: spaces.Dict, buffer_size: int, n_envs: int) -> int:
    """Bytes the arrays of a :class:`GoalRelabelingReplayBuffer` of ``buffer_size`` slots take."""
    return n_envs * (buffer_size // n_envs) * (_StateLayout(observation_space).width + SLOT_OVERHEAD_BYTES)


def physical_memory_bytes() -> int | None:
    """This machine's physical memory (None where the OS does not say)."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None


def check_buffer_fits(observation_space: spaces.Dict, buffer_size: int, n_envs: int) -> None:
    """Refuse a buffer larger than this machine's memory, with both figures.

    Its arrays are allocated up front but only touched as they fill, so an oversized buffer would be
    accepted and then kill the run (or the machine) when it fills, hours later.
    """
    needed, limit = buffer_bytes(observation_space, buffer_size, n_envs), physical_memory_bytes()
    if limit is not None and needed > limit:
        raise ConfigError(f"the replay buffer (buffer_size={buffer_size:,} over n_envs={n_envs:,}) needs "
                          f"{needed / GIB:,.1f} GiB, more than this machine's {limit / GIB:,.1f} GiB of "
                          f"memory: lower buffer_size or n_envs")


class EpisodePlacement(NamedTuple):
    """Where :meth:`GoalRelabelingReplayBuffer.add_episodes` puts each of E episodes."""

    column: np.ndarray  # (E,) the column holding the episode
    first: np.ndarray  # (n_envs,) the first episode of each column (E where a column holds none)
    offset: np.ndarray  # (E,) the column step of the episode's first state


def place_episodes(lengths: np.ndarray, n_envs: int) -> EpisodePlacement:
    """Contiguous runs of episodes, about ``total states / n_envs`` states per column, in order."""
    states = np.asarray(lengths, dtype=np.int64) + 1
    starts = np.cumsum(states) - states
    column = starts * n_envs // int(states.sum())
    first = np.searchsorted(column, np.arange(n_envs))
    return EpisodePlacement(column, first, starts - starts[first[column]])


def buffer_size_for(lengths: np.ndarray, n_envs: int) -> int:
    """The smallest ``buffer_size`` whose ``n_envs`` columns hold these episodes (``add_episodes``)."""
    placement = place_episodes(lengths, n_envs)
    return n_envs * max(int((placement.offset + np.asarray(lengths) + 1).max()), 2)


class GoalRelabelingReplayBuffer(DictReplayBuffer):
    """Replay buffer of GoalEnv trajectories that relabels goals, rewards and MC returns at sample time.

    It subclasses ``DictReplayBuffer`` only so that SB3's ``load_replay_buffer`` (which requires a
    ``ReplayBuffer``) accepts it; the storage is its own, so the parent constructor is bypassed.

    Parameters
    ----------
    buffer_size : int
        Total number of state slots; each of the ``n_envs`` columns gets ``buffer_size // n_envs``.
        Terminal observations take a slot too, so slightly fewer transitions fit.
    observation_space : spaces.Dict
        GoalEnv space with ``"observation"``, ``"achieved_goal"`` and ``"desired_goal"`` boxes (other
        keys are stored as well). Each key is stored in its space's dtype.
    action_space : spaces.Discrete
    device : th.device or str
    n_envs : int
    optimize_memory_usage : bool
        Must be ``False``: states are stored once anyway (SB3 always passes the flag).
    compute_reward : callable
        ``compute_reward(achieved_goal, desired_goal, info)`` vectorised over leading dims; called with
        ``info=None``.
    goal_key : callable, optional
        ``goal_key(goals) -> uint64`` with ``compute_reward(a, d) == (goal_key(a) == goal_key(d))``.
        When given, keys of stored achieved goals are kept per slot and rewards become integer compares.
    goal_mixture : dict, optional
        Fractions over ``GOAL_SOURCES`` (missing keys count as 0), summing to 1.
        Default ``{"future": 1.0}``.
    gamma : float
        Discount of the future-goal law and of the MC returns, in ``(0, 1]``.
    compute_mc_returns : bool
        Also return the discounted return to the end of the stored episode under the relabeled goal.
    """

    # Proposal rounds of rejection sampling before falling back to an exact scan (see ``_draw_slots``).
    max_rejection_rounds = 8

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Dict,
        action_space: spaces.Discrete,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        *,
        compute_reward: RewardFn,
        goal_key: GoalKeyFn | None = None,
        goal_mixture: Mapping[str, float] | None = None,
        gamma: float = 0.99,
        compute_mc_returns: bool = False,
    ) -> None:
        check_goal_spaces(observation_space, action_space)
        if optimize_memory_usage:
            raise ValueError("optimize_memory_usage must be False: this buffer stores each state only once")
        check_positive_int(n_envs=n_envs, buffer_size=buffer_size)
        if buffer_size // n_envs < 2:
            raise ValueError(f"buffer_size must give at least 2 slots per env (buffer_size >= 2 * n_envs), "
                             f"got buffer_size={buffer_size}, n_envs={n_envs}")
        if not 0.0 < gamma <= 1.0:
            raise ValueError(f"gamma must be in (0, 1], got {gamma}")
        check_buffer_fits(observation_space, buffer_size, n_envs)
        BaseBuffer.__init__(self, buffer_size, observation_space, action_space, device, n_envs=n_envs)
        n_slots = buffer_size // n_envs
        self.buffer_size = n_slots  # per column, as in SB3's ReplayBuffer
        self.handle_timeout_termination = True  # dones exclude truncations; SB3's loader checks the flag
        self.goal_mixture = DEFAULT_GOAL_MIXTURE if goal_mixture is None else goal_mixture
        self.gamma = float(gamma)
        self.compute_mc_returns = bool(compute_mc_returns)
        # Seeded from NumPy's global RNG, so SB3's set_random_seed (called before the buffer is built)
        # makes sampling reproducible, while sampling itself uses the faster Generator API.
        self._rng = np.random.default_rng(np.random.randint(2**31))

        total = n_envs * n_slots
        self._layout = _StateLayout(observation_space)
        self._rows = np.zeros((total, self._layout.width), dtype=np.uint8)
        self._actions = np.empty(total, dtype=np.int64)  # -1: a state without action (terminal, last)
        self._terminated = np.zeros(total, dtype=np.float32)
        self._step = np.empty(total, dtype=np.int64)  # absolute column step held by the slot, -1: empty
        self._episode = np.zeros(total, dtype=np.int64)  # per-column episode ordinal of the slot
        # Last stored absolute step of each episode, indexed by ordinal modulo the table width. Every
        # episode holds >= 2 slots, so at most T // 2 + 1 episodes of a column have live slots at once.
        self._episode_width = n_slots // 2 + 1
        self._episode_last = np.zeros(n_envs * self._episode_width, dtype=np.int64)
        self._column_start = np.arange(n_envs, dtype=np.int64) * n_slots
        self._episode_row = np.arange(n_envs, dtype=np.int64) * self._episode_width
        self.reset()
        self.set_reward_fn(compute_reward, goal_key)

    # ------------------------------------------------------------------------------------ state
    @property
    def goal_mixture(self) -> dict[str, float]:
        """Fraction of each source in ``GOAL_SOURCES``; settable (validated) to change the mixture."""
        return dict(zip(GOAL_SOURCES, self._fractions.tolist()))

    @goal_mixture.setter
    def goal_mixture(self, goal_mixture: Mapping[str, float]) -> None:
        self._fractions = _check_goal_mixture(goal_mixture)

    def reset(self) -> None:
        """Forget all stored data (the arrays are kept and overwritten later)."""
        super().reset()
        self._step.fill(-1)
        self._actions.fill(-1)
        self._head = np.full(self.n_envs, -1, dtype=np.int64)  # absolute step of each column's last state
        self._running = np.zeros(self.n_envs, dtype=bool)  # whether that state continues an episode
        self._n_episodes = np.zeros(self.n_envs, dtype=np.int64)

    def set_reward_fn(self, compute_reward: RewardFn, goal_key: GoalKeyFn | None = None) -> None:
        """Attach the reward function (and optional goal key), e.g. after unpickling.

        The keys of all stored achieved goals are recomputed here rather than pickled: they are derived
        data, and recomputing them also covers a buffer that was filled without a key function.
        """
        if not callable(compute_reward):
            raise ValueError(f"compute_reward must be callable, got {type(compute_reward).__name__}")
        if goal_key is not None and not callable(goal_key):
            raise ValueError(f"goal_key must be callable or None, got {type(goal_key).__name__}")
        self._compute_reward: RewardFn | None = compute_reward
        self._goal_key: GoalKeyFn | None = goal_key
        self._achieved_key: np.ndarray | None = None
        if goal_key is not None:
            self._achieved_key = np.asarray(goal_key(self._field("achieved_goal")), dtype=np.uint64)

    def __getstate__(self) -> dict[str, Any]:
        """Drop the callables (often bound to an unpicklable env) and the keys derived from them."""
        state = self.__dict__.copy()
        state.update(_compute_reward=None, _goal_key=None, _achieved_key=None)
        return state

    def stored_states(self) -> dict[str, np.ndarray]:
        """Every stored state, ``{key: (n_states, *shape)}`` in slot order (e.g. a dataset's support)."""
        stored = self._step >= 0
        return {key: self._field(key)[stored] for key in self._layout.fields}

    def _field(self, key: str) -> np.ndarray:
        """View ``(n_envs * T, *shape)`` of one observation key over all slots."""
        return self._layout.field(self._rows, key)

    # -------------------------------------------------------------------------------------- add
    def add(  # type: ignore[override]
        self,
        obs: dict[str, np.ndarray],
        next_obs: dict[str, np.ndarray],
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """Store one vec-env step; ``next_obs`` holds the terminal observation of envs that are done.

        ``reward`` is ignored: rewards are recomputed for the relabeled goal at sample time. Infos are
        read only for the envs that are done (to separate truncation from termination).
        """
        del reward
        n_slots = self.buffer_size
        done = np.asarray(done, dtype=bool).reshape(self.n_envs)
        # A running column continues only if ``obs`` is the state it stored last; otherwise the env was
        # reset behind the buffer's back (e.g. a new ``learn`` call) and the old episode is cut there.
        rows = self._layout.pack(obs, self.n_envs)
        next_rows = self._layout.pack(next_obs, self.n_envs)
        # Checked once here, where collected states enter training, instead of in every critic forward.
        check_cell_codes("obs", rows)
        check_cell_codes("next_obs", next_rows)
        head_slots = self._column_start + self._head % n_slots
        continuing = self._running.copy()
        continuing[np.flatnonzero(self._rows[head_slots] != rows) // self._layout.width] = False
        start = np.where(continuing, self._head, self._head + 1)
        self._n_episodes += ~continuing
        slots = self._column_start + start % n_slots
        next_slots = self._column_start + (start + 1) % n_slots
        # Continuing columns rewrite their last state with identical bytes: cheaper than masking.
        self._rows[slots] = rows
        self._rows[next_slots] = next_rows
        self._step[slots] = start
        self._step[next_slots] = start + 1
        self._episode[slots] = self._n_episodes
        self._episode[next_slots] = self._n_episodes
        self._actions[slots] = np.asarray(action).reshape(self.n_envs)
        self._actions[next_slots] = -1
        terminated = done.copy()
        for env_index in np.flatnonzero(done):
            terminated[env_index] = not infos[env_index].get("TimeLimit.truncated", False)
        self._terminated[slots] = terminated
        self._episode_last[self._episode_row + self._n_episodes % self._episode_width] = start + 1
        if self._goal_key is not None:
            # Only states that follow a transition are ever read through their key (rewards, returns).
            self._achieved_key[next_slots] = self._goal_key(next_obs["achieved_goal"])
        self._head = start + 1
        self._running = ~done
        written = int(self._head.max()) + 1
        self.full = written >= n_slots
        self.pos = written % n_slots

    def add_episodes(self, observations: Mapping[str, np.ndarray], actions: np.ndarray,
                     lengths: np.ndarray, terminated: np.ndarray) -> None:
        """Store whole episodes at once (an offline dataset) in an empty buffer, with array writes only.

        Episodes are spread over the columns in order, each column taking about the same number of
        states, so that sampling's proposals (uniform over every column's filled part) are rarely
        rejected.

        Parameters
        ----------
        observations : dict of np.ndarray
            Every observation key, ``(sum(lengths + 1), *shape)``: each episode's states, its initial
            and final one included, the episodes one after another.
        actions : np.ndarray
            ``(sum(lengths),)`` actions, the episodes one after another.
        lengths : np.ndarray
            ``(E,)`` transitions of each episode, at least 1.
        terminated : np.ndarray
            ``(E,)`` whether each episode's last transition terminated it (rather than truncated it).
        """
        if self._head.max() >= 0:
            raise ValueError("add_episodes fills an empty buffer: call reset() first")
        lengths = np.asarray(lengths, dtype=np.int64).reshape(-1)
        terminated = np.asarray(terminated, dtype=bool).reshape(-1)
        actions = np.asarray(actions).reshape(-1)
        if len(lengths) == 0 or lengths.min() < 1:
            raise ValueError("lengths must hold at least one episode, each of at least one transition")
        if terminated.shape != lengths.shape:
            raise ValueError(f"terminated must have one flag per episode ({len(lengths)}), "
                             f"got shape {terminated.shape}")
        states = lengths + 1
        total = int(states.sum())
        if len(actions) != total - len(lengths):
            raise ValueError(f"actions must hold sum(lengths) = {total - len(lengths):,} entries, "
                             f"got {len(actions):,}")
        rows = self._layout.pack(observations, total)
        check_cell_codes("observations", rows)
        n_slots = self.buffer_size
        column, first, offset = place_episodes(lengths, self.n_envs)
        ends = offset + states  # one past each episode's last state
        if ends.max() > n_slots:
            raise ValueError(f"the buffer holds {n_slots:,} states per column ({self.n_envs} columns), "
                             f"the episodes need {int(ends.max()):,}: build it with buffer_size >= "
                             f"{buffer_size_for(lengths, self.n_envs):,}")
        owner = np.repeat(np.arange(len(lengths)), states)
        last = np.cumsum(states) - 1  # position of each episode's final state among all states
        step = offset[owner] + np.arange(total) - (last + 1 - states)[owner]
        slots = column[owner] * n_slots + step
        ordinal = np.arange(len(lengths)) - first[column] + 1  # per column, from 1 as add() counts
        self._rows[slots] = rows
        self._step[slots] = step
        self._episode[slots] = ordinal[owner]
        is_action = np.ones(total, dtype=bool)
        is_action[last] = False
        self._actions[slots[is_action]] = actions
        self._actions[slots[last]] = -1
        self._terminated[slots] = 0.0
        self._terminated[slots[last - 1]] = terminated
        self._episode_last[column * self._episode_width + ordinal % self._episode_width] = ends - 1
        if self._goal_key is not None:
            self._achieved_key[slots] = self._goal_key(self._layout.field(rows, "achieved_goal"))
        used = np.unique(column)
        self._head[used] = np.maximum.reduceat(ends - 1, np.searchsorted(column, used))
        self._n_episodes[used] = np.bincount(column, minlength=self.n_envs)[used]
        self._running[:] = False
        written = int(self._head.max()) + 1
        self.full = written >= n_slots
        self.pos = written % n_slots

    # ---------------------------------------------------------------------------------- sampling
    def _is_transition(self, slots: np.ndarray) -> np.ndarray:
        """Whether each slot starts a transition (see the module docstring for why this suffices)."""
        return self._actions[slots] >= 0

    def _is_state(self, slots: np.ndarray) -> np.ndarray:
        """Whether each slot holds a stored state."""
        return self._step[slots] >= 0

    def _draw_slots(self, n: int, accept: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        """Draw ``n`` slots uniformly among those ``accept`` marks valid, by rejection sampling.

        Proposals are uniform over the filled part of every column; keeping the first ``n`` accepted
        ones is exactly uniform over the valid slots. Invalid slots (terminal states, the running state
        of each column, columns filled less than others) are a small fraction, so one round almost
        always suffices; after ``max_rejection_rounds`` an exact scan of the buffer takes over.
        """
        n_filled = self.size()
        if n_filled == 0:
            raise RuntimeError("the replay buffer holds no transition yet: call add() before sampling")
        n_proposals = self.n_envs * n_filled
        found: list[np.ndarray] = []
        n_found, acceptance = 0, 1.0
        for _ in range(self.max_rejection_rounds):
            proposals = self._rng.integers(0, n_proposals, int((n - n_found) * 1.1 / acceptance) + 16)
            if n_filled < self.buffer_size:
                proposals = proposals // n_filled * self.buffer_size + proposals % n_filled
            ok = accept(proposals)
            found.append(proposals[ok])
            n_found += len(found[-1])
            if n_found >= n:
                return np.concatenate(found)[:n]
            acceptance = max(ok.mean(), 1.0 / 64)
        columns, rows = np.divmod(np.arange(n_proposals), n_filled)
        candidates = columns * self.buffer_size + rows
        valid = candidates[accept(candidates)]
        return valid[self._rng.integers(0, len(valid), n)]

    def sample(  # type: ignore[override]
        self, batch_size: int, env: VecNormalize | None = None
    ) -> GoalReplaySamples:
        """Sample ``batch_size`` transitions uniformly and relabel their goals with the mixture.

        Parameters
        ----------
        batch_size : int
        env : None
            Must be ``None``: normalising observations would break goal comparisons, and the stored
            observations are categorical cell codes.
        """
        if env is not None:
            raise ValueError("env must be None: GoalRelabelingReplayBuffer does not support VecNormalize")
        check_positive_int(batch_size=batch_size)
        if self._compute_reward is None:
            raise RuntimeError("no reward function attached (the buffer was unpickled): "
                               "call set_reward_fn(compute_reward, goal_key) before sampling")
        return self._get_samples(self._draw_slots(batch_size, self._is_transition))

    def sample_goals(self, n: int) -> th.Tensor:
        """Achieved goals of ``n`` stored states drawn uniformly (any episode, any column).

        Terminal states are included, so goals reached only at the end of episodes are represented.
        """
        slots = self._draw_slots(n, self._is_state)
        return self._tensor(self._field("achieved_goal")[slots])

    def _assign_sources(self, n: int) -> np.ndarray:
        """Goal source of each batch row: exact (rounded) counts of the mixture, randomly permuted."""
        sources = np.repeat(np.arange(len(GOAL_SOURCES), dtype=np.int8), _exact_counts(self._fractions, n))
        self._rng.shuffle(sources)
        return sources

    def _get_samples(  # type: ignore[override]
        self, batch_inds: np.ndarray, env: VecNormalize | None = None
    ) -> GoalReplaySamples:
        """Build the relabeled batch for the transition slots ``batch_inds`` (``env`` is unused)."""
        del env
        n_slots = self.buffer_size
        slots = batch_inds
        position = slots % n_slots  # in the column's ring
        column_start = slots - position
        next_slots = column_start + (position + 1) % n_slots
        episode_rows = slots // n_slots * self._episode_width + self._episode[slots] % self._episode_width
        n_later = self._episode_last[episode_rows] - self._step[slots]

        sources = self._assign_sources(len(slots))
        goal_slots = next_slots.copy()  # rows of the "next" source keep it
        future = sources == _FUTURE
        uniforms = self._rng.random(int(future.sum()))
        offsets = truncated_geometric_offsets(uniforms, n_later[future], self.gamma)
        goal_slots[future] = column_start[future] + (position[future] + offsets) % n_slots
        random = sources == _RANDOM
        if random.any():
            goal_slots[random] = self._draw_slots(int(random.sum()), self._is_state)
        goals = self._field("achieved_goal")[goal_slots]
        own_goal = sources == _ENV
        goals[own_goal] = self._field("desired_goal")[slots[own_goal]]

        goal_keys = None if self._goal_key is None else np.asarray(self._goal_key(goals), dtype=np.uint64)
        mc_returns = None
        if self.compute_mc_returns:
            # Rewards of every later step of the episode, padded to the longest one in the batch.
            horizon = np.arange(int(n_later.max()))
            later_slots = position[:, None] + 1 + horizon
            # Wrap into the ring (n_later < n_slots, so once is enough) without a slow integer modulo.
            np.subtract(later_slots, n_slots, out=later_slots, where=later_slots >= n_slots)
            later_slots += column_start[:, None]
            row_keys = None if goal_keys is None else goal_keys[:, None]
            step_rewards = self._rewards(later_slots, goals[:, None], row_keys) * (horizon < n_later[:, None])
            rewards = np.ascontiguousarray(step_rewards[:, 0])
            mc_returns = step_rewards @ (self.gamma ** horizon).astype(np.float32)
        else:
            rewards = self._rewards(next_slots, goals, goal_keys)

        to_torch = self._tensor
        goals_tensor = to_torch(goals)
        keys = [key for key in self._layout.fields if key != "desired_goal"]
        observations = {key: to_torch(self._field(key)[slots]) for key in keys}
        next_observations = {key: to_torch(self._field(key)[next_slots]) for key in keys}
        observations["desired_goal"] = next_observations["desired_goal"] = goals_tensor
        return GoalReplaySamples(
            observations=observations,
            actions=to_torch(self._actions[slots].reshape(-1, 1)),
            next_observations=next_observations,
            dones=to_torch(self._terminated[slots].reshape(-1, 1)),
            rewards=to_torch(rewards.reshape(-1, 1)),
            mc_returns=None if mc_returns is None else to_torch(mc_returns.reshape(-1, 1)),
            goal_sources=th.from_numpy(sources),
        )

    def _tensor(self, array: np.ndarray) -> th.Tensor:
        """Tensor on ``self.device`` sharing memory with ``array`` on the CPU.

        Every array passed here is a fresh gather, so sharing is safe; ``from_numpy`` costs about half
        of SB3's ``to_torch`` (``as_tensor``), which adds up over the ten tensors of a batch.
        """
        return th.from_numpy(array).to(self.device)

    def _rewards(
        self, state_slots: np.ndarray, goals: np.ndarray, goal_keys: np.ndarray | None
    ) -> np.ndarray:
        """Float32 rewards of reaching the states in ``state_slots`` for ``goals`` (and their keys).

        ``goals`` and ``goal_keys`` broadcast against ``state_slots``: one goal per batch row, shared by
        the row's whole horizon when computing returns.
        """
        if goal_keys is not None:
            return (self._achieved_key[state_slots] == goal_keys).astype(np.float32)
        achieved = self._field("achieved_goal")[state_slots]
        goals = np.broadcast_to(goals, achieved.shape)
        return np.asarray(self._compute_reward(achieved, goals, None), dtype=np.float32)
