"""``sb3-stitch sweep SPEC.yml``: a grid of ``train`` runs on this machine or a Ray cluster, resumable.

The spec is expanded and every trial checked before Ray starts (:mod:`sb3_stitch.sweep.spec`); the
trials run as Ray tasks (:mod:`sb3_stitch.sweep.runner`); at the end the complete runs are summarised
(IQM with 95% bootstrap CIs) and ``<out>/report/`` is written by the code of ``sb3-stitch analyze``.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import TYPE_CHECKING

from rich.console import Console
from rich.markup import escape
from rich.table import Table

from sb3_stitch.argtypes import non_negative_float, non_negative_int, path_arg, positive_float, positive_int
from sb3_stitch.cli.options import report_error
from sb3_stitch.paths import output_dir

if TYPE_CHECKING:
    from sb3_stitch.sweep.spec import Sweep


def selection_arg(text: str) -> tuple[str, list[str]]:
    """``KEY=V1,V2`` of ``--only`` as (key, values); keys are checked against the sweep's trials."""
    key, sep, values = text.partition("=")
    if not sep or not key or not values or "" in values.split(","):
        raise argparse.ArgumentTypeError(f"expected KEY=V1[,V2...] (e.g. algo=gcdqn_td,crl), got {text!r}")
    return key, values.split(",")


def merge_selections(selections: list[tuple[str, list[str]]]) -> dict[str, list[str]]:
    """Repeated ``--only`` of one key add values to it: ``--only seed=0 --only seed=1`` is ``seed=0,1``."""
    merged: dict[str, list[str]] = {}
    for key, values in selections:
        merged.setdefault(key, []).extend(value for value in values if value not in merged.get(key, []))
    return merged


def add_sweep_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.add_argument("spec", type=path_arg, metavar="SPEC.yml",
                        help="sweep spec (see zoo_configs/sweeps/)")
    parser.add_argument("--out", type=path_arg, default=None,
                        help="root of the trials' run directories; None means runs/<spec name>")
    parser.add_argument("--address", default=None,
                        help="Ray cluster address HOST:PORT; None means RAY_ADDRESS, else a local Ray with "
                             "this machine's CPUs")
    parser.add_argument("--cpus-per-trial", type=positive_float, default=1,
                        help="CPUs Ray reserves per trial")
    parser.add_argument("--gpus-per-trial", type=non_negative_float, default=0,
                        help="GPUs Ray reserves per trial (fractions share a GPU)")
    parser.add_argument("--max-concurrent", type=positive_int, default=None,
                        help="trials running at once; None means as many as the resources allow")
    parser.add_argument("--retries", type=non_negative_int, default=2,
                        help="retries of a trial whose process or node died (it resumes from its "
                             "checkpoint); a trial that fails with an error is reported, not retried")
    parser.add_argument("--num-threads", type=positive_int, default=1, help="torch threads per trial")
    parser.add_argument("--resume", action="store_true",
                        help="continue a sweep whose out directory holds trials: complete ones are skipped, "
                             "interrupted ones resume, new ones start")
    parser.add_argument("--only", type=selection_arg, action="append", default=[], metavar="KEY=V1[,V2]",
                        help="run the part of the sweep whose trials have one of these values (repeat for "
                             "several keys: all must match); keys: algo, task, variant, seed, dataset")
    parser.add_argument("--dry-run", action="store_true",
                        help="print the trials, each with what --resume would do with it (skip, resume, "
                             "start), its run state and the time it still needs at the rates measured so "
                             "far, and exit")
    return parser


def print_trials(sweep: Sweep, console: Console, concurrency: int = 1) -> None:
    """The trials in the order they start, each with what ``--resume`` would do with it and why.

    The action (skip a complete run, extend one whose budget the spec has raised, resume a begun one
    from its checkpoint, start; a complete run over the spec's budget is refused) is the sweep's own
    rule (:func:`sb3_stitch.sweep.trial.planned_action`), so a sweep continued over sessions can be
    planned from the dry run alone; so is its cost: each trial's time left
    (:func:`sb3_stitch.sweep.progress.time_left`) and their sum, at ``concurrency`` trials at a time.
    """
    from sb3_stitch.common.run_state import read_run_state
    from sb3_stitch.sweep.progress import (TrialProgress, format_duration, read_progress, time_left,
                                           time_left_summary)
    from sb3_stitch.sweep.trial import (DIVERGED, EXTEND, NO_CHECKPOINT, OVER_BUDGET, RESUME, SKIP, START,
                                        planned_action)

    refused = (DIVERGED, OVER_BUDGET, NO_CHECKPOINT, "unreadable")
    rows, progress = [], []
    counts = dict.fromkeys((SKIP, RESUME, START, EXTEND, *refused), 0)
    for trial in sweep.trials:
        try:
            state = read_run_state(trial.run_dir)
        except ValueError as error:  # the sweep itself would stop on this trial
            action, detail, info = "unreadable", str(error), TrialProgress()
        else:
            action = planned_action(trial.run_dir, state, trial.n_timesteps)
            detail = state.describe() if state else ("no run state" if action == RESUME else "not started")
            info = read_progress(trial.run_dir, resume_point=True)
        counts[action] += 1
        rows.append((trial, action, detail))
        progress.append(info)
    # The sweep trains no unreadable trial (it stops), nor a diverged, over-budget or checkpointless one
    # it would extend: no time left to give.
    left = [None if action in refused else seconds
            for (_, action, _), seconds in zip(rows, time_left(sweep.trials, progress))]
    summary = ", ".join(f"{counts[action]} to {action}" for action in (SKIP, RESUME, START))
    if counts[EXTEND]:
        summary += f", {counts[EXTEND]} to {EXTEND}"
    for action in refused:
        if counts[action]:
            summary += f", {counts[action]} {action}"
    # Each run directory is <out>/<algo>/<task>/<variant>/seed_<seed>: said once in the caption rather than
    # in a column that repeats the other four and folds over several lines in a terminal.
    table = Table(title=f"sweep {sweep.name}: {len(sweep.trials)} trials ({summary})",
                  caption=f"run directories: {sweep.out}/<algo>/<task>/<variant>/seed_<seed>")
    for column in ("#", "algo", "task", "variant", "seed", "budget", "action", "state", "time left"):
        table.add_column(column, overflow="fold")
    for i, ((trial, action, detail), seconds) in enumerate(zip(rows, left), 1):
        table.add_row(str(i), trial.algo_label, trial.task_id, trial.variant, str(trial.seed),
                      f"{trial.n_timesteps:,} {trial.clock}", action, detail, format_duration(seconds))
    console.print(table)
    console.print(time_left_summary(left, concurrency), markup=False, highlight=False, soft_wrap=True)
    print_datasets(sweep, console)


def print_datasets(sweep: Sweep, console: Console) -> None:
    """The sweep's datasets, each there already or to be made first, with the command that makes it
    (what the sweep itself runs), so that they can also be made ahead, one per core."""
    if not sweep.datasets:
        return
    table = Table(title=f"datasets: {len(sweep.missing_datasets)} of {len(sweep.datasets)} to make before "
                        f"the trials start")
    for column in ("name", "task", "kind", "episodes", "epsilon", "seed", "path", "state"):
        table.add_column(column, overflow="fold")
    for dataset in sweep.datasets:
        table.add_row(dataset.name, dataset.task_id, dataset.kind, f"{dataset.episodes:,}",
                      f"{dataset.epsilon:g}", str(dataset.seed), str(dataset.path),
                      "there" if dataset.exists else "to make")
    console.print(table)
    for dataset in sweep.missing_datasets:
        console.print(dataset.command(), markup=False, highlight=False, soft_wrap=True)


def make_datasets(sweep: Sweep, console: Console) -> None:
    """Make the sweep's missing datasets, one after another, before any trial starts (the generator is
    :mod:`analysis.datasets`'s, as ``sb3-stitch dataset`` runs it)."""
    from analysis.datasets import make_dataset
    from envs import task_from_id

    for dataset in sweep.missing_datasets:
        console.print(f"making dataset {dataset.path}: {dataset.command()}", markup=False, highlight=False,
                      soft_wrap=True)
        make_dataset(task_from_id(dataset.task_id), dataset.kind, dataset.episodes, dataset.path,
                     dataset.epsilon if dataset.kind == "noisy" else None, dataset.seed, progress_bar=False)


def summarize_sweep(out: Path, console: Console) -> None:
    """IQM [95% CI] of the complete runs, and the analysis report in ``<out>/report``.

    A sweep whose trials evaluated the train split alone (a tuning study) gets its table; the report,
    which compares the splits, is skipped with the reason.
    """
    from analysis.report import write_report
    from analysis.runs import load_runs
    from analysis.stats import final_summary, print_table, success_overview

    try:
        print_table(success_overview(final_summary(load_runs(out))),
                    "final success (IQM [95% CI] over seeds)", console)
    except (ValueError, FileNotFoundError) as error:
        console.print(f"no summary: {escape(str(error))}")
        return
    try:
        path = write_report(out, out / "report", console=Console(quiet=True))
        console.print(f"report written to {path}", markup=False, highlight=False, soft_wrap=True)
    except (ValueError, FileNotFoundError) as error:
        console.print(f"no report: {escape(str(error))}")


def run_sweep_command(args: argparse.Namespace, console: Console | None = None) -> int:
    # The spec module resolves every trial through the experiment layer: imported here, not while the CLI
    # package loads.
    from sb3_stitch.sweep.spec import SpecError, load_spec, select_trials

    console = console or Console()
    try:
        sweep = load_spec(args.spec, args.out)
        only = merge_selections(args.only)
        if only:
            sweep = select_trials(sweep, only)
        output_dir(sweep.out, "--out")  # the dry run too: it plans what the real run must be able to do
    except (SpecError, ValueError, FileNotFoundError) as error:
        return report_error("sweep", error)
    out = sweep.out
    if args.dry_run:
        # What runs at once here: --max-concurrent, else as many trials as this machine's CPUs hold.
        concurrency = args.max_concurrent or max(1, int((os.cpu_count() or 1) // args.cpus_per_trial))
        print_trials(sweep, console, concurrency)
        return 0
    from sb3_stitch.sweep.runner import existing_trials, run_sweep

    existing = existing_trials(sweep)
    if existing and not args.resume:
        return report_error("sweep", f"{len(existing)} of the {len(sweep.trials)} trials already have run "
                                     f"directories under {out}; pass --resume to continue the sweep "
                                     f"(complete trials are skipped, or extended where the spec's budget "
                                     f"has grown) or choose another --out")
    try:
        make_datasets(sweep, console)
    except ValueError as error:  # DatasetError is a ConfigError, a ValueError
        return report_error("sweep", error)
    result = run_sweep(sweep, args.cpus_per_trial, args.gpus_per_trial, args.max_concurrent, args.retries,
                       args.address, args.num_threads, console)
    for name, error in result.errors.items():
        console.print(f"[red]failed[/red] {escape(name)}: {escape(error)}")
    if result.interrupted:
        part = "".join(f" --only {key}={','.join(values)}" for key, values in only.items())
        console.print(f"Sweep interrupted. Continue with: sb3-stitch sweep {args.spec} --out {out}{part} "
                      f"--resume",
                      markup=False, highlight=False, soft_wrap=True)
        return 130
    summarize_sweep(out, console)
    return 1 if result.n_failed else 0
