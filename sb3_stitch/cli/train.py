"""``sb3-stitch train``: train one algorithm on one task with the stitching evaluation, into a run directory.

Everything that can be wrong with a request (algorithm, task, config file, section, key, value) is
found while resolving it, before the run directory is created or any env step is taken: the config
section is checked against the algorithm's constructor and the model is built first.
"""

from __future__ import annotations

import argparse
import shutil
import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch as th
from rich.console import Console
from stable_baselines3.common import logger as sb3_logger
from stable_baselines3.common.logger import Logger, make_output_format
from tqdm import TqdmExperimentalWarning

from analysis.tracker import SupportTracker
from envs import REGIMES, Task, env_id, make_task
from sb3_stitch import ALGORITHMS, StitchingEvalCallback
from sb3_stitch.cli import runs
from sb3_stitch.cli.options import positive_int, report_error
from sb3_stitch.cli.tables import print_results
from sb3_stitch.common.policies import CRITIC_SIZES
from sb3_stitch.zoo.config import (
    SCALES, ConfigError, check_section, config_path, constructor_parameters, load_config_file, model_kwargs,
    select_section,
)

TARGETS = ("td", "mc")
N_EVALUATIONS = 10  # evaluations during training when --eval-freq is not given (the last at the end)
EVAL_SEED_OFFSET = 10_000  # evaluation layouts are drawn from a stream the training envs never use


def algorithms_with(parameter: str) -> list[str]:
    """The registered algorithms whose constructor takes ``parameter`` (e.g. "target": TD/MC)."""
    return sorted(name for name, cls in ALGORITHMS.items() if parameter in constructor_parameters(cls))


def add_train_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The ``train`` options; with no option at all they give the README's main job."""
    parser.add_argument("--algo", choices=sorted(ALGORITHMS), default="gcdqn", help="algorithm")
    parser.add_argument("--task", choices=REGIMES, default="quarters", help="stitching regime")
    parser.add_argument("--grid-size", type=positive_int, default=4, help="N of the N x N grid")
    parser.add_argument("--n-boxes", type=positive_int, default=1, help="number of boxes")
    parser.add_argument("--n-on-target", type=positive_int, default=None,
                        help="few_to_many only: boxes that start on their target in training; None means 1")
    parser.add_argument("--target", choices=TARGETS, default=None,
                        help=f"TD or MC critic target, for {', '.join(algorithms_with('target'))}; "
                             f"None keeps the config's")
    parser.add_argument("--critic", choices=sorted(CRITIC_SIZES), default=None,
                        help="critic size: small = MLP (256, 256), big = residual width 1024, 2 blocks; "
                             "None keeps the config's")
    parser.add_argument("--scale", choices=sorted(SCALES), default="cpu",
                        help="which shipped configs --conf defaults to: cpu (minutes) or full (the paper's)")
    parser.add_argument("--conf", type=Path, default=None,
                        help="rl-zoo style YAML config; its section is the task's train env id, else "
                             "'default'; "
                             "None means zoo_configs/[cpu/][big/]<algo>.yml per --scale and --critic")
    parser.add_argument("--seed", type=int, default=0, help="seed of the model and of the training envs")
    parser.add_argument("--timesteps", type=positive_int, default=None,
                        help="env steps, all envs together; None keeps the config's n_timesteps")
    parser.add_argument("--n-envs", type=positive_int, default=None,
                        help="parallel envs, keeping the replay capacity per env; None keeps the config's "
                             "n_envs")
    parser.add_argument("--run-dir", type=Path, default=Path("runs"),
                        help="root of the run directories <run-dir>/<algo>/<task-id>/seed_<seed>/")
    parser.add_argument("--eval-freq", type=positive_int, default=None,
                        help=f"env steps (all envs together) between stitching evaluations; "
                             f"None means {N_EVALUATIONS} evaluations per run")
    parser.add_argument("--eval-episodes", type=positive_int, default=200,
                        help="evaluation episodes per split")
    parser.add_argument("--track-pairs", action="store_true",
                        help="also record (state, goal) pairs in train_support.npz")
    parser.add_argument("--device", default="auto", help="torch device")
    parser.add_argument("--num-threads", type=int, default=1,
                        help="torch CPU threads; small critics train fastest on one (idle OpenMP threads "
                             "spin and steal shared cores), 0 keeps torch's default")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing run directory")
    return parser


@dataclass
class TrainRequest:
    """A checked training request: everything needed to build the model."""

    algo: str
    algo_class: type
    task: Task
    conf: Path
    section: str
    hyperparams: dict[str, Any]  # constructor arguments, ``policy`` included
    n_envs: int
    n_timesteps: int
    seed: int


def resolve(args: argparse.Namespace) -> TrainRequest:
    """Turn the command line into a checked request (ConfigError / ValueError naming what is wrong)."""
    task = make_task(args.task, grid_size=args.grid_size, n_boxes=args.n_boxes, n_on_target=args.n_on_target)
    algo_class = ALGORITHMS[args.algo]
    conf = args.conf if args.conf is not None else config_path(args.algo, args.scale, args.critic)
    name, section = select_section(load_config_file(conf), env_id(task, "train"), conf)
    if args.n_envs is not None:
        if "buffer_size" in section:
            section["buffer_size"] = section["buffer_size"] // section.get("n_envs", 1) * args.n_envs
        section["n_envs"] = args.n_envs
    if args.timesteps is not None:
        section["n_timesteps"] = args.timesteps
    if args.target is not None:
        if args.algo not in algorithms_with("target"):
            raise ConfigError(f"--target applies to algorithms with a TD/MC target "
                              f"({', '.join(algorithms_with('target'))}); {args.algo} has none")
        section["target"] = args.target
    policy_kwargs = section.get("policy_kwargs") or {}
    if args.critic is not None and isinstance(policy_kwargs, Mapping):  # check_section names a non-mapping
        section["policy_kwargs"] = {**policy_kwargs, "net_arch": args.critic}
    check_section(algo_class, section, f"{conf} [{name}]")
    if "n_timesteps" not in section:
        raise ConfigError(f"{conf} [{name}]: n_timesteps is missing (set it there or pass --timesteps)")
    hyperparams = {"policy": section.get("policy", "MultiInputPolicy"), **model_kwargs(section)}
    return TrainRequest(args.algo, algo_class, task, Path(conf), name, hyperparams,
                        int(section.get("n_envs", 1)), int(section["n_timesteps"]), args.seed)


def build_model(request: TrainRequest, device: str) -> Any:
    env = request.task.make_vec_env("train", n_envs=request.n_envs, seed=request.seed)
    return request.algo_class(env=env, seed=request.seed, device=device, verbose=0, **request.hyperparams)


def run_config(request: TrainRequest, model: Any, eval_freq: int, eval_episodes: int) -> dict[str, Any]:
    """The ``config.yml`` of the run (the keys of docs/run_layout.md first), from the built model."""
    hyperparams = runs.resolved_hyperparams(model, request.hyperparams)
    return {
        "algo": runs.algo_label(request.algo, hyperparams),
        "algo_class": f"{request.algo_class.__module__}.{request.algo_class.__qualname__}",
        "task_id": request.task.task_id,
        "regime": request.task.regime,
        "task": runs.task_kwargs(request.task),
        "critic": runs.critic_label(model.policy.net_arch),
        "seed": request.seed,
        "n_envs": request.n_envs,
        "n_timesteps": request.n_timesteps,
        "hyperparams": hyperparams,
        "algo_name": request.algo,
        "conf": {"file": str(request.conf), "section": request.section},
        "eval": {"freq": eval_freq, "episodes": eval_episodes, "seed": request.seed + EVAL_SEED_OFFSET},
        "device": str(model.device),
    }


def _prepare_run_dir(run_dir: Path, overwrite: bool) -> None:
    if run_dir.exists() and any(run_dir.iterdir()):
        if not overwrite:
            raise ConfigError(f"run directory {run_dir} already holds a run; pass --overwrite to replace it "
                              f"or choose another --seed / --run-dir")
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)


def make_logger(run_dir: Path, console: Console) -> Logger:
    """SB3 logger writing ``progress.csv`` and, where tensorboard is installed, events under ``tb/``."""
    formats = [make_output_format("csv", str(run_dir))]
    if sb3_logger.SummaryWriter is None:
        console.print("tensorboard is not installed: no tensorboard events (pip install tensorboard)",
                      soft_wrap=True)
    else:
        formats.append(make_output_format("tensorboard", str(run_dir / runs.TENSORBOARD_DIR)))
    return Logger(str(run_dir), formats)


def run_train(args: argparse.Namespace, console: Console | None = None) -> int:
    """Resolve, build, train, save and print the final evaluation; returns the exit status."""
    console = console or Console()
    if args.num_threads > 0:
        th.set_num_threads(args.num_threads)
    try:
        request = resolve(args)
        model = build_model(request, args.device)
        eval_freq = args.eval_freq or max(request.n_timesteps // N_EVALUATIONS, 1)
        config = run_config(request, model, eval_freq, args.eval_episodes)
        run_dir = runs.run_dir_of(args.run_dir, config["algo"], request.task, request.seed)
        _prepare_run_dir(run_dir, args.overwrite)
    except (ConfigError, ValueError, FileNotFoundError) as error:
        return report_error("train", error)
    runs.write_config(run_dir, config)
    model.set_logger(make_logger(run_dir, console))
    evaluation = StitchingEvalCallback(request.task, eval_freq=max(eval_freq // request.n_envs, 1),
                                       n_eval_episodes=args.eval_episodes,
                                       seed=request.seed + EVAL_SEED_OFFSET,
                                       log_path=run_dir / runs.EVALUATIONS_FILE)
    title = f"{config['algo']} on {request.task.task_id}"
    console.print(f"Training {title} for {request.n_timesteps:,} env steps ({request.n_envs} envs; config "
                  f"{request.conf} [{request.section}]) into {run_dir}", markup=False, highlight=False,
                  soft_wrap=True)
    start = time.perf_counter()
    support = SupportTracker(run_dir, track_pairs=args.track_pairs)
    with warnings.catch_warnings():  # SB3's progress bar uses tqdm.rich, which warns that it is experimental
        warnings.simplefilter("ignore", TqdmExperimentalWarning)
        model.learn(request.n_timesteps, callback=[evaluation, support], progress_bar=True)
    seconds = time.perf_counter() - start
    if model.logger.name_to_value:  # the final evaluation, recorded after the last periodic dump
        model.logger.dump(model.num_timesteps)
    model.logger.close()
    model.save(run_dir / runs.MODEL_FILE)
    print_results(evaluation.last_results, f"{title}: {model.num_timesteps:,} env steps in {seconds:.0f} s",
                  console)
    console.print(f"Run directory: {run_dir}", markup=False, highlight=False, soft_wrap=True)
    return 0
