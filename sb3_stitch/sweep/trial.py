"""One sweep trial: an ``sb3-stitch train`` run that starts, resumes or is skipped by its run state.

This is what a Ray task executes, and it knows nothing of Ray: whether the run directory holds a
complete run (skip it), a stopped or killed one (``--resume`` from its checkpoint) or nothing (start)
is read from the directory itself, so a retry after a dead worker and a ``sweep --resume`` after a
dead driver take the same path. Every attempt is logged to ``<run_dir>.log`` beside the run directory.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import socket
from pathlib import Path
from typing import Any

from rich.console import Console

from sb3_stitch.common.checkpoints import latest_checkpoint
from sb3_stitch.common.run_state import INTERRUPTED, RUNNING, RunState, read_run_state, write_run_state
from sb3_stitch.runs import CHECKPOINT_DIR, CONFIG_FILE

STOPPED_STATUSES = (130, 143)  # sb3-stitch train stopped by SIGINT / SIGTERM
SKIP, RESUME, START = "skip", "resume", "start"


class TrialError(RuntimeError):
    """A trial whose ``sb3-stitch train`` failed by itself (bad config, a bug): not worth a blind retry."""


def trial_log_path(run_dir: str | os.PathLike) -> Path:
    run_dir = Path(run_dir)
    return run_dir.with_name(f"{run_dir.name}.log")


def attempts_so_far(run_dir: str | os.PathLike) -> int:
    """How many attempts the trial's log records."""
    path = trial_log_path(run_dir)
    if not path.is_file():
        return 0
    return sum(line.startswith("attempt ") for line in path.read_text().splitlines())


def planned_action(run_dir: str | os.PathLike, state: RunState | None) -> str:
    """What a sweep does with a trial whose run directory holds ``state`` (its :func:`read_run_state`).

    ``SKIP`` a complete run, ``RESUME`` a begun one (its ``config.yml`` exists: stopped, killed, failed
    or older than run states), ``START`` the rest. The one rule behind :func:`run_trial`, the sweep's
    choice of trials to launch and ``sweep --dry-run``.
    """
    if state is not None and state.is_complete:
        return SKIP
    return RESUME if (Path(run_dir) / CONFIG_FILE).is_file() else START


def run_trial(argv: list[str] | tuple[str, ...], run_dir: str | os.PathLike,
              num_threads: int = 1) -> dict[str, Any]:
    """Run, resume or skip the trial whose ``sb3-stitch train`` command line is ``argv``.

    Returns a summary ``{"state", "num_timesteps", "attempt", "host", "pid"}``. Raises
    :class:`TrialError` when training itself fails.
    """
    from sb3_stitch.cli.train import add_train_arguments, run_train

    run_dir = Path(run_dir)
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    state = read_run_state(run_dir)
    attempt = attempts_so_far(run_dir) + 1
    where = f"on {socket.gethostname()} (pid {os.getpid()})"
    action = planned_action(run_dir, state)
    if action == SKIP:
        return {"state": state.state, "num_timesteps": state.num_timesteps, "attempt": attempt - 1,
                "host": socket.gethostname(), "pid": os.getpid(), "skipped": True}
    if action == RESUME:
        if state is not None and state.state == RUNNING:
            # The scheduler runs one attempt of a trial at a time: a "running" state left by a previous
            # attempt on another host (whose pid cannot be checked from here) belongs to a dead process.
            write_run_state(run_dir, INTERRUPTED, state.num_timesteps, state.n_timesteps)
        checkpoint = latest_checkpoint(run_dir / CHECKPOINT_DIR, verify_hashes=False)
        start = (f"checkpoint at {checkpoint.num_timesteps:,} env steps" if checkpoint
                 else "step 0 (no checkpoint)")
        line = f"attempt {attempt} {where}: resuming from the {start}"
        command = ["--resume", str(run_dir), "--no-progress-bar", "--num-threads", str(num_threads)]
    else:
        line = f"attempt {attempt} {where}: starting"
        command = [*argv[1:], "--no-progress-bar", "--num-threads", str(num_threads), "--overwrite"]
    args = add_train_arguments(argparse.ArgumentParser()).parse_args(command)
    with trial_log_path(run_dir).open("a") as log:
        log.write(line + "\n")
        log.flush()
        with contextlib.redirect_stderr(log):
            status = run_train(args, Console(file=log, width=120, force_terminal=False))
    final = read_run_state(run_dir)
    summary = {"state": final.state if final else "failed",
               "num_timesteps": final.num_timesteps if final else 0,
               "attempt": attempt, "host": socket.gethostname(), "pid": os.getpid(), "skipped": False}
    if status == 0 or status in STOPPED_STATUSES:
        return summary
    tail = trial_log_path(run_dir).read_text().strip().splitlines()[-1:]
    raise TrialError(f"{run_dir}: sb3-stitch train exited with status {status}: {' '.join(tail)}")
