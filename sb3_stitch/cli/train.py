"""``sb3-stitch train``: the command line of :mod:`sb3_stitch.experiment`, and what it prints.

The options map one to one onto :class:`~sb3_stitch.experiment.TrainOptions` (their defaults are its
defaults); resolving, training, checkpoints and resuming are the experiment layer's. This module adds
the argparse types, the progress bar's terminal check, the messages and the exit status: 0 for a
complete run, 2 for a refused request or a diverged run, 130 / 143 for a run stopped by SIGINT /
SIGTERM.
"""

from __future__ import annotations

import argparse
from dataclasses import fields
from pathlib import Path

from rich.console import Console

from envs import REGIMES, SPLITS
from sb3_stitch import ALGORITHMS
from sb3_stitch import runs
from sb3_stitch.argtypes import non_negative_int, num_threads, path_arg, positive_int, seed_int
from sb3_stitch.cli.options import report_error, show_progress
from sb3_stitch.cli.tables import print_results
from sb3_stitch.common.networks import PRECISIONS
from sb3_stitch.common.off_policy import TARGETS
from sb3_stitch.common.policies import CRITIC_SIZES
from sb3_stitch.common.run_state import COMPLETE, FAILED
from sb3_stitch.config import SCALES
from sb3_stitch.errors import ConfigError
from sb3_stitch.experiment import (CHECKPOINT_INTERVAL_S, DIVERGED_HINT, N_EVALUATIONS, Experiment, Outcome,
                                   TrainOptions, algorithms_with)
from sb3_stitch.signals import StopOnSignals

DEFAULTS = TrainOptions()


def add_train_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The ``train`` options (:class:`~sb3_stitch.experiment.TrainOptions`, with its defaults)."""
    parser.add_argument("--algo", choices=sorted(ALGORITHMS), default=DEFAULTS.algo, help="algorithm")
    parser.add_argument("--task", choices=REGIMES, default=DEFAULTS.task, help="stitching regime")
    parser.add_argument("--grid-size", type=positive_int, default=DEFAULTS.grid_size,
                        help="N of the N x N grid")
    parser.add_argument("--n-boxes", type=positive_int, default=DEFAULTS.n_boxes, help="number of boxes")
    parser.add_argument("--n-on-target", type=positive_int, default=DEFAULTS.n_on_target,
                        help="few_to_many only: boxes that start on their target in training; None means 1")
    parser.add_argument("--quarter-filter", action="store_true", default=DEFAULTS.quarter_filter,
                        help="quarters only: truncate a training episode when the agent leaves the two "
                             "quarters' bounding rectangle (task id ...-filtered: the ablation, and the "
                             "earlier runs); without it the paper's set-up, as its authors ran it")
    parser.add_argument("--target", choices=TARGETS, default=DEFAULTS.target,
                        help=f"TD or MC critic target, for {', '.join(algorithms_with('target'))}; "
                             f"None keeps the config's")
    parser.add_argument("--critic", choices=sorted(CRITIC_SIZES), default=DEFAULTS.critic,
                        help="critic size: small = MLP (256, 256), big = residual width 1024, 2 blocks; "
                             "None keeps the config's")
    parser.add_argument("--scale", choices=sorted(SCALES), default=DEFAULTS.scale,
                        help="which shipped configs --conf defaults to: cpu (minutes) or full (the paper's)")
    parser.add_argument("--conf", type=path_arg, default=DEFAULTS.conf,
                        help="rl-zoo style YAML config; its section is the task's train env id, else "
                             "'default'; a relative path is read from the current directory, else from "
                             "the config folder zoo_configs/; "
                             "None means zoo_configs/[cpu/][big/]<algo>.yml per --scale and --critic")
    parser.add_argument("--seed", type=seed_int, default=DEFAULTS.seed,
                        help="seed of the model and of the training envs")
    parser.add_argument("--timesteps", type=positive_int, default=DEFAULTS.timesteps,
                        help="env steps, all envs together, rounded up to whole rollouts (with a notice); "
                             "None keeps the config's n_timesteps. With --resume: the new total")
    parser.add_argument("--n-envs", type=positive_int, default=DEFAULTS.n_envs,
                        help="parallel envs, keeping the replay capacity per env; None keeps the config's "
                             "n_envs")
    parser.add_argument("--run-dir", type=path_arg, default=DEFAULTS.run_dir,
                        help="root of the run directories <run-dir>/<algo>/<task-id>/seed_<seed>/")
    parser.add_argument("--eval-freq", type=positive_int, default=DEFAULTS.eval_freq,
                        help=f"env steps (all envs together) between stitching evaluations; "
                             f"None means {N_EVALUATIONS} evaluations per run")
    parser.add_argument("--eval-episodes", type=positive_int, default=DEFAULTS.eval_episodes,
                        help="evaluation episodes per split")
    parser.add_argument("--eval-splits", nargs="+", choices=SPLITS, default=list(DEFAULTS.eval_splits),
                        help="splits evaluated during training; tuning runs evaluate train alone, so the "
                             "test split is never seen while hyperparameters are chosen")
    parser.add_argument("--checkpoint-freq", type=non_negative_int, default=DEFAULTS.checkpoint_freq,
                        help=f"env steps (all envs together, rounded up to whole rollouts) between "
                             f"checkpoints; None means at every evaluation and at least every "
                             f"{CHECKPOINT_INTERVAL_S // 60} minutes; 0 disables them")
    parser.add_argument("--resume", type=path_arg, default=DEFAULTS.resume, metavar="RUN_DIR",
                        help="continue an interrupted run (or extend a finished one with --timesteps) from "
                             "its checkpoint, with the config stored in the run")
    parser.add_argument("--track-pairs", action="store_true",
                        help="also record (state, goal) pairs in train_support.npz")
    parser.add_argument("--device", default=DEFAULTS.device,
                        help="torch device; auto takes a CUDA GPU where there is one, else the CPU")
    parser.add_argument("--num-threads", type=num_threads, default=DEFAULTS.num_threads,
                        help="torch CPU threads; small critics train fastest on one (idle OpenMP threads "
                             "spin and steal shared cores)")
    parser.add_argument("--params", nargs="+", default=list(DEFAULTS.params), metavar="KEY=VALUE",
                        help="override config keys (YAML values, dotted keys for policy_kwargs), e.g. "
                             "learning_rate=3e-4 policy_kwargs.energy=l2; checked like the config")
    parser.add_argument("--precision", choices=PRECISIONS, default=DEFAULTS.precision,
                        help="critic arithmetic: bf16 runs its forward and backward under autocast (fp32 "
                             "weights and optimizer); None keeps the config's (fp32 by default)")
    parser.add_argument("--variant", default=DEFAULTS.variant, type=variant_name,
                        help="name of this set of --params: runs go to <run-dir>/<algo>/<task-id>/<variant>/"
                             "seed_<seed>/ and analysis keeps variants apart")
    parser.add_argument("--dataset", type=Path, default=DEFAULTS.dataset, metavar="DIR",
                        help="train offline on this dataset (sb3-stitch dataset), with no env step: "
                             "--timesteps, --eval-freq and --checkpoint-freq then count gradient updates "
                             "(None: as many as the config's online run); the variant defaults to "
                             "offline_<kind>")
    parser.add_argument("--no-progress-bar", action="store_true", help="no progress bar (logs, sweeps)")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing run directory")
    return parser


def variant_name(text: str) -> str:
    """A variant name usable as one directory level (:func:`sb3_stitch.runs.check_path_part`)."""
    try:
        return runs.check_path_part(text, "the variant")
    except ConfigError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def options_from_args(args: argparse.Namespace) -> TrainOptions:
    """The parsed command line as options; a progress bar only where stdout is a terminal."""
    values = {option.name: getattr(args, option.name) for option in fields(TrainOptions)}
    values.update(eval_splits=tuple(args.eval_splits), params=tuple(args.params),
                  no_progress_bar=not show_progress(not args.no_progress_bar))
    return TrainOptions(**values)


def run_train(args: argparse.Namespace, console: Console | None = None) -> int:
    """``sb3-stitch train``: :func:`train` of the parsed command line."""
    return train(options_from_args(args), console)


def train(options: TrainOptions, console: Console | None = None) -> int:
    """Prepare and run the experiment of ``options``, printing its progress; returns the exit status.

    SIGINT and SIGTERM stop training at the next safe point, write a checkpoint and the model so far,
    and return 130 / 143 with the command that resumes the run.
    """
    console = console or Console()

    def say(text: str) -> None:
        console.print(text, markup=False, highlight=False, soft_wrap=True)

    with StopOnSignals() as signals:  # a signal while the request resolves stops the run at once
        try:
            experiment = Experiment.prepare(options, say)
        except (ConfigError, ValueError, FileNotFoundError) as error:
            return report_error("train", error)
        if signals.received is None:
            say(_start_line(experiment))
        outcome = experiment.run(signals)
    return _report(experiment, outcome, signals, say, console)


def _start_line(experiment: Experiment) -> str:
    request, total = experiment.request, experiment.request.n_timesteps
    clock = request.clock
    if experiment.resumed_from is None:
        where = f"on dataset {request.dataset}" if request.dataset is not None else f"{request.n_envs} envs"
        return (f"Training {experiment.title} for {total:,} {clock} ({where}; config "
                f"{request.conf} [{request.section}]) into {experiment.run_dir}")
    return (f"Resuming {experiment.title} in {experiment.run_dir} from its checkpoint at "
            f"{experiment.model.num_timesteps:,} {clock}, to {total:,}")


def _report(experiment: Experiment, outcome: Outcome, signals: StopOnSignals, say, console: Console) -> int:
    """The outcome's lines and exit status."""
    run_dir = experiment.run_dir
    if outcome.state == COMPLETE:
        print_results(outcome.results, f"{experiment.title}: {outcome.num_timesteps:,} "
                                       f"{experiment.request.clock} in {outcome.seconds:.0f} s", console)
        say(f"Run directory: {run_dir}")
        return 0
    if outcome.state == FAILED:
        return report_error("train", f"{outcome.error}. {DIVERGED_HINT}")
    say(f"Stopped by {signals.name} at {outcome.num_timesteps:,} of {outcome.n_timesteps:,} "
        f"{experiment.request.clock}. "
        f"Resume with: sb3-stitch train --resume {run_dir}")
    return signals.exit_status
