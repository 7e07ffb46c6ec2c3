"""SIGINT / SIGTERM as a request to stop training at its next safe point, not as a traceback."""

from __future__ import annotations

import signal
import threading
from types import FrameType
from typing import Any

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopOnSignals:
    """While active, SIGINT and SIGTERM ask the bound model to stop (``request_stop()``).

    A signal that arrives before a model is bound is remembered and passed on at :meth:`bind`. Further
    signals (a second Ctrl-C while a checkpoint is being written) only repeat the request, so nothing
    is cut off half-written. The exit status of a stopped command is ``128 + signal number``: 130
    for SIGINT, 143 for SIGTERM, as shells report them.
    """

    def __init__(self) -> None:
        self.received: int | None = None
        self._model: Any = None
        self._previous: dict[int, Any] = {}

    def __enter__(self) -> StopOnSignals:
        if threading.current_thread() is not threading.main_thread():
            return self  # Python delivers signals to the main thread only; nothing to install here
        for signum in STOP_SIGNALS:
            self._previous[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc_info: Any) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.received is None:
            self.received = signum
        if self._model is not None:
            self._model.request_stop()

    def bind(self, model: Any) -> None:
        """Direct stop requests to ``model`` (and pass on one that already arrived)."""
        self._model = model
        if self.received is not None:
            model.request_stop()

    @property
    def exit_status(self) -> int:
        return 128 + int(self.received or 0)

    @property
    def name(self) -> str:
        return signal.Signals(self.received).name if self.received else ""
