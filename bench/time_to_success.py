"""Time to a solved task: wall time and env steps until 0.9 train success, ours against stock SB3.

Each contender trains in its own process with one torch thread, two at a time (one per core of this
machine), and is evaluated on 200 train-split episodes (Boltzmann actions for ours, SB3's greedy
``predict`` for DQN) every ``--eval-every`` env steps; it stops at ``--threshold`` train success or at
``--time-limit`` seconds of wall time. Evaluation time is excluded from the wall time reported.

- ours: every agent of ``sb3_stitch`` with its CPU config (``zoo_configs/cpu/<algo>.yml``, 64 envs of the
  native VecEnv), built exactly as ``sb3-stitch train`` builds it;
- stock: SB3's ``DQN("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer)`` with SB3's
  defaults otherwise, on ``gymnasium.make("BoxMoving-v0", ...)`` with the task's train split (one env,
  DummyVecEnv).

    python bench/time_to_success.py [--tasks no_stitching-g4-b1 quarters-g4-b1] [--agents ...]
                                    [--time-limit 600] [--threshold 0.9] [--eval-every 12800]
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor
from typing import NamedTuple

import gymnasium as gym
import torch as th
from rich.console import Console
from rich.table import Table
from stable_baselines3 import DQN, HerReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback

import envs
from sb3_stitch.common.evaluation import rollout_split
from sb3_stitch.experiment import TrainOptions, build_model, resolve

STOCK = "stock SB3 DQN+HER"
OURS = ("gcdqn_td", "gcdqn_mc", "clearning_td", "clearning_mc", "crl", "cmd")
TASKS = ("no_stitching-g4-b1", "quarters-g4-b1")
EVAL_EPISODES = 200


class Outcome(NamedTuple):
    agent: str
    task: str
    seconds: float | None  # wall time of training until the threshold, None if not reached
    env_steps: int | None
    best_success: float
    trained_seconds: float  # all training time (the limit when not reached)


class UntilSolved(BaseCallback):
    """Evaluate every ``every`` env steps, stop at ``threshold`` train success or the time limit.

    Evaluation runs inside ``_on_step`` but its duration is subtracted, so ``seconds`` is training only.
    """

    def __init__(self, task: envs.Task, every: int, threshold: float, time_limit: float, seed: int) -> None:
        super().__init__()
        self.config, self.every, self.threshold, self.time_limit = (task.config("train"), every, threshold,
                                                                    time_limit)
        self.seed = seed
        self.evaluation_seconds = 0.0
        self.reached: tuple[float, int] | None = None
        self.best = 0.0
        self._next = every

    def _on_training_start(self) -> None:
        self.start = time.perf_counter()

    def training_seconds(self) -> float:
        return time.perf_counter() - self.start - self.evaluation_seconds

    def _on_step(self) -> bool:
        if self.training_seconds() > self.time_limit:
            return False
        if self.num_timesteps < self._next:
            return True
        self._next += self.every
        seconds = self.training_seconds()
        began = time.perf_counter()
        success = rollout_split(self.model, self.config, EVAL_EPISODES, self.seed).success
        self.evaluation_seconds += time.perf_counter() - began
        self.best = max(self.best, success)
        if success >= self.threshold:
            self.reached = (seconds, self.num_timesteps)
            return False
        return True


def build(agent: str, task: envs.Task, seed: int):
    if agent == STOCK:
        env = gym.make("BoxMoving-v0", **task.env_kwargs("train"))
        return DQN("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer, seed=seed, device="cpu")
    algo, _, target = agent.partition("_")
    params = dict(task.params)
    options = TrainOptions(algo=algo, task=task.regime, grid_size=params["grid_size"],
                           n_boxes=params["n_boxes"], seed=seed, target=target or None)
    return build_model(resolve(options), "cpu")


def race(agent: str, task_id: str, every: int, threshold: float, time_limit: float, seed: int) -> Outcome:
    th.set_num_threads(1)
    task = envs.task_from_id(task_id)
    model = build(agent, task, seed)
    callback = UntilSolved(task, every, threshold, time_limit, seed + 10_000)
    model.learn(10**12, callback=callback)
    seconds, steps = callback.reached or (None, None)
    return Outcome(agent, task_id, seconds, steps, callback.best, callback.training_seconds())


def table(outcomes: list[Outcome], threshold: float, time_limit: float) -> Table:
    result = Table(title=f"Time to {threshold:.0%} train success ({EVAL_EPISODES} episodes; "
                         f"limit {time_limit:.0f} s of training; one thread each, two at a time)")
    for column in ("task", "agent", "seconds", "env steps", "best success", "x faster than stock"):
        result.add_column(column, justify="left" if column in ("task", "agent") else "right")
    stock = {o.task: o for o in outcomes if o.agent == STOCK}
    for outcome in outcomes:
        reference = stock.get(outcome.task)
        if outcome.seconds is None:
            ratio = "-"
        elif reference is None or outcome.agent == STOCK:
            ratio = "1.0" if outcome.agent == STOCK else "n/a"
        elif reference.seconds is None:
            ratio = f"> {reference.trained_seconds / outcome.seconds:.0f}"
        else:
            ratio = f"{reference.seconds / outcome.seconds:.1f}"
        seconds = (f"{outcome.seconds:.0f}" if outcome.seconds is not None
                   else f"> {outcome.trained_seconds:.0f}")
        steps = f"{outcome.env_steps:,}" if outcome.env_steps is not None else "-"
        result.add_row(outcome.task, outcome.agent, seconds, steps, f"{outcome.best_success:.3f}", ratio)
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    parser.add_argument("--agents", nargs="+", default=[STOCK, *OURS], help=f"any of {[STOCK, *OURS]}")
    parser.add_argument("--time-limit", type=float, default=600.0, help="seconds of training per contender")
    parser.add_argument("--threshold", type=float, default=0.9)
    parser.add_argument("--eval-every", type=int, default=12_800, help="env steps between evaluations")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2, help="contenders trained at once")
    args = parser.parse_args()
    unknown = sorted(set(args.agents) - {STOCK, *OURS})
    if unknown:
        parser.error(f"--agents: unknown {unknown}; valid: {[STOCK, *OURS]}")
    jobs = [(agent, task) for task in args.tasks for agent in args.agents]
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        futures = [pool.submit(race, agent, task, args.eval_every, args.threshold, args.time_limit, args.seed)
                   for agent, task in jobs]
        outcomes = [future.result() for future in futures]
    Console().print(table(outcomes, args.threshold, args.time_limit))


if __name__ == "__main__":
    main()
