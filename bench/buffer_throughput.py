"""Throughput of the goal-relabeling replay buffer, the hot path of training.

Fills a buffer of 256 env columns x 1000 slots of 5x5 grids with episodes of length 100 (ends staggered
across columns, as in a real vec env), then reports the median time of ``add`` (one vec-env step) and of
``sample(256)`` with the future + random mixture, with and without Monte-Carlo returns, for both the
``goal_key`` fast path and the ``compute_reward`` fallback.

Run: ``python bench/buffer_throughput.py``
"""

from __future__ import annotations

import time

import numpy as np
import torch as th
from gymnasium import spaces

from envs.config import compute_reward, goal_key
from sb3_stitch.common.buffers import GoalRelabelingReplayBuffer

N_ENVS, N_SLOTS, N_CELLS, EPISODE_LENGTH, BATCH_SIZE = 256, 1000, 25, 100, 256
MIXTURE = {"future": 0.5, "random": 0.5}


def make_buffer(use_key: bool, mc_returns: bool) -> GoalRelabelingReplayBuffer:
    cell = spaces.Box(0, 11, (N_CELLS,), np.uint8)
    space = spaces.Dict({"observation": cell, "achieved_goal": cell, "desired_goal": cell})
    return GoalRelabelingReplayBuffer(
        N_ENVS * N_SLOTS, space, spaces.Discrete(6), device="cpu", n_envs=N_ENVS,
        compute_reward=compute_reward, goal_key=goal_key if use_key else None,
        goal_mixture=MIXTURE, gamma=0.99, compute_mc_returns=mc_returns,
    )


def make_steps(n_steps: int, rng: np.random.Generator) -> list[tuple]:
    """Pre-built ``add`` arguments, so that the timing covers the buffer only."""
    grids = rng.integers(0, 12, (n_steps + 1, N_ENVS, N_CELLS), dtype=np.uint8)
    goals = rng.integers(0, 12, (N_ENVS, N_CELLS), dtype=np.uint8)
    phase = rng.integers(0, EPISODE_LENGTH, N_ENVS)
    infos = [{"TimeLimit.truncated": True} for _ in range(N_ENVS)]
    steps = []
    for t in range(n_steps):
        obs = {"observation": grids[t], "achieved_goal": grids[t], "desired_goal": goals}
        nxt = {"observation": grids[t + 1], "achieved_goal": grids[t + 1], "desired_goal": goals}
        done = (t + phase) % EPISODE_LENGTH == EPISODE_LENGTH - 1
        steps.append((obs, nxt, rng.integers(0, 6, N_ENVS), np.zeros(N_ENVS, np.float32), done, infos))
    return steps


def median_us(fn, n_calls: int) -> float:
    times = []
    for _ in range(n_calls):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1e6 * float(np.median(times))


def main() -> None:
    th.set_num_threads(1)
    rng = np.random.default_rng(0)
    steps = make_steps(N_SLOTS + 200, rng)
    print(f"buffer: {N_ENVS} envs x {N_SLOTS} slots, {N_CELLS} cells, episodes of {EPISODE_LENGTH} steps, "
          f"mixture {MIXTURE}, batch {BATCH_SIZE}")
    for use_key in (True, False):
        path = "goal_key" if use_key else "compute_reward"
        buffer = make_buffer(use_key, mc_returns=False)
        for args in steps[:N_SLOTS]:
            buffer.add(*args)
        extra = iter(steps[N_SLOTS:])
        add_us = median_us(lambda: buffer.add(*next(extra)), 200)
        print(f"[{path:>14}] add ({N_ENVS} envs): {add_us:8.1f} us")
        for mc_returns in (False, True):
            buffer.compute_mc_returns = mc_returns
            sample_us = median_us(lambda: buffer.sample(BATCH_SIZE), 300 if use_key else 30)
            print(f"[{path:>14}] sample({BATCH_SIZE}), mc_returns={mc_returns!s:>5}: {sample_us:8.1f} us")


if __name__ == "__main__":
    main()
