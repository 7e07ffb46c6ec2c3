"""Find run directories and load their evaluations into one tidy table.

Every later step (statistics, figures, the report) works on a single long DataFrame with one row per
(run, timesteps, split, metric), so that grouping by algorithm, task or critic size is a ``groupby``
rather than a walk over folders. The folder layout is the contract of ``docs/run_layout.md``:
``runs/<algo>/<task-id>/seed_<s>/`` holding ``config.yml`` and ``evaluations.csv``.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from sb3_stitch.common.run_state import read_run_state
from sb3_stitch.layout import CONFIG_FILE, EVALUATIONS_FILE, MODEL_FILE
from sb3_stitch.runs import DEFAULT_VARIANT, critic_table_label, load_model, read_run_config

RUN_FILES = (CONFIG_FILE, EVALUATIONS_FILE)

# Columns of evaluations.csv, and of the loaded table (the run's identity first, its folder last).
EVALUATION_COLUMNS = ("timesteps", "split", "metric", "value")
RUN_KEYS = ("algo", "task", "critic", "variant", "seed")
COLUMNS = (*RUN_KEYS, *EVALUATION_COLUMNS, "complete", "run_dir")
CONFIG_KEYS = ("algo", "task_id", "critic", "seed")


class RunKey(NamedTuple):
    """A run's identity, read from its ``config.yml`` by :meth:`of` alone: every table of runs, records
    and rollouts carries it (:meth:`columns`), so that no code recovers it from a display label."""

    algo: str  # the config's algorithm label, e.g. gcdqn_td
    task: str
    critic: str  # critic_table_label: small, big or custom
    variant: str
    seed: int

    @classmethod
    def of(cls, config: Mapping[str, Any]) -> RunKey:
        """The key of a run's config (a run without a variant is the :data:`DEFAULT_VARIANT`)."""
        return cls(str(config["algo"]), str(config["task_id"]), critic_table_label(config["critic"]),
                   str(config.get("variant") or DEFAULT_VARIANT), int(config["seed"]))

    @property
    def agent(self) -> str:
        """The agent as tables and figures show it: ``algo``, or ``algo[variant]`` for a named variant.

        For display and grouping only: the parts are this key's fields, never parsed back from it.
        """
        return self.algo if self.variant == DEFAULT_VARIANT else f"{self.algo}[{self.variant}]"

    def columns(self) -> dict[str, Any]:
        """The key as a table's identity columns (:data:`RUN_KEYS`), ``algo`` holding :attr:`agent`: the
        tables compare agents, and a named variant is an agent of its own."""
        return {**self._asdict(), "algo": self.agent}


def run_key(run_dir: str | Path) -> RunKey:
    """The :class:`RunKey` of the run (or record) in ``run_dir``."""
    return RunKey.of(read_analysis_config(run_dir))


def run_status(run_dir: str | Path) -> str | None:
    """None for a complete run, else what it is (e.g. ``"interrupted at 6,400 / 400,000 env steps"``).

    A run from before run states existed counts as complete when it holds its final model.
    """
    run_dir = Path(run_dir)
    state = read_run_state(run_dir)
    if state is None:
        return None if (run_dir / MODEL_FILE).is_file() else f"without a run state or a {MODEL_FILE}"
    return None if state.is_complete else state.describe()


def check_run_dir(path: str | Path) -> Path:
    """Return ``path`` as a Path, raising FileNotFoundError naming the first run file it lacks.

    An incomplete run (see :func:`run_status`) may lack ``evaluations.csv``: it stopped before its first
    evaluation.
    """
    path = Path(path)
    for name in RUN_FILES:
        if not (path / name).is_file() and (name == CONFIG_FILE or run_status(path) is None):
            raise FileNotFoundError(f"{path} is not a run directory: missing {path / name} "
                                    f"(a run holds {' and '.join(RUN_FILES)}, see docs/run_layout.md)")
    return path


def find_run_dirs(paths: str | Path | Iterable[str | Path]) -> list[Path]:
    """Expand run directories and roots holding many runs into a sorted list of run directories.

    A path with a ``config.yml`` is taken as a run and, when complete, must also hold
    ``evaluations.csv``; any other directory is searched recursively for runs. Failing loudly on a
    complete run without evaluations is deliberate: silently dropping it would change the number of
    seeds behind a number. Incomplete runs are found too; :func:`load_runs` decides what to do with them.

    Raises
    ------
    FileNotFoundError
        A path does not exist, a run lacks ``evaluations.csv``, or a root holds no run at all.
    """
    if isinstance(paths, (str, Path)):
        paths = [paths]
    found: set[Path] = set()
    for path in map(Path, paths):
        if not path.exists():
            raise FileNotFoundError(f"run directory or root {path} does not exist")
        if not path.is_dir():
            raise FileNotFoundError(f"{path} is not a directory: pass run directories or roots holding them")
        if (path / CONFIG_FILE).is_file():
            found.add(check_run_dir(path))
            continue
        below = [check_run_dir(config.parent) for config in path.rglob(CONFIG_FILE)]
        if not below:
            raise FileNotFoundError(f"{path} is not a run directory (missing {path / CONFIG_FILE}) and holds "
                                    f"no run below it")
        found.update(below)
    if not found:
        raise ValueError("paths must name at least one run directory or root, got none")
    return sorted(found)


def read_analysis_config(run_dir: str | Path, required: Sequence[str] = CONFIG_KEYS) -> dict[str, Any]:
    """The ``config.yml`` of a run analysis can read (:func:`check_run_dir`), checked for the ``required``
    keys (those identifying the run); :func:`sb3_stitch.runs.read_run_config` reads any run's."""
    return read_run_config(check_run_dir(run_dir), required=tuple(required))


def read_evaluations(run_dir: str | Path) -> pd.DataFrame:
    """The run's ``evaluations.csv``, checked for the tidy columns and their types (a ValueError naming
    the file, where pandas' own errors name neither file nor row)."""
    path = check_run_dir(run_dir) / EVALUATIONS_FILE
    try:
        table = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as error:
        raise ValueError(f"{path} is not a readable CSV file: {error}") from None
    missing = [column for column in EVALUATION_COLUMNS if column not in table.columns]
    if missing:
        raise ValueError(f"{path} lacks the columns {missing} (it needs {list(EVALUATION_COLUMNS)})")
    table = table[list(EVALUATION_COLUMNS)]
    for column in ("timesteps", "value"):  # a value may be empty (NaN), a step count may not
        numbers = pd.to_numeric(table[column], errors="coerce")
        bad = numbers.isna() & (table[column].notna() | (column == "timesteps"))
        if bad.any():
            row = int(bad.to_numpy().argmax())
            raise ValueError(f"{path}, line {row + 2}: {column} must be a number, got "
                             f"{table[column].iloc[row]!r}")
    return table.astype({"timesteps": "int64", "split": "str", "metric": "str", "value": "float64"})


def load_run_evaluations(run_dir: str | Path) -> pd.DataFrame:
    """One run's evaluations with its identity (:meth:`RunKey.columns`), completeness and folder."""
    table = read_evaluations(run_dir)
    return table.assign(**run_key(run_dir).columns(), complete=run_status(run_dir) is None,
                        run_dir=str(Path(run_dir)))[list(COLUMNS)]


def incomplete_runs(run_dirs: Iterable[str | Path]) -> list[tuple[Path, str]]:
    """The runs among ``run_dirs`` that are not complete, with what they are (:func:`run_status`)."""
    return [(Path(d), status) for d in run_dirs if (status := run_status(d)) is not None]


def complete_run_dirs(paths: str | Path | Iterable[str | Path], note: str) -> list[Path]:
    """The complete runs among :func:`find_run_dirs` of ``paths``; each other one is listed on stderr as
    ``<note>: <run> is <status>``, so that a number never stands on fewer runs without a word."""
    run_dirs = find_run_dirs(paths)
    left_out = dict(incomplete_runs(run_dirs))
    for run_dir, status in left_out.items():
        print(f"{note}: {run_dir} is {status}", file=sys.stderr)
    return [run_dir for run_dir in run_dirs if run_dir not in left_out]


def check_poolable(run_dirs: Sequence[str | Path]) -> None:
    """Refuse to pool runs of one group (algorithm, task, critic) with duplicate seeds or budgets that differ.

    Statistics over seeds assume one run per seed at one budget; a copied run or a run extended to
    more env steps would silently bias them.
    """
    groups: dict[tuple, list[tuple[Path, int, Any]]] = {}
    for run_dir in run_dirs:
        config = read_analysis_config(run_dir)
        key = RunKey.of(config)
        groups.setdefault((key.agent, key.task, key.critic), []).append(
            (Path(run_dir), key.seed, config.get("n_timesteps")))
    for (algo, task, critic), members in groups.items():
        group = f"{algo} on {task} ({critic} critic)"
        by_seed: dict[int, list[Path]] = {}
        for run_dir, seed, _ in members:
            by_seed.setdefault(seed, []).append(run_dir)
        duplicates = {seed: dirs for seed, dirs in by_seed.items() if len(dirs) > 1}
        if duplicates:
            seed, dirs = next(iter(duplicates.items()))
            raise ValueError(f"{group}: seed {seed} appears in {len(dirs)} runs "
                             f"({', '.join(map(str, dirs))}); statistics need one run per seed")
        budgets = {budget for _, _, budget in members}
        if len(budgets) > 1:
            listing = "; ".join(f"{run_dir}: {budget}" for run_dir, _, budget in members)
            raise ValueError(f"{group}: runs with different budgets (n_timesteps) cannot be pooled: "
                             f"{listing}")


def load_runs(paths: str | Path | Iterable[str | Path], include_incomplete: bool = False) -> pd.DataFrame:
    """Load every complete run under ``paths`` (see :func:`find_run_dirs`) into one tidy DataFrame.

    Parameters
    ----------
    paths : path or iterable of paths
        Run directories and/or roots holding them.
    include_incomplete : bool
        Keep interrupted, failed and running runs too (their ``complete`` column is False); by default
        they are left out (list them with :func:`incomplete_runs`).

    Returns
    -------
    pandas.DataFrame
        Columns ``algo, task, critic, variant, seed`` (:meth:`RunKey.columns`), ``timesteps, split,
        metric, value, complete, run_dir``.

    Raises
    ------
    ValueError
        No run to load, or runs of one group that cannot be pooled (:func:`check_poolable`).
    """
    run_dirs = find_run_dirs(paths)
    left_out = {run_dir for run_dir, _ in incomplete_runs(run_dirs)}
    chosen = [d for d in run_dirs
              if (include_incomplete or d not in left_out) and (d / EVALUATIONS_FILE).is_file()]
    if not chosen:
        raise ValueError(f"none of the {len(run_dirs)} runs found has a complete evaluation "
                         f"({len(left_out)} incomplete; include_incomplete=True, or --include-incomplete, "
                         f"keeps those with evaluations)")
    check_poolable(chosen)
    return pd.concat([load_run_evaluations(run_dir) for run_dir in chosen], ignore_index=True)


def final_values(df: pd.DataFrame) -> pd.DataFrame:
    """The last evaluation of every run, per split and metric.

    Final performance is what the paper's bar and scatter plots compare. The last row is taken per
    (run, split, metric), so a metric logged less often than the others still has a final value.
    A run is its ``run_dir`` where the table has one, else its key (:data:`RUN_KEYS`).
    """
    missing = [column for column in (*RUN_KEYS, *EVALUATION_COLUMNS) if column not in df.columns]
    if missing:
        raise ValueError(f"df lacks the columns {missing}; load it with load_runs()")
    run = ["run_dir"] if "run_dir" in df.columns else list(RUN_KEYS)
    df = df.reset_index(drop=True)  # idxmax returns labels: they must be unique
    last = df.groupby([*run, "split", "metric"], sort=False)["timesteps"].idxmax()
    return df.loc[last.sort_values().to_numpy()].reset_index(drop=True)


def retained_values(final: pd.DataFrame) -> pd.DataFrame:
    """Each run's final test value over its final train value, as rows of split ``"retained"``.

    The gap ``train - test`` grows with train success itself: a critic at 0.2 train cannot lose more
    than 0.2, one at 0.9 can lose 0.9. The share of train success kept at test compares agents, and
    budgets, that learned the training task to different degrees. A run with train value 0 has no share
    (NaN, which :func:`analysis.stats.summarize` drops), since it has learned nothing to keep.

    Parameters
    ----------
    final : pandas.DataFrame
        Rows of :func:`final_values` of one metric, with a ``train`` and a ``test`` row per run.
    """
    if final["metric"].nunique() > 1:
        raise ValueError(f"the share kept at test is of one metric; got {sorted(final['metric'].unique())}")
    run = ["run_dir"] if "run_dir" in final.columns else list(RUN_KEYS)
    train = final[final["split"] == "train"].set_index(run)
    test = final[final["split"] == "test"].set_index(run)["value"].reindex(train.index)
    share = test / train["value"].where(train["value"] > 0)
    return train.assign(split="retained", value=share).reset_index()


def seed_values(final: pd.DataFrame, by: Sequence[str]) -> dict[tuple, np.ndarray]:
    """The values of each group of ``by`` in seed order, NaN dropped and empty groups left out.

    What a comparison of two independently trained groups resamples (one value per seed), from rows of
    :func:`final_values`.
    """
    groups = {key: group.sort_values("seed")["value"].dropna().to_numpy()
              for key, group in final.groupby(list(by))}
    return {key: seeds for key, seeds in groups.items() if seeds.size}
