"""What the subcommands share: argparse value types and the error line."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable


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


def report_error(command: str, error: Exception | str) -> int:
    """Print ``sb3-stitch COMMAND: error: ...`` to stderr (argparse's style) and return exit status 2."""
    print(f"sb3-stitch {command}: error: {error}", file=sys.stderr)
    return 2
