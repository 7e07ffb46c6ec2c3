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

from sb3_stitch.common.run_logger import PROGRESS_FILE
from sb3_stitch.common.run_state import COMPLETE, read_run_state
from sb3_stitch.runs import EVALUATIONS_FILE

if TYPE_CHECKING:
    from sb3_stitch.sweep.spec import Trial

_TAIL_BYTES = 8192


@dataclass(frozen=True)
class TrialProgress:
    state: str | None = None
    steps: int = 0
    total: int = 0
    steps_per_s: float = 0.0
    train: float | None = None
    test: float | None = None
    attempts: int = 0
    checkpointed_steps: int = 0  # env steps the run state records: where a resume continues from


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


def read_progress(run_dir: str | os.PathLike, attempts: int = 0) -> TrialProgress:
    run_dir = Path(run_dir)
    state = read_run_state(run_dir)
    if state is None:
        return TrialProgress(attempts=attempts)
    steps, rate = state.num_timesteps, 0.0
    # The last rows, not the last row: the final one of a run holds the closing update and evaluation
    # alone, without the time/ columns.
    header, rows = header_and_tail(run_dir / PROGRESS_FILE, n_lines=4)
    timed = [row for row in (dict(zip(header, row)) for row in rows)
             if row.get("time/total_timesteps") and row.get("time/fps")]
    if timed:
        try:
            steps = max(steps, int(float(timed[-1]["time/total_timesteps"])))
            rate = float(timed[-1]["time/fps"])
        except ValueError:
            pass
    train = test = None
    _, rows = header_and_tail(run_dir / EVALUATIONS_FILE, n_lines=12)
    for timesteps, split, metric, value in (row for row in rows if len(row) == 4):
        if metric == "success" and split == "train":
            train = float(value)
        elif metric == "success" and split == "test":
            test = float(value)
    return TrialProgress(state.state, steps, state.n_timesteps, rate, train, test, attempts,
                         state.num_timesteps)


def time_left(trials: Sequence[Trial], progress: Sequence[TrialProgress]) -> list[float | None]:
    """Seconds each trial still needs if the sweep is resumed now; None where no rate is known yet.

    A begun trial continues from the env steps its run state records (its last checkpoint) up to the
    budget recorded there, a new one from 0 up to the trial's budget. Its rate is its own (env steps
    per second of its latest process, SB3's ``time/fps``, which includes evaluations), else the median
    rate of the sweep's trials of the same agent and task, else of the same agent: one agent's cost per
    step barely depends on the seed, so a sweep's first trials say what the rest will cost. Complete
    trials need 0.

    Parameters
    ----------
    trials : sequence of Trial
    progress : sequence of TrialProgress
        :func:`read_progress` of each trial's run directory, in the same order.
    """
    by_task: dict[tuple[str, str], list[float]] = defaultdict(list)
    by_algo: dict[str, list[float]] = defaultdict(list)
    for trial, info in zip(trials, progress):
        if info.steps_per_s > 0:
            by_task[trial.algo_label, trial.task_id].append(info.steps_per_s)
            by_algo[trial.algo_label].append(info.steps_per_s)
    left: list[float | None] = []
    for trial, info in zip(trials, progress):
        if info.state == COMPLETE:
            left.append(0.0)
            continue
        rates = ([info.steps_per_s] if info.steps_per_s > 0
                 else by_task.get((trial.algo_label, trial.task_id)) or by_algo.get(trial.algo_label))
        steps = max((info.total or trial.n_timesteps) - info.checkpointed_steps, 0)
        left.append(steps / statistics.median(rates) if rates else None)
    return left
