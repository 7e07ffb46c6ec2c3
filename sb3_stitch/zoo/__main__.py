"""``python -m sb3_stitch.zoo train|enjoy [rl-zoo options]``: rl-zoo with the sb3-stitch algorithms.

Before handing the command line over to rl-zoo's ``train()`` or ``enjoy()`` unchanged, the launcher

- registers the algorithms of ``sb3_stitch.ALGORITHMS`` (and their Optuna samplers, for ``-optimize``);
- makes :func:`sb3_stitch.zoo.make_box_moving_vec_env` the vec env class when ``--env`` is a
  box-moving id (``--vec-env`` is then ignored: the native env is already batched);
- ``train`` with one of our algorithms and no ``-conf``: uses the CPU-scale config
  ``zoo_configs/cpu/<algo>.yml`` (full scale: ``-conf zoo_configs/<algo>.yml``), and checks the YAML
  section rl-zoo will read, so that a bad key or value fails before any env is built;
- ``enjoy`` on a box-moving id: adds ``--no-render`` (the env renders to text or RGB arrays, not to a
  window; record GIFs with ``sb3-stitch record``).

Examples::

    python -m sb3_stitch.zoo train --algo gcdqn --env BoxMoving-quarters-g4-b1-train-v0 -f logs
    python -m sb3_stitch.zoo train --algo crl --env BoxMoving-few_to_many-g5-b3-m1-train-v0 \\
        -conf zoo_configs/crl.yml --seed 1 \\
        -params "policy_kwargs:dict(net_arch='small', repr_dim=64, energy='dot', target_entropy=1.0)"
    python -m sb3_stitch.zoo train --algo gcdqn --env BoxMoving-quarters-g4-b1-train-v0 -params "target:'mc'"
    python -m sb3_stitch.zoo train --algo gcdqn --env BoxMoving-quarters-g4-b1-train-v0 \\
        -optimize --n-trials 20
    python -m sb3_stitch.zoo enjoy --algo gcdqn --env BoxMoving-quarters-g4-b1-train-v0 -f logs
"""

from __future__ import annotations

import argparse
import importlib
import sys
import zipfile
from collections.abc import Callable, Sequence
from pathlib import Path

import gymnasium as gym
import rl_zoo3.utils
from rl_zoo3.exp_manager import ExperimentManager

from sb3_stitch import ALGORITHMS
from sb3_stitch.config import ConfigError, check_section, config_path, load_config_file, select_section
from sb3_stitch.zoo import is_box_moving, make_box_moving_vec_env, register

# rl-zoo's entry points, imported on use: ``rl_zoo3.enjoy`` needs packages (requests) that training does not.
COMMANDS = {"train": "rl_zoo3.train", "enjoy": "rl_zoo3.enjoy"}
USAGE = (f"usage: python -m sb3_stitch.zoo {{{','.join(COMMANDS)}}} [rl-zoo options]  "
         f"(--help for rl-zoo's help)")


def _peek(args: Sequence[str]) -> argparse.Namespace:
    """The options the launcher acts on, parsed with rl-zoo's spellings (abbreviations included)."""
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--algo")
    parser.add_argument("--env")
    parser.add_argument("-conf", "--conf-file")
    parser.add_argument("-params", "--hyperparams", nargs="+", default=[])
    parser.add_argument("-n", "--n-timesteps", type=int, default=None)
    parser.add_argument("-i", "--trained-agent", default="")
    parser.add_argument("-f", "--folder", default=None)
    parser.add_argument("--exp-id", type=int, default=0)
    parser.add_argument("--gym-packages", nargs="+", default=[])
    parser.add_argument("--env-kwargs", nargs="+", default=[])
    try:
        return parser.parse_known_args(args)[0]
    except SystemExit:  # a malformed value (-n abc): rl-zoo's own parser reports it with its usage
        return parser.parse_known_args([])[0]


def _check_arguments(command: str, peek: argparse.Namespace) -> None:
    """Refuse what rl-zoo would silently reinterpret or end in a traceback on, before it starts.

    rl-zoo reads ``-n`` below 1 as "keep the config's n_timesteps" (``-n -5`` trains 400k steps), and
    an unknown env id, a missing ``-i`` model or ``enjoy -f`` folder fail deep inside it.
    """
    if peek.n_timesteps is not None and peek.n_timesteps < 1:
        raise ConfigError(f"-n/--n-timesteps must be a positive integer (rl-zoo would read "
                          f"{peek.n_timesteps} as 'keep the config's n_timesteps'), got {peek.n_timesteps}")
    if peek.env and not peek.gym_packages and peek.env not in gym.envs.registry:
        raise ConfigError(f"--env {peek.env!r} is not a registered gymnasium id; the box-moving ids are "
                          f"BoxMoving-v0 and BoxMoving-<task id>-<train|test>-v0 (sb3-stitch tasks lists "
                          f"them); other ids need --gym-packages")
    if command == "train" and peek.trained_agent and not (
            peek.trained_agent.endswith(".zip") and Path(peek.trained_agent).is_file()):
        raise ConfigError(f"-i/--trained-agent {peek.trained_agent} must be an existing .zip model file")
    if command == "train" and peek.trained_agent and not _is_sb3_zip(Path(peek.trained_agent)):
        raise ConfigError(f"-i/--trained-agent {peek.trained_agent} is not a saved SB3 model (a zip "
                          f"archive holding 'data', as model.save writes)")
    if command == "enjoy" and peek.folder is not None:
        folder = Path(peek.folder)
        if not folder.is_dir():
            raise ConfigError(f"-f/--folder {peek.folder} is not a directory (rl-zoo's log folder, "
                              f"holding <algo>/<env>_<id>/)")
        log_path = _zoo_log_path(folder, peek.algo, peek.env, peek.exp_id) if peek.algo and peek.env else None
        if log_path is not None and not log_path.is_dir():
            raise ConfigError(f"-f/--folder {peek.folder} holds no {peek.algo} run on {peek.env} "
                              f"(rl-zoo looks for {log_path}/)")


def _zoo_log_path(folder: Path, algo: str, env: str, exp_id: int) -> Path:
    """The run folder rl-zoo's ``enjoy`` loads from (``rl_zoo3.utils.get_model_path``'s rule): exp id 0
    is the latest ``<env>_<id>``, a positive one that one, else the algorithm's folder itself."""
    if exp_id == 0:
        exp_id = rl_zoo3.utils.get_latest_run_id(str(folder / algo), env)
    return folder / algo / f"{env}_{exp_id}" if exp_id > 0 else folder / algo


def _is_sb3_zip(path: Path) -> bool:
    """Whether ``path`` is a zip archive with SB3's ``data`` entry (what ``model.save`` writes)."""
    try:
        with zipfile.ZipFile(path) as archive:
            return "data" in archive.namelist()
    except (zipfile.BadZipFile, OSError):
        return False


def _hyperparams(items: Sequence[str], option: str = "-params") -> dict:
    """``-params key:value ...`` (or ``--env-kwargs``) as rl-zoo reads them (each value evaluated as
    Python, as rl-zoo's StoreDict does)."""
    params = {}
    for item in items:
        key, sep, value = item.partition(":")
        if not sep:
            raise ConfigError(f"{option} takes key:value pairs, got {item!r}")
        try:
            params[key] = eval(value, {})  # rl-zoo's StoreDict evaluates the same string
        except Exception as error:  # noqa: BLE001 - any Python error in the user's value
            raise ConfigError(f"{option} {item!r}: the value is not a Python expression ({error})") from None
    return params


def _check_box_moving(command: str, peek: argparse.Namespace) -> None:
    """Refuse what a box-moving id cannot take: ``--env-kwargs`` that change a task id's own settings or
    that the env refuses, and rl-zoo's own algorithms without a config (their default ``MlpPolicy``
    cannot read the dict observations, and rl-zoo ships no section for these ids)."""
    env_kwargs = _hyperparams(peek.env_kwargs, "--env-kwargs")
    task_kwargs = gym.envs.registry[peek.env].kwargs
    fixed = sorted(set(env_kwargs) & set(task_kwargs))
    if fixed:
        raise ConfigError(f"--env-kwargs {', '.join(fixed)}: {peek.env} is a task id, which sets "
                          f"{', '.join(f'{key}={task_kwargs[key]!r}' for key in fixed)}; "
                          f"pick the task's own id (sb3-stitch tasks) or BoxMoving-v0 with --env-kwargs")
    try:
        gym.make(peek.env, **env_kwargs).close()
    except (TypeError, ValueError) as error:
        raise ConfigError(f"--env-kwargs {' '.join(peek.env_kwargs)}: {error}") from None
    if command == "train" and peek.algo and peek.algo not in ALGORITHMS and peek.conf_file is None:
        raise ConfigError(f"--algo {peek.algo}: rl-zoo's own {peek.algo} has no config for box-moving envs "
                          f"(its default MlpPolicy cannot read their dict observations); use one of "
                          f"{sorted(ALGORITHMS)}, or give -conf with policy: MultiInputPolicy")


def _check_config(algo: str, env_id: str, path: str, params: Sequence[str] = (),
                  n_timesteps: int | None = None) -> None:
    """Check the section rl-zoo will read from a YAML config, with ``-params`` (and ``-n``) applied as
    rl-zoo does.

    ``.py`` configs and modules are rl-zoo's own. ``-params`` replaces whole keys (``policy_kwargs``
    included), as in rl-zoo; ``-n`` replaces ``n_timesteps``, so the budget's feasibility is checked
    on the one that trains.
    """
    if not path.endswith((".yml", ".yaml")):
        return
    name, section = select_section(load_config_file(path), env_id, path)
    where = f"{path} [{name}]" + (" with -params" if params else "")
    if n_timesteps is not None:
        section["n_timesteps"] = n_timesteps
    check_section(ALGORITHMS[algo], {**section, **_hyperparams(params)}, where, zoo=True)


def prepare(command: str, args: Sequence[str]) -> list[str]:
    """Register, pick the vec env class, and return rl-zoo's argument list for ``command``."""
    register()
    args = list(args)
    peek = _peek(args)
    _check_arguments(command, peek)
    box_moving = is_box_moving(peek.env)
    if box_moving:
        _check_box_moving(command, peek)
        # A class attribute read through instances: staticmethod keeps the factory unbound.
        ExperimentManager.default_vec_env_cls = staticmethod(make_box_moving_vec_env)
    if command == "train" and peek.algo in ALGORITHMS:
        conf = peek.conf_file
        if conf is None:
            conf = str(config_path(peek.algo))
            args += ["--conf-file", conf]
        _check_config(peek.algo, peek.env or "", conf, peek.hyperparams, peek.n_timesteps)
    if command == "enjoy" and box_moving and "--no-render" not in args:
        args.append("--no-render")
    return args


def entry_point(command: str) -> Callable[[], None]:
    """rl-zoo's ``train`` / ``enjoy`` function."""
    try:
        module = importlib.import_module(COMMANDS[command])
    except ImportError as error:
        raise ConfigError(f"rl-zoo's {command} cannot be imported: {error}") from error
    return getattr(module, command)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in COMMANDS:
        print(USAGE, file=sys.stderr)
        return 2
    command = argv[0]
    try:
        run = entry_point(command)
        args = prepare(command, argv[1:])
    except ConfigError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    sys.argv = [f"python -m sb3_stitch.zoo {command}", *args]
    run()
    return 0


if __name__ == "__main__":
    sys.exit(main())
