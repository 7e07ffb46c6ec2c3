"""Find run directories and load their evaluations into one tidy table.

Every later step (statistics, figures, the report) works on a single long DataFrame with one row per
(run, timesteps, split, metric), so that grouping by algorithm, task or critic size is a ``groupby``
rather than a walk over folders. The folder layout is the contract of ``docs/run_layout.md``:
``runs/<algo>/<task-id>/seed_<s>/`` holding ``config.yml`` and ``evaluations.csv``.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from sb3_stitch.runs import CONFIG_FILE, EVALUATIONS_FILE, SUPPORT_FILE, load_model
from sb3_stitch.runs import read_config as read_run_config

RUN_FILES = (CONFIG_FILE, EVALUATIONS_FILE)

# Columns of evaluations.csv, and of the loaded table (the run's identity first, its folder last).
EVALUATION_COLUMNS = ("timesteps", "split", "metric", "value")
RUN_KEYS = ("algo", "task", "critic", "seed")
COLUMNS = (*RUN_KEYS, *EVALUATION_COLUMNS, "run_dir")
CONFIG_KEYS = ("algo", "task_id", "critic", "seed")


def check_run_dir(path: str | Path) -> Path:
    """Return ``path`` as a Path, raising FileNotFoundError naming the first run file it lacks."""
    path = Path(path)
    for name in RUN_FILES:
        if not (path / name).is_file():
            raise FileNotFoundError(f"{path} is not a run directory: missing {path / name} "
                                    f"(a run holds {' and '.join(RUN_FILES)}, see docs/run_layout.md)")
    return path


def find_run_dirs(paths: str | Path | Iterable[str | Path]) -> list[Path]:
    """Expand run directories and roots holding many runs into a sorted list of run directories.

    A path with a ``config.yml`` is taken as a run and must also hold ``evaluations.csv``; any other
    directory is searched recursively for runs. Failing loudly on a half-written run (a config but no
    evaluations) is deliberate: silently dropping it would change the number of seeds behind a number.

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


def read_config(run_dir: str | Path, required: Sequence[str] = CONFIG_KEYS) -> dict[str, Any]:
    """The run's ``config.yml`` as a dict, checked for the ``required`` keys (those identifying the run)."""
    return read_run_config(check_run_dir(run_dir), required=tuple(required))


def critic_label(critic: Any) -> str:
    """A table label for the config's ``critic``: the preset name, or ``"custom"`` for a spec mapping."""
    return critic if isinstance(critic, str) else "custom"


def read_evaluations(run_dir: str | Path) -> pd.DataFrame:
    """The run's ``evaluations.csv``, checked for the tidy columns."""
    path = check_run_dir(run_dir) / EVALUATIONS_FILE
    table = pd.read_csv(path)
    missing = [column for column in EVALUATION_COLUMNS if column not in table.columns]
    if missing:
        raise ValueError(f"{path} lacks the columns {missing} (it needs {list(EVALUATION_COLUMNS)})")
    table = table[list(EVALUATION_COLUMNS)]
    return table.astype({"timesteps": "int64", "split": "str", "metric": "str", "value": "float64"})


def load_run(run_dir: str | Path) -> pd.DataFrame:
    """One run's evaluations with its identity (algo, task, critic, seed) and folder as columns."""
    config = read_config(run_dir)
    table = read_evaluations(run_dir)
    identity = {"algo": str(config["algo"]), "task": str(config["task_id"]),
                "critic": critic_label(config["critic"]), "seed": int(config["seed"])}
    return table.assign(**identity, run_dir=str(Path(run_dir)))[list(COLUMNS)]


def load_runs(paths: str | Path | Iterable[str | Path]) -> pd.DataFrame:
    """Load every run under ``paths`` (see :func:`find_run_dirs`) into one tidy DataFrame.

    Returns
    -------
    pandas.DataFrame
        Columns ``algo, task, critic, seed, timesteps, split, metric, value, run_dir``.
    """
    tables = [load_run(run_dir) for run_dir in find_run_dirs(paths)]
    return pd.concat(tables, ignore_index=True)


def final_values(df: pd.DataFrame) -> pd.DataFrame:
    """The last evaluation of every run, per split and metric.

    Final performance is what the paper's bar and scatter plots compare. The last row is taken per
    (run, split, metric), so a metric logged less often than the others still has a final value.
    A run is its ``run_dir`` where the table has one, else its (algo, task, critic, seed).
    """
    missing = [column for column in (*RUN_KEYS, *EVALUATION_COLUMNS) if column not in df.columns]
    if missing:
        raise ValueError(f"df lacks the columns {missing}; load it with load_runs()")
    run = ["run_dir"] if "run_dir" in df.columns else list(RUN_KEYS)
    df = df.reset_index(drop=True)  # idxmax returns labels: they must be unique
    last = df.groupby([*run, "split", "metric"], sort=False)["timesteps"].idxmax()
    return df.loc[last.sort_values().to_numpy()].reset_index(drop=True)
