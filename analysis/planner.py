"""Exact optimal plans of box-moving episodes, and the breadth-first search that certifies them.

Why a closed form exists: the grid has no walls and boxes never block the agent, so walking from cell
``u`` to cell ``v`` costs their Manhattan distance whatever the layout. A plan is therefore a tour of
*transfers* (walk to a box, pick it up: +1, walk to an empty cell, put it down: +1), and the goal is
the box *set*, so boxes are interchangeable. Every box off a target must be picked up, and every empty
target must receive a box. The planner takes the cheapest tour that moves exactly those boxes, each
straight onto an empty target: minimum over the order of the pick-ups and the box-to-target
assignment (all permutations, vectorised over instances), plus one put-down first when the agent
starts carrying a box. Boxes already on a target stay.

Exactness is verified, not proven: dropping a box half-way, or moving a box off a target to refill
that target later, could in principle shorten a tour; each such detour costs two extra actions, and
no case where one pays off has been found. The planner agrees with plain breadth-first search over the
full state space (:func:`bfs_lengths`, expanded through :class:`envs.core.BoxMovingCore`) on every
state (boxes on or off targets, carrying or not) of every target set of 2x2 grids with 1 and 2
boxes, 3x3 grids with 1 to 6 boxes and 4x4 grids with 1 to 3 boxes, and on every state of sampled
target sets of 4x4 with 4 and 5 boxes, 5x5 with 2 and 3 boxes and 6x6 with 2 and 3 boxes; it also
reproduces the 300 optimal lengths recorded from the paper's implementation.
``tests/test_analysis_planner.py`` re-checks a subset.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache
from itertools import permutations
from typing import NamedTuple

import numpy as np

from envs.codes import N_ACTIONS, Action, decode
from envs.core import BoxMovingCore
from envs.generators import DefaultGenerator, Layout
from envs.keys import sorted_contains, state_keys, tagged_keys

# Which optimal plan the planner picks among equals (rows before columns, the first best tour of the
# enumeration): datasets record it, so a change of that choice must bump it.
PLANNER_VERSION = 1
# Observation code of the agent's cell, indexed [box on the cell, carrying].
_AGENT_CELL_CODE = np.array([[3, 4], [5, 11]], dtype=np.uint8)
# Tours enumerate (pick-up order) x (assignment) permutations: (k!)^2 per instance, ~14k at k = 5.
MAX_MOVING_BOXES = 5
# Instances solved per vectorised block, so the (block, orders, assignments) cost tensor stays small.
_BLOCK_COMBINATIONS = 4_000_000


class Problem(NamedTuple):
    """Factored start states and goals of E instances (what the planner and the searches take)."""

    box: np.ndarray  # (E, C) bool, boxes on the grid
    target: np.ndarray  # (E, C) bool, the goal's box layout
    agent: np.ndarray  # (E,) int64
    carrying: np.ndarray  # (E,) bool

    @property
    def grid_size(self) -> int:
        return int(round(self.box.shape[1] ** 0.5))

    def observations(self) -> np.ndarray:
        """Observations (E, C) uint8 of the states (targets are not part of them)."""
        obs = self.box.astype(np.uint8)
        rows = np.arange(len(obs))
        obs[rows, self.agent] = _AGENT_CELL_CODE[obs[rows, self.agent], self.carrying.astype(np.intp)]
        return obs


class Plans(NamedTuple):
    """Optimal lengths and one optimal action sequence per instance."""

    lengths: np.ndarray  # (E,) int64
    actions: np.ndarray  # (E, max length) int8, padded with -1 (the golden file's convention)


def problem_from_grids(grids: np.ndarray) -> Problem:
    """Problems of code grids ``(E, N, N)`` with targets (as recorded, or ``Rollouts.init_grids``)."""
    grids = np.asarray(grids)
    if grids.ndim != 3 or grids.shape[1] != grids.shape[2]:
        raise ValueError(f"grids must have shape (E, N, N), got {grids.shape}")
    factored = decode(grids)
    return _checked(Problem(factored.box, factored.target, factored.agent.astype(np.int64),
                            factored.carrying))


def problem_from_observations(observations: np.ndarray, goals: np.ndarray) -> Problem:
    """Problems of observations ``(E, C)`` and goal observations ``(E, C)`` (targets = goal's boxes)."""
    observations, goals = np.asarray(observations), np.asarray(goals)
    if observations.ndim != 2 or observations.shape != goals.shape:
        raise ValueError(f"observations and goals must both have shape (E, C), got {observations.shape} "
                         f"and {goals.shape}")
    size = int(round(observations.shape[1] ** 0.5))
    state = decode(observations.reshape(-1, size, size))
    target = decode(goals.reshape(-1, size, size)).box
    return _checked(Problem(state.box, target, state.agent.astype(np.int64), state.carrying))


def _checked(problem: Problem) -> Problem:
    n_box = problem.box.sum(axis=1) + problem.carrying
    n_target = problem.target.sum(axis=1)
    if np.any(n_box != n_target):
        bad = np.flatnonzero(n_box != n_target)[:5].tolist()
        raise ValueError(f"every instance needs as many boxes (on the grid or carried) as targets; "
                         f"instances {bad} differ")
    return problem


@cache
def manhattan(grid_size: int) -> np.ndarray:
    """Walking distances between all cells, (C, C) int64 (no walls: Manhattan distance)."""
    rows, cols = np.divmod(np.arange(grid_size**2), grid_size)
    return np.abs(rows[:, None] - rows[None, :]) + np.abs(cols[:, None] - cols[None, :])


@cache
def _permutations(k: int) -> np.ndarray:
    """All orders of ``k`` items, (k!, k) (one empty order for k = 0)."""
    orders = list(permutations(range(k)))
    return np.array(orders, dtype=np.intp).reshape(len(orders), k)


# ---------------------------------------------------------------------------------- planner
def _cells(mask: np.ndarray, k: int) -> np.ndarray:
    """Cell indices ``(E, k)`` of a mask with exactly ``k`` set cells per row (row-major order)."""
    return np.nonzero(mask)[1].reshape(len(mask), k)


def _best_tours(dist: np.ndarray, agent: np.ndarray, sources: np.ndarray, sinks: np.ndarray,
                carrying: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cheapest walk, pick-up order and assignment of instances sharing (k, carrying).

    Not carrying, the tour is ``agent, s[o0], t[a0], s[o1], t[a1], ...``; carrying, it starts with a
    put-down: ``agent, t[a0], s[o0], t[a1], s[o1], t[a2], ...``. Returns the walking distance (the
    actions are added by the caller) and the best order and assignment per instance.
    """
    k = sources.shape[1]
    orders, assigns = _permutations(k), _permutations(k + carrying)
    pair = dist[sources[:, :, None], sinks[:, None, :]]  # (G, k, k + carrying) source-sink walks
    if carrying:
        walk = dist[agent[:, None], sinks[:, assigns[:, 0]]][:, None, :]
        for i in range(k):
            walk = walk + pair[:, orders[:, i, None], assigns[None, :, i]]
            walk = walk + pair[:, orders[:, i, None], assigns[None, :, i + 1]]
    else:
        walk = dist[agent[:, None], sources[:, orders[:, 0]]][:, :, None]
        for i in range(k):
            walk = walk + pair[:, orders[:, i, None], assigns[None, :, i]]
            if i + 1 < k:
                walk = walk + pair[:, orders[:, i + 1, None], assigns[None, :, i]]
    flat = walk.reshape(len(walk), -1)
    best = flat.argmin(axis=1)
    order_index, assign_index = np.divmod(best, len(assigns))
    return flat[np.arange(len(flat)), best], orders[order_index], assigns[assign_index]


def _solve(problem: Problem, with_routes: bool) -> tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
    """Optimal lengths (E,) and, if asked, routes: per group (instance rows, cells visited (G, R))."""
    box, target, agent, carrying = problem
    dist = manhattan(problem.grid_size)
    off_target = box & ~target
    n_sources = off_target.sum(axis=1)
    if n_sources.max(initial=0) > MAX_MOVING_BOXES:
        raise ValueError(f"the planner enumerates pick-up orders: at most MAX_MOVING_BOXES="
                         f"{MAX_MOVING_BOXES} boxes off target are supported, got {n_sources.max()}")
    lengths = np.zeros(len(box), dtype=np.int64)
    routes: list[tuple[np.ndarray, np.ndarray]] = []
    for k in np.unique(n_sources):
        for carry in (False, True):
            rows = np.flatnonzero((n_sources == k) & (carrying == carry))
            if len(rows) == 0 or (k == 0 and not carry):
                continue
            n_combinations = len(_permutations(k)) * len(_permutations(k + carry))
            block = max(1, _BLOCK_COMBINATIONS // n_combinations)
            for start in range(0, len(rows), block):
                part = rows[start: start + block]
                sources = _cells(off_target[part], k)
                sinks = _cells(target[part] & ~box[part], k + carry)
                walk, order, assign = _best_tours(dist, agent[part], sources, sinks, carry)
                lengths[part] = walk + 2 * k + carry
                if with_routes:
                    routes.append((part, _route(agent[part], sources, sinks, order, assign, carry)))
    return lengths, routes


def _route(agent: np.ndarray, sources: np.ndarray, sinks: np.ndarray, order: np.ndarray,
           assign: np.ndarray, carrying: bool) -> np.ndarray:
    """Cells of the tour ``(G, 1 + 2k + carrying)``: the start, then alternating put/pick cells."""
    picks = np.take_along_axis(sources, order, axis=1)
    puts = np.take_along_axis(sinks, assign, axis=1)
    k = picks.shape[1]
    route = np.empty((len(agent), 1 + 2 * k + carrying), dtype=np.int64)
    route[:, 0] = agent
    first_pick = 1 + carrying
    route[:, first_pick::2] = picks
    route[:, 1 + (not carrying)::2] = puts
    return route


def _route_actions(routes: np.ndarray, carrying: bool, grid_size: int) -> tuple[np.ndarray, np.ndarray]:
    """Flat actions and per-instance lengths of routes: per leg vertical, horizontal moves, then the event.

    Built with one ``np.repeat`` over all legs of all instances, not a loop over steps.
    """
    rows, cols = np.divmod(routes, grid_size)
    d_row, d_col = np.diff(rows, axis=1), np.diff(cols, axis=1)
    n_legs = d_row.shape[1]
    # Events alternate pick / put, starting with a put when the agent starts carrying.
    event = np.where((np.arange(n_legs) + carrying) % 2 == 0, Action.PICK_UP, Action.PUT_DOWN)
    codes = np.stack([np.where(d_row > 0, Action.DOWN, Action.UP),
                      np.where(d_col > 0, Action.RIGHT, Action.LEFT),
                      np.broadcast_to(event, d_row.shape)], axis=2)
    counts = np.stack([np.abs(d_row), np.abs(d_col), np.ones_like(d_row)], axis=2)
    actions = np.repeat(codes.reshape(-1), counts.reshape(-1)).astype(np.int8)
    return actions, counts.reshape(len(routes), -1).sum(axis=1)


def optimal_lengths(grids: np.ndarray) -> np.ndarray:
    """Minimal number of steps to the goal of every code grid ``(E, N, N)`` (targets included)."""
    return _solve(problem_from_grids(grids), with_routes=False)[0]


def optimal_lengths_from(observations: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """Minimal number of steps from observations ``(E, C)`` to the box layouts of goals ``(E, C)``."""
    return _solve(problem_from_observations(observations, goals), with_routes=False)[0]


def solve(problem: Problem) -> np.ndarray:
    """Optimal lengths of factored problems (the entry point of the searches in this package)."""
    return _solve(_checked(problem), with_routes=False)[0]


def optimal_plans(grids: np.ndarray) -> Plans:
    """Optimal lengths and one optimal action sequence per code grid ``(E, N, N)``.

    Each plan walks rows first, then columns, between its pick-up and put-down cells; executed from
    the grid it reaches the goal exactly at its last action.
    """
    return _plans(problem_from_grids(grids))


def optimal_plans_from(observations: np.ndarray, goals: np.ndarray) -> Plans:
    """:func:`optimal_plans` from observations ``(E, C)`` and goal observations ``(E, C)``."""
    return _plans(problem_from_observations(observations, goals))


def _plans(problem: Problem) -> Plans:
    lengths, routes = _solve(problem, with_routes=True)
    actions = np.full((len(lengths), int(lengths.max(initial=0))), -1, dtype=np.int8)
    for rows, route in routes:
        flat, counts = _route_actions(route, bool(problem.carrying[rows[0]]), problem.grid_size)
        ends = np.cumsum(counts)
        owner = np.repeat(np.arange(len(rows)), counts)
        position = np.arange(len(flat)) - np.repeat(ends - counts, counts)
        actions[rows[owner], position] = flat
    return Plans(lengths, actions)


# ------------------------------------------------------------------- batched state-space search
class Successors(NamedTuple):
    """The six successors of every state of a batch, in state-major order ``(6F, ...)``."""

    observation: np.ndarray  # (6F, C) uint8
    box: np.ndarray  # (6F, C) bool
    agent: np.ndarray  # (6F,) int64
    carrying: np.ndarray  # (6F,) bool
    success: np.ndarray  # (6F,) bool, box layout equals the target layout and not carrying
    left_region: np.ndarray  # (6F,) bool, agent outside ``allowed`` (all False without a region)


def successors(problem: Problem, allowed: np.ndarray | None = None) -> Successors:
    """Apply every action to every state, as one batched step of :class:`envs.core.BoxMovingCore`.

    Going through the env core (rather than re-implementing the dynamics) is what makes a search
    built on it an independent check of the planner.
    """
    n, size = len(problem.box), problem.grid_size
    if n == 0:
        empty = np.zeros((0, size * size), dtype=bool)
        return Successors(empty.astype(np.uint8), empty, np.zeros(0, np.int64), np.zeros(0, bool),
                          np.zeros(0, bool), np.zeros(0, bool))
    n_actions = N_ACTIONS * n
    core = BoxMovingCore(n_actions, DefaultGenerator(size))
    rows = np.arange(n_actions)
    region = None if allowed is None else np.repeat(allowed, N_ACTIONS, axis=0)
    box, target, agent, carrying = (np.repeat(field, N_ACTIONS, axis=0) for field in problem)
    core.load(rows, Layout(box, target, agent, region), carrying)
    result = core.step(np.tile(np.arange(N_ACTIONS), n))
    left = np.zeros(n_actions, dtype=bool) if region is None else ~region[rows, core.agent]
    return Successors(core.observation(), core.box.copy(), core.agent.copy(), core.carrying.copy(),
                      result.success, left)


def _solved(problem: Problem) -> np.ndarray:
    return np.all(problem.box == problem.target, axis=1) & ~problem.carrying


def bfs_lengths(grids: np.ndarray, max_depth: int = 200) -> np.ndarray:
    """Minimal number of steps to the goal by breadth-first search over the full state space.

    All instances are searched at once: the frontier of every instance is expanded as one batch
    through the env core, and visited states are kept as sorted (instance, state) keys. Exponential in
    the number of boxes: meant for certifying the planner on small grids. Returns -1 where no
    solution is found within ``max_depth`` steps.
    """
    problem = problem_from_grids(grids)
    size, n = problem.grid_size, len(problem.box)
    lengths = np.where(_solved(problem), 0, -1).astype(np.int64)
    instance = np.flatnonzero(lengths < 0)
    front = Problem(*(field[instance] for field in problem))
    visited = np.sort(tagged_keys(instance, state_keys(front.observations(), size), size, n))
    for depth in range(1, max_depth + 1):
        if len(instance) == 0:
            break
        succ = successors(front)
        owner = np.repeat(instance, N_ACTIONS)
        lengths[np.unique(owner[succ.success])] = depth
        open_rows = np.flatnonzero(lengths[owner] < 0)
        keys = tagged_keys(owner[open_rows], state_keys(succ.observation[open_rows], size), size, n)
        keys, first = np.unique(keys, return_index=True)
        fresh = ~sorted_contains(visited, keys)
        visited = np.sort(np.concatenate([visited, keys[fresh]]))
        rows = open_rows[first[fresh]]
        instance = owner[rows]
        front = Problem(succ.box[rows], problem.target[instance], succ.agent[rows], succ.carrying[rows])
    return lengths


def optimal_path_within(grids: np.ndarray, allowed: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """Whether some optimal plan of each grid visits only states whose key ``allowed(keys)`` accepts.

    Breadth-first search over allowed states, pruned to states on optimal paths: a successor at depth
    ``d + 1`` is kept only if its distance to the goal (the planner's) is ``L* - d - 1``. The pruning
    is as exact as the planner (see the module docstring for how that is verified), and it keeps the
    search to the (small) union of optimal paths, so it runs on any grid the planner handles, where a
    plain search restricted to allowed states would enumerate them all. All instances are searched as
    one batch.
    """
    problem = problem_from_grids(grids)
    size, n = problem.grid_size, len(problem.box)
    optimal = solve(problem)
    ok = np.zeros(n, dtype=bool)
    instance = np.flatnonzero(allowed(state_keys(problem.observations(), size)))
    ok[instance[optimal[instance] == 0]] = True
    instance = instance[optimal[instance] > 0]
    front = Problem(*(field[instance] for field in problem))
    depth = 0
    while len(instance):
        succ = successors(front)
        owner = np.repeat(instance, N_ACTIONS)
        depth += 1
        keys = state_keys(succ.observation, size)
        candidate = Problem(succ.box, problem.target[owner], succ.agent, succ.carrying)
        on_path = (solve(candidate) == optimal[owner] - depth) & allowed(keys)
        ok[np.unique(owner[on_path & (optimal[owner] == depth)])] = True
        rows = np.flatnonzero(on_path & (optimal[owner] > depth))
        _, first = np.unique(tagged_keys(owner[rows], keys[rows], size, n), return_index=True)
        rows = rows[first]
        instance = owner[rows]
        front = Problem(succ.box[rows], problem.target[instance], succ.agent[rows], succ.carrying[rows])
    return ok
