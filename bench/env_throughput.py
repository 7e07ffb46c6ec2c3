"""Env throughput: transitions/s of the batched core, the native VecEnv, the single env and DummyVecEnv.

5x5 grid, 3 boxes, uniformly random actions drawn before the timed loops. Rows:

- core: ``BoxMovingCore.step`` + ``observation()`` (no auto-reset, no infos): the ceiling; at one env
  it is what a single-env step cost when the single env went through the core's batched step;
- single env: ``gymnasium.make("BoxMoving-v0")`` (its wrappers included) stepped and reset by hand, as
  third-party code uses it; its scalar fast path must make a step at least 4x cheaper than the
  one-env core's;
- BoxMovingVecEnv: ``step`` with SB3 auto-reset and the infos a learner reads (those of ended envs);
- DummyVecEnv over the single ``BoxMovingEnv``: one Python call per env per step, so its cost per
  transition is flat in the number of envs (batching buys it nothing), which is the point of the
  comparison.

Each figure is the best of ``--repeats`` timed passes: the machine is shared, and the best pass is the
one least disturbed. The CPU-time rate (this process's CPU seconds) is printed beside the wall-clock
one; a large gap means other processes took the cores during the run. Targets on a 2-core machine:
core >= 10M/s and VecEnv >= 4M/s at 1024 envs, VecEnv >= 20x DummyVecEnv (wall clock), single env
>= 4x the one-env core.

    python bench/env_throughput.py [--repeats 3] [--quick]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import NamedTuple

import gymnasium as gym
import numpy as np
from rich.console import Console
from rich.table import Table
from stable_baselines3.common.vec_env import DummyVecEnv

from envs import BoxMovingEnv, BoxMovingVecEnv, EnvConfig

KWARGS = {"grid_size": 5, "n_boxes": 3}
BATCHED_SIZES = (256, 1024, 4096)
DUMMY_SIZES = (16, 256)
TARGETS = {"core": 10e6, "BoxMovingVecEnv": 4e6}  # transitions/s at 1024 envs
TARGET_RATIO = 20.0
SINGLE_TARGET_RATIO = 4.0  # single env / one-env core


class Row(NamedTuple):
    front: str
    n_envs: int
    wall: float  # transitions/s, wall clock
    cpu: float  # transitions/s, CPU time of this process


def best_rates(step: Callable[[np.ndarray], object], actions: np.ndarray,
               repeats: int) -> tuple[float, float]:
    """Best wall-clock and CPU-time transitions/s over ``repeats`` passes over ``actions`` (T, B)."""
    for warmup in actions[:5]:
        step(warmup)
    wall = cpu = 0.0
    for _ in range(repeats):
        start_wall, start_cpu = time.perf_counter(), time.process_time()
        for batch in actions:
            step(batch)
        wall = max(wall, actions.size / (time.perf_counter() - start_wall))
        cpu = max(cpu, actions.size / max(time.process_time() - start_cpu, 1e-9))
    return wall, cpu


def core_step(n_envs: int) -> Callable[[np.ndarray], object]:
    core = EnvConfig(**KWARGS).make_core(n_envs, seed=0)
    core.reset()

    def step(actions: np.ndarray) -> object:
        core.step(actions)
        return core.observation()

    return step


def vec_env_step(n_envs: int) -> Callable[[np.ndarray], object]:
    env = BoxMovingVecEnv(n_envs, seed=0, **KWARGS)
    env.reset()

    def step(actions: np.ndarray) -> object:
        obs, _, dones, infos = env.step(actions)
        return obs, [infos[i] for i in np.flatnonzero(dones)]  # what a learner reads

    return step


def single_step(n_envs: int) -> Callable[[np.ndarray], object]:
    assert n_envs == 1
    env = gym.make("BoxMoving-v0", **KWARGS)
    env.reset(seed=0)

    def step(actions: np.ndarray) -> object:
        result = env.step(actions[0])
        if result[2] or result[3]:
            env.reset()
        return result

    return step


def dummy_step(n_envs: int) -> Callable[[np.ndarray], object]:
    env = DummyVecEnv([lambda: BoxMovingEnv(**KWARGS)] * n_envs)
    env.seed(0)
    env.reset()
    return env.step


def measure(repeats: int, quick: bool) -> list[Row]:
    """One row per (front, n_envs); step counts keep each pass near 0.1-0.5 s."""
    rng = np.random.default_rng(0)
    batched_transitions, dummy_transitions = (200_000, 5_000) if quick else (2_000_000, 40_000)
    rows = []
    for name, build, sizes, budget in [
        ("core", core_step, (1,), dummy_transitions),
        ("core", core_step, BATCHED_SIZES, batched_transitions),
        ("BoxMovingVecEnv", vec_env_step, BATCHED_SIZES, batched_transitions),
        ("single env", single_step, (1,), dummy_transitions),
        ("DummyVecEnv", dummy_step, DUMMY_SIZES, dummy_transitions),
    ]:
        for n_envs in sizes:
            actions = rng.integers(0, 6, size=(max(20, budget // n_envs), n_envs))
            rows.append(Row(name, n_envs, *best_rates(build(n_envs), actions, repeats)))
    return rows


def report(rows: list[Row], repeats: int) -> None:
    console = Console()
    table = Table(title=f"Env throughput, 5x5 grid, 3 boxes, random actions (best of {repeats})")
    for column in ("front", "n_envs", "transitions/s", "CPU-time transitions/s", "us / transition"):
        table.add_column(column, justify="left" if column == "front" else "right")
    for row in rows:
        table.add_row(row.front, str(row.n_envs), f"{row.wall:,.0f}", f"{row.cpu:,.0f}",
                      f"{1e6 / row.wall:.3f}")
    console.print(table)

    rate = {(row.front, row.n_envs): row.wall for row in rows}
    dummy = max(r for (name, _), r in rate.items() if name == "DummyVecEnv")
    ratio = rate["BoxMovingVecEnv", 1024] / dummy
    console.print(f"VecEnv (1024 envs) / best DummyVecEnv: [bold]{ratio:.1f}x[/bold] "
                  f"(target >= {TARGET_RATIO:.0f}x: {'met' if ratio >= TARGET_RATIO else 'MISSED'})")
    single = rate["single env", 1] / rate["core", 1]
    console.print(f"single env / one-env core: [bold]{single:.1f}x[/bold] "
                  f"(target >= {SINGLE_TARGET_RATIO:.0f}x: "
                  f"{'met' if single >= SINGLE_TARGET_RATIO else 'MISSED'})")
    for name, target in TARGETS.items():
        got = rate[name, 1024]
        console.print(f"{name} at 1024 envs: {got / 1e6:.2f} M/s "
                      f"(target >= {target / 1e6:.0f} M/s: {'met' if got >= target else 'MISSED'})")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help="fewer steps, for a smoke run")
    args = parser.parse_args(argv)
    report(measure(args.repeats, args.quick), args.repeats)


if __name__ == "__main__":
    main()
