"""SB3's logger for a run directory, able to continue the logs of a run resumed from a checkpoint.

A resumed run keeps one ``progress.csv`` and one tensorboard history: the CSV is cut back to the rows
it had at the checkpoint and continued, and the tensorboard writer purges the events a crashed
process wrote after the checkpoint (``SummaryWriter(purge_step=...)``), so no step appears twice and
none is missing.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from stable_baselines3.common import logger as sb3_logger
from stable_baselines3.common.logger import CSVOutputFormat, KVWriter, Logger, TensorBoardOutputFormat

from sb3_stitch.layout import PROGRESS_FILE, TENSORBOARD_DIR



class ContinuedCSVOutputFormat(CSVOutputFormat):
    """SB3's CSV writer over an existing file, keeping its header and first ``keep_rows`` rows."""

    def __init__(self, filename: str | os.PathLike, keep_rows: int) -> None:
        path = Path(filename)
        lines = path.read_text().splitlines(keepends=True) if path.exists() else []
        if lines and len(lines) < keep_rows + 1:
            raise ValueError(f"{path} has {len(lines) - 1} rows, fewer than the {keep_rows} its checkpoint "
                             f"recorded")
        super().__init__(str(path))
        if lines:
            self.keys = lines[0].rstrip("\n").split(self.separator)
            self.file.writelines(lines[:keep_rows + 1])
            self.file.flush()


class ContinuedTensorBoardOutputFormat(TensorBoardOutputFormat):
    """SB3's tensorboard writer that hides earlier events at or after ``purge_step``."""

    def __init__(self, folder: str | os.PathLike, purge_step: int) -> None:
        self.writer = sb3_logger.SummaryWriter(log_dir=str(folder), purge_step=purge_step)
        self._is_closed = False


def count_csv_rows(path: Path) -> int:
    """Data rows of a CSV file (0 when it does not exist)."""
    if not path.exists():
        return 0
    with path.open("rb") as handle:
        return max(sum(1 for _ in handle) - 1, 0)


def make_run_logger(run_dir: str | os.PathLike, resume: Mapping[str, Any] | None = None,
                    tensorboard: bool = True) -> Logger:
    """SB3 logger writing ``progress.csv`` and, where tensorboard is installed, events under ``tb/``.

    Parameters
    ----------
    run_dir : path
        The run directory.
    resume : mapping, optional
        A :class:`RunLogState` state from a checkpoint: continue the logs from there.
    tensorboard : bool
        Write tensorboard events when the package is installed.
    """
    run_dir = Path(run_dir)
    csv_path = run_dir / PROGRESS_FILE
    formats: list[KVWriter]
    if resume is None:
        formats = [CSVOutputFormat(str(csv_path))]
    else:
        formats = [ContinuedCSVOutputFormat(csv_path, resume["progress_rows"])]
    if tensorboard and sb3_logger.SummaryWriter is not None:
        folder = run_dir / TENSORBOARD_DIR
        formats.append(TensorBoardOutputFormat(str(folder)) if resume is None
                       else ContinuedTensorBoardOutputFormat(folder, resume["num_timesteps"] + 1))
    return Logger(str(run_dir), formats)


class RunLogState:
    """The run's SB3 logger, and its part of a checkpoint.

    The checkpoint part is the number of rows written so far and the values recorded but not yet
    dumped: SB3 records the ``train/*`` values of an update phase and writes them at the next dump,
    during the following rollout, so a checkpoint between the two must carry them for that row to be
    whole.

    Usage: ``load_state_dict`` (when resuming) then :meth:`attach` to give the model its logger.
    """

    def __init__(self, run_dir: str | os.PathLike, tensorboard: bool = True) -> None:
        self.run_dir = Path(run_dir)
        self.tensorboard = tensorboard
        self.model: Any = None
        self._restored: Mapping[str, Any] | None = None

    def attach(self, model: Any) -> Logger:
        """Give ``model`` the run's logger, continuing the restored logs if there are any."""
        logger = make_run_logger(self.run_dir, self._restored, self.tensorboard)
        if self._restored is not None:
            logger.name_to_value.update(self._restored["name_to_value"])
            logger.name_to_count.update(self._restored["name_to_count"])
            logger.name_to_excluded.update(self._restored["name_to_excluded"])
        model.set_logger(logger)
        self.model = model
        return logger

    def state_dict(self) -> dict[str, Any]:
        logger = self.model.logger
        return {"progress_rows": count_csv_rows(self.run_dir / PROGRESS_FILE),
                "num_timesteps": int(self.model.num_timesteps),
                "name_to_value": dict(logger.name_to_value), "name_to_count": dict(logger.name_to_count),
                "name_to_excluded": dict(logger.name_to_excluded)}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self._restored = dict(state)
