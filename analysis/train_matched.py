"""Agents compared at the same stage of learning: test success where train success first reaches a level.

At one budget a slow learner is read mid-curve and a fast one at its plateau, and on this benchmark test
success lags train success while an agent learns (CRL on Few-to-Many 4x4: 0.64 train / 0.42 test at 403k
env steps, 0.89 / 0.78 at 800k, seed 0). So the slow learner's gap is partly its stage of learning, and
"a wider gap" can mean "learns more slowly" twice over. Reading every run's curve where its train
success first reaches a level compares the agents' test success at equal train success.

A fast learner passes a level well inside one evaluation interval (CRL: 0.42 to 0.64 train in 80k
steps), so the first evaluation at or above the level would read it later in its learning than a slow
one. The crossing is therefore interpolated linearly between the two evaluations that bracket it, on
both splits and in env steps.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path

import pandas as pd

from analysis.runs import RUN_KEYS, find_run_dirs, load_runs
from analysis.stats import DEFAULT_REPS, DEFAULT_SEED, interval_cells, summarize

SPLITS = ("train", "test")


def at_train_level(df: pd.DataFrame, level: float) -> pd.DataFrame:
    """Per run, where its train success first reaches ``level``, interpolated between evaluations.

    Between the last evaluation below ``level`` and the first at or above it, train success, test
    success and env steps are interpolated linearly to the point where train success equals ``level``.
    A run whose first evaluation is already at or above ``level`` is read at that evaluation.

    Parameters
    ----------
    df : pandas.DataFrame
        :func:`analysis.runs.load_runs` of runs evaluated on both splits.
    level : float
        Train success to reach, in (0, 1].

    Returns
    -------
    pandas.DataFrame
        One row per run that reaches ``level`` (the others are left out), in the order of the run keys:
        the keys, ``timesteps``, ``train`` and ``test`` success there.
    """
    if not 0 < level <= 1:
        raise ValueError(f"level must be a train success in (0, 1], got {level!r}")
    success = df[(df["metric"] == "success") & df["split"].isin(["train", "test"])]
    if set(success["split"]) != {"train", "test"}:
        raise ValueError(f"runs must be evaluated on both splits with metric 'success'; got the splits "
                         f"{sorted(set(success['split']))}")
    run = ["run_dir", *RUN_KEYS] if "run_dir" in success.columns else list(RUN_KEYS)
    curves = (success.pivot_table(index=[*run, "timesteps"], columns="split", values="value")
              .reset_index().sort_values([*run, "timesteps"], kind="stable"))
    read = ["timesteps", "train", "test"]
    before = curves.groupby(run)[read].shift(1).add_prefix("before_")
    curves = curves.join(before)
    first = curves[curves["train"] >= level].groupby(run).head(1)
    # Interpolate from the evaluation before to this one; a run's first evaluation has none before it,
    # so it starts from itself and is read as it is (step 1).
    start = {column: first[f"before_{column}"].fillna(first[column]) for column in read}
    step = ((level - start["train"]) / (first["train"] - start["train"])).where(
        first["before_train"].notna(), 1.0)
    at = {column: start[column] + step * (first[column] - start[column]) for column in read}
    return first[run].assign(**at).sort_values(list(RUN_KEYS), kind="stable").reset_index(drop=True)


def train_matched_table(records: str | Path | Iterable[str | Path], levels: Sequence[float] = (0.25, 0.5),
                        reps: int = DEFAULT_REPS, seed: int = DEFAULT_SEED) -> pd.DataFrame:
    """Per (task, agent, level): how many runs reach the train success ``level``, the median env steps
    at which they do, and their train and test success there (IQM [95% stratified bootstrap CI] over
    the runs that reach it; "n/a" where none does). Train success there is the level itself except for
    runs whose first evaluation already passed it (:func:`at_train_level`).

    Raises ValueError for a level outside (0, 1] and for runs without both splits.
    """
    df = load_runs(find_run_dirs(records))
    keys = ["task", "algo"]
    runs = df.groupby(keys)["seed"].nunique()
    index = pd.MultiIndex.from_tuples([(*key, level) for key in runs.index for level in levels],
                                      names=[*keys, "level"])
    first = pd.concat([at_train_level(df, level).assign(level=level) for level in levels], ignore_index=True)
    tidy = first.melt(id_vars=[column for column in first.columns if column not in SPLITS],
                      value_vars=list(SPLITS), var_name="split")
    cells = pd.DataFrame(index=index, columns=list(SPLITS))
    if not tidy.empty:
        summary = summarize(tidy, by=[*keys, "level", "split"], reps=reps, seed=seed)
        cells = interval_cells(summary, [*keys, "level"])[list(SPLITS)].reindex(index)
    steps = first.groupby([*keys, "level"]).agg(reached=("seed", "size"), timesteps=("timesteps", "median"))
    steps = steps.reindex(index)
    reached = steps["reached"].fillna(0).astype(int)
    total = runs.reindex(index.droplevel("level")).to_numpy()
    table = cells.fillna("n/a").assign(
        reached=[f"{n} of {t}" for n, t in zip(reached, total)],
        timesteps=steps["timesteps"].round().astype("Int64"))
    return table.reset_index()[[*keys, "level", "reached", "timesteps", *SPLITS]]
