"""Run directories (``runs/<algo>/<task-id>/seed_<s>/``, see docs/run_layout.md): naming, config, loading.

``config.yml`` is written fully resolved, every constructor argument with the value the model was
built with, so that a run can be rebuilt from its folder alone (``Algo(env=env, **hyperparams)``)
and so that analysis never has to know an algorithm's defaults.
"""

from __future__ import annotations

import enum
import numbers
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from envs import Task, make_task
from sb3_stitch.common.policies import CRITIC_SIZES, resolve_critic
from sb3_stitch.zoo.config import LAUNCHER_KEYS, POLICY_LAUNCHER_KEYS, constructor_parameters

CONFIG_FILE = "config.yml"
MODEL_FILE = "model.zip"
EVALUATIONS_FILE = "evaluations.csv"
TENSORBOARD_DIR = "tb"
REQUIRED_KEYS = ("algo", "algo_class", "task", "task_id", "n_envs", "seed")


def algo_label(name: str, hyperparams: Mapping[str, Any]) -> str:
    """The run's algorithm label: the registry name, plus the TD/MC target where the algorithm has one."""
    target = hyperparams.get("target")
    return f"{name}_{target}" if target is not None else name


def run_dir_of(root: str | Path, label: str, task: Task, seed: int) -> Path:
    return Path(root) / label / task.task_id / f"seed_{seed}"


def task_kwargs(task: Task) -> dict[str, Any]:
    """The :func:`envs.make_task` arguments that rebuild ``task``."""
    return {"regime": task.regime, **dict(task.params)}


def critic_label(net_arch: Any) -> str | dict[str, Any]:
    """"small" / "big" when the critic is one of the presets, else the explicit architecture."""
    spec = resolve_critic(net_arch)
    return next((name for name, preset in CRITIC_SIZES.items() if preset == spec), spec)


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


def read_config(run_dir: str | Path) -> dict[str, Any]:
    """A run's ``config.yml``, checked for the keys the CLI needs (FileNotFoundError / ValueError)."""
    from analysis.runs import read_config as read_run_config

    return read_run_config(run_dir, required=REQUIRED_KEYS)


def load_run(run_dir: str | Path, device: str = "auto") -> tuple[dict[str, Any], Task, Any]:
    """The config, task and trained model (:func:`analysis.runs.load_model`) of a run."""
    from analysis.runs import load_model

    config = read_config(run_dir)
    return config, make_task(**config["task"]), load_model(run_dir, device=device)
