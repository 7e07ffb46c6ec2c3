"""Support and optimality measures of a training run and its test rollouts.

- coverage: the fraction of the states the training distribution can reach that training visited;
- off-support: where test rollouts leave the training support, and how success differs when they do;
- the (state, goal) view: test pairs whose start and goal were each seen in training, never together;
- closed vs open (the paper's "Interpreting setups difficulty"): a test episode is *closed* when some
  optimal solution stays on the training support, and a set-up is labelled closed when at least
  ``CLOSED_THRESHOLD`` of its test episodes are;
- optimality: steps to first success over the optimal length, and how well a critic ranks states by
  their exact distance to the goal.
"""

from __future__ import annotations

from itertools import combinations
from math import comb
from typing import NamedTuple

import numpy as np
import pandas as pd
from scipy.stats import spearmanr

from analysis.planner import Problem, optimal_lengths, optimal_lengths_from, optimal_path_within, successors
from envs.codes import HAS_TARGET, N_ACTIONS
from envs.config import EnvConfig
from envs.generators import QUARTER_PAIRS, DefaultGenerator, QuartersGenerator
from envs.keys import box_counts, sorted_contains, state_keys, tagged_keys
from envs.validation import check_positive_int
from sb3_stitch.common.rollouts import Rollouts
from sb3_stitch.common.support import SupportIndex

# A set-up is "closed" when at least this fraction of its test episodes has an optimal solution on the
# training support. Not 1.0: with finite training data a handful of unlucky episodes should not flip
# a set-up whose solutions are essentially all on support; 0.95 tolerates 1 in 20.
CLOSED_THRESHOLD = 0.95
# Enumerating reachable states is refused when the state space (its closed-form size) exceeds this.
MAX_ENUMERATED_STATES = 5_000_000


# ------------------------------------------------------------------------------------ coverage
class Coverage(NamedTuple):
    n_visited: int  # reachable states visited in training
    n_reachable: int  # states the training generator (and its filter) can reach
    fraction: float


def state_count(grid_size: int, n_boxes_min: int, n_boxes_max: int) -> int:
    """Number of states with ``n_boxes_min..n_boxes_max`` boxes, carried box included.

    With ``n`` boxes on ``C = N * N`` cells: the agent is on any of the ``C`` cells, and either all
    ``n`` boxes lie on the grid (``comb(C, n)`` layouts) or it carries one (``comb(C, n - 1)``).
    """
    cells = grid_size**2
    return sum(cells * (comb(cells, n) + comb(cells, n - 1)) for n in range(n_boxes_min, n_boxes_max + 1))


def _box_range(config: EnvConfig) -> tuple[int, int]:
    level = config.level
    if isinstance(level, QuartersGenerator):
        return level.n_boxes, level.n_boxes
    return level.n_boxes_min, level.n_boxes_max


def _closed_form(config: EnvConfig) -> bool:
    """The default generator starts from every layout with ``n`` boxes (agent anywhere), and every
    carrying state is one pick-up (plus at most one move onto a box) away: with two steps per episode,
    every state is reachable and the count is :func:`state_count`."""
    return isinstance(config.level, DefaultGenerator) and config.episode_length >= 2


def reachable_state_count(config: EnvConfig, max_states: int = MAX_ENUMERATED_STATES) -> int:
    """Number of states the episodes of ``config`` can visit.

    The closed form :func:`state_count` for the default generator; Quarters episodes are confined by
    their start quarter, region filter and horizon, so their states are enumerated
    (:func:`reachable_states`).
    """
    if _closed_form(config):
        return state_count(config.grid_size, *_box_range(config))
    return len(reachable_states(config, max_states))


def _layouts(cells: np.ndarray, n_boxes: int, n_cells: int) -> np.ndarray:
    """Every layout of ``n_boxes`` boxes on ``cells``, (K, n_cells) bool."""
    chosen = np.array(list(combinations(cells.tolist(), n_boxes)), dtype=np.intp)
    box = np.zeros((len(chosen), n_cells), dtype=bool)
    box[np.arange(len(chosen))[:, None], chosen] = True
    return box


def _start_states(config: EnvConfig) -> tuple[Problem, np.ndarray, np.ndarray | None]:
    """Every possible start state of ``config``: states, their region index, the region masks.

    Quarters: per (box quarter, target quarter) pair, the box layouts and agent cells of the box
    quarter; pairs sharing a bounding rectangle share a region. Default: every layout and agent cell.
    Targets do not change the dynamics, so the problems' targets are placeholders (the boxes).
    """
    level, n_cells = config.level, config.grid_size**2
    groups: list[tuple[np.ndarray, np.ndarray, int]] = []  # (layouts, agent cells, region)
    regions = None
    if isinstance(level, QuartersGenerator):
        quarters = level.quarter_cells()
        pairs = QUARTER_PAIRS[level.pairs]
        region_of = np.zeros(len(pairs), dtype=np.int64)
        if level.filter_region:
            regions, region_of = np.unique(level.region_masks(), axis=0, return_inverse=True)
        for pair, (box_quarter, _) in enumerate(pairs):
            groups.append((_layouts(quarters[box_quarter], level.n_boxes, n_cells), quarters[box_quarter],
                           int(region_of.reshape(-1)[pair])))
    else:
        for n in range(level.n_boxes_min, level.n_boxes_max + 1):
            groups.append((_layouts(np.arange(n_cells), n, n_cells), np.arange(n_cells), 0))
    box = np.concatenate([np.repeat(layouts, len(agents), axis=0) for layouts, agents, _ in groups])
    agent = np.concatenate([np.tile(agents, len(layouts)) for layouts, agents, _ in groups]).astype(np.int64)
    region = np.concatenate([np.full(len(layouts) * len(agents), r) for layouts, agents, r in groups])
    return Problem(box, box, agent, np.zeros(len(box), dtype=bool)), region, regions


def reachable_states(config: EnvConfig, max_states: int = MAX_ENUMERATED_STATES) -> np.ndarray:
    """Sorted state keys of every state an episode of ``config`` can observe.

    Breadth-first search through the env core from every possible start state, ``episode_length``
    steps deep, per allowed region: a step that leaves the region is observed (it is the episode's
    terminal observation) but not expanded. Exponential in the number of boxes, so refused when the
    closed-form size of the state space exceeds ``max_states``; ``terminate_on_success`` is refused
    too (states past a success would depend on the targets, which the state keys leave out).
    """
    if config.terminate_on_success:
        raise ValueError("reachable_states enumerates episodes without their targets; "
                         "terminate_on_success must be False")
    bound = state_count(config.grid_size, *_box_range(config))
    if bound > max_states:
        raise ValueError(f"enumerating the states of grid_size={config.grid_size} with {_box_range(config)} "
                         f"boxes could visit {bound} states, above max_states={max_states}")
    size = config.grid_size
    front, region, regions = _start_states(config)
    n_regions = int(region.max(initial=0)) + 1
    keys = state_keys(front.observations(), size)
    _, first = np.unique(tagged_keys(region, keys, size, n_regions), return_index=True)
    front, region = Problem(*(field[first] for field in front)), region[first]
    visited = np.sort(tagged_keys(region, keys[first], size, n_regions))
    seen = [keys[first]]
    for _ in range(config.episode_length):
        if len(region) == 0:
            break
        succ = successors(front, None if regions is None else regions[region])
        owner = np.repeat(region, N_ACTIONS)
        plain = state_keys(succ.observation, size)
        tagged, first = np.unique(tagged_keys(owner, plain, size, n_regions), return_index=True)
        fresh = ~sorted_contains(visited, tagged)
        visited = np.sort(np.concatenate([visited, tagged[fresh]]))
        seen.append(plain[first[fresh]])
        rows = first[fresh][~succ.left_region[first[fresh]]]
        region = owner[rows]
        # Targets are placeholders again (the boxes): only the dynamics matter here.
        front = Problem(succ.box[rows], succ.box[rows], succ.agent[rows], succ.carrying[rows])
    return np.unique(np.concatenate(seen))


def coverage(support: SupportIndex, config: EnvConfig, max_states: int = MAX_ENUMERATED_STATES) -> Coverage:
    """Fraction of the states reachable under the training ``config`` that ``support`` visited."""
    _check_grid(support, config.grid_size)
    if _closed_form(config):
        low, high = _box_range(config)
        n_boxes = box_counts(support.states.keys, support.grid_size)
        n_visited = int(np.count_nonzero((n_boxes >= low) & (n_boxes <= high)))
        n_reachable = state_count(config.grid_size, low, high)
    else:
        reachable = reachable_states(config, max_states)
        n_visited, n_reachable = int(support.states.contains(reachable).sum()), len(reachable)
    return Coverage(n_visited, n_reachable, n_visited / n_reachable)


def _check_grid(support: SupportIndex, grid_size: int) -> None:
    if support.grid_size != grid_size:
        raise ValueError(f"the support index is of grid_size={support.grid_size}, the episodes of "
                         f"grid_size={grid_size}")


# --------------------------------------------------------------------------------- off-support
class OffSupport(NamedTuple):
    on_support: np.ndarray  # (E, T + 1) bool, per recorded state (after the end: the last state's)
    off_fraction: np.ndarray  # (E,) float, share of the episode's states off support
    first_off_step: np.ndarray  # (E,) int64, first state off support (0 = the start), -1 if none
    stayed: np.ndarray  # (E,) bool, the whole episode stayed on support
    success_stayed: float  # success rate of the episodes that stayed (nan if none)
    success_left: float  # success rate of the episodes that left (nan if none)


def _rate(values: np.ndarray) -> float:
    return float(values.mean()) if len(values) else float("nan")


def off_support(rollouts: Rollouts, support: SupportIndex) -> OffSupport:
    """Where test rollouts leave the training support, and their success with and without leaving."""
    _check_grid(support, rollouts.grid_size)
    on = support.contains(rollouts.states)
    inside = rollouts.step_mask()
    off = ~on & inside
    off_fraction = off.sum(axis=1) / inside.sum(axis=1)
    first_off = np.where(off.any(axis=1), off.argmax(axis=1), -1)
    stayed = ~off.any(axis=1)
    return OffSupport(on, off_fraction, first_off, stayed, _rate(rollouts.success[stayed]),
                      _rate(rollouts.success[~stayed]))


def episode_table(split: str, rollouts: Rollouts, off: OffSupport,
                  optimal_length: np.ndarray | None = None) -> pd.DataFrame:
    """One row per rolled-out episode of ``split``: success, first solved and first off-support steps.

    The per-episode table that run records (``episodes.csv``) and reports (``rollout_episodes.csv``)
    both write, so the two read back the same way. Columns: ``split``, ``episode`` (from 0),
    ``success`` (0/1, solved at the end), ``off_support_fraction`` (rounded to 4 decimals),
    ``first_off_step`` (the first state off support, 0 = the start; -1 if the episode stayed on support)
    and ``first_success_step`` (the first solved state on the same scale; -1 if never solved). Episodes
    run on after they are solved, so the two steps together say whether an episode left the support
    while solving or only afterwards. Given ``optimal_length`` (the planner's fewest steps from each
    start, e.g. :func:`analysis.planner.optimal_lengths` of ``rollouts.init_grids``), a last column
    ``optimal_length`` holds it: how long a task is, to compare splits whose tasks differ in length.
    """
    table = pd.DataFrame({"split": split, "episode": np.arange(len(rollouts.success)),
                          "success": np.asarray(rollouts.success).astype(int),
                          "off_support_fraction": np.round(off.off_fraction, 4),
                          "first_off_step": off.first_off_step,
                          "first_success_step": rollouts.first_success})
    if optimal_length is not None:
        table["optimal_length"] = np.asarray(optimal_length, dtype=np.int64)
    return table


def left_while_solving(first_off_step: np.ndarray, first_success_step: np.ndarray) -> np.ndarray:
    """Per episode, whether it left the training support before it was first solved.

    Episodes run on after the goal is reached, and an off-support visit after that cannot explain a
    failure to reach it. A solved state that is itself off support counts as leaving while solving, and
    so does any off-support visit of an episode never solved.

    Parameters
    ----------
    first_off_step, first_success_step : (E,) integer arrays
        The first state off support and the first solved state (0 = the start; -1 if none), as in
        :func:`episode_table`.
    """
    first_off, solved = np.asarray(first_off_step), np.asarray(first_success_step)
    return (first_off >= 0) & ~((solved >= 0) & (solved < first_off))


# The test episodes a record keeps whole, for pictures (the paper's figure ood_example): the first
# failure that left the support while solving, the first failure that did not (it stayed on the
# support, or left it only after solving the task and undoing it), and the first success that left it
# while solving. The two failure kinds split every failure, as the failure-causes figure does.
EXAMPLE_KINDS = ("failure_left", "failure_on_support", "success_left")
# The fields of each example (:func:`example_episodes`), which analysis.records.load_examples reads.
EXAMPLE_FIELDS = ("kind", "episode", "states", "on_support", "targets", "length", "first_off_step",
                  "first_success_step", "success")


def example_episodes(rollouts: Rollouts, off: OffSupport) -> dict[str, np.ndarray]:
    """The first episode of each of :data:`EXAMPLE_KINDS` (the kinds that occur), with what a picture needs.

    The first rather than a chosen one, so an example is a fact of the rollouts, not a pick.

    Returns
    -------
    dict of arrays, one row per example, keyed by :data:`EXAMPLE_FIELDS`:
        ``kind`` (str), ``episode`` (index among the rollouts), ``states`` (T + 1, C) uint8,
        ``on_support`` (T + 1,) bool, ``targets`` (C,) bool, ``length``, ``first_off_step``,
        ``first_success_step`` and ``success``.
    """
    success = np.asarray(rollouts.success, dtype=bool)
    left = left_while_solving(off.first_off_step, rollouts.first_success)
    masks = {"failure_left": ~success & left, "failure_on_support": ~success & ~left,
             "success_left": success & left}
    kinds = [kind for kind in EXAMPLE_KINDS if masks[kind].any()]
    episodes = np.array([int(np.argmax(masks[kind])) for kind in kinds], dtype=np.int64)
    targets = HAS_TARGET[rollouts.init_grids.reshape(rollouts.n_episodes, -1)]
    return {"kind": np.array(kinds, dtype=str), "episode": episodes,
            "states": rollouts.states[episodes], "on_support": off.on_support[episodes],
            "targets": targets[episodes], "length": rollouts.lengths[episodes],
            "first_off_step": off.first_off_step[episodes],
            "first_success_step": rollouts.first_success[episodes], "success": success[episodes]}


class PairNovelty(NamedTuple):
    start_seen: np.ndarray  # (E,) bool, the start state was visited in training
    goal_seen: np.ndarray  # (E,) bool, the goal's box layout was a training goal
    pair_seen: np.ndarray  # (E,) bool, the start was visited while pursuing that goal
    novel: np.ndarray  # (E,) bool, start and goal seen, never together: the stitching case
    novel_fraction: float


def pair_novelty(rollouts: Rollouts, support: SupportIndex) -> PairNovelty:
    """The (state, goal) view of test episodes; needs an index built with ``track_pairs=True``."""
    _check_grid(support, rollouts.grid_size)
    starts = rollouts.states[:, 0]
    start_seen = support.contains(starts)
    goal_seen = support.contains_goals(rollouts.goals)
    pair_seen = support.contains_pairs(starts, rollouts.goals)
    novel = start_seen & goal_seen & ~pair_seen
    return PairNovelty(start_seen, goal_seen, pair_seen, novel, float(novel.mean()))


# ------------------------------------------------------------------------------ closed vs open
class ClosedOpen(NamedTuple):
    closed: np.ndarray  # (E,) bool, some optimal solution of the episode stays on the support
    closed_fraction: float
    label: str  # "closed" or "open"
    threshold: float


def closed_vs_open(init_grids: np.ndarray, support: SupportIndex,
                   threshold: float = CLOSED_THRESHOLD) -> ClosedOpen:
    """Label a set-up from its test start grids ``(E, N, N)`` (e.g. ``Rollouts.init_grids``).

    An episode is closed when some optimal solution visits only training states (start and end
    included), decided exactly by :func:`analysis.planner.optimal_path_within`. The set-up is
    "closed" when at least ``threshold`` of its episodes are, else "open".
    """
    if not 0.0 < threshold <= 1.0:
        raise ValueError(f"threshold must be in (0, 1], got {threshold}")
    init_grids = np.asarray(init_grids)
    _check_grid(support, init_grids.shape[-1])
    closed = optimal_path_within(init_grids, support.states.contains)
    fraction = float(closed.mean())
    return ClosedOpen(closed, fraction, "closed" if fraction >= threshold else "open", threshold)


# ------------------------------------------------------------------------------------- loops
LOOP_WINDOW = 10  # steps at the end of an episode that must repeat for it to count as stuck


def ends_in_loop(rollouts: Rollouts, window: int = LOOP_WINDOW) -> np.ndarray:
    """Per episode, whether its last ``window`` states go round a fixed point or a two-state cycle.

    Each of those states equals the state two steps before it (a no-op repeated, e.g. picking up where
    there is no box, or two actions undoing each other). A deterministic policy in such a loop never
    leaves it, so a greedy policy that fails this way is stuck, not slow; Boltzmann sampling escapes it.
    An episode of fewer than ``window + 1`` steps never qualifies (its first two states have no state two
    steps before them).
    """
    check_positive_int(window=window)
    steps = np.arange(rollouts.states.shape[1])
    last = rollouts.lengths[:, None]
    in_window = (steps > last - window) & (steps <= last)  # the last ``window`` states of each episode
    repeats = np.zeros(rollouts.states.shape[:2], dtype=bool)
    repeats[:, 2:] = (rollouts.states[:, 2:] == rollouts.states[:, :-2]).all(axis=2)
    return (repeats | ~in_window).all(axis=1)


def failures_looping(rollouts: Rollouts, window: int = LOOP_WINDOW) -> float:
    """The share of the failed episodes that end in a loop (:func:`ends_in_loop`); nan without failures."""
    return _rate(ends_in_loop(rollouts, window)[~rollouts.success])


# ---------------------------------------------------------------------------------- optimality
def optimality_ratio(rollouts: Rollouts, optimal: np.ndarray | None = None) -> np.ndarray:
    """Steps to first success over the optimal length, per episode (>= 1; nan if never solved).

    ``optimal`` defaults to the planner's lengths of ``rollouts.init_grids``.
    """
    optimal = optimal_lengths(rollouts.init_grids) if optimal is None else np.asarray(optimal)
    if optimal.shape != rollouts.first_success.shape:
        raise ValueError(f"optimal must hold one length per episode {rollouts.first_success.shape}, "
                         f"got {optimal.shape}")
    solved = rollouts.first_success > 0
    return np.where(solved, rollouts.first_success / np.maximum(optimal, 1), np.nan)


def state_distances(rollouts: Rollouts) -> np.ndarray:
    """Exact steps to the goal of every recorded state, (E, T + 1) int64 (for critic diagnostics)."""
    e, t, c = rollouts.states.shape
    goals = np.repeat(rollouts.goals, t, axis=0)
    return optimal_lengths_from(rollouts.states.reshape(e * t, c), goals).reshape(e, t)


def visited_pairs(rollouts: Rollouts, n_pairs: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Up to ``n_pairs`` (state, goal) pairs drawn without replacement from the states the episodes
    visited, each with its episode's goal: where a critic's values are probed against the exact
    distance (states an agent reaches, on the split whose goals it was asked for)."""
    inside = rollouts.step_mask()
    goals = np.broadcast_to(rollouts.goals[:, None], rollouts.states.shape)[inside]
    pick = np.random.default_rng(seed).permutation(len(goals))[:n_pairs]
    return rollouts.states[inside][pick], goals[pick]


def critic_rank_correlation(values: np.ndarray, optimal_distances: np.ndarray) -> float:
    """Spearman rank correlation of critic values with minus the exact distances to the goal.

    1 means the critic orders states exactly as the optimal distance does (closer is better); it
    ignores the scale of the values, which differs between TD, MC and contrastive critics.
    """
    values = np.asarray(values, dtype=np.float64).reshape(-1)
    distances = np.asarray(optimal_distances).reshape(-1)
    if values.shape != distances.shape or len(values) < 2:
        raise ValueError(f"values and optimal_distances need the same number (>= 2) of entries, got "
                         f"{np.shape(values)} and {np.shape(optimal_distances)}")
    if not np.all(np.isfinite(values)):
        raise ValueError("values must be finite")
    return float(spearmanr(values, -distances).statistic)
