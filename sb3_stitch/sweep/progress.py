"""A trial's progress read from its run directory: state, env steps, rate and last success rates.

Only the header and the last line of ``progress.csv`` and ``evaluations.csv`` are read, so polling a
large sweep every second stays cheap whatever the length of its logs.
"""

from __future__ import annotations

import csv
import io
import os
from dataclasses import dataclass
from pathlib import Path

from sb3_stitch.common.run_logger import PROGRESS_FILE
from sb3_stitch.common.run_state import read_run_state
from sb3_stitch.runs import EVALUATIONS_FILE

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
    header, rows = header_and_tail(run_dir / PROGRESS_FILE)
    if rows and "time/total_timesteps" in header:
        row = dict(zip(header, rows[-1]))
        try:
            steps = max(steps, int(float(row["time/total_timesteps"])))
            rate = float(row.get("time/fps") or 0.0)
        except ValueError:
            pass
    train = test = None
    _, rows = header_and_tail(run_dir / EVALUATIONS_FILE, n_lines=12)
    for timesteps, split, metric, value in (row for row in rows if len(row) == 4):
        if metric == "success" and split == "train":
            train = float(value)
        elif metric == "success" and split == "test":
            test = float(value)
    return TrialProgress(state.state, steps, state.n_timesteps, rate, train, test, attempts)
