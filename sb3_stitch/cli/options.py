"""What the subcommands share: argparse value types, output path checks and the error line."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable
from pathlib import Path

from sb3_stitch.errors import ConfigError


def _bounded(text: str, cast: Callable[[str], float], low: float, strict: bool, kind: str) -> float:
    """``text`` as a number of ``kind`` above ``low``
    (argparse reports ``argument --option: must be ...``)."""
    try:
        value = cast(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be {kind}, got {text!r}") from None
    if value < low or (strict and value == low):
        raise argparse.ArgumentTypeError(f"must be {kind}, got {value}")
    return value


def positive_int(text: str) -> int:
    """An integer >= 1."""
    return _bounded(text, int, 0, True, "a positive integer")


def non_negative_int(text: str) -> int:
    """An integer >= 0."""
    return _bounded(text, int, 0, False, "a non-negative integer")


def positive_float(text: str) -> float:
    """A number > 0."""
    return _bounded(text, float, 0.0, True, "a number > 0")


def non_negative_float(text: str) -> float:
    """A number >= 0."""
    return _bounded(text, float, 0.0, False, "a number >= 0")


def at_most(high: int, reason: str) -> Callable[[str], int]:
    """An argparse type: a positive integer up to ``high``; above it the message gives ``reason``.

    Values far beyond what a command can use are accepted by a plain ``positive_int`` and fail hours
    later (or never end); the bound says why it is there.
    """
    def parse(text: str) -> int:
        value = positive_int(text)
        if value > high:
            raise argparse.ArgumentTypeError(f"must be at most {high:,} ({reason}), got {value:,}")
        return value

    parse.__name__ = "positive_int"  # argparse names the type in its messages
    return parse


CPUS = os.cpu_count() or 1
num_threads = at_most(CPUS, "this machine's CPUs; more torch threads than CPUs only contend for them")


def output_dir(path: Path, option: str) -> Path:
    """``path``, checked to be a directory that exists or can be created and written into.

    Raises
    ------
    ConfigError
        Naming ``option`` when ``path`` is a file, lies under a file, or its nearest existing
        ancestor is not writable: found before any work, not when the first file is written.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{option} {path} is a file, not a directory")
    ancestor = path
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ConfigError(f"{option} {path} cannot be created: {ancestor} is a file, not a directory")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise ConfigError(f"{option} {path} cannot be written: no write permission in {ancestor}")
    return path


def output_file(path: Path, option: str, suffix: str) -> Path:
    """``path``, checked to be a writable file path ending in ``suffix`` (ConfigError naming ``option``)."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{option} {path} is a directory; give a file path ending in {suffix}")
    if path.suffix.lower() != suffix:
        raise ConfigError(f"{option} {path} must end in {suffix} (the file format), got "
                          f"{path.suffix or 'no extension'}")
    output_dir(path.parent, f"{option} {path}: folder")
    return path


def show_progress(requested: bool = True) -> bool:
    """Whether to draw a progress bar: when asked for and stdout is a terminal.

    Redirected to a log file (sweeps, nohup, CI), a bar's every redraw would become a line of its own.
    """
    return requested and sys.stdout.isatty()


def report_error(command: str, error: Exception | str) -> int:
    """Print ``sb3-stitch COMMAND: error: ...`` to stderr (argparse's style) and return exit status 2."""
    print(f"sb3-stitch {command}: error: {error}", file=sys.stderr)
    return 2
