"""``sb3-stitch``: train, evaluate, record and analyze stitching experiments, and play the env.

Commands (``sb3-stitch COMMAND --help`` lists every option with its default):

- ``train``: one algorithm on one task, with the train/test stitching evaluation, into
  ``runs/<algo>/<task-id>/seed_<s>/`` (docs/run_layout.md). With no option it is the README's main
  job: GCDQN-TD on Quarters 4x4 with one box at CPU scale, about 2 minutes on one CPU thread.
- ``eval RUN_DIR``: success on the train and test splits, and the gap.
- ``record RUN_DIR``: one episode as a GIF.
- ``play``: the keyboard game (the options of ``box-moving-play``).
- ``dataset TASK``: an offline dataset of a task's train split (expert, noisy or explore episodes of
  the exact planner), in Minari's format, for ``train --dataset``.
- ``tasks``: the paper's task ids, with their regime, grid, boxes and gymnasium ids.
- ``runs ROOT``: the run directories under ROOT, with their state, env steps and last success.
- ``sweep SPEC.yml``: a grid of ``train`` runs (``zoo_configs/sweeps/``) on Ray, locally or on a cluster.
- ``analyze RUN_DIR...``: the analysis report (the options of ``python -m analysis``).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from envs import play as box_moving_play
from sb3_stitch.cli.dataset import add_dataset_arguments, run_dataset
from sb3_stitch.cli.evaluate import add_eval_arguments, add_record_arguments, run_eval, run_record
from sb3_stitch.cli.listing import add_runs_arguments, add_tasks_arguments, run_runs, run_tasks
from sb3_stitch.cli.sweep import add_sweep_arguments, run_sweep_command
from sb3_stitch.cli.train import add_train_arguments, run_train


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults after every option, descriptions kept as written."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sb3-stitch", description=__doc__, formatter_class=HelpFormatter)
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    subcommands = [
        ("train", "train an algorithm on a task into a run directory", add_train_arguments, run_train),
        ("eval", "evaluate a run on the train and test splits", add_eval_arguments, run_eval),
        ("record", "write one episode of a run as a GIF", add_record_arguments, run_record),
        ("dataset", "generate an offline dataset of a task's train split with the exact planner",
         add_dataset_arguments, run_dataset),
        ("tasks", "list the paper's task ids", add_tasks_arguments, run_tasks),
        ("runs", "list the run directories under a folder", add_runs_arguments, run_runs),
        ("sweep", "run a grid of train runs on this machine or a Ray cluster", add_sweep_arguments,
         run_sweep_command),
    ]
    for name, summary, add_arguments, run in subcommands:
        subparser = commands.add_parser(name, help=summary, description=summary,
                                        formatter_class=HelpFormatter)
        add_arguments(subparser)
        subparser.set_defaults(run=run)
    # play and analyze forward their whole command lines (--help included) to box-moving-play and to
    # `python -m analysis`: the analysis package (matplotlib, seaborn) loads only when it runs.
    commands.add_parser("play", help="play the env from the keyboard (options: sb3-stitch play --help)",
                        add_help=False).set_defaults(run=None)
    commands.add_parser("analyze",
                        help="write the analysis report of runs (options: sb3-stitch analyze --help)",
                        add_help=False).set_defaults(run=None)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args, extra = parser.parse_known_args(sys.argv[1:] if argv is None else list(argv))
    if args.command == "play":
        return box_moving_play.main(extra)
    if args.command == "analyze":
        from analysis.__main__ import main as analyze

        return analyze(extra, prog="sb3-stitch analyze")
    if extra:
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    return args.run(args)


__all__ = ["build_parser", "main"]
