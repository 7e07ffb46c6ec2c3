"""Find run directories and load their evaluations into one tidy table.

Every later step (statistics, figures, the report) works on a single long DataFrame with one row per
(run, timesteps, split, metric), so that grouping by algorithm, task or critic size is a ``groupby``
rather than a walk over folders. The folder layout is the contract of ``docs/run_layout.md``:
``runs/<algo>/<task-id>/seed_<s>/`` holding ``config.yml`` and ``evaluations.csv``.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import pandas as pd
import yaml

CONFIG_FILE = "config.yml"
EVALUATIONS_FILE = "evaluations.csv"
MODEL_FILE = "model.zip"
SUPPORT_FILE = "train_support.npz"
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
    path = check_run_dir(run_dir) / CONFIG_FILE
    with open(path) as f:
        config = yaml.safe_load(f)
    if not isinstance(config, dict):
        raise ValueError(f"{path} must hold a mapping, got {type(config).__name__}")
    missing = [key for key in required if key not in config]
    if missing:
        raise ValueError(f"{path} lacks the keys {missing} (it needs {list(required)})")
    return config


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


def algo_class_of(config: dict[str, Any]) -> type:
    """The model class a run config names in ``algo_class`` (a dotted path, e.g. ``"sb3_stitch.GCDQN"``)."""
    dotted = config.get("algo_class")
    if not isinstance(dotted, str) or "." not in dotted:
        raise ValueError(f"config.yml must name the model class as algo_class: "
                         f"'<module>.<Class>', e.g. 'sb3_stitch.GCDQN', got {dotted!r}")
    module_name, class_name = dotted.rsplit(".", 1)
    algo_class = getattr(importlib.import_module(module_name), class_name, None)
    if algo_class is None:
        raise ValueError(f"algo_class {dotted!r}: module {module_name!r} has no {class_name!r}")
    return algo_class


def load_model(run_dir: str | Path, device: str = "cpu") -> Any:
    """Load the run's ``model.zip`` with the class its config names in ``algo_class``.

    ``algo_class`` is a dotted path such as ``"sb3_stitch.GCDQN"``; resolving it from the config keeps
    analysis independent of which algorithms exist (any SB3-style class with ``.load(path)`` works).
    The model gets a replay buffer of two slots per env: evaluating needs none, and the configured
    one can hold millions of transitions.
    """
    run_dir = check_run_dir(run_dir)
    config = read_config(run_dir)
    path = run_dir / MODEL_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir} holds no trained model: missing {path}")
    algo_class = algo_class_of(config)
    overrides = {"buffer_size": 2 * int(config["n_envs"])} if "n_envs" in config else {}
    return algo_class.load(path, device=device, **overrides)
