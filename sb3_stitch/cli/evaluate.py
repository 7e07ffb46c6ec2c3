"""``sb3-stitch eval`` and ``sb3-stitch record``: a trained run's success table, and one episode as a GIF.

Both read only the run directory (``config.yml`` names the algorithm class and the task), so they work
on any run, whichever algorithm produced it.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console

from envs import SPLITS, save_gif
from envs.codes import HAS_AGENT, HAS_BOX, IS_CARRYING, decode, encode
from envs.config import EnvConfig
from envs.render import FPS_REASON, MAX_FPS
from sb3_stitch import runs
from sb3_stitch.argtypes import at_most, path_arg, positive_int, seed_int
from sb3_stitch.cli.options import report_error, show_progress
from sb3_stitch.cli.tables import print_results
from sb3_stitch.common.evaluation import evaluate_stitching, evaluation_rows
from sb3_stitch.common.rollouts import rollout
from sb3_stitch.experiment import resolve_device
from sb3_stitch.paths import output_file

BOTH = "both"
# Bounds of what an evaluation can use: beyond them a command runs for days or fills the memory (the
# episodes' states are kept), and tells nothing more.
EPISODES = at_most(100_000, "the success rate's standard error is below 0.002 there; more only costs time")
EPISODE_LENGTH = at_most(10_000, "100x the benchmark's horizon; a policy not done by then is stuck")
FPS = at_most(MAX_FPS, FPS_REASON)
RUN_DIR_HELP = "a run directory (holding config.yml and model.zip, or the checkpoint of an interrupted run)"


def add_eval_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.add_argument("run_dir", type=path_arg, metavar="RUN_DIR", help=RUN_DIR_HELP)
    parser.add_argument("--split", choices=(*SPLITS, BOTH), default=BOTH,
                        help="split(s) to evaluate; both also reports the generalization gap")
    parser.add_argument("--episodes", type=EPISODES, default=500, help="episodes per split")
    parser.add_argument("--seed", type=seed_int, default=0,
                        help="seed of the episodes (test split: seed + 1)")
    parser.add_argument("--deterministic", action="store_true",
                        help="greedy actions instead of sampling the Boltzmann policy (the paper samples)")
    parser.add_argument("--episode-length", type=EPISODE_LENGTH, default=None,
                        help="steps per episode instead of the run's task's, on the same start states: "
                             "whether more time turns test failures into successes")
    parser.add_argument("--device", default="auto", help="torch device")
    output = parser.add_mutually_exclusive_group()
    output.add_argument("--json", action="store_true",
                        help="print the results as one JSON object (for scripts) instead of the table")
    output.add_argument("--csv", action="store_true",
                        help="print the results as CSV rows split,metric,value (evaluations.csv's columns) "
                             "instead of the table")
    return parser


def add_record_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.add_argument("run_dir", type=path_arg, metavar="RUN_DIR", help=RUN_DIR_HELP)
    parser.add_argument("--split", choices=SPLITS, default="test", help="split the episode is drawn from")
    parser.add_argument("--out", type=path_arg, default=None,
                        help="GIF path; None means RUN_DIR/episode_<split>.gif")
    parser.add_argument("--seed", type=seed_int, default=0,
                        help="seed of the episode layout and of the actions")
    parser.add_argument("--fps", type=FPS, default=4, help="frames per second")
    parser.add_argument("--full-episode", action="store_true",
                        help="play to the horizon instead of stopping at the first success")
    parser.add_argument("--deterministic", action="store_true",
                        help="greedy actions instead of sampling the Boltzmann policy")
    parser.add_argument("--device", default="auto", help="torch device")
    return parser


def announce_source(model: Any, console: Console) -> None:
    """Say so when the model is not a complete run's final one (an interrupted run's checkpoint)."""
    source = getattr(model, "source", "final model")
    if source != "final model":
        console.print(f"Using the {source}", markup=False, highlight=False, soft_wrap=True)


def results_json(results: dict[str, Any], config: dict[str, Any], args: argparse.Namespace,
                 episode_length: int) -> str:
    """The results of ``eval --json``: the run, the settings and every split's metrics (NaN as null)."""
    splits = {split: {metric: None if math.isnan(value) else value
                      for metric, value in result.as_dict().items()}
              for split, result in results.items() if split in SPLITS}
    document = {"run_dir": str(args.run_dir), "algo": config["algo"], "task_id": config["task_id"],
                "seed": config["seed"], "episodes": args.episodes, "eval_seed": args.seed,
                "deterministic": args.deterministic, "episode_length": episode_length, "splits": splits,
                "gap": results.get("gap")}
    return json.dumps(document, indent=2)


def results_csv(results: dict[str, Any]) -> str:
    """The results of ``eval --csv``: evaluations.csv's rows without the step column."""
    rows = evaluation_rows(results, timesteps=0)
    lines = [f"{row['split']},{row['metric']},{row['value']}" for row in rows]
    return "\n".join(["split,metric,value", *lines])


def run_eval(args: argparse.Namespace, console: Console | None = None) -> int:
    # With --json / --csv stdout holds the data alone; notes (an interrupted run's model) go to stderr.
    console = console or Console(stderr=args.json or args.csv)
    try:
        config, task, model = runs.load_run(args.run_dir, resolve_device(args.device))
    except (FileNotFoundError, ValueError) as error:
        return report_error("eval", error)
    announce_source(model, console)
    if args.episode_length is not None:
        task = task.with_episode_length(args.episode_length)
    results = evaluate_stitching(model, task, args.episodes, args.seed, args.deterministic,
                                 progress_bar=show_progress(),
                                 splits=SPLITS if args.split == BOTH else [args.split])
    if args.json or args.csv:
        print(results_json(results, config, args, task.train.episode_length) if args.json
              else results_csv(results))
        return 0
    horizon = "" if args.episode_length is None else f", {task.train.episode_length} steps per episode"
    print_results(results, f"{config['algo']} on {config['task_id']} (seed {config['seed']}): "
                           f"{args.episodes} episodes per split{horizon}", console)
    return 0


def record_episode(model: Any, config: EnvConfig, seed: int, deterministic: bool = False,
                   stop_at_success: bool = True) -> tuple[list[np.ndarray], int | None]:
    """Play one evaluation episode of ``config`` (:func:`~sb3_stitch.common.rollouts.rollout`).

    Returns the grids of the episode (targets drawn in, the start included) and the step of its
    first success (None when unsolved); the episode stops there unless ``stop_at_success`` is False.
    The policy's sampling is seeded with ``seed`` (by ``rollout``, in a forked torch generator).
    """
    episode = rollout(model, config, 1, seed, deterministic)
    first = int(episode.first_success[0])
    last = first if stop_at_success and first > 0 else int(episode.lengths[0])
    side = episode.grid_size
    start = decode(episode.init_grids)
    observed = episode.states[0, : last + 1].astype(np.intp)
    agents = HAS_AGENT[observed].argmax(axis=1)
    grids = encode(HAS_BOX[observed], np.repeat(start.target, len(observed), axis=0), agents,
                   IS_CARRYING[observed[np.arange(len(observed)), agents]])
    return list(grids.reshape(-1, side, side)), (first if first > 0 else None)


def run_record(args: argparse.Namespace, console: Console | None = None) -> int:
    console = console or Console()
    out = args.out if args.out is not None else Path(args.run_dir) / f"episode_{args.split}.gif"
    try:
        output_file(out, "--out", ".gif")
        config, task, model = runs.load_run(args.run_dir, resolve_device(args.device))
    except (FileNotFoundError, ValueError) as error:
        return report_error("record", error)
    announce_source(model, console)
    grids, first_success = record_episode(model, task.config(args.split), args.seed, args.deterministic,
                                          stop_at_success=not args.full_episode)
    path = save_gif(grids, out, fps=args.fps)
    outcome = f"solved at step {first_success}" if first_success is not None else "not solved"
    console.print(f"{config['algo']} on {config['task_id']} ({args.split} split, seed {args.seed}): "
                  f"{outcome}; {len(grids)} frames written to {path}", markup=False, highlight=False,
                  soft_wrap=True)
    return 0
