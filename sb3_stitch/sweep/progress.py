"""A trial's progress read from its run directory: state, env steps, rate and last success rates.

Only the header and the last line of ``progress.csv`` and ``evaluations.csv`` are read, so polling a
large sweep every second stays cheap whatever the length of its logs. :func:`time_left` turns the rates
measured so far into what the rest of a sweep will cost, for planning it over sessions.
"""

from __future__ import annotations

import csv
import io
import os
import statistics
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from sb3_stitch.common.checkpoints import latest_checkpoint
from sb3_stitch.common.run_state import COMPLETE, read_run_state
from sb3_stitch.layout import CHECKPOINT_DIR, EVALUATIONS_FILE, PROGRESS_FILE

if TYPE_CHECKING:
    from sb3_stitch.sweep.spec import Trial

_TAIL_BYTES = 8192
# A process's own rate counts once it has trained this long: just after a start or a resume, SB3's
# time/fps is mostly warm-up (buffer filling, the first evaluation).
MIN_RATE_SECONDS = 120.0


@dataclass(frozen=True)
class TrialProgress:
    state: str | None = None
    steps: int = 0
    total: int = 0
    steps_per_s: float = 0.0
    train: float | None = None
    test: float | None = None
    attempts: int = 0
    elapsed: float = 0.0  # seconds the latest process had trained at the row its rate comes from
    resume_from: int = 0  # env steps a resume continues from (read_progress(resume_point=True))


def header_and_tail(path: Path, n_lines: int = 1) -> tuple[list[str], list[list[str]]]:
    """The CSV header and its last ``n_lines`` complete rows, reading the file's end only."""
    if not path.is_file():
        return [], []
    with path.open("rb") as handle:
        header = handle.readline().decode()
        size = handle.seek(0, os.SEEK_END)
        handle.seek(max(size - _TAIL_BYTES, len(header)))
        tail = handle.read().decode(errors="replace")
    lines = [line for line in tail.splitlines()[1 if size - _TAIL_BYTES > len(header) else 0:] if line]
    rows = list(csv.reader(io.StringIO("\n".join(lines[-n_lines:]))))
    return next(csv.reader([header])) if header else [], rows


def read_progress(run_dir: str | os.PathLike, attempts: int = 0, resume_point: bool = False
                  ) -> TrialProgress:
    """What the run directory says of a trial; ``resume_point`` also reads where a resume (or the
    extension of a complete run) would start: its latest checkpoint, since the run state's step count
    is later for a run that failed mid-way."""
    run_dir = Path(run_dir)
    state = read_run_state(run_dir)
    if state is None:
        return TrialProgress(attempts=attempts)
    steps, rate, elapsed = state.num_timesteps, 0.0, 0.0
    # The last rows, not the last row: the final one of a run holds the closing update and evaluation
    # alone, without the time/ columns.
    header, rows = header_and_tail(run_dir / PROGRESS_FILE, n_lines=4)
    timed = [row for row in (dict(zip(header, row)) for row in rows)
             if row.get("time/total_timesteps") and row.get("time/fps")]
    if timed:
        try:
            steps = max(steps, int(float(timed[-1]["time/total_timesteps"])))
            rate = float(timed[-1]["time/fps"])
            elapsed = float(timed[-1].get("time/time_elapsed") or 0.0)
        except ValueError:
            pass
    train = test = None
    _, rows = header_and_tail(run_dir / EVALUATIONS_FILE, n_lines=12)
    for timesteps, split, metric, value in (row for row in rows if len(row) == 4):
        if metric == "success" and split == "train":
            train = float(value)
        elif metric == "success" and split == "test":
            test = float(value)
    resume_from = 0
    if resume_point:
        checkpoint = latest_checkpoint(run_dir / CHECKPOINT_DIR, verify_hashes=False)
        resume_from = checkpoint.num_timesteps if checkpoint else 0
    return TrialProgress(state.state, steps, state.n_timesteps, rate, train, test, attempts, elapsed,
                         resume_from)


def time_left(trials: Sequence[Trial], progress: Sequence[TrialProgress]) -> list[float | None]:
    """Seconds each trial still needs if the sweep is resumed now; None where no rate is known yet.

    A trial trains up to its budget (:attr:`~sb3_stitch.sweep.spec.Trial.n_timesteps`, which a resume
    or an extension trains a begun run to) from its ``resume_from``, 0 for a new one; a complete trial
    needs 0 unless its budget has grown since. Its rate is its own (env steps per second of its latest
    process, SB3's ``time/fps``, which includes evaluations) once that process has trained
    :data:`MIN_RATE_SECONDS`; else the median rate of the sweep's measured trials of the same agent,
    task and variant, else of the same agent and variant, else of the same agent: one agent's cost per
    step barely depends on the seed, so a sweep's first trials say what the rest will cost.

    Parameters
    ----------
    trials : sequence of Trial
    progress : sequence of TrialProgress
        :func:`read_progress` of each trial's run directory (``resume_point=True``), in the same order.
    """
    def keys(trial: Trial) -> tuple[tuple[str, ...], ...]:
        return ((trial.algo_label, trial.task_id, trial.variant), (trial.algo_label, trial.variant),
                (trial.algo_label,))

    measured: dict[tuple[str, ...], list[float]] = defaultdict(list)
    for trial, info in zip(trials, progress):
        if info.steps_per_s > 0 and info.elapsed >= MIN_RATE_SECONDS:
            for key in keys(trial):
                measured[key].append(info.steps_per_s)
    left: list[float | None] = []
    for trial, info in zip(trials, progress):
        if info.state == COMPLETE and info.steps >= trial.n_timesteps:
            left.append(0.0)
            continue
        if info.steps_per_s > 0 and info.elapsed >= MIN_RATE_SECONDS:
            rate = info.steps_per_s
        else:
            rate = next((statistics.median(measured[key]) for key in keys(trial) if measured.get(key)), None)
        steps = max(trial.n_timesteps - info.resume_from, 0)
        left.append(steps / rate if rate else None)
    return left


def format_duration(seconds: float | None) -> str:
    """``"?"`` (unknown), ``"-"`` (nothing left), seconds below a minute, minutes below an hour, hours."""
    if seconds is None:
        return "?"
    if seconds == 0:
        return "-"
    if seconds < 60:
        return f"{seconds:.0f} s"
    return f"{seconds / 60:.0f} min" if seconds < 3600 else f"{seconds / 3600:.1f} h"


def time_left_summary(left: Sequence[float | None], concurrency: int) -> str:
    """What the trials still need in all: trial-hours, and wall-clock hours at ``concurrency`` at a time."""
    known = [seconds for seconds in left if seconds is not None]
    if not known:
        return "time left: not known until a trial of each agent has trained for a while"
    pending = [seconds for seconds in known if seconds > 0]
    hours = sum(pending) / 3600
    # Never less than the longest trial, and fewer trials than slots leave slots idle.
    wall = max([*pending, sum(pending) / max(1, min(concurrency, len(pending)))]) / 3600
    line = (f"time left at the measured rates: {hours:.1f} trial-hours, about {wall:.1f} h "
            f"with {concurrency} trial{'s' if concurrency > 1 else ''} at a time")
    unknown = len(left) - len(known)
    if unknown:
        line += f", plus {unknown} trial{'s' if unknown > 1 else ''} of agents with no measured rate yet"
    return line
