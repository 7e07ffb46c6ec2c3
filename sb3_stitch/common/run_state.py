"""What a run directory holds, said truthfully: ``running``, ``interrupted``, ``failed`` or ``complete``.

Training writes ``run_state.json`` when it starts, at every checkpoint, and when it ends. A process
killed without a chance to write (SIGKILL, OOM, power loss) leaves ``running`` behind; the recorded
pid and host let any reader on the same host see that the process is gone and report the run as
``interrupted``. On another host a live process cannot be told from a dead one, so such a run reads
as ``running`` with its host named.
"""

from __future__ import annotations

import json
import os
import socket
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from sb3_stitch.layout import RUN_STATE_FILE

RUNNING, INTERRUPTED, FAILED, COMPLETE = "running", "interrupted", "failed", "complete"
STATES = (RUNNING, INTERRUPTED, FAILED, COMPLETE)


@dataclass(frozen=True)
class RunState:
    """One run's state.

    Attributes
    ----------
    state : {"running", "interrupted", "failed", "complete"}
    num_timesteps : int
        Env steps done (all envs together) when the state was written; for a running run, at its
        last checkpoint.
    n_timesteps : int
        The run's configured total.
    time : str
        When the state was written (ISO 8601, UTC).
    pid, host : int, str
        The training process.
    error : str, optional
        A failed run's error message.
    stale : bool
        Read as ``running`` but its process is gone: reported as ``interrupted``.
    """

    state: str
    num_timesteps: int
    n_timesteps: int
    time: str
    pid: int
    host: str
    error: str | None = None
    stale: bool = False

    @property
    def is_complete(self) -> bool:
        return self.state == COMPLETE

    def describe(self) -> str:
        """One line for tables and messages, e.g. ``interrupted at 12,800 / 400,000 env steps``."""
        text = f"{self.state} at {self.num_timesteps:,} / {self.n_timesteps:,} env steps"
        if self.stale:
            text += f" (its process {self.pid} on {self.host} is gone)"
        elif self.state == RUNNING:
            text += f" (process {self.pid} on {self.host})"
        if self.error:
            text += f": {self.error}"
        return text


def write_run_state(run_dir: str | os.PathLike, state: str, num_timesteps: int, n_timesteps: int,
                    error: str | None = None) -> RunState:
    """Record ``state`` for this process (atomically: a reader never sees half a file)."""
    if state not in STATES:
        raise ValueError(f"state must be one of {STATES}, got {state!r}")
    record = RunState(state, int(num_timesteps), int(n_timesteps),
                      time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), os.getpid(), socket.gethostname(),
                      error)
    path = Path(run_dir) / RUN_STATE_FILE
    tmp = path.with_name(f".{RUN_STATE_FILE}.tmp-{os.getpid()}")
    fields = asdict(record)
    del fields["stale"]
    tmp.write_text(json.dumps(fields, indent=2) + "\n")
    os.replace(tmp, path)
    return record


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def read_run_state(run_dir: str | os.PathLike) -> RunState | None:
    """The run's state, None for a run written before run states existed.

    A ``running`` state whose process is gone from this host is returned as ``interrupted`` with
    ``stale=True``. Raises ValueError naming the file when it is corrupt.
    """
    path = Path(run_dir) / RUN_STATE_FILE
    if not path.is_file():
        return None
    try:
        fields: dict[str, Any] = json.loads(path.read_text())
        record = RunState(**fields)
    except (ValueError, TypeError) as error:
        raise ValueError(f"{path} is not a valid run state: {error}") from None
    if record.state not in STATES:
        raise ValueError(f"{path}: state must be one of {STATES}, got {record.state!r}")
    if record.state == RUNNING and record.host == socket.gethostname() and not _process_alive(record.pid):
        return replace(record, state=INTERRUPTED, stale=True)
    return record
