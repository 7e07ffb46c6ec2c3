"""rl-zoo style hyperparameter files: where they live, how a section is chosen, and how it is checked.

The ``zoo_configs/`` YAML files are read twice: by rl-zoo itself (through ``python -m sb3_stitch.zoo``)
and by ``sb3-stitch train``. Both read them through the helpers below so that a section means the same
in both, and so that a typo in a key or an out-of-range value is reported, naming the key and what is
allowed, before any env or model is built.

A section maps rl-zoo's own keys (:data:`ZOO_KEYS`) and the keyword arguments of the algorithm's
constructor (found by signature, so every algorithm of ``sb3_stitch.ALGORITHMS`` is covered without a
list of its own) to values. ``policy_kwargs`` is checked against the policy's constructor the same way.
"""

from __future__ import annotations

import importlib
import importlib.resources
import inspect
import math
import numbers
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from sb3_stitch.common.policies import resolve_critic
from sb3_stitch.errors import ConfigError

# The config folder (zoo_configs/, package data: the repository's folder in a checkout, the installed
# copy after a wheel install); the CPU-scale files, the default of both launchers, sit in cpu/.
CONFIG_DIR = Path(str(importlib.resources.files("zoo_configs"))).resolve()
SCALES = {"cpu": CONFIG_DIR / "cpu", "full": CONFIG_DIR}
BIG_CRITIC_DIR = "big"
DEFAULT_SECTION = "default"

# Keys rl-zoo consumes itself (not constructor arguments). The CLI reads n_envs, n_timesteps and policy
# and ignores monitor_kwargs (it logs success through its own stitching evaluation).
ZOO_KEYS = ("n_envs", "n_timesteps", "policy", "monitor_kwargs")
# Constructor arguments that the launchers set, so a config must not.
LAUNCHER_KEYS = frozenset({"env", "seed", "verbose", "device", "tensorboard_log", "_init_setup_model"})
POLICY_LAUNCHER_KEYS = frozenset({"observation_space", "action_space", "lr_schedule", "target_critic"})
# Keys whose string values rl-zoo evaluates as Python (the CLI takes plain YAML values only).
ZOO_EVALUATED = frozenset({"policy_kwargs", "replay_buffer_kwargs", "monitor_kwargs", "learning_rate"})


def config_path(algo: str, scale: str = "cpu", critic: str | None = None) -> Path:
    """The shipped config of ``algo`` at ``scale`` ("cpu" or "full").

    ``critic="big"`` picks the big-critic file (``<scale dir>/big/<algo>.yml``) where one is shipped:
    its sections are keyed by env id like the others, so the big-critic runs need files of their own.
    """
    if scale not in SCALES:
        raise ConfigError(f"scale must be one of {sorted(SCALES)}, got {scale!r}")
    folder = SCALES[scale]
    if critic == "big" and (folder / BIG_CRITIC_DIR / f"{algo}.yml").is_file():
        folder = folder / BIG_CRITIC_DIR
    return folder / f"{algo}.yml"


def portable_config_path(path: str | Path) -> str:
    """How a run config records the config file it was built from: relative to :data:`CONFIG_DIR` when the
    file is one of the shipped configs, else its absolute path.

    A record committed from one machine then names ``cpu/tuned/crl.yml`` rather than that machine's
    checkout, so that it reads the same on every other one (:func:`recorded_config_path` reads it back).
    """
    absolute = Path(path).absolute()
    try:
        return absolute.resolve().relative_to(CONFIG_DIR).as_posix()
    except ValueError:
        return str(absolute)


def recorded_config_path(text: str | Path) -> Path:
    """The config file a run config's ``conf.file`` names: relative to :data:`CONFIG_DIR`, or absolute
    (:func:`portable_config_path`; records written before relative paths hold absolute ones)."""
    path = Path(text)
    return path if path.is_absolute() else CONFIG_DIR / path


def find_config_file(path: str | Path) -> Path:
    """The config file a ``--conf`` option or a sweep spec's ``conf:`` names, as an absolute path.

    One rule for both, so that a spec runs from any directory as its trials would from the shell: an
    absolute path is itself; a relative one is read from the current directory when it is there, else
    from the config folder (:data:`CONFIG_DIR`), where a leading ``zoo_configs/`` names that folder
    (``zoo_configs/cpu/gcdqn.yml`` and ``cpu/gcdqn.yml`` are the same shipped file). A file in neither
    place is a ConfigError naming both.
    """
    path = Path(path).expanduser()
    if path.is_absolute() or path.exists():
        return path.absolute()
    parts = path.parts[1:] if path.parts and path.parts[0] == CONFIG_DIR.name else path.parts
    shipped = CONFIG_DIR.joinpath(*parts)
    if shipped.exists():
        return shipped
    raise ConfigError(f"config file {path} does not exist: looked in the current directory "
                      f"({Path.cwd()}) and in the config folder ({CONFIG_DIR})")


def read_yaml(path: Path) -> Any:
    """A YAML file's content; a syntax error is a ValueError naming the file and the line."""
    try:
        with path.open() as handle:
            return yaml.safe_load(handle)
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f"{path}, line {mark.line + 1}" if mark is not None else str(path)
        problem = getattr(error, "problem", None) or str(error)
        raise ValueError(f"{where}: malformed YAML ({problem})") from None


def read_named_yaml(path: Path, kind: str, example: str | Path,
                    error: type[ConfigError] = ConfigError) -> Any:
    """The content of a YAML file the user named as ``kind`` (e.g. "config file").

    A directory (the usual slip: the folder of the files), a missing file or malformed YAML is ``error``
    naming ``kind`` and the path, the directory case with ``example`` of a file to give instead.
    """
    if path.is_dir():
        raise error(f"{kind} {path} is a directory; give a YAML file (e.g. {example})")
    if not path.is_file():
        raise error(f"{kind} {path} does not exist")
    try:
        return read_yaml(path)
    except ValueError as problem:
        raise error(str(problem)) from None


def load_config_file(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read a YAML config: a mapping of section name (env id or ``default``) to a mapping of keys."""
    path = Path(path)
    sections = read_named_yaml(path, "config file", path / "gcdqn.yml")
    if not isinstance(sections, dict) or not sections:
        raise ConfigError(f"config file {path} must map section names (env ids or {DEFAULT_SECTION!r}) to "
                          f"hyperparameters, got {type(sections).__name__}")
    for name, section in sections.items():
        if not isinstance(section, dict):
            raise ConfigError(f"section {name!r} of {path} must be a mapping of hyperparameters, "
                              f"got {type(section).__name__}")
    return sections


def select_section(sections: Mapping[str, dict[str, Any]], env_id: str, path: str | Path) -> tuple[str, dict]:
    """The section of ``env_id``, else the ``default`` one (rl-zoo's rule), as ``(name, copy)``."""
    for name in (env_id, DEFAULT_SECTION):
        if name in sections:
            return name, dict(sections[name])
    raise ConfigError(f"{path} has no section {env_id!r} and no {DEFAULT_SECTION!r} section; "
                      f"its sections: {sorted(sections)}")


def constructor_parameters(cls: type) -> dict[str, inspect.Parameter]:
    """Keyword parameters of ``cls(...)``, following ``**kwargs`` up the MRO to the base constructors."""
    parameters: dict[str, inspect.Parameter] = {}
    for klass in cls.__mro__:
        if "__init__" not in vars(klass):
            continue
        forwards = False
        for name, parameter in inspect.signature(vars(klass)["__init__"]).parameters.items():
            if parameter.kind is inspect.Parameter.VAR_KEYWORD:
                forwards = True
            elif name != "self" and parameter.kind is not inspect.Parameter.VAR_POSITIONAL:
                parameters.setdefault(name, parameter)
        if not forwards:
            break
    return parameters


def policy_class(algo_class: type, policy: Any) -> type:
    """The policy class a config's ``policy`` names: an alias of the algorithm or a dotted import path."""
    aliases = getattr(algo_class, "policy_aliases", {})
    if isinstance(policy, type):
        return policy
    if isinstance(policy, str) and policy in aliases:
        return aliases[policy]
    if isinstance(policy, str) and "." in policy:
        module_name, _, name = policy.rpartition(".")
        try:
            return getattr(importlib.import_module(module_name), name)
        except (ImportError, AttributeError) as error:
            raise ConfigError(f"policy {policy!r} cannot be imported: {error}") from error
    raise ConfigError(f"policy must be one of {sorted(aliases)} or a dotted import path, got {policy!r}")


def _number(key: str, value: Any, low: float, strict: bool = True, integer: bool = False) -> None:
    kind = numbers.Integral if integer else numbers.Real
    ok = (isinstance(value, kind) and not isinstance(value, bool) and math.isfinite(value)
          and (value > low if strict else value >= low))
    if not ok:
        what = "an integer" if integer else "a finite number"
        bound = f"> {low}" if strict else f">= {low}"
        raise ConfigError(f"{key} must be {what} {bound}, got {value!r}")


def non_finite_keys(values: Any, prefix: str = "") -> list[str]:
    """Dotted keys of the NaN and infinite numbers in ``values`` (mappings and lists walked through).

    A non-finite hyperparameter (``learning_rate=.inf``, ``policy_kwargs.temperature_lr=nan``) turns
    every weight into NaN at the first update, after which training "completes" with a policy that
    always takes action 0: it is refused wherever it appears.
    """
    if isinstance(values, Mapping):
        return [key for name, value in values.items() for key in non_finite_keys(value, f"{prefix}{name}.")]
    if isinstance(values, (list, tuple)):
        return [key for i, value in enumerate(values) for key in non_finite_keys(value, f"{prefix}{i}.")]
    if isinstance(values, numbers.Real) and not isinstance(values, bool) and not math.isfinite(values):
        return [f"{prefix.rstrip('.')}={values!r}"]
    return []


def check_finite(section: Mapping[str, Any]) -> None:
    """Refuse NaN and infinite values anywhere in ``section`` (ConfigError naming each key)."""
    bad = non_finite_keys(section)
    if bad:
        raise ConfigError(f"hyperparameters must be finite numbers, got {', '.join(bad)}")


def check_values(section: Mapping[str, Any]) -> None:
    """Range checks of the keys whose bad values SB3 would only notice during training (or never)."""
    check_finite(section)
    if not isinstance(section.get("monitor_kwargs", {}), (Mapping, str)):  # rl-zoo passes it on as **kwargs
        raise ConfigError(f"monitor_kwargs must be a mapping, e.g. {{info_keywords: [is_success]}} (or a "
                          f"string rl-zoo evaluates to one), got {section['monitor_kwargs']!r}")
    for key in ("n_envs", "n_timesteps", "batch_size"):
        if key in section:
            _number(key, section[key], 0, integer=True)
    if "learning_starts" in section:
        _number("learning_starts", section["learning_starts"], 0, strict=False, integer=True)
    if "learning_rate" in section:
        _number("learning_rate", section["learning_rate"], 0)
    if "gradient_steps" in section and section["gradient_steps"] != -1:
        _number("gradient_steps (or -1: one per collected step)", section["gradient_steps"], 0, integer=True)
    if "train_freq" in section:
        freq = section["train_freq"]
        pair = isinstance(freq, (list, tuple)) and len(freq) == 2
        frequency, unit = (freq[0], freq[1]) if pair else (freq, "step")
        _number("train_freq", frequency, 0, integer=True)
        if unit not in ("step", "episode"):
            raise ConfigError(f"train_freq must be an integer or [n, 'step' | 'episode'], got {freq!r}")
    if "buffer_size" in section:
        n_envs = section.get("n_envs", 1)
        _number("buffer_size", section["buffer_size"], 0, integer=True)
        if section["buffer_size"] < 2 * n_envs:
            raise ConfigError(f"buffer_size must give at least 2 slots per env "
                              f"(>= 2 * n_envs = {2 * n_envs}), got {section['buffer_size']}")


def check_feasible(algo_class: type, section: Mapping[str, Any]) -> None:
    """Refuse a budget under which training cannot do what the section asks (keys missing from it take
    the constructor's defaults).

    Without this, ``learning_starts`` at or above the budget finishes a "complete" run with zero
    updates, and a batch larger than the buffer (or than the transitions the budget collects) samples
    the same few transitions over and over.
    """
    parameters = constructor_parameters(algo_class)

    def value(key: str) -> Any:
        return section[key] if key in section else parameters[key].default

    batch_size, buffer_size = value("batch_size"), value("buffer_size")
    learning_starts = value("learning_starts")
    if batch_size > buffer_size:
        raise ConfigError(f"batch_size ({batch_size:,}) must be <= buffer_size ({buffer_size:,}): a batch "
                          f"cannot hold more transitions than the buffer")
    n_timesteps = section.get("n_timesteps")
    if n_timesteps is None:
        return
    if learning_starts >= n_timesteps:
        raise ConfigError(f"learning_starts ({learning_starts:,}) must be below n_timesteps "
                          f"({n_timesteps:,}): no update would ever run")
    if batch_size > n_timesteps:
        raise ConfigError(f"batch_size ({batch_size:,}) must be <= n_timesteps ({n_timesteps:,}): the budget "
                          f"collects fewer transitions than one batch")


def _check_policy_kwargs(algo_class: type, section: Mapping[str, Any]) -> None:
    policy = policy_class(algo_class, section.get("policy", "MultiInputPolicy"))
    policy_kwargs = section.get("policy_kwargs") or {}
    if not isinstance(policy_kwargs, Mapping):
        raise ConfigError(f"policy_kwargs must be a mapping, got {policy_kwargs!r}")
    valid = sorted(set(constructor_parameters(policy)) - POLICY_LAUNCHER_KEYS)
    unknown = sorted(set(policy_kwargs) - set(valid))
    if unknown:
        raise ConfigError(f"unknown policy_kwargs {unknown} for {policy.__name__}; valid: {valid}")
    if "net_arch" in policy_kwargs:
        try:
            resolve_critic(policy_kwargs["net_arch"])
        except ValueError as error:
            raise ConfigError(f"policy_kwargs.{error}") from None


def check_section(algo_class: type, section: Mapping[str, Any], where: str = "config",
                  zoo: bool = False) -> None:
    """Check a section's keys (and ``policy_kwargs`` keys) against the algorithm and policy constructors.

    Parameters
    ----------
    algo_class : type
    section : mapping
    where : str
        Prefix of the error messages, e.g. ``"zoo_configs/cpu/crl.yml [default]"``.
    zoo : bool
        The section is read by rl-zoo, which evaluates string values of :data:`ZOO_EVALUATED` keys as
        Python (and ``learning_rate: lin_<value>`` as a schedule): those are left to it.

    Raises
    ------
    ConfigError
        Naming the first unknown or launcher-owned key with the valid keys, or an out-of-range value.
    """
    if zoo:
        section = {key: value for key, value in section.items()
                   if not (key in ZOO_EVALUATED and isinstance(value, str))}
    try:
        valid = sorted((set(constructor_parameters(algo_class)) - LAUNCHER_KEYS) | set(ZOO_KEYS))
        unknown = sorted(set(section) - set(valid))
        owned = sorted(set(unknown) & LAUNCHER_KEYS)
        if owned:
            raise ConfigError(f"{owned} are set by the launcher (command-line options), not by configs")
        if unknown:
            raise ConfigError(f"unknown keys {unknown} for {algo_class.__name__}; valid keys: {valid}")
        check_values(section)  # its range messages first; then the other numeric keys' types
        _check_number_types(algo_class, section)
        check_feasible(algo_class, section)
        _check_policy_kwargs(algo_class, section)
    except ConfigError as error:
        raise ConfigError(f"{where}: {error}") from None


def _check_number_types(algo_class: type, section: Mapping[str, Any]) -> None:
    """Refuse a non-number for a constructor argument whose default is a number (``gamma: [1]``, ``tau:
    fast``), which would otherwise end in a TypeError inside the constructor or in the first update."""
    parameters = constructor_parameters(algo_class)
    for key, value in section.items():
        default = parameters[key].default if key in parameters else None
        if isinstance(default, numbers.Real) and not isinstance(default, bool) and (
                isinstance(value, bool) or not isinstance(value, numbers.Real)):
            raise ConfigError(f"{key} must be a number (its default is {default!r}), got {value!r}")


def model_kwargs(section: Mapping[str, Any]) -> dict[str, Any]:
    """The section's constructor arguments (rl-zoo's own keys removed; ``policy`` is positional)."""
    return {key: value for key, value in section.items() if key not in ZOO_KEYS}


def parse_params(texts: list[str] | tuple[str, ...]) -> dict[str, Any]:
    """``KEY=VALUE`` strings (values in YAML, dotted keys for nesting) as one nested mapping.

    ``["learning_rate=3e-4", "policy_kwargs.energy=l2"]`` gives
    ``{"learning_rate": 0.0003, "policy_kwargs": {"energy": "l2"}}``.
    """
    params: dict[str, Any] = {}
    given: dict[str, str] = {}
    for text in texts:
        key, sep, value = text.partition("=")
        if not sep or not key or any(not part for part in key.split(".")):
            raise ConfigError(f"--params takes KEY=VALUE (dotted keys for nesting, e.g. "
                              f"policy_kwargs.energy=l2), got {text!r}")
        try:
            parsed = yaml.safe_load(value)
        except yaml.YAMLError as error:
            raise ConfigError(f"--params {text!r}: the value is not valid YAML ({error})") from None
        if isinstance(parsed, str):  # PyYAML reads 1e-4 (no dot) as a string
            try:
                parsed = float(parsed)
            except ValueError:
                pass
        if key in given:
            raise ConfigError(f"--params gives {key} twice ({given[key]!r} and {text!r}); give it once")
        given[key] = text
        *parents, leaf = key.split(".")
        node = params
        for part in parents:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"--params {text!r}: {part!r} is given both as a value and as a mapping")
        node[leaf] = parsed
    return params


def apply_overrides(section: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """``section`` with ``overrides`` merged in: mappings (``policy_kwargs``) key by key, others replaced."""
    merged = dict(section)
    for key, value in overrides.items():
        if isinstance(value, Mapping) and isinstance(merged.get(key), Mapping):
            merged[key] = apply_overrides(merged[key], value)
        else:
            merged[key] = value
    return merged
