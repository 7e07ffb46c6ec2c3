"""The evaluation table every command prints: one row per split, the generalization gap below."""

from __future__ import annotations

import math
from typing import Any

from rich.console import Console
from rich.table import Table

from sb3_stitch.common.evaluation import SplitResult

COLUMNS = ("split", "success", "any step", "boxes on target", "steps to success", "episodes")


def results_table(results: dict[str, Any], title: str) -> Table:
    """A rich table of :func:`sb3_stitch.evaluate_stitching`-style results (any subset of the splits).

    ``success`` is the paper's metric (all boxes on target at the end of the episode), ``any step``
    counts episodes solved at some step, ``steps to success`` averages the first solved step over those;
    the caption holds the gap (train minus test success) when both splits are present.
    """
    table = Table(title=title)
    for column in COLUMNS:
        table.add_column(column, justify="left" if column == "split" else "right")
    for split, result in results.items():
        if not isinstance(result, SplitResult):
            continue
        steps = "-" if math.isnan(result.first_success_step) else f"{result.first_success_step:.1f}"
        table.add_row(split, f"{result.success:.3f}", f"{result.success_any:.3f}",
                      f"{result.boxes_on_target:.2f}", steps, str(result.n_episodes))
    if "gap" in results:
        table.caption = f"generalization gap (train - test success): {results['gap']:+.3f}"
    return table


def print_results(results: dict[str, Any], title: str, console: Console | None = None) -> None:
    (console or Console()).print(results_table(results, title))
