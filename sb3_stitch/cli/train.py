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
from tqdm import TqdmExperimentalWarning

from envs import REGIMES, SPLITS, Task, env_id, make_task
from sb3_stitch import ALGORITHMS, StitchingEvalCallback
from sb3_stitch import runs
from sb3_stitch.cli.options import (non_negative_int, num_threads, output_dir, positive_int, report_error,
                                    show_progress)
from sb3_stitch.cli.signals import StopOnSignals
from sb3_stitch.cli.tables import print_results
from sb3_stitch.common.buffers import check_buffer_fits
from sb3_stitch.common.checkpoints import Checkpoint, CheckpointCallback, latest_checkpoint
from sb3_stitch.common.evaluation import check_splits
from sb3_stitch.common.networks import PRECISIONS
from sb3_stitch.common.off_policy import TARGETS, check_device
from sb3_stitch.common.policies import CRITIC_SIZES
from sb3_stitch.common.run_logger import PROGRESS_FILE, RunLogState
from sb3_stitch.common.run_state import (COMPLETE, FAILED, INTERRUPTED, RUNNING, read_run_state,
                                         write_run_state)
from sb3_stitch.common.tracker import SupportTracker
from sb3_stitch.config import (
    SCALES, apply_overrides, check_section, config_path, constructor_parameters,
    load_config_file, model_kwargs, parse_params, select_section,
)
from sb3_stitch.errors import CheckpointError, ConfigError, TrainingDivergedError

N_EVALUATIONS = 10  # evaluations during training when --eval-freq is not given (the last at the end)
EVAL_SEED_OFFSET = 10_000  # evaluation layouts are drawn from a stream the training envs never use
CHECKPOINT_INTERVAL_S = 600  # a checkpoint at least this often (wall time) unless --checkpoint-freq 0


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
    parser.add_argument("--quarter-filter", action="store_true",
                        help="quarters only: truncate a training episode when the agent leaves the two "
                             "quarters' bounding rectangle (task id ...-filtered: the ablation, and the "
                             "earlier runs); without it the paper's set-up, as its authors ran it")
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
    parser.add_argument("--seed", type=non_negative_int, default=0,
                        help="seed of the model and of the training envs")
    parser.add_argument("--timesteps", type=positive_int, default=None,
                        help="env steps, all envs together, rounded up to whole rollouts (with a notice); "
                             "None keeps the config's n_timesteps. With --resume: the new total")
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
    parser.add_argument("--eval-splits", nargs="+", choices=SPLITS, default=list(SPLITS),
                        help="splits evaluated during training; tuning runs evaluate train alone, so the "
                             "test split is never seen while hyperparameters are chosen")
    parser.add_argument("--checkpoint-freq", type=non_negative_int, default=None,
                        help=f"env steps (all envs together, rounded up to whole rollouts) between "
                             f"checkpoints; None means at every evaluation and at least every "
                             f"{CHECKPOINT_INTERVAL_S // 60} minutes; 0 disables them")
    parser.add_argument("--resume", type=Path, default=None, metavar="RUN_DIR",
                        help="continue an interrupted run (or extend a finished one with --timesteps) from "
                             "its checkpoint, with the config stored in the run")
    parser.add_argument("--track-pairs", action="store_true",
                        help="also record (state, goal) pairs in train_support.npz")
    parser.add_argument("--device", default="auto",
                        help="torch device; auto takes a CUDA GPU where there is one, else the CPU")
    parser.add_argument("--num-threads", type=num_threads, default=1,
                        help="torch CPU threads; small critics train fastest on one (idle OpenMP threads "
                             "spin and steal shared cores)")
    parser.add_argument("--params", nargs="+", default=[], metavar="KEY=VALUE",
                        help="override config keys (YAML values, dotted keys for policy_kwargs), e.g. "
                             "learning_rate=3e-4 policy_kwargs.energy=l2; checked like the config")
    parser.add_argument("--precision", choices=PRECISIONS, default=None,
                        help="critic arithmetic: bf16 runs its forward and backward under autocast (fp32 "
                             "weights and optimizer); None keeps the config's (fp32 by default)")
    parser.add_argument("--variant", default=None, type=variant_name,
                        help="name of this set of --params: runs go to <run-dir>/<algo>/<task-id>/<variant>/"
                             "seed_<seed>/ and analysis keeps variants apart")
    parser.add_argument("--no-progress-bar", action="store_true", help="no progress bar (logs, sweeps)")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing run directory")
    return parser


def variant_name(text: str) -> str:
    """A variant name usable as one directory level (:func:`sb3_stitch.runs.check_path_part`)."""
    try:
        return runs.check_path_part(text, "the variant")
    except ConfigError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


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


def resolve_section(args: argparse.Namespace) -> tuple[Task, Path, str, dict[str, Any]]:
    """The task, config file, section name and checked section (rl-zoo keys included) a command trains.

    Options (``--n-envs``, ``--timesteps``, ``--target``, ``--params``, ``--critic``, ``--precision``) are
    applied to the file's section; ConfigError / ValueError name what is wrong. The section is what a
    tuned config committed from this run must hold (``analysis.experiments.tuned_section``).
    """
    task = make_task(args.task, grid_size=args.grid_size, n_boxes=args.n_boxes, n_on_target=args.n_on_target,
                     quarter_filter=args.quarter_filter)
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
    section = apply_overrides(section, parse_params(args.params))
    policy_kwargs = section.get("policy_kwargs") or {}
    if isinstance(policy_kwargs, Mapping):  # else check_section names the non-mapping
        for key, value in (("net_arch", args.critic), ("precision", args.precision)):
            if value is not None:
                policy_kwargs = {**policy_kwargs, key: value}
        if policy_kwargs:
            section["policy_kwargs"] = policy_kwargs
    check_section(algo_class, section, f"{conf} [{name}]")
    if "n_timesteps" not in section:
        raise ConfigError(f"{conf} [{name}]: n_timesteps is missing (set it there or pass --timesteps)")
    buffer_size = section.get("buffer_size", constructor_parameters(algo_class)["buffer_size"].default)
    try:  # before the envs are built: n_envs alone may not fit either
        check_buffer_fits(task.make_env("train").observation_space, buffer_size, section.get("n_envs", 1))
    except ConfigError as error:
        raise ConfigError(f"{conf} [{name}]: {error}") from None
    return task, Path(conf), name, section


def resolve(args: argparse.Namespace) -> TrainRequest:
    """Turn the command line into a checked request (ConfigError / ValueError naming what is wrong)."""
    task, conf, name, section = resolve_section(args)
    hyperparams = {"policy": section.get("policy", "MultiInputPolicy"), **model_kwargs(section)}
    return TrainRequest(args.algo, ALGORITHMS[args.algo], task, conf, name, hyperparams,
                        int(section.get("n_envs", 1)), int(section["n_timesteps"]), args.seed)


def request_from_config(config: Mapping[str, Any]) -> TrainRequest:
    """The request a run's ``config.yml`` records, to continue it with ``--resume``."""
    algo = config.get("algo_name")
    if algo not in ALGORITHMS:
        raise ConfigError(f"config.yml names algo_name {algo!r}, not one of {sorted(ALGORITHMS)}")
    return TrainRequest(algo, ALGORITHMS[algo], make_task(**config["task"]), Path(config["conf"]["file"]),
                        config["conf"]["section"], dict(config["hyperparams"]), int(config["n_envs"]),
                        int(config["n_timesteps"]), int(config["seed"]))


def build_model(request: TrainRequest, device: str) -> Any:
    env = request.task.make_vec_env("train", n_envs=request.n_envs, seed=request.seed)
    return request.algo_class(env=env, seed=request.seed, device=device, verbose=0, **request.hyperparams)


def resolve_device(device: str, console: Console) -> str:
    """``device``, checked: a CUDA device needs a GPU; ``auto`` says once when it falls back to the CPU."""
    if device == "auto":
        if th.cuda.is_available():
            return device
        console.print("--device auto: no CUDA GPU on this machine, training on the CPU", soft_wrap=True)
        return "cpu"
    try:
        check_device(device)
    except ValueError:
        raise ConfigError(f"--device {device}: CUDA is not available on this machine (use --device cpu, or "
                          f"auto to take a GPU only where there is one)") from None
    except RuntimeError as error:  # torch's own parse error of a device string
        raise ConfigError(f"--device {device}: {error}") from None
    return device


def whole_rollouts(steps: int, rollout: int, option: str, console: Console | None) -> int:
    """``steps`` rounded up to whole rollouts, with a notice on ``console`` when that changes it.

    SB3 collects a whole rollout (``train_freq`` steps of every env) before it checks the total, so a
    total that is not a multiple would silently become the next one. ``console=None`` rounds a value
    the user did not give (one derived from others) without a notice about an option never passed.
    """
    rounded = -(-steps // rollout) * rollout
    if rounded != steps and console is not None:
        console.print(f"{option} {steps:,} is rounded up to {rounded:,} env steps (whole rollouts of "
                      f"{rollout:,} = train_freq x n_envs steps)",
                      soft_wrap=True, markup=False, highlight=False)
    return rounded


def rollout_size(train_freq: Any, n_envs: int) -> int:
    """Env steps (all envs together) of one rollout: ``train_freq`` steps of every env.

    ``train_freq`` as SB3 takes it: ``n``, ``(n, "step")`` (a list in a YAML config) or a ``TrainFreq``.
    """
    frequency = getattr(train_freq, "frequency", train_freq)
    return int(frequency if isinstance(frequency, int) else frequency[0]) * int(n_envs)


def checkpoint_settings(freq: int) -> dict[str, Any]:
    """The ``checkpoint`` entry of ``config.yml``: env steps between checkpoints (0: none), wall-time
    bound."""
    return {"freq": freq, "max_interval_s": CHECKPOINT_INTERVAL_S if freq else None}


def run_config(request: TrainRequest, model: Any, eval_freq: int, eval_episodes: int, checkpoint_freq: int,
               track_pairs: bool, variant: str | None = None,
               eval_splits: tuple[str, ...] = SPLITS) -> dict[str, Any]:
    """The ``config.yml`` of the run (the keys of docs/run_layout.md first), from the built model."""
    hyperparams = runs.resolved_hyperparams(model, request.hyperparams)
    return {
        "algo": runs.algo_label(request.algo, hyperparams),
        "algo_class": f"{request.algo_class.__module__}.{request.algo_class.__qualname__}",
        "task_id": request.task.task_id,
        "regime": request.task.regime,
        "task": runs.task_kwargs(request.task),
        "critic": runs.critic_label(model.policy.net_arch),
        "variant": variant,
        "seed": request.seed,
        "n_envs": request.n_envs,
        "n_timesteps": request.n_timesteps,
        "hyperparams": hyperparams,
        "algo_name": request.algo,
        "conf": {"file": str(request.conf), "section": request.section},
        "eval": {"freq": eval_freq, "episodes": eval_episodes, "seed": request.seed + EVAL_SEED_OFFSET,
                 "splits": list(eval_splits)},
        "checkpoint": checkpoint_settings(checkpoint_freq),
        "support": {"track_pairs": bool(track_pairs)},
        "device": str(model.device),
    }


def _prepare_run_dir(run_dir: Path, overwrite: bool) -> None:
    if run_dir.exists() and any(run_dir.iterdir()):
        if not overwrite:
            state = read_run_state(run_dir)
            if state is not None and not state.is_complete:
                raise ConfigError(f"run directory {run_dir} holds a run that is {state.describe()}; "
                                  f"continue it with `sb3-stitch train --resume {run_dir}`, or pass "
                                  f"--overwrite to replace it")
            raise ConfigError(f"run directory {run_dir} already holds a run; pass --overwrite to replace it "
                              f"or choose another --seed / --run-dir")
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)


@dataclass
class TrainingSession:
    """A model ready to train into its run directory, with the callbacks that make up the run."""

    model: Any
    request: TrainRequest
    config: dict[str, Any]
    run_dir: Path
    evaluation: StitchingEvalCallback
    support: SupportTracker
    checkpointer: CheckpointCallback
    resumed_from: Checkpoint | None = None

    @property
    def checkpoints_enabled(self) -> bool:
        return bool(self.config["checkpoint"]["freq"])


def _session(request: TrainRequest, config: dict[str, Any], run_dir: Path, device: str, model: Any = None,
             checkpoint: Checkpoint | None = None) -> TrainingSession:
    """Build the run's callbacks and, from ``checkpoint`` when resuming, the model and their states."""
    n_envs = request.n_envs
    evaluation = StitchingEvalCallback(request.task, eval_freq=max(config["eval"]["freq"] // n_envs, 1),
                                       n_eval_episodes=config["eval"]["episodes"],
                                       seed=config["eval"]["seed"],
                                       log_path=run_dir / runs.EVALUATIONS_FILE,
                                       splits=config["eval"].get("splits", SPLITS))
    support = SupportTracker(run_dir, track_pairs=config["support"]["track_pairs"])
    log = RunLogState(run_dir)
    parts = {"evaluation": evaluation, "support": support, "log": log}
    if checkpoint is not None:
        model = checkpoint.load_model(request.algo_class, device, parts)
    log.attach(model)
    freq = config["checkpoint"]["freq"]

    def record_progress(saved: Checkpoint) -> None:
        write_run_state(run_dir, RUNNING, saved.num_timesteps, request.n_timesteps)

    checkpointer = CheckpointCallback(run_dir / runs.CHECKPOINT_DIR, save_freq=freq or None,
                                      max_interval=config["checkpoint"]["max_interval_s"], parts=parts,
                                      on_save=record_progress)
    return TrainingSession(model, request, config, run_dir, evaluation, support, checkpointer, checkpoint)


def _start(args: argparse.Namespace, console: Console) -> TrainingSession:
    """A new run from the command line."""
    output_dir(args.run_dir, "--run-dir")
    device = resolve_device(args.device, console)
    request = resolve(args)
    model = build_model(request, device)
    rollout = rollout_size(model.train_freq, model.n_envs)
    option = "--timesteps" if args.timesteps is not None else "n_timesteps"
    request.n_timesteps = whole_rollouts(request.n_timesteps, rollout, option, console)
    eval_freq = args.eval_freq or max(request.n_timesteps // N_EVALUATIONS, 1)
    checkpoint_freq = eval_freq if args.checkpoint_freq is None else args.checkpoint_freq
    if checkpoint_freq:
        checkpoint_freq = whole_rollouts(checkpoint_freq, rollout, "--checkpoint-freq",
                                         console if args.checkpoint_freq is not None else None)
    config = run_config(request, model, eval_freq, args.eval_episodes, checkpoint_freq, args.track_pairs,
                        args.variant, check_splits(args.eval_splits))
    run_dir = runs.run_dir_of(args.run_dir, config["algo"], request.task, request.seed, args.variant)
    _prepare_run_dir(run_dir, args.overwrite)
    runs.write_config(run_dir, config)
    return _session(request, config, run_dir, device, model=model)


# Options that --resume accepts: they extend the run or say where it runs, not what the experiment is.
RESUME_OPTIONS = frozenset({"resume", "timesteps", "device", "num_threads", "checkpoint_freq",
                            "no_progress_bar"})


def _check_resume_options(args: argparse.Namespace) -> None:
    defaults = vars(add_train_arguments(argparse.ArgumentParser()).parse_args([]))
    for name, value in vars(args).items():
        if name in defaults and name not in RESUME_OPTIONS and value != defaults[name]:
            raise ConfigError(
                f"--resume continues the run with the config stored in it; "
                f"--{name.replace('_', '-')} would change the experiment (only "
                f"{', '.join('--' + o.replace('_', '-') for o in sorted(RESUME_OPTIONS - {'resume'}))} "
                f"may be given)")


def _resume(args: argparse.Namespace, console: Console) -> TrainingSession:
    """Continue (or extend) the run in ``args.resume`` from its latest complete checkpoint."""
    _check_resume_options(args)
    run_dir = args.resume
    config = runs.read_config(run_dir)
    state = read_run_state(run_dir)
    if state is not None and state.state == RUNNING:
        raise ConfigError(f"run {run_dir} is {state.describe()}: it cannot be resumed while it runs")
    device = resolve_device(args.device, console)
    request = request_from_config(config)
    try:
        checkpoint = latest_checkpoint(Path(run_dir) / runs.CHECKPOINT_DIR, strict=True)
    except CheckpointError as error:
        raise _cannot_continue(run_dir, error) from None
    done = checkpoint.num_timesteps if checkpoint is not None else 0
    if checkpoint is None and state is not None and state.num_timesteps > 0:
        raise ConfigError(f"run {run_dir} is {state.describe()} but holds no complete checkpoint "
                          f"(checkpoints disabled, or none written yet): it cannot continue exactly; "
                          f"start it again with --overwrite")
    model = None
    if checkpoint is None:  # stopped before its first checkpoint: start it again from its config
        model = build_model(request, device)
        for name in (runs.EVALUATIONS_FILE, PROGRESS_FILE):
            (Path(run_dir) / name).unlink(missing_ok=True)
    rollout = rollout_size(config["hyperparams"]["train_freq"], request.n_envs)
    if args.timesteps is not None:
        request.n_timesteps = whole_rollouts(args.timesteps, rollout, "--timesteps", console)
    if request.n_timesteps <= done and (state is None or state.is_complete):
        raise ConfigError(f"run {run_dir} is complete at {done:,} env steps; pass --timesteps with a larger "
                          f"total to extend it")
    if request.n_timesteps < done:
        raise ConfigError(f"--timesteps {request.n_timesteps:,} is below the {done:,} env steps the run "
                          f"has done")
    if args.checkpoint_freq is not None:
        freq = args.checkpoint_freq and whole_rollouts(args.checkpoint_freq, rollout, "--checkpoint-freq",
                                                       console)
        config["checkpoint"] = checkpoint_settings(freq)
    config["n_timesteps"] = request.n_timesteps
    try:  # a state.pkl that matches its manifest but not the format fails as it loads
        session = _session(request, config, Path(run_dir), device, model=model, checkpoint=checkpoint)
    except CheckpointError as error:
        raise _cannot_continue(run_dir, error) from None
    runs.write_config(run_dir, config)
    return session


def _cannot_continue(run_dir: Path, error: CheckpointError) -> CheckpointError:
    """Why a run with an unusable checkpoint cannot be resumed, keeping the run (never --overwrite)."""
    return CheckpointError(f"run {run_dir} cannot continue: {error}. The run is kept as it is (sb3-stitch "
                           f"eval reads its newest model); train again into another --run-dir or --seed")


def run_train(args: argparse.Namespace, console: Console | None = None) -> int:
    """Resolve, build, train, save and print the final evaluation; returns the exit status.

    SIGINT and SIGTERM stop training at the next safe point, write a checkpoint and the model so far,
    and return 130 / 143 with the command that resumes the run.
    """
    console = console or Console()
    th.set_num_threads(args.num_threads)
    with StopOnSignals() as signals:
        try:
            session = _resume(args, console) if args.resume is not None else _start(args, console)
        except (ConfigError, ValueError, FileNotFoundError) as error:
            return report_error("train", error)
        return _train(session, signals, console, progress_bar=show_progress(not args.no_progress_bar))


def _train(session: TrainingSession, signals: StopOnSignals, console: Console,
           progress_bar: bool = True) -> int:
    model, request, run_dir = session.model, session.request, session.run_dir
    total = request.n_timesteps
    title = f"{session.config['algo']} on {request.task.task_id}"
    signals.bind(model)
    seconds = 0.0
    if signals.received is None:
        write_run_state(run_dir, RUNNING, model.num_timesteps, total)
        if session.resumed_from is None:
            console.print(f"Training {title} for {total:,} env steps ({request.n_envs} envs; config "
                          f"{request.conf} [{request.section}]) into {run_dir}", markup=False,
                          highlight=False, soft_wrap=True)
        else:
            console.print(f"Resuming {title} in {run_dir} from its checkpoint at {model.num_timesteps:,} env "
                          f"steps, to {total:,}", markup=False, highlight=False, soft_wrap=True)
        start = time.perf_counter()
        try:
            with warnings.catch_warnings():  # SB3's progress bar uses tqdm.rich,
                                             # which warns that it is experimental
                warnings.simplefilter("ignore", TqdmExperimentalWarning)
                model.learn(total - model.num_timesteps, callback=[session.evaluation, session.support,
                                                                   session.checkpointer],
                            progress_bar=progress_bar, reset_num_timesteps=session.resumed_from is None)
        except TrainingDivergedError as error:
            return _diverged(session, error)
        except Exception as error:
            write_run_state(run_dir, FAILED, model.num_timesteps, total,
                            error=f"{type(error).__name__}: {error}")
            raise
        seconds = time.perf_counter() - start
    if signals.received is not None and model.num_timesteps < total:
        return _stop(session, signals, console)
    if model.logger.name_to_value:  # the final evaluation, recorded after the last periodic dump
        model.logger.record("time/total_timesteps", model.num_timesteps)  # so the row says its step
        model.logger.dump(model.num_timesteps)
    if session.checkpoints_enabled:  # so that --resume --timesteps can extend the finished run
        session.checkpointer.save()
    model.logger.close()
    model.save(run_dir / runs.MODEL_FILE)
    write_run_state(run_dir, COMPLETE, model.num_timesteps, total)
    print_results(session.evaluation.last_results,
                  f"{title}: {model.num_timesteps:,} env steps in {seconds:.0f} s", console)
    console.print(f"Run directory: {run_dir}", markup=False, highlight=False, soft_wrap=True)
    return 0


def _diverged(session: TrainingSession, error: TrainingDivergedError) -> int:
    """A run whose loss became non-finite: marked failed, pointing to its last finite checkpoint.

    The NaN weights are not saved (no ``model.zip``, no new checkpoint): the last checkpoint is the
    newest finite model. Resuming would diverge again with the same config, so the hint is to change it.
    """
    last = session.checkpointer.last or session.resumed_from
    where = (f"the last finite checkpoint is {last.path} at {last.num_timesteps:,} env steps"
             if last is not None else "no checkpoint was written before it")
    message = f"{error}; {where}"
    write_run_state(session.run_dir, FAILED, session.model.num_timesteps, session.request.n_timesteps,
                    error=f"{type(error).__name__}: {message}")
    session.model.logger.close()
    return report_error("train", f"{message}. Train again with a changed config (e.g. --params "
                                 f"learning_rate=...) and --overwrite, or into another --run-dir")


def _stop(session: TrainingSession, signals: StopOnSignals, console: Console) -> int:
    """After a stop request: checkpoint and model so far, the run state, and how to resume."""
    model, run_dir = session.model, session.run_dir
    steps = model.num_timesteps
    if steps > 0:
        session.checkpointer.save()
        model.save(run_dir / runs.MODEL_FILE)
    model.logger.close()
    write_run_state(run_dir, INTERRUPTED, steps, session.request.n_timesteps)
    console.print(f"Stopped by {signals.name} at {steps:,} of {session.request.n_timesteps:,} env steps. "
                  f"Resume with: sb3-stitch train --resume {run_dir}", markup=False, highlight=False,
                  soft_wrap=True)
    return signals.exit_status
