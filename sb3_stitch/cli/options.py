"""What the subcommands share: argparse value types and the error line."""

from __future__ import annotations

import argparse
import sys


def positive_int(text: str) -> int:
    """An integer >= 1 (argparse reports ``argument --option: must be a positive integer, got ...``)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {value}")
    return value


def report_error(command: str, error: Exception | str) -> int:
    """Print ``sb3-stitch COMMAND: error: ...`` to stderr (argparse's style) and return exit status 2."""
    print(f"sb3-stitch {command}: error: {error}", file=sys.stderr)
    return 2


def non_negative_int(text: str) -> int:
    """An integer >= 0 (argparse reports ``argument --option: must be a non-negative integer, got ...``)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {value}")
    return value


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None


def positive_float(text: str) -> float:
    """A number > 0."""
    value = _number(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {value}")
    return value


def non_negative_float(text: str) -> float:
    """A number >= 0."""
    value = _number(text)
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value
