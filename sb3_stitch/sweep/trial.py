"""One sweep trial: an :class:`~sb3_stitch.experiment.Experiment` that starts, resumes, extends or is
skipped by its run state.

This is what a Ray task executes, and it knows nothing of Ray: whether the run directory holds a
complete run (skip it, or extend it from its final checkpoint when the spec's budget has grown), a
stopped or killed one (resume from its checkpoint) or nothing (start) is read from the directory
itself, so a retry after a dead worker and a ``sweep --resume`` after a dead driver take the same path.
An extended run is the run the longer budget would have trained from the start, bit for bit: nothing
in training depends on the total (the evaluations keep the run's own interval, and draw from their
own stream). Every attempt is logged to ``<run_dir>.log`` beside the run directory.
"""

from __future__ import annotations

import os
import socket
from dataclasses import replace
from pathlib import Path
from typing import Any, TextIO

from sb3_stitch.common.checkpoints import latest_checkpoint
from sb3_stitch.common.evaluation import SplitResult
from sb3_stitch.common.run_state import (FAILED, INTERRUPTED, RUNNING, RunState, read_run_state,
                                         write_run_state)
from sb3_stitch.errors import ConfigError
from sb3_stitch.experiment import Experiment, Outcome, TrainOptions, diverged
from sb3_stitch.layout import CHECKPOINT_DIR, CONFIG_FILE
from sb3_stitch.runs import read_run_config

SKIP, EXTEND, RESUME, START = "skip", "extend", "resume", "start"
DIVERGED, OVER_BUDGET, NO_CHECKPOINT = "diverged", "over budget", "no checkpoint"
# A diverged trial's resume would repeat its diverging updates exactly (its config is the run's).
DIVERGED_TRIAL_HINT = ("a sweep neither resumes nor restarts a diverged trial: change its settings in the "
                       "spec (a new variant is a new trial), or delete its run directory to run it again")


class TrialError(RuntimeError):
    """A trial whose training failed by itself (bad config, divergence): not worth a blind retry."""


def trial_log_path(run_dir: str | os.PathLike) -> Path:
    run_dir = Path(run_dir)
    return run_dir.with_name(f"{run_dir.name}.log")


def attempts_so_far(run_dir: str | os.PathLike) -> int:
    """How many attempts the trial's log records."""
    path = trial_log_path(run_dir)
    if not path.is_file():
        return 0
    return sum(line.startswith("attempt ") for line in path.read_text().splitlines())


def planned_action(run_dir: str | os.PathLike, state: RunState | None, budget: int | None = None) -> str:
    """What a sweep does with a trial whose run directory holds ``state`` (its :func:`read_run_state`),
    when its spec asks for ``budget`` (:attr:`~sb3_stitch.sweep.spec.Trial.n_timesteps`; None: the run's
    own).

    ``SKIP`` a complete run of that budget, ``EXTEND`` a complete run of a smaller one (``NO_CHECKPOINT``
    where it holds no checkpoint to go on from, as a record copied without one), ``OVER_BUDGET`` one of
    a larger (a run cannot be shortened: see :func:`refusal_message`), ``DIVERGED`` a run
    stopped by a non-finite loss (left as it is: see :data:`DIVERGED_TRIAL_HINT`), ``RESUME`` a begun
    one (its ``config.yml`` exists: stopped, killed, failed otherwise or older than run states),
    ``START`` the rest. The one rule behind :func:`run_trial`, the sweep's choice of trials to launch
    and ``sweep --dry-run``.
    """
    if state is not None and state.is_complete:
        if budget is None or budget == state.n_timesteps:
            return SKIP
        if budget < state.n_timesteps:
            return OVER_BUDGET
        # A checkpoint folder left empty or half-written is no checkpoint either: resuming would fail.
        has_checkpoint = latest_checkpoint(Path(run_dir) / CHECKPOINT_DIR, verify_hashes=False)
        return EXTEND if has_checkpoint is not None else NO_CHECKPOINT
    if diverged(state):
        return DIVERGED
    return RESUME if (Path(run_dir) / CONFIG_FILE).is_file() else START


def refusal_message(action: str, run_dir: str | os.PathLike, state: RunState, budget: int) -> str | None:
    """Why a sweep trains a trial of this :func:`planned_action` not at all (None: it trains or skips it)."""
    if action == DIVERGED:
        return f"{run_dir}: the run is {state.describe()}; {DIVERGED_TRIAL_HINT}"
    if action == NO_CHECKPOINT:
        return (f"{run_dir}: the run is {state.describe()}, less than the spec's {budget:,}, and holds no "
                f"complete checkpoint to extend it from (a record without its {CHECKPOINT_DIR}/?): copy "
                f"the run directory whole, or train it again under another --out")
    if action == OVER_BUDGET:
        return (f"{run_dir}: the run is {state.describe()}, more than the spec's {budget:,}; a run cannot "
                f"be shortened: give the spec its earlier budget, or another --out for the shorter runs")
    return None


def run_trial(options: TrainOptions, run_dir: str | os.PathLike, num_threads: int = 1,
              budget: int | None = None) -> dict[str, Any]:
    """Run, resume, extend or skip the trial that ``options`` train into ``run_dir``, to ``budget`` (the
    trial's :attr:`~sb3_stitch.sweep.spec.Trial.n_timesteps`; None: a begun run's own budget).

    Returns a summary ``{"state", "num_timesteps", "attempt", "host", "pid"}``. Raises
    :class:`TrialError` when training itself fails, or the run cannot train to ``budget``.
    """
    run_dir = Path(run_dir)
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    state = read_run_state(run_dir)
    attempt = attempts_so_far(run_dir) + 1
    where = f"on {socket.gethostname()} (pid {os.getpid()})"
    action = planned_action(run_dir, state, budget)
    refusal = refusal_message(action, run_dir, state, budget)
    if refusal is not None:
        raise TrialError(refusal)
    if action == SKIP:
        return {"state": state.state, "num_timesteps": state.num_timesteps, "attempt": attempt - 1,
                "host": socket.gethostname(), "pid": os.getpid(), "skipped": True}
    if action in (RESUME, EXTEND):
        if state is not None and state.state == RUNNING:
            # The scheduler runs one attempt of a trial at a time: a "running" state left by a previous
            # attempt on another host (whose pid cannot be checked from here) belongs to a dead process.
            write_run_state(run_dir, INTERRUPTED, state.num_timesteps, state.n_timesteps)
        checkpoint = latest_checkpoint(run_dir / CHECKPOINT_DIR, verify_hashes=False)
        clock = read_run_config(run_dir, required=()).get("clock", "env steps")
        start = (f"checkpoint at {checkpoint.num_timesteps:,} {clock}" if checkpoint
                 else "step 0 (no checkpoint)")
        verb = "extending" if action == EXTEND else "resuming"
        to = f", to {budget:,} {clock}" if budget is not None else ""
        line = f"attempt {attempt} {where}: {verb} from the {start}{to}"
        options = TrainOptions(resume=run_dir, timesteps=budget, no_progress_bar=True,
                               num_threads=num_threads)
    else:
        line = f"attempt {attempt} {where}: starting"
        options = replace(options, no_progress_bar=True, num_threads=num_threads, overwrite=True)
    with trial_log_path(run_dir).open("a") as log:
        _log(log, line)
        try:
            experiment = Experiment.prepare(options, lambda text: _log(log, text))
            outcome = experiment.run()
        except (ConfigError, ValueError, FileNotFoundError) as error:
            _log(log, f"error: {error}")
            raise TrialError(f"{run_dir}: {error}") from None
        _log(log, _outcome_line(outcome, experiment.request.clock))
    if outcome.state == FAILED:
        raise TrialError(f"{run_dir}: {outcome.error}")
    return {"state": outcome.state, "num_timesteps": outcome.num_timesteps, "attempt": attempt,
            "host": socket.gethostname(), "pid": os.getpid(), "skipped": False}


def _log(log: TextIO, line: str) -> None:
    log.write(line + "\n")
    log.flush()


def _outcome_line(outcome: Outcome, clock: str) -> str:
    """``complete at 800 / 800 env steps (train success 0.750, test success 0.250)``; ``clock``: what the
    run counts (updates offline)."""
    success = ", ".join(f"{split} success {result.success:.3f}" for split, result in outcome.results.items()
                        if isinstance(result, SplitResult))
    line = f"{outcome.state} at {outcome.num_timesteps:,} / {outcome.n_timesteps:,} {clock}"
    line += f" ({success})" if success else ""
    return line + (f": {outcome.error}" if outcome.error else "")
