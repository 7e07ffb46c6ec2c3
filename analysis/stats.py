"""Interquartile means with stratified-bootstrap confidence intervals over seeds (via rliable).

The paper reports the IQM over seeds with 95% stratified bootstrap CIs (Agarwal et al., 2021); this
module computes exactly that with ``rliable`` and lays the result out as a tidy table, one row per
(algo, task, critic, split, metric), next to the plain mean and standard deviation.

Bootstraps are drawn per run group (algo, task, critic) with a fixed seed, so a group's interval does
not change when other runs are loaded next to it, and rerunning an analysis reproduces its numbers.
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path
from types import ModuleType

import numpy as np
import pandas as pd
from rich.console import Console
from rich.table import Table
from rich.text import Text

from analysis.runs import final_values
from envs.validation import check_positive_int

DEFAULT_REPS = 2000
DEFAULT_SEED = 0
CONFIDENCE = 0.95
SUMMARY_KEYS = ("algo", "task", "critic", "split", "metric")
CURVE_KEYS = ("algo", "task", "critic", "split", "timesteps")
STAT_COLUMNS = ("iqm", "ci_low", "ci_high", "mean", "std", "n_seeds")
# Bootstraps are drawn per run group (the keys of ``by`` among these), see the module docstring.
RUN_GROUP_KEYS = ("algo", "task", "critic")


@contextlib.contextmanager
def _pandas2_deprecate_kwarg() -> Iterator[None]:
    """Let arch 7 (rliable 1.2 pins ``arch<8``) import under pandas 3.

    arch 7 decorates a method with ``pandas.util._decorators.deprecate_kwarg(old, new)`` at import time,
    a call pandas 3 rejects since it made the warning class the first argument. The adapter below is
    installed only while rliable imports arch, then pandas is left as it was.
    """
    import pandas.util._decorators as decorators

    original = decorators.deprecate_kwarg

    def adapter(*args, **kwargs):
        if args and isinstance(args[0], str):
            return original(FutureWarning, *args, **kwargs)
        return original(*args, **kwargs)

    decorators.deprecate_kwarg = adapter
    try:
        yield
    finally:
        decorators.deprecate_kwarg = original


def _rliable_library() -> ModuleType:
    """rliable's ``library`` module (imported lazily: arch is slow to import)."""
    try:
        from rliable import library
    except TypeError:
        with _pandas2_deprecate_kwarg():
            from rliable import library
    return library


@contextlib.contextmanager
def _seeded_global_rng(seed: int) -> Iterator[None]:
    """Seed numpy's global RNG for the duration of a bootstrap, then restore it.

    rliable's stratified bootstrap draws its indices with ``np.random.choice`` and ignores its
    ``random_state`` argument, so the global RNG is the only way to make intervals reproducible; saving
    and restoring it keeps the caller's random stream untouched.
    """
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)


def iqm(values: Sequence[float] | np.ndarray) -> float:
    """Interquartile mean (25% trimmed mean) of a 1-D array of per-seed values."""
    values = np.asarray(values, dtype=float)
    if values.ndim != 1 or values.size == 0:
        raise ValueError(f"values must be a non-empty 1-D array, got shape {values.shape}")
    return float(_columnwise_iqm(values[:, None])[0])


def _columnwise_iqm(scores: np.ndarray) -> np.ndarray:
    """IQM of every column: rliable's ``aggregate_iqm`` (``trim_mean(x, 0.25)``) per column.

    The same cut as ``scipy.stats.trim_mean(scores, 0.25, axis=0)`` (``int(0.25 * n)`` values off each
    end), computed directly: scipy's per-call input handling costs more than the statistic itself and
    the bootstrap calls this ``reps`` times.
    """
    n_runs = scores.shape[0]
    cut = int(0.25 * n_runs)
    return np.sort(scores, axis=0)[cut:n_runs - cut].mean(axis=0)


def iqm_intervals(scores: np.ndarray, reps: int = DEFAULT_REPS, seed: int = DEFAULT_SEED,
                  confidence: float = CONFIDENCE) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Column-wise IQM and stratified bootstrap CI of a score matrix ``(n_runs, n_columns)``.

    Each column is a separate quantity (a task, a metric, an evaluation step) measured on ``n_runs``
    seeds; rliable's stratified bootstrap resamples the runs within every column independently, so one
    bootstrap yields the interval of every column at the cost of one.

    Returns
    -------
    point, low, high : numpy.ndarray
        Each of shape ``(n_columns,)``.
    """
    scores = np.asarray(scores, dtype=float)
    if scores.ndim != 2 or 0 in scores.shape:
        raise ValueError(f"scores must be a non-empty (n_runs, n_columns) matrix, got shape {scores.shape}")
    if np.isnan(scores).any():
        raise ValueError("scores must not hold NaN (drop missing seeds before bootstrapping)")
    check_positive_int(reps=reps)
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    library = _rliable_library()
    with _seeded_global_rng(seed), warnings.catch_warnings():
        # arch warns that rliable passes the deprecated random_state; the RNG is seeded above.
        warnings.simplefilter("ignore", FutureWarning)
        points, intervals = library.get_interval_estimates(
            {"scores": scores}, _columnwise_iqm, reps=reps, confidence_interval_size=confidence)
    low, high = intervals["scores"]
    return points["scores"], low, high


def iqm_ci(values: Sequence[float] | np.ndarray, reps: int = DEFAULT_REPS, seed: int = DEFAULT_SEED,
           confidence: float = CONFIDENCE) -> tuple[float, float, float]:
    """IQM and its stratified bootstrap CI ``(iqm, low, high)`` of a 1-D array of per-seed values."""
    values = np.asarray(values, dtype=float)
    if values.ndim != 1 or values.size == 0:
        raise ValueError(f"values must be a non-empty 1-D array, got shape {values.shape}")
    point, low, high = iqm_intervals(values[:, None], reps, seed, confidence)
    return float(point[0]), float(low[0]), float(high[0])


def iqm_difference_ci(a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray,
                      reps: int = DEFAULT_REPS, seed: int = DEFAULT_SEED,
                      confidence: float = CONFIDENCE) -> tuple[float, float, float]:
    """IQM(a) - IQM(b) and its percentile bootstrap CI ``(difference, low, high)``.

    ``a`` and ``b`` are per-seed values of two independently trained groups (a big and a small critic,
    a TD and an MC agent), so each bootstrap replicate resamples the seeds of each group on its own:
    the interval says whether two groups differ by more than their seeds do, which two overlapping
    per-group CIs cannot say. With 4-5 seeds per group a percentile interval covers somewhat less than
    ``confidence``: read an interval that barely excludes 0 as suggestive.
    """
    groups = [np.asarray(values, dtype=float) for values in (a, b)]
    for name, values in zip("ab", groups):
        if values.ndim != 1 or values.size == 0 or np.isnan(values).any():
            raise ValueError(f"{name} must be a non-empty 1-D array without NaN, got {values!r}")
    check_positive_int(reps=reps)
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    rng = np.random.default_rng(seed)
    replicates = [_columnwise_iqm(values[rng.integers(0, values.size, size=(values.size, reps))])
                  for values in groups]
    low, high = np.quantile(replicates[0] - replicates[1], [(1 - confidence) / 2, (1 + confidence) / 2])
    return iqm(groups[0]) - iqm(groups[1]), float(low), float(high)


def _check_one_row_per_run(df: pd.DataFrame, by: list[str]) -> None:
    """Refuse tables where a run contributes several values to a group (e.g. all its timesteps)."""
    run = ["run_dir"] if "run_dir" in df.columns else ["seed"]
    if run[0] not in df.columns:
        return
    duplicated = df.duplicated([*by, *run])
    if duplicated.any():
        example = df.loc[duplicated, [*by, *run]].iloc[0].to_dict()
        raise ValueError(f"df holds several rows per run in a group of by={by}, e.g. {example}; pass "
                         f"final_values(df), or add 'timesteps' to by for learning curves")


def summarize(df: pd.DataFrame, by: Sequence[str] = SUMMARY_KEYS, reps: int = DEFAULT_REPS,
              seed: int = DEFAULT_SEED, confidence: float = CONFIDENCE) -> pd.DataFrame:
    """IQM with CI, mean, std and seed count of ``value`` per group of ``by``.

    Parameters
    ----------
    df : pandas.DataFrame
        Tidy table with a ``value`` column and at most one row per run in each group, typically
        ``final_values(load_runs(...))``; with ``"timesteps"`` in ``by``, a whole learning curve.
    by : sequence of str
        Grouping columns; defaults to (algo, task, critic, split, metric).
    reps, seed, confidence
        Bootstrap replications, RNG seed and CI coverage.

    Returns
    -------
    pandas.DataFrame
        ``by`` columns then ``iqm, ci_low, ci_high, mean, std, n_seeds``, sorted by ``by``. Missing
        values (NaN) are dropped per group; ``std`` is the sample standard deviation (NaN for one seed)
        and a group without any value has NaN statistics and ``n_seeds`` 0.
    """
    by = list(by)
    missing = [column for column in (*by, "value") if column not in df.columns]
    if missing:
        raise ValueError(f"df lacks the columns {missing} needed to summarise by={by}")
    if not by:
        raise ValueError("by must name at least one grouping column")
    _check_one_row_per_run(df, by)
    groups = df.groupby(by, sort=True)["value"]
    table = groups.agg(mean="mean", std="std", n_seeds="count").reset_index()
    table[["iqm", "ci_low", "ci_high"]] = np.nan
    values = [group.dropna().to_numpy() for _, group in groups]
    # One bootstrap per run group and seed count: the columns of a score matrix share n_runs.
    run_group = [key for key in by if key in RUN_GROUP_KEYS]
    for (*_, n), batch in table.groupby([*run_group, "n_seeds"], sort=False):
        if n == 0:
            continue
        rows = batch.index
        scores = np.stack([values[i] for i in rows], axis=1)
        point, low, high = iqm_intervals(scores, reps, seed, confidence)
        table.loc[rows, ["iqm", "ci_low", "ci_high"]] = np.stack([point, low, high], axis=1)
    table["n_seeds"] = table["n_seeds"].astype("int64")
    return table[[*by, *STAT_COLUMNS]]


def final_summary(df: pd.DataFrame, reps: int = DEFAULT_REPS, seed: int = DEFAULT_SEED) -> pd.DataFrame:
    """Summary of the final evaluation of every run (see :func:`summarize`), the report's main table."""
    return summarize(final_values(df), reps=reps, seed=seed)


def learning_curves(df: pd.DataFrame, metric: str = "success", splits: Sequence[str] = ("train", "test"),
                    reps: int = DEFAULT_REPS, seed: int = DEFAULT_SEED) -> pd.DataFrame:
    """IQM and CI of ``metric`` over seeds at every evaluation step, per run group and split."""
    missing = [column for column in ("metric", "split") if column not in df.columns]
    if missing:
        raise ValueError(f"df lacks the columns {missing}; load it with load_runs()")
    rows = df[(df["metric"] == metric) & df["split"].isin(list(splits))]
    if rows.empty:
        raise ValueError(f"df holds no rows with metric={metric!r} and split in {list(splits)}; it has the "
                         f"metrics {sorted(df['metric'].unique())} and splits {sorted(df['split'].unique())}")
    return summarize(rows, by=CURVE_KEYS, reps=reps, seed=seed)


def _check_summary(table: pd.DataFrame) -> None:
    missing = [column for column in STAT_COLUMNS if column not in table.columns]
    if missing:
        raise ValueError(f"table lacks the columns {missing}; build it with summarize()")


def format_interval(row: pd.Series, digits: int = 3) -> str:
    """``"0.812 [0.701, 0.905]"``: an IQM with its CI, as printed in tables and the report."""
    if np.isnan(row["iqm"]):
        return "n/a"
    return f"{row['iqm']:.{digits}f} [{row['ci_low']:.{digits}f}, {row['ci_high']:.{digits}f}]"


def interval_cells(summary: pd.DataFrame, index: Sequence[str], columns: str = "split") -> pd.DataFrame:
    """A :func:`summarize` table made wide for reading: one ``"IQM [low, high]"`` cell per ``index`` row
    and value of ``columns``."""
    _check_summary(summary)
    cells = summary.assign(cell=summary.apply(format_interval, axis=1))
    return cells.pivot(index=list(index), columns=columns, values="cell")


def format_summary(table: pd.DataFrame, digits: int = 3) -> pd.DataFrame:
    """A summary table with IQM and CI merged into one readable string column per row."""
    _check_summary(table)
    keys = [column for column in table.columns if column not in STAT_COLUMNS]
    return table[keys].assign(**{
        f"IQM [{CONFIDENCE:.0%} CI]": table.apply(format_interval, axis=1, digits=digits),
        "mean": table["mean"].round(digits), "std": table["std"].round(digits), "n_seeds": table["n_seeds"],
    })


def success_overview(table: pd.DataFrame, metric: str = "success") -> pd.DataFrame:
    """One row per run group: final ``metric`` IQM [CI] on train and test, and the gap, side by side.

    The long summary has a row per split; the question a reader asks (how much is lost at test time)
    needs the splits next to each other.
    """
    _check_summary(table)
    rows = table[table["metric"] == metric]
    if rows.empty:
        raise ValueError(f"table holds no rows with metric={metric!r}")
    keys = ["algo", "task", "critic"]
    cells = rows.assign(cell=rows.apply(format_interval, axis=1))
    wide = cells.pivot(index=keys, columns="split", values="cell")
    splits = [split for split in ("train", "test", "gap") if split in wide.columns]
    return wide[splits].join(rows.groupby(keys)["n_seeds"].min()).reset_index()


def print_table(table: pd.DataFrame, title: str | None = None, console: Console | None = None) -> None:
    """Print any DataFrame as a rich table (numbers right-aligned), to ``console`` or stdout.

    Pass a ``rich.console.Console`` (e.g. ``Console(record=True)`` or one writing to a file) to capture
    the output.
    """
    rich_table = Table(title=title)
    for column in table.columns:
        numeric = pd.api.types.is_numeric_dtype(table[column])
        # Fold rather than truncate: on a narrow terminal a cut-off number is worse than a wrapped one.
        rich_table.add_column(str(column), justify="right" if numeric else "left", overflow="fold",
                              min_width=min(len(str(column)), 7))
    for row in table.itertuples(index=False):
        # Text, not markup: a variant label such as crl[lr1e-3] would otherwise be read as a style tag.
        rich_table.add_row(*(Text(f"{value:.3f}" if isinstance(value, float) else str(value))
                             for value in row))
    (console or Console()).print(rich_table)


def markdown_table(table: pd.DataFrame, digits: int = 3) -> str:
    """A DataFrame as a GitHub markdown table: floats rounded to ``digits``, NaN as n/a, flags as yes / no."""
    def cell(value: object) -> str:
        if isinstance(value, (bool, np.bool_)):
            return "yes" if value else "no"
        if isinstance(value, (float, np.floating)):
            return "n/a" if np.isnan(value) else f"{value:.{digits}f}"
        return str(value).replace("|", "\\|")

    lines = ["| " + " | ".join(map(str, table.columns)) + " |", "|" + "---|" * len(table.columns)]
    lines += ["| " + " | ".join(cell(value) for value in row) + " |" for row in table.itertuples(index=False)]
    return "\n".join(lines)


def print_summary(table: pd.DataFrame, title: str | None = None, console: Console | None = None) -> None:
    """Print a summary table (from :func:`summarize`) on the terminal, IQM and CI in one column."""
    print_table(format_summary(table), title, console)


def save_table(table: pd.DataFrame, path: str | Path) -> Path:
    """Write a table as CSV (creating the parent folder) and return its path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(path, index=False)
    return path

