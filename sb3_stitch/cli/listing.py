"""``sb3-stitch tasks`` and ``sb3-stitch runs ROOT``: what can be trained, and what has been.

Both print a table, or with ``--json`` one JSON list for scripts, so that nobody has to read the
README for a task id or walk run directories by hand for a sweep's state.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from envs import PAPER_TASKS, SPLITS, env_id
from sb3_stitch import runs
from sb3_stitch.argtypes import path_arg
from sb3_stitch.cli.options import report_error
from sb3_stitch.layout import CONFIG_FILE


def add_tasks_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.add_argument("--json", action="store_true", help="print a JSON list instead of the table")
    return parser


def add_runs_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.add_argument("root", type=path_arg, metavar="ROOT",
                        help="a run directory or a folder holding runs")
    parser.add_argument("--json", action="store_true", help="print a JSON list instead of the table")
    return parser


RUN_COLUMNS = ("run_dir", "algo", "task_id", "variant", "seed", "state", "steps", "total", "clock",
               "train_success", "test_success")


def task_rows() -> list[dict[str, Any]]:
    """One row per paper task: its id, regime, grid, boxes (on target for Few-to-Many), gymnasium ids."""
    rows = []
    for task_id, task in PAPER_TASKS.items():
        params = dict(task.params)
        rows.append({"task_id": task_id, "regime": task.regime, "grid_size": params["grid_size"],
                     "n_boxes": params["n_boxes"], "n_on_target": params.get("n_on_target"),
                     "gym_ids": [env_id(task, split) for split in SPLITS]})
    return rows


def run_rows(root: Path) -> list[dict[str, Any]]:
    """One row per run directory under ``root``: identity, state, steps and last success rates.

    ``steps`` and ``total`` count what the run's ``clock`` says: env steps online, updates offline.
    """
    from sb3_stitch.sweep.progress import read_progress  # reads run directories only (no Ray)

    if not root.is_dir():
        raise FileNotFoundError(f"ROOT {root} is not a directory: pass a run directory or a folder of runs")
    rows = []
    for config_path in sorted(root.rglob(CONFIG_FILE)):
        run_dir = config_path.parent
        row = dict.fromkeys(RUN_COLUMNS)
        try:  # one unreadable run is listed as such, not the end of the listing
            config, progress = runs.read_run_config(run_dir), read_progress(run_dir)
        except ValueError as error:
            rows.append({**row, "run_dir": str(run_dir), "state": f"unreadable: {error}"})
            continue
        rows.append({"run_dir": str(run_dir), "algo": config["algo"], "task_id": config["task_id"],
                     "variant": config.get("variant"), "seed": config["seed"], "state": progress.state,
                     "steps": progress.steps, "total": progress.total,
                     "clock": config.get("clock", "env steps"), "train_success": progress.train,
                     "test_success": progress.test})
    if not rows:
        raise FileNotFoundError(f"no run directory (holding {CONFIG_FILE}) under {root}")
    return rows


def print_rows(rows: Sequence[dict[str, Any]], title: str, as_json: bool, console: Console) -> None:
    """``rows`` as JSON, or as a table with one column per key (lists one item a line, None as '-').

    Ids are never folded: a table redirected to a file (80 columns) stays as wide as its rows.
    """
    if as_json:
        print(json.dumps(list(rows), indent=2))
        return
    table = Table(title=title)
    for column in rows[0]:
        table.add_column(column, no_wrap=True)
    for row in rows:
        table.add_row(*(_cell(value) for value in row.values()))
    console.width = max(console.width, table_width(rows))
    console.print(table)


def table_width(rows: Sequence[dict[str, Any]]) -> int:
    """Characters a table of ``rows`` needs: each column's widest cell or header, plus the borders."""
    widths = [max(len(column), *(max(map(len, _cell(row[column]).splitlines()), default=0) for row in rows))
              for column in rows[0]]
    return sum(widths) + 3 * len(widths) + 1


def _cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, list):
        return "\n".join(map(str, value))
    if isinstance(value, float):
        return f"{value:.3f}"
    return f"{value:,}" if isinstance(value, int) else str(value)


def run_tasks(args: argparse.Namespace, console: Console | None = None) -> int:
    print_rows(task_rows(), "the paper's tasks (sb3-stitch train --task REGIME --grid-size N --n-boxes K)",
               args.json, console or Console())
    return 0


def run_runs(args: argparse.Namespace, console: Console | None = None) -> int:
    try:
        rows = run_rows(args.root)
    except (FileNotFoundError, ValueError) as error:
        return report_error("runs", error)
    print_rows(rows, f"runs under {args.root}", args.json, console or Console())
    return 0
