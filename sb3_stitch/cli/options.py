"""What the subcommands share beyond the value types (:mod:`sb3_stitch.argtypes`): progress bars and the
error line."""

from __future__ import annotations

import sys


def show_progress(requested: bool = True) -> bool:
    """Whether to draw a progress bar: when asked for and stdout is a terminal.

    Redirected to a log file (sweeps, nohup, CI), a bar's every redraw would become a line of its own.
    """
    return requested and sys.stdout.isatty()


def report_error(command: str, error: Exception | str) -> int:
    """Print ``sb3-stitch COMMAND: error: ...`` to stderr (argparse's style) and return exit status 2."""
    print(f"sb3-stitch {command}: error: {error}", file=sys.stderr)
    return 2
