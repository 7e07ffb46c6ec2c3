"""Sweep specs: a YAML grid of training runs, expanded into options and checked before anything starts.

A spec (``zoo_configs/sweeps/*.yml``)::

    name: few_to_many_cpu
    base:                          # train options shared by every trial (long names, - or _)
      timesteps: 1_000_000
      eval_freq: 200_000
    axes:                          # every combination is a trial
      algo: [gcdqn_td, crl]        # registry name, plus _td / _mc where the algorithm has a target
      conf: ["zoo_configs/compare/{algo}.yml"]   # {algo}: the registry name (gcdqn, crl, ...),
                                   # {label}: the axis value (gcdqn_td, crl, ...)
      task: [few_to_many-g4-b3-m1] # task ids (envs.task_from_id)
      critic: [small]
      variant:                     # named overrides of hyperparameters or policy_kwargs
        default: {}
        l2: {policy_kwargs: {energy: l2}}
      seed: [0, 1]
    groups:                        # optional, instead of one product: a product per group
      - {algo: [crl], variant: [l2]}

An offline sweep adds a ``datasets`` section and a ``dataset`` axis of its names
(:mod:`sb3_stitch.sweep.datasets`): each trial then trains on its task's dataset of that name, its
budget (``timesteps``) counts gradient updates, and its variant is ``offline_<name>``
(``offline_<name>_<variant>`` beside a named variant), so offline runs never share a directory with
online ones.

Within ``groups``, each entry gives some axes; the others take their values from ``axes``. Each trial
is one run directory ``<out>/<algo>/<task id>/<variant>/seed_<s>/``, trained from its
:class:`~sb3_stitch.experiment.TrainOptions`, which :func:`~sb3_stitch.experiment.resolve` checks here
exactly as ``sb3-stitch train`` would.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from envs import make_task, task_from_id
from sb3_stitch import ALGORITHMS
from sb3_stitch.config import find_config_file, read_named_yaml
from sb3_stitch.errors import ConfigError, SpecError
from sb3_stitch.experiment import TrainOptions, algorithms_with, planned_budget, resolve
from sb3_stitch.runs import DEFAULT_VARIANT, algo_label, check_path_part
from sb3_stitch.sweep.datasets import DatasetEntry, PlannedDataset, parse_datasets

SPEC_KEYS = ("name", "description", "datasets", "base", "axes", "groups")
AXES = ("algo", "conf", "task", "critic", "variant", "dataset", "seed", "timesteps")
REQUIRED_AXES = ("algo", "task")
# Train options a trial's axes or the sweep itself set: a spec's base must not.
SWEEP_OPTIONS = frozenset({"algo", "target", "task", "grid_size", "n_boxes", "n_on_target", "quarter_filter",
                           "conf", "critic", "seed", "params", "variant", "run_dir", "resume", "overwrite",
                           "no_progress_bar", "dataset"})
TASK_OPTIONS = ("grid_size", "n_boxes", "n_on_target", "quarter_filter")
TRAIN_OPTIONS = frozenset(option.name for option in fields(TrainOptions))


@dataclass(frozen=True)
class Trial:
    """One training run of a sweep: its identity, its run directory and the options that train it."""

    algo_label: str
    task_id: str
    variant: str
    seed: int
    run_dir: Path
    options: TrainOptions = field(repr=False)
    # The budget its config and options resolve to, in ``clock``, rounded up to whole rollouts as the run
    # rounds it: what ``--resume`` trains the run to (extending a complete run with a smaller budget).
    n_timesteps: int = field(repr=False)
    clock: str = field(default="env steps", repr=False)  # "updates" for an offline trial
    dataset: PlannedDataset | None = field(default=None, repr=False)

    @property
    def name(self) -> str:
        return f"{self.algo_label}/{self.task_id}/{self.variant}/seed_{self.seed}"


@dataclass(frozen=True)
class Sweep:
    name: str
    out: Path
    trials: tuple[Trial, ...]
    datasets: tuple[PlannedDataset, ...] = ()  # those its trials read, in the order they first do

    @property
    def missing_datasets(self) -> list[PlannedDataset]:
        """The datasets to make before the trials start."""
        return [dataset for dataset in self.datasets if not dataset.exists]


ONLINE = "online"  # the dataset value --only selects online trials by
# What ``--only`` selects trials by: a trial's identity, the parts of its run directory's name.
SELECTORS = {"algo": lambda trial: trial.algo_label, "task": lambda trial: trial.task_id,
             "variant": lambda trial: trial.variant, "seed": lambda trial: str(trial.seed),
             "dataset": lambda trial: trial.dataset.name if trial.dataset else ONLINE}


def select_trials(sweep: Sweep, only: Mapping[str, Sequence[str]]) -> Sweep:
    """The part of ``sweep`` whose trials match every selection, in the spec's order.

    A sweep too long for one session runs in parts (``sweep --only algo=gcdqn_td,gcdqn_mc --only
    seed=0,1``): each part is a sweep of its own under the same ``--out``, and a trial keeps its run
    directory whichever part runs it. Keys are those of :data:`SELECTORS`; a key or value that no trial
    of the sweep has is a SpecError naming the ones it has, since a typo would otherwise select nothing.
    """
    trials = sweep.trials
    for key, values in only.items():
        if key not in SELECTORS:
            raise SpecError(f"--only {key}=...: unknown key; valid keys: {list(SELECTORS)}")
        present = list(dict.fromkeys(SELECTORS[key](trial) for trial in sweep.trials))
        unknown = [value for value in values if value not in present]
        if unknown:
            raise SpecError(f"--only {key}: {unknown} not in this sweep; its values: {present}")
        trials = tuple(trial for trial in trials if SELECTORS[key](trial) in values)
    if not trials:
        raise SpecError(f"--only {dict(only)} selects no trial of {sweep.name} (each value exists, "
                        f"but not together)")
    read = {trial.dataset.path for trial in trials if trial.dataset}
    datasets = tuple(dataset for dataset in sweep.datasets if dataset.path in read)
    return replace(sweep, trials=trials, datasets=datasets)


def split_algo_label(label: str, where: str) -> tuple[str, str | None]:
    """``gcdqn_td`` -> (``gcdqn``, ``td``); ``crl`` -> (``crl``, None)."""
    if label in ALGORITHMS:
        return label, None
    name, _, target = label.rpartition("_")
    if name in algorithms_with("target") and target in ("td", "mc"):
        return name, target
    valid = sorted([*(a for a in ALGORITHMS if a not in algorithms_with("target")),
                    *(f"{a}_{t}" for a in algorithms_with("target") for t in ("td", "mc")),
                    *algorithms_with("target")])
    raise SpecError(f"{where}: unknown algorithm {label!r}; valid: {valid}")


def _option_value(dest: str, value: Any, where: str) -> Any:
    """One base option's value as :class:`TrainOptions` holds it (``eval_splits``: a list or one name)."""
    if isinstance(getattr(TrainOptions, dest), bool) and not isinstance(value, bool):
        raise SpecError(f"{where}: {dest} is a flag: true or false, got {value!r}")
    if dest == "eval_splits":
        return tuple(value) if isinstance(value, list) else (value,)
    return value


def _flatten(overrides: Mapping[str, Any], prefix: str = "") -> list[str]:
    """Nested overrides as ``--params`` entries: {"policy_kwargs": {"energy": "l2"}} ->
    policy_kwargs.energy=l2."""
    items = []
    for key, value in overrides.items():
        if isinstance(value, Mapping) and value:
            items += _flatten(value, f"{prefix}{key}.")
        else:
            items.append(f"{prefix}{key}={value}")
    return items


def _axis_values(name: str, values: Any, where: str) -> list[Any] | dict[str, Any]:
    if name == "variant":
        if isinstance(values, list) and all(isinstance(v, str) for v in values):
            return {v: None for v in values}  # names only, defined in axes
        if not isinstance(values, Mapping) or not values:
            raise SpecError(f"{where}.variant must map variant names to overrides (or list names), "
                            f"got {values!r}")
        for variant, overrides in values.items():
            check_path_part(variant, f"{where}.variant: a variant name", SpecError)
            if overrides is not None and not isinstance(overrides, Mapping):
                raise SpecError(f"{where}.variant.{variant} must be a mapping of overrides, "
                                f"got {overrides!r}")
        return dict(values)
    if not isinstance(values, list):
        values = [values]
    if not values:
        raise SpecError(f"{where}.{name} has no values")
    return values


def load_spec(path: str | Path, out: str | Path | None = None) -> Sweep:
    """Read, expand and check the spec at ``path``; trials run under ``out`` (default ``runs/<name>``)."""
    path = Path(path)
    spec = read_named_yaml(path, "sweep spec", "zoo_configs/sweeps/comparison.yml", SpecError)
    if not isinstance(spec, Mapping):
        raise SpecError(f"{path} must hold a mapping with keys {list(SPEC_KEYS)}")
    return expand(spec, out, str(path))


def expand(spec: Mapping[str, Any], out: str | Path | None = None, where: str = "spec") -> Sweep:
    """The trials of a parsed spec (SpecError naming the key on any problem)."""
    unknown = sorted(set(spec) - set(SPEC_KEYS))
    if unknown:
        raise SpecError(f"{where}: unknown keys {unknown}; valid keys: {list(SPEC_KEYS)}")
    name = check_path_part(spec.get("name"), f"{where}: name", SpecError)
    out = Path(out) if out is not None else Path("runs") / name
    base = spec.get("base") or {}
    if not isinstance(base, Mapping):
        raise SpecError(f"{where}.base must map train options to values, got {base!r}")
    base_options: dict[str, Any] = {}
    for key, value in base.items():
        dest = str(key).replace("-", "_")
        if dest not in TRAIN_OPTIONS:
            raise SpecError(f"{where}.base: unknown train option {key!r}; valid: "
                            f"{sorted(TRAIN_OPTIONS - SWEEP_OPTIONS)}")
        if dest in SWEEP_OPTIONS:
            raise SpecError(f"{where}.base: {key!r} is set by the sweep (axes or trial layout), not by base")
        base_options[dest] = _option_value(dest, value, f"{where}.base.{key}")
    axes = spec.get("axes")
    if not isinstance(axes, Mapping):
        raise SpecError(f"{where}.axes must map axis names ({list(AXES)}) to values, got {axes!r}")
    unknown = sorted(set(axes) - set(AXES))
    if unknown:
        raise SpecError(f"{where}.axes: unknown axes {unknown}; valid axes: {list(AXES)}")
    axes = {axis: _axis_values(axis, values, f"{where}.axes") for axis, values in axes.items()}
    if "timesteps" in axes and any(str(key).replace("-", "_") == "timesteps" for key in base):
        raise SpecError(f"{where}: timesteps is both in base and in axes; give it in one place")
    missing = [axis for axis in REQUIRED_AXES if axis not in axes]
    if missing:
        raise SpecError(f"{where}.axes: missing {missing} (every trial needs an algorithm and a task)")
    variants = axes.get("variant", {DEFAULT_VARIANT: {}})
    datasets = parse_datasets(spec.get("datasets"), f"{where}.datasets")
    groups = spec.get("groups")
    if groups is None:
        groups = [{}]
    elif not isinstance(groups, list) or not groups:
        raise SpecError(f"{where}.groups must be a non-empty list of mappings of axes to values")
    combos = []
    for g, group in enumerate(groups):
        label = f"{where}.groups[{g}]"
        if not isinstance(group, Mapping):
            raise SpecError(f"{label} must map axes to values, got {group!r}")
        unknown = sorted(set(group) - set(AXES))
        if unknown:
            raise SpecError(f"{label}: unknown axes {unknown}; valid axes: {list(AXES)}")
        chosen = {**axes, **{axis: _axis_values(axis, values, label) for axis, values in group.items()}}
        variant_names = list(chosen.get("variant", variants))
        for variant in variant_names:
            if variant not in variants or variants[variant] is None and variant != DEFAULT_VARIANT:
                raise SpecError(f"{label}.variant: {variant!r} is not defined in axes.variant")
        keys = [axis for axis in AXES if axis in chosen and axis != "variant"]
        for values in itertools.product(*(chosen[axis] for axis in keys), variant_names):
            combos.append((dict(zip([*keys, "variant"], values)), label))
    trials = [_trial(combo, variants, datasets, base_options, out, label) for combo, label in combos]
    seen: dict[Path, str] = {}
    planned: dict[Path, PlannedDataset] = {}
    for trial, (combo, label) in zip(trials, combos):
        if trial.run_dir in seen:
            raise SpecError(f"{label}: two trials map to one run directory {trial.run_dir} "
                            f"({seen[trial.run_dir]} and {combo}); give them different variants")
        seen[trial.run_dir] = str(combo)
        dataset = trial.dataset
        if dataset is not None and planned.setdefault(dataset.path, dataset) != dataset:
            other = planned[dataset.path]
            raise SpecError(f"{where}.datasets: {dataset.path} would hold two datasets, {other.name!r} of "
                            f"{other.task_id} and {dataset.name!r} of {dataset.task_id}; put {{task}} and "
                            f"{{name}} in the path")
    return Sweep(name, out, tuple(trials), tuple(planned.values()))


def _offline(combo: Mapping[str, Any], datasets: Mapping[str, DatasetEntry], task_id: str, variant: str,
             where: str) -> tuple[PlannedDataset | None, str]:
    """The trial's dataset (checked, if it exists already, to hold what the spec says) and its variant."""
    if "dataset" not in combo:
        return None, variant
    name = combo["dataset"]
    if name not in datasets:
        raise SpecError(f"{where}.dataset: {name!r} is not defined in the spec's datasets section "
                        f"(defined: {sorted(datasets)})")
    at = f"{where}.dataset {name!r}"
    dataset = datasets[name].planned(task_id, at)
    dataset.check(at)
    offline = f"offline_{name}"
    return dataset, offline if variant == DEFAULT_VARIANT else f"{offline}_{variant}"


def _trial(combo: Mapping[str, Any], variants: Mapping[str, Any], datasets: Mapping[str, DatasetEntry],
           base: Mapping[str, Any], out: Path, where: str) -> Trial:
    label = str(combo["algo"])
    algo, target = split_algo_label(label, f"{where}.algo")
    task_id = str(combo["task"])
    try:
        task = task_from_id(task_id)
    except (ValueError, TypeError) as error:
        raise SpecError(f"{where}.task: {error}") from None
    params = dict(task.params)
    task_options = {key: params[key] for key in TASK_OPTIONS if params.get(key) is not None}
    if make_task(task.regime, **task_options).task_id != task_id:
        raise SpecError(f"{where}.task: {task_id!r} sets more than a training run can pass (grid size, "
                        f"boxes, boxes on target, Quarters filter); use ids of the form "
                        f"regime-gN-bK[-mM][-filtered], e.g. {task.task_id.split('-q')[0]}")
    seed = combo.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SpecError(f"{where}.seed: seeds are non-negative integers, got {seed!r}")
    variant = str(combo["variant"])
    dataset, run_variant = _offline(combo, datasets, task.task_id, variant, where)
    conf = None
    if "conf" in combo:
        try:
            conf_text = str(combo["conf"]).format(algo=algo, label=label)
        except (KeyError, IndexError, ValueError) as error:
            raise SpecError(f"{where}.conf: {combo['conf']!r} is not a valid template ({error!r}); "
                            f"it may use {{algo}} (e.g. gcdqn) and {{label}} (e.g. gcdqn_td)") from None
        try:  # as `train --conf` finds it: from the current directory, else the config folder
            conf = find_config_file(conf_text).resolve()
        except ConfigError as error:
            raise SpecError(f"{where}.conf: {error}") from None
    axes = {key: combo[key] for key in ("critic", "timesteps") if key in combo}
    try:
        options = TrainOptions(algo=algo, task=task.regime, **task_options, target=target, conf=conf,
                               params=tuple(_flatten(variants.get(variant) or {})), variant=run_variant,
                               seed=seed, run_dir=out, dataset=None if dataset is None else dataset.path,
                               **axes, **base)
        # every option, config, key and value is checked before anything starts (the dataset by _offline)
        request = resolve(options, dataset_made_later=True)
    except (ConfigError, ValueError, FileNotFoundError) as error:
        raise SpecError(f"{where} ({label}, {task_id}, {run_variant}): {error}") from None
    resolved_label = algo_label(algo, request.hyperparams)
    run_dir = out / resolved_label / task.task_id / run_variant / f"seed_{seed}"
    return Trial(resolved_label, task.task_id, run_variant, seed, run_dir, options, planned_budget(request),
                 request.clock, dataset)
