"""``sb3-stitch dataset TASK``: an offline dataset of a task's train split, made with the exact planner.

The generator lives in :mod:`analysis.datasets` (it needs the planner), loaded only when the command
runs; the format (Minari's) in :mod:`sb3_stitch.common.datasets`. Exit status 0, or 2 for a refused
request.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from rich.console import Console

from envs import TaskError, task_from_id
from sb3_stitch.argtypes import non_negative_int, positive_int
from sb3_stitch.cli.options import report_error, show_progress
from sb3_stitch.common.datasets import KINDS, read_info
from sb3_stitch.errors import ConfigError


def add_dataset_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.add_argument("task", metavar="TASK", help="task id, e.g. quarters-g4-b1 (sb3-stitch tasks lists "
                                                     "the paper's); episodes follow its train split")
    parser.add_argument("--kind", choices=KINDS, required=True,
                        help="expert: optimal plans; noisy: each action random with probability --epsilon, "
                             "then re-planned; explore: uniformly random actions")
    parser.add_argument("--episodes", type=positive_int, required=True, help="number of episodes")
    parser.add_argument("--out", type=Path, required=True,
                        help="new directory for the Minari dataset (DIR/data/...); never overwritten")
    parser.add_argument("--epsilon", type=float, default=None,
                        help="--kind noisy: probability of a random action, in [0, 1]; None means 0.2")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="seed of the layouts and actions")
    parser.add_argument("--no-progress-bar", action="store_true", help="no progress bar (logs)")
    return parser


def run_dataset(args: argparse.Namespace, console: Console | None = None) -> int:
    """Generate and write the dataset; print what was written."""
    from analysis.datasets import make_dataset

    console = console or Console()
    try:
        task = task_from_id(args.task)
        start = time.perf_counter()
        path = make_dataset(task, args.kind, args.episodes, args.out, args.epsilon, args.seed,
                            progress_bar=show_progress(not args.no_progress_bar))
    except (ConfigError, TaskError) as error:
        return report_error("dataset", error)
    seconds = time.perf_counter() - start
    info = read_info(path)
    console.print(f"Wrote {args.episodes:,} {info.kind} episodes of {info.task_id} (train split, epsilon "
                  f"{info.epsilon:g}, seed {info.seed}) in {seconds:.1f} s to {path} (Minari id "
                  f"{info.dataset_id}); train on it with: sb3-stitch train --dataset {path} ...",
                  markup=False, highlight=False, soft_wrap=True)
    return 0
