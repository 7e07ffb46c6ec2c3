"""Issue 31's box-count table: does the gap widen with more boxes on their targets in training?

The tasks are Few-to-Many with one box count and 1 .. n_boxes - 1 of them on target in training (none
at test), and No Stitching with the same boxes, where none starts on target (train = test): the
paper's figure all_three_setups_generalized as a table, per agent and n_on_target, with each setting's
closed/open label and support coverage from the records (as :func:`analysis.experiments.support_table`
reads them), and the paper's ranking sentence ("DQN, using TD updates, consistently sustains the highest
performance") as differences with CIs (:func:`box_count_ranking`).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import pandas as pd

from analysis.experiments import common_label
from analysis.records import load_records
from analysis.runs import final_values, find_run_dirs, load_runs, seed_values
from analysis.stats import DEFAULT_REPS, DEFAULT_SEED, interval_cells, iqm_difference_ci, summarize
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


def box_count_ranking(records: str | Path | Iterable[str | Path], reference: str = "gcdqn_td",
                      splits: Iterable[str] = ("test", "gap"), reps: int = DEFAULT_REPS,
                      seed: int = DEFAULT_SEED) -> pd.DataFrame:
    """``reference`` against every other agent, per setting: IQM(reference) - IQM(other) of final success.

    Two overlapping per-agent CIs cannot say whether one agent beats another; the CI of the difference
    (:func:`analysis.stats.iqm_difference_ci`, each agent's seeds resampled on their own) can. One row
    per (grid size, n_on_target, split, other agent) where both agents have records, with both seed
    counts; the paper's sentence holds at a setting where the ``test`` difference's CI lies above zero.

    Raises ValueError when ``reference`` has no records.
    """
    df = load_runs(find_run_dirs(records))
    splits = list(splits)
    final = final_values(df[(df["metric"] == "success") & df["split"].isin(splits)])
    if reference not in set(final["algo"]):
        raise ValueError(f"reference {reference!r} has no records; agents: {sorted(set(final['algo']))}")
    values = seed_values(final, ["task", "algo", "split"])
    rows = []
    for (task, algo, split), others in values.items():
        best = values.get((task, reference, split))
        if algo == reference or best is None:
            continue
        difference, low, high = iqm_difference_ci(best, others, reps, seed)
        rows.append({**task_setting(task), "split": split, "comparison": f"{reference} - {algo}",
                     "difference": difference, "ci_low": low, "ci_high": high,
                     "n_seeds": f"{best.size} / {others.size}"})
    columns = ["grid_size", "n_boxes", "n_on_target", "split", "comparison", "difference", "ci_low",
               "ci_high", "n_seeds"]
    table = pd.DataFrame(rows, columns=columns)
    table["split"] = pd.Categorical(table["split"], categories=splits)
    return table.sort_values(["grid_size", "comparison", "n_on_target", "split"],
                             kind="stable").reset_index(drop=True)
