"""Run directories (``runs/<algo>/<task-id>/seed_<s>/``, see docs/run_layout.md): naming, config, loading.

The library writes run directories and reads back what training needs (the config, the latest
model); :mod:`analysis` reads them through this module, never the other way round.

``config.yml`` is written fully resolved, every constructor argument with the value the model was
built with, so that a run can be rebuilt from its folder alone (``Algo(env=env, **hyperparams)``)
and so that analysis never has to know an algorithm's defaults.
"""

from __future__ import annotations

import enum
import importlib
import numbers
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from envs import Task, make_task
from sb3_stitch.common.checkpoints import latest_checkpoint
from sb3_stitch.common.policies import CRITIC_SIZES, resolve_critic
from sb3_stitch.common.run_state import read_run_state
from sb3_stitch.config import LAUNCHER_KEYS, POLICY_LAUNCHER_KEYS, constructor_parameters, read_yaml
from sb3_stitch.errors import ConfigError
from sb3_stitch.layout import CHECKPOINT_DIR, CONFIG_FILE, MODEL_FILE

DEFAULT_VARIANT = "default"  # the variant of a sweep trial without overrides
REQUIRED_KEYS = ("algo", "algo_class", "task", "task_id", "n_envs", "seed")


def algo_label(name: str, hyperparams: Mapping[str, Any]) -> str:
    """The run's algorithm label: the registry name, plus the TD/MC target where the algorithm has one."""
    target = hyperparams.get("target")
    return f"{name}_{target}" if target is not None else name


def check_path_part(name: Any, what: str, error: type[ConfigError] = ConfigError) -> str:
    """``name`` if it is one directory level; else ``error`` (a ConfigError) naming ``what``.

    Names that become directories (sweep names, variants) must stay under the root they are joined
    to: ``..`` or ``a/b`` would write runs elsewhere, and ``seed_*`` would read as a seed level.
    """
    if (not isinstance(name, str) or name in ("", ".", "..") or "/" in name or "\\" in name
            or name.startswith("seed_")):
        raise error(f"{what} must be a plain directory name (one level: no '/', not '.', '..' or "
                          f"'seed_*'), got {name!r}")
    return name


def run_dir_of(root: str | Path, label: str, task: Task, seed: int, variant: str | None = None) -> Path:
    """``<root>/<label>/<task id>/[<variant>/]seed_<seed>``."""
    task_dir = Path(root) / label / task.task_id
    return (task_dir / variant if variant else task_dir) / f"seed_{seed}"


def task_kwargs(task: Task) -> dict[str, Any]:
    """The :func:`envs.make_task` arguments that rebuild ``task``."""
    return {"regime": task.regime, **dict(task.params)}


def critic_label(net_arch: Any) -> str | dict[str, Any]:
    """"small" / "big" when the critic is one of the presets, else the explicit architecture."""
    spec = resolve_critic(net_arch)
    return next((name for name, preset in CRITIC_SIZES.items() if preset == spec), spec)


def critic_table_label(critic: str | Mapping[str, Any]) -> str:
    """A config's ``critic`` (:func:`critic_label`) as a table label: the preset name, or ``"custom"``."""
    return critic if isinstance(critic, str) else "custom"


def yaml_safe(value: Any) -> Any:
    """``value`` in plain YAML types.

    Tuples (SB3's ``TrainFreq`` too) become lists, enums their value and classes their import path, so
    that ``yaml.safe_dump`` writes (and ``safe_load`` reads) every config.
    """
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, enum.Enum):
        return yaml_safe(value.value)
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, numbers.Number):
        return value
    if isinstance(value, Mapping):
        return {str(key): yaml_safe(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [yaml_safe(item) for item in value]
    if isinstance(value, type):
        return f"{value.__module__}.{value.__qualname__}"
    return repr(value)


def _is_plain(value: Any) -> bool:
    return value is None or isinstance(value, (bool, int, float, str))


def resolved_hyperparams(model: Any, given: Mapping[str, Any]) -> dict[str, Any]:
    """Every constructor argument of ``model``: the given value, else the one the model holds.

    Arguments the model does not keep as an attribute are recorded with their declared default. The
    policy kwargs get the policy constructor's plain defaults (numbers, strings) filled in.
    """
    resolved: dict[str, Any] = {}
    for name, parameter in constructor_parameters(type(model)).items():
        if name in LAUNCHER_KEYS:
            continue
        if name in given:
            resolved[name] = given[name]
        else:
            resolved[name] = getattr(model, name, parameter.default)
    policy_defaults = {name: p.default for name, p in constructor_parameters(type(model.policy)).items()
                       if name not in POLICY_LAUNCHER_KEYS and p.default is not p.empty
                       and _is_plain(p.default)}
    resolved["policy_kwargs"] = {**policy_defaults, **dict(given.get("policy_kwargs") or {})}
    return yaml_safe(resolved)


def write_config(run_dir: Path, config: Mapping[str, Any]) -> Path:
    path = run_dir / CONFIG_FILE
    with path.open("w") as handle:
        yaml.safe_dump(yaml_safe(dict(config)), handle, sort_keys=False)
    return path


def read_run_config(run_dir: str | Path, required: tuple[str, ...] = REQUIRED_KEYS) -> dict[str, Any]:
    """A run's ``config.yml``, checked for the ``required`` keys (FileNotFoundError / ValueError)."""
    path = Path(run_dir) / CONFIG_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir} is not a run directory: missing {path} (see docs/run_layout.md)")
    config = read_yaml(path)
    if not isinstance(config, dict):
        raise ValueError(f"{path} must hold a mapping, got {type(config).__name__}")
    missing = [key for key in required if key not in config]
    if missing:
        raise ValueError(f"{path} lacks the keys {missing} (it needs {list(required)})")
    return with_legacy_quarter_filter(config)


def with_legacy_quarter_filter(config: dict[str, Any]) -> dict[str, Any]:
    """``config`` naming the task its run trained on, also when it was written before the Quarters
    filter became an option.

    Until then every Quarters task truncated its training episodes when the agent left the two
    quarters' bounding rectangle, and its ``task`` section had no ``quarter_filter`` key; the same
    section now builds the unfiltered task (the paper's). Such a config gets ``quarter_filter: true``
    and the filtered task id (``quarters-g6-b4-filtered``), so that every reader (analysis, ``eval``,
    ``--resume``) rebuilds the task the run trained on. Other configs are returned as they are.
    """
    task = config.get("task")
    if not isinstance(task, Mapping) or task.get("regime") != "quarters" or "quarter_filter" in task:
        return config
    task = {**task, "quarter_filter": True}
    return {**config, "task": task, "task_id": make_task(**task).task_id}


def algo_class_of(config: Mapping[str, Any]) -> type:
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


def latest_model_path(run_dir: str | Path) -> tuple[Path, str]:
    """The run's newest model and what it is.

    A complete run (or one from before run states existed) has its final ``model.zip``; any other run
    has the model of its latest checkpoint (a stop writes it with ``model.zip`` at the same step; a
    killed run has only the checkpoint). Returns ``(path, description)``.
    """
    run_dir = Path(run_dir)
    state = read_run_state(run_dir)
    final = run_dir / MODEL_FILE
    if state is None or state.is_complete:
        if not final.is_file():
            raise FileNotFoundError(f"{run_dir} holds no trained model: missing {final}")
        return final, "final model"
    checkpoint = latest_checkpoint(run_dir / CHECKPOINT_DIR, verify_hashes=False)
    if checkpoint is not None:
        return checkpoint.model_path, (f"model at {checkpoint.num_timesteps:,} env steps (checkpoint) "
                                       f"of a run that is {state.describe()}")
    if final.is_file():
        return final, f"model of a run that is {state.describe()}"
    raise FileNotFoundError(f"{run_dir} holds no trained model yet: the run is {state.describe()} and wrote "
                            f"no checkpoint")


def load_model(run_dir: str | Path, device: str = "cpu") -> Any:
    """Load the run's newest model (:func:`latest_model_path`) with the class its config names.

    The model's ``source`` attribute says which model it is (e.g. a checkpoint of an interrupted run).

    ``algo_class`` is a dotted path such as ``"sb3_stitch.GCDQN"``; resolving it from the config keeps
    readers independent of which algorithms exist (any SB3-style class with ``.load(path)`` works).
    The model gets a replay buffer of two slots per env: evaluating needs none, and the configured
    one can hold millions of transitions. A run whose config and model disagree on the grid is an
    error naming both.
    """
    config = read_run_config(run_dir, required=("algo_class", "task", "n_envs"))
    path, source = latest_model_path(run_dir)
    algo_class = algo_class_of(config)
    overrides = {"buffer_size": 2 * int(config["n_envs"])}
    model = algo_class.load(path, device=device, **overrides)
    model.source = source
    cells = int(np.prod(model.observation_space["observation"].shape))
    grid_size = int(config["task"].get("grid_size", 0))
    if cells != grid_size * grid_size:
        raise ValueError(f"{run_dir}: config.yml says a {grid_size}x{grid_size} grid but {path} was "
                         f"trained on {cells} cells ({int(round(cells ** 0.5))}x{int(round(cells ** 0.5))})")
    return model


def load_run(run_dir: str | Path, device: str = "auto") -> tuple[dict[str, Any], Task, Any]:
    """The config, task and newest model (:func:`load_model`) of a run."""
    config = read_run_config(run_dir)
    return config, make_task(**config["task"]), load_model(run_dir, device=device)
