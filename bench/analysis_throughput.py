"""Throughput of the support diagnostics: key packing, membership, exact planning, tracker overhead.

On 5x5 grids with 3 boxes (the Few-to-Many set-up): state keys packed per second from observations,
membership queries per second against a training-sized support index, optimal plan lengths solved per
second, and the cost of :class:`analysis.SupportTracker` during a short ``learn()`` of SB3's stock DQN
on ``BoxMovingVecEnv`` (the time spent inside the tracker, and the wall-clock difference with vs
without it, both as a fraction of the run without it).

Run: ``python bench/analysis_throughput.py``
"""

from __future__ import annotations

import time

import numpy as np
from stable_baselines3 import DQN

from analysis import SupportIndex, SupportTracker, optimal_lengths, state_keys
from envs import BoxMovingVecEnv, make_task

TASK = make_task("few_to_many", 5, 3, 1)
N_ENVS, N_STEPS = 1024, 1000  # 1M observations of random play
DQN_ENVS, DQN_STEPS, REPEATS = 16, 20_000, 3


def random_play(n_envs: int, n_steps: int) -> np.ndarray:
    core = TASK.train.make_core(n_envs, seed=0)
    core.reset()
    rng = np.random.default_rng(0)
    return np.stack([core.step_autoreset(rng.integers(0, 6, n_envs)).observation for _ in range(n_steps)])


def best_rate(n_items: int, fn, repeats: int = 5) -> float:
    """Items per second of the fastest of ``repeats`` calls (the least disturbed by other load)."""
    fn()
    best = min(_timed(fn) for _ in range(repeats))
    return n_items / best


def _timed(fn) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


class TimedTracker(SupportTracker):
    """The tracker, with the time spent in its hooks accumulated."""

    elapsed = 0.0

    def _on_training_start(self) -> None:
        start = time.perf_counter()
        super()._on_training_start()
        self.elapsed += time.perf_counter() - start

    def _on_step(self) -> bool:
        start = time.perf_counter()
        result = super()._on_step()
        self.elapsed += time.perf_counter() - start
        return result

    def _on_training_end(self) -> None:
        start = time.perf_counter()
        super()._on_training_end()
        self.elapsed += time.perf_counter() - start


def learn_seconds(tracker: SupportTracker | None) -> float:
    env = BoxMovingVecEnv(DQN_ENVS, seed=0, **TASK.env_kwargs("train"))
    model = DQN("MultiInputPolicy", env, buffer_size=20_000, learning_starts=1_000, seed=0)
    start = time.perf_counter()
    model.learn(DQN_STEPS, callback=tracker)
    return time.perf_counter() - start


def main() -> None:
    obs = random_play(N_ENVS, N_STEPS).reshape(-1, 25)
    rate = best_rate(len(obs), lambda: state_keys(obs))
    print(f"state keys packed:      {rate / 1e6:6.2f} M observations/s")

    support = SupportIndex(5)
    support.add(obs)
    keys = state_keys(random_play(N_ENVS // 4, N_STEPS).reshape(-1, 25))
    rate = best_rate(len(keys), lambda: support.states.contains(keys))
    print(f"membership queries:     {rate / 1e6:6.2f} M keys/s against {len(support)} distinct states")
    rate = best_rate(len(obs), lambda: support.contains(obs), repeats=3)
    print(f"membership from obs:    {rate / 1e6:6.2f} M observations/s (packing included)")

    core = TASK.test.make_core(20_000, seed=1)
    core.reset()
    grids = core.grids()
    rate = best_rate(len(grids), lambda: optimal_lengths(grids), repeats=3)
    print(f"optimal solves (5x5, 3 boxes): {rate:,.0f} /s")

    without, with_tracker, inside = [], [], []
    for _ in range(REPEATS):  # interleaved, so slow phases of the machine hit both alike
        without.append(learn_seconds(None))
        tracker = TimedTracker()
        with_tracker.append(learn_seconds(tracker))
        inside.append(tracker.elapsed)
    base = min(without)
    print(f"DQN learn({DQN_STEPS}) on {DQN_ENVS} envs: {base:.2f} s without tracker, "
          f"{min(with_tracker):.2f} s with")
    print(f"tracker overhead:       {min(inside) / base:6.2%} of learn() inside the tracker, "
          f"{(min(with_tracker) - base) / base:+6.2%} wall clock ({len(tracker.support)} states recorded)")


if __name__ == "__main__":
    main()
