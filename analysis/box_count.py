"""Issue 31's box-count table: does the gap widen with more boxes on their targets in training?

The tasks are Few-to-Many with one box count and 1 .. n_boxes - 1 of them on target in training (none
at test), and No Stitching with the same boxes, where none starts on target (train = test): the
paper's figure all_three_setups_generalized as a table, per agent and n_on_target, with each setting's
closed/open label and support coverage from the records (as :func:`analysis.experiments.support_table`
reads them).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import pandas as pd

from analysis.experiments import common_label
from analysis.records import load_records
from analysis.runs import final_values, find_run_dirs, load_runs
from analysis.stats import DEFAULT_REPS, DEFAULT_SEED, interval_cells, summarize
from envs.tasks import task_from_id

SPLITS = ("train", "test", "gap")
# No Stitching starts every box off its target in training, as at test: 0 on target.
REGIMES = ("no_stitching", "few_to_many")


def task_setting(task_id: str) -> dict[str, int]:
    """A task's ``grid_size``, ``n_boxes`` and ``n_on_target`` (in training), read from its
    :class:`envs.tasks.Task`.

    Raises ValueError for a regime whose training boxes are not placed by n_on_target.
    """
    task = task_from_id(task_id)
    if task.regime not in REGIMES:
        raise ValueError(f"the box-count sweep reads tasks of the regimes {list(REGIMES)}, got {task_id!r}")
    params = dict(task.params)
    return {"grid_size": params["grid_size"], "n_boxes": params["n_boxes"],
            "n_on_target": params.get("n_on_target", 0)}


def box_count_summary(records: str | Path | Iterable[str | Path], reps: int = DEFAULT_REPS,
                      seed: int = DEFAULT_SEED) -> pd.DataFrame:
    """Final success per (task, agent, split), IQM with a 95% stratified bootstrap CI, with the task's
    :func:`task_setting` columns; rows sorted by grid size, agent and n_on_target.

    Tasks of one grid size must share their box count: the x axis varies n_on_target alone.
    """
    df = load_runs(find_run_dirs(records))
    summary = summarize(final_values(df[(df["metric"] == "success") & df["split"].isin(SPLITS)]),
                        reps=reps, seed=seed)
    settings = pd.DataFrame([{"task": task, **task_setting(task)} for task in summary["task"].unique()])
    boxes = settings.groupby("grid_size")["n_boxes"].nunique()
    if (boxes > 1).any():
        raise ValueError(f"the tasks of one grid size must have one box count, got "
                         f"{sorted(settings['task'])}")
    summary = summary.merge(settings, on="task")
    order = ["grid_size", "algo", "n_on_target", "split"]
    return summary.sort_values(order, kind="stable").reset_index(drop=True)


def box_count_table(records: str | Path | Iterable[str | Path], summary: pd.DataFrame) -> pd.DataFrame:
    """One row per (grid size, agent, n_on_target): train, test and gap as IQM [95% CI], the seeds, the
    test set-up's label (closed, open, or mixed where seeds disagree), its closed fraction and the
    training support's coverage (means over seeds).

    ``summary`` is :func:`box_count_summary` of the same ``records`` (passed so the table and the figure
    share one bootstrap).
    """
    keys = ["grid_size", "n_boxes", "n_on_target", "task", "algo"]
    cells = interval_cells(summary, keys)[list(SPLITS)]
    table = cells.join(summary.groupby(keys)["n_seeds"].min()).reset_index()
    test = load_records(find_run_dirs(records)).query("split == 'test'")
    support = test.groupby(["task", "algo"]).agg(
        test_label=("test_label", common_label), test_closed_fraction=("test_closed_fraction", "mean"),
        support_coverage=("support_coverage", "mean"))
    table = table.join(support.round(3), on=["task", "algo"])
    return table.sort_values(["grid_size", "algo", "n_on_target"], kind="stable").reset_index(drop=True)
