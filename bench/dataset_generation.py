"""Offline dataset throughput: planner generation, the Minari write, the read back and the buffer fill.

For each task and kind, about ``--transitions`` transitions (the episode count is set from a pilot
batch's mean length) go through the whole path of ``sb3-stitch dataset`` and ``train --dataset``:

- generate: :func:`analysis.datasets.generate`, episodes as arrays (batched core and planner);
- write: :func:`sb3_stitch.common.datasets.write_dataset`, one HDF5 group per episode (Minari's layout);
- read: :func:`sb3_stitch.common.datasets.read_dataset`, through Minari's own loader;
- fill: :meth:`GoalRelabelingReplayBuffer.add_episodes`, the one bulk write of offline training.

Each phase prints its transitions/s in wall-clock and in this process's CPU time (one core: the
generator is single-threaded); a large gap means other processes took the cores. The target is a
1M-transition dataset (generate + write) in minutes on one core.

    python bench/dataset_generation.py [--transitions 1000000] [--tasks quarters-g6-b4 ...]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from analysis.datasets import NOISY_EPSILON, generate, generate_batch
from analysis.planner import PLANNER_VERSION
from envs import task_from_id
from sb3_stitch.common.buffers import GoalRelabelingReplayBuffer, buffer_size_for
from sb3_stitch.common.datasets import KINDS, DatasetInfo, fill_buffer, read_dataset, write_dataset

TASKS = ("quarters-g6-b4", "few_to_many-g5-b3-m1")
PILOT_EPISODES = 512


def timed(work):
    """(result, wall seconds, CPU seconds) of ``work()``."""
    wall, cpu = time.perf_counter(), time.process_time()
    result = work()
    return result, time.perf_counter() - wall, time.process_time() - cpu


def bench(task_id: str, kind: str, transitions: int, root: Path) -> list[tuple[str, int, float, float]]:
    task = task_from_id(task_id)
    epsilon = NOISY_EPSILON if kind == "noisy" else None
    rate = {"expert": 0.0, "noisy": NOISY_EPSILON, "explore": 1.0}[kind]
    rng = np.random.default_rng(0)
    pilot = generate_batch(task, kind, PILOT_EPISODES, rate, rng, rng)
    n_episodes = int(np.ceil(transitions / pilot.lengths.mean()))
    batches, wall, cpu = timed(lambda: list(generate(task, kind, n_episodes, epsilon, seed=0)))
    n = sum(batch.n_transitions for batch in batches)
    rows = [("generate", n, wall, cpu)]
    info = DatasetInfo(task_id, kind, rate, 0, PLANNER_VERSION)
    path = root / f"{task_id}-{kind}"
    _, wall, cpu = timed(lambda: write_dataset(path, info, batches))
    rows.append(("write", n, wall, cpu))
    dataset, wall, cpu = timed(lambda: read_dataset(path))
    rows.append(("read", n, wall, cpu))
    env = task.make_vec_env("train")
    episodes = dataset.episodes
    buffer = GoalRelabelingReplayBuffer(buffer_size_for(episodes.lengths, 1), env.observation_space,
                                        env.action_space, device="cpu", compute_reward=env.compute_reward,
                                        goal_key=env.goal_key)
    _, wall, cpu = timed(lambda: fill_buffer(buffer, episodes))
    rows.append(("fill", n, wall, cpu))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--transitions", type=int, default=1_000_000, help="transitions per dataset")
    parser.add_argument("--tasks", nargs="+", default=list(TASKS), help="task ids")
    parser.add_argument("--kinds", nargs="+", default=list(KINDS), choices=KINDS)
    args = parser.parse_args()
    table = Table(title=f"Offline datasets, about {args.transitions:,} transitions each")
    for column in ("task", "kind", "phase", "transitions", "wall s", "CPU s", "wall tr/s", "CPU tr/s"):
        table.add_column(column, justify="left" if column in ("task", "kind", "phase") else "right")
    with tempfile.TemporaryDirectory() as root:
        for task_id in args.tasks:
            for kind in args.kinds:
                for phase, n, wall, cpu in bench(task_id, kind, args.transitions, Path(root)):
                    table.add_row(task_id, kind, phase, f"{n:,}", f"{wall:.1f}", f"{cpu:.1f}",
                                  f"{n / wall:,.0f}", f"{n / max(cpu, 1e-9):,.0f}")
    Console(width=130).print(table)


if __name__ == "__main__":
    main()
