"""Argparse value types shared by every command line of the project (``sb3-stitch``, ``python -m analysis``).

They live outside :mod:`sb3_stitch.cli` so that the analysis package's own command lines can use them
without importing the CLI, which stands on top of everything else.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
from collections.abc import Callable


def _bounded(text: str, cast: Callable[[str], float], low: float, strict: bool, kind: str) -> float:
    """``text`` as a number of ``kind`` above ``low``
    (argparse reports ``argument --option: must be ...``)."""
    try:
        value = cast(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be {kind}, got {text!r}") from None
    if not math.isfinite(value) or value < low or (strict and value == low):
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
THREADS_REASON = "this machine's CPUs; more torch threads than CPUs only contend for them"
num_threads = at_most(CPUS, THREADS_REASON)


SEED_MAX = 2 ** 32 - 1  # numpy's and SB3's seeding take 32-bit seeds


def seed_int(text: str) -> int:
    """A seed: an integer in [0, 2**32 - 1], one rule for every command."""
    value = non_negative_int(text)
    if value > SEED_MAX:
        raise argparse.ArgumentTypeError(f"must be at most 2**32 - 1 = {SEED_MAX:,} (numpy and SB3 take "
                                         f"32-bit seeds), got {value:,}")
    return value


def path_arg(text: str) -> Path:
    """A non-empty path: an empty value (an unset shell variable) would mean the current directory."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must be a path, got an empty string")
    return Path(text)
