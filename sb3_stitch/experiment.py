"""The experiment layer: one training run, from typed options to a finished run directory.

Everything that runs a training job lives here, under every front that starts one: ``sb3-stitch
train`` maps its command line to :class:`TrainOptions`, a sweep builds them per trial, scripts write
them by hand. Three steps, each usable alone:

1. :class:`TrainOptions`: what was asked for (the options of ``sb3-stitch train``, with its defaults);
2. :func:`resolve`: a checked :class:`TrainRequest` (config file read, section chosen, options
   applied, task built, budget and memory checked) before any run directory exists or any env step
   is taken, so that a bad request fails in a second rather than after hours;
3. :class:`Experiment`: the model, the callbacks (stitching evaluation, support tracker, checkpoints)
   and the run directory, new or resumed from its checkpoint; :meth:`Experiment.run` trains, writes
   the run state and the model and returns an :class:`Outcome`. Printing is left to the caller.

An offline run (``dataset``: a directory written by ``sb3-stitch dataset``) takes no env step: its
model stands on one (never stepped) train env, its replay buffer holds the dataset, and its clock is
gradient updates: ``timesteps``, ``eval_freq``, ``checkpoint_freq``, ``num_timesteps`` and the
``timesteps`` column of ``evaluations.csv`` (and ``time/total_timesteps`` of ``progress.csv``) all
count updates. Without ``timesteps`` it performs as many updates as the online run of its config.
Its checkpoints hold the buffer like online ones, so a resume continues exactly.

Error messages name options in their command-line spelling (``--timesteps``), which is also their
field name with ``-`` for ``_``. This module imports nothing from :mod:`sb3_stitch.cli`.
"""

from __future__ import annotations

import shutil
import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import torch as th
from tqdm import TqdmExperimentalWarning

from envs import REGIMES, SPLITS, Task, env_id, make_task
from sb3_stitch import ALGORITHMS, StitchingEvalCallback
from sb3_stitch import runs
from sb3_stitch.argtypes import CPUS, THREADS_REASON
from sb3_stitch.common.buffers import check_buffer_fits
from sb3_stitch.common.checkpoints import Checkpoint, RunCheckpointer, latest_checkpoint
from sb3_stitch.common.datasets import check_dataset_task, read_dataset, read_info
from sb3_stitch.common.evaluation import check_splits
from sb3_stitch.common.networks import PRECISIONS
from sb3_stitch.common.off_policy import DEFAULT_TRAIN_FREQ, TARGETS, check_device
from sb3_stitch.common.policies import CRITIC_SIZES
from sb3_stitch.common.run_logger import RunLogState
from sb3_stitch.common.run_state import (COMPLETE, FAILED, INTERRUPTED, RUNNING, RunState, read_run_state,
                                         write_run_state)
from sb3_stitch.common.tracker import SupportTracker
from sb3_stitch.config import (
    SCALES, apply_overrides, check_section, config_path, constructor_parameters, find_config_file,
    load_config_file, model_kwargs, parse_params, portable_config_path, recorded_config_path, select_section,
)
from sb3_stitch.errors import CheckpointError, ConfigError, TrainingDivergedError
from sb3_stitch.layout import CHECKPOINT_DIR, EVALUATIONS_FILE, MODEL_FILE, PROGRESS_FILE
from sb3_stitch.paths import output_dir
from sb3_stitch.signals import StopOnSignals

N_EVALUATIONS = 10  # evaluations during training when eval_freq is not given (the last at the end)
EVAL_SEED_OFFSET = 10_000  # evaluation layouts are drawn from a stream the training envs never use
CHECKPOINT_INTERVAL_S = 600  # a checkpoint at least this often (wall time) unless checkpoint_freq=0

Notify = Callable[[str], None]


def _silent(text: str) -> None:
    """The default :data:`Notify`: scripts that want the notices pass ``print``."""


def algorithms_with(parameter: str) -> list[str]:
    """The registered algorithms whose constructor takes ``parameter`` (e.g. "target": TD/MC)."""
    return sorted(name for name, cls in ALGORITHMS.items() if parameter in constructor_parameters(cls))


@dataclass(frozen=True)
class TrainOptions:
    """What a training run is asked to be: the options of ``sb3-stitch train``, with the same defaults.

    With no field set it is the README's main job (GCDQN-TD on Quarters 4x4 with one box, CPU scale).
    ``None`` keeps the config file's value (``timesteps``, ``n_envs``, ``target``, ``critic``,
    ``precision``) or derives one (``eval_freq``: :data:`N_EVALUATIONS` per run; ``checkpoint_freq``: at
    every evaluation and every :data:`CHECKPOINT_INTERVAL_S` seconds; ``conf``: the shipped config of
    ``algo`` at ``scale`` and ``critic``). ``params`` are ``KEY=VALUE`` overrides as ``--params`` takes
    them. ``dataset`` makes the run offline (see the module docstring); its variant defaults to
    ``offline_<kind>``. ``resume`` names a run directory to continue with its stored config: the other
    fields then keep their defaults, except those of :data:`RESUME_OPTIONS`.
    """

    algo: str = "gcdqn"
    task: str = "quarters"  # the regime; grid_size, n_boxes, n_on_target, quarter_filter complete the task
    grid_size: int = 4
    n_boxes: int = 1
    n_on_target: int | None = None
    quarter_filter: bool = False
    target: str | None = None
    critic: str | None = None
    scale: str = "cpu"
    conf: Path | None = None
    seed: int = 0
    timesteps: int | None = None
    n_envs: int | None = None
    run_dir: Path = Path("runs")
    eval_freq: int | None = None
    eval_episodes: int = 200
    eval_splits: tuple[str, ...] = SPLITS
    checkpoint_freq: int | None = None
    resume: Path | None = None
    track_pairs: bool = False
    device: str = "auto"
    num_threads: int = 1
    params: tuple[str, ...] = ()
    precision: str | None = None
    variant: str | None = None
    no_progress_bar: bool = False
    overwrite: bool = False
    dataset: Path | None = None


# Options that resume accepts: they extend the run or say where it runs, not what the experiment is.
RESUME_OPTIONS = frozenset({"resume", "timesteps", "device", "num_threads", "checkpoint_freq",
                            "no_progress_bar"})
# Lower bounds of the integer options; those in OPTIONAL_COUNTS may also be None.
COUNTS = {"grid_size": 1, "n_boxes": 1, "n_on_target": 1, "seed": 0, "timesteps": 1, "n_envs": 1,
          "eval_freq": 1, "eval_episodes": 1, "checkpoint_freq": 0, "num_threads": 1}
OPTIONAL_COUNTS = frozenset({"n_on_target", "timesteps", "n_envs", "eval_freq", "checkpoint_freq"})


def _choices() -> dict[str, tuple[list[str], bool]]:
    """The options with fixed choices, and whether None (keep the config's) is one of them."""
    return {"algo": (sorted(ALGORITHMS), False), "task": (list(REGIMES), False),
            "target": (list(TARGETS), True), "critic": (sorted(CRITIC_SIZES), True),
            "scale": (sorted(SCALES), False), "precision": (list(PRECISIONS), True)}


def check_options(options: TrainOptions) -> None:
    """Refuse option values of the wrong type or range (ConfigError naming the option).

    The command line's argparse types check the same before this runs; options built in Python (a
    script, a sweep spec's values) meet these checks first.
    """
    for name, low in COUNTS.items():
        value = getattr(options, name)
        if value is None and name in OPTIONAL_COUNTS:
            continue
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            kind = "a positive integer" if low else "a non-negative integer"
            raise ConfigError(f"{name} must be {kind}{' or None' if name in OPTIONAL_COUNTS else ''}, "
                              f"got {value!r}")
    if options.num_threads > CPUS:
        raise ConfigError(f"num_threads must be at most {CPUS:,} ({THREADS_REASON}), "
                          f"got {options.num_threads}")
    for name, (valid, optional) in _choices().items():
        value = getattr(options, name)
        if not (value in valid or optional and value is None):
            raise ConfigError(f"{name} must be one of {valid}{' or None' if optional else ''}, got {value!r}")
    for name in ("quarter_filter", "track_pairs", "no_progress_bar", "overwrite"):
        if not isinstance(getattr(options, name), bool):
            raise ConfigError(f"{name} is a flag: True or False, got {getattr(options, name)!r}")
    if isinstance(options.params, str) or not all(isinstance(text, str) for text in options.params):
        raise ConfigError(f"params must be a sequence of KEY=VALUE strings, got {options.params!r}")
    try:
        check_splits(options.eval_splits)
    except ValueError as error:
        raise ConfigError(f"eval_splits: {error}") from None
    if options.variant is not None:
        runs.check_path_part(options.variant, "the variant")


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
    dataset: Path | None = None  # an offline run's dataset directory

    @property
    def clock(self) -> str:
        """What ``n_timesteps`` and the run's step counts count."""
        return "updates" if self.dataset is not None else "env steps"


def resolve_section(options: TrainOptions) -> tuple[Task, Path, str, dict[str, Any]]:
    """The task, config file, section name and checked section (rl-zoo keys included) a run trains.

    Options (``n_envs``, ``timesteps``, ``target``, ``params``, ``critic``, ``precision``) are applied to
    the file's section; ConfigError / ValueError name what is wrong. The section is what a tuned config
    committed from this run must hold (``tuned_section`` of ``docs/results_page.py``).
    """
    check_options(options)
    task = make_task(options.task, grid_size=options.grid_size, n_boxes=options.n_boxes,
                     n_on_target=options.n_on_target,
                     quarter_filter=options.quarter_filter)
    algo_class = ALGORITHMS[options.algo]
    conf = (find_config_file(options.conf) if options.conf is not None
            else config_path(options.algo, options.scale, options.critic))
    name, section = select_section(load_config_file(conf), env_id(task, "train"), conf)
    if options.n_envs is not None:
        if "buffer_size" in section:
            section["buffer_size"] = section["buffer_size"] // section.get("n_envs", 1) * options.n_envs
        section["n_envs"] = options.n_envs
    if options.timesteps is not None and options.dataset is None:  # offline, it counts updates (resolve)
        section["n_timesteps"] = options.timesteps
    if options.target is not None:
        if options.algo not in algorithms_with("target"):
            raise ConfigError(f"--target applies to algorithms with a TD/MC target "
                              f"({', '.join(algorithms_with('target'))}); {options.algo} has none")
        section["target"] = options.target
    section = apply_overrides(section, parse_params(list(options.params)))
    policy_kwargs = section.get("policy_kwargs") or {}
    if isinstance(policy_kwargs, Mapping):  # else check_section names the non-mapping
        for key, value in (("net_arch", options.critic), ("precision", options.precision)):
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


def resolve(options: TrainOptions, dataset_made_later: bool = False) -> TrainRequest:
    """Turn options into a checked request (ConfigError / ValueError naming what is wrong).

    ``dataset_made_later``: ``options.dataset`` is one a sweep makes before its trials start, and checks
    against the trial's task itself (:mod:`sb3_stitch.sweep.datasets`), so it need not exist yet.
    """
    task, conf, name, section = resolve_section(options)
    hyperparams = {"policy": section.get("policy", "MultiInputPolicy"), **model_kwargs(section)}
    n_envs, n_timesteps = int(section.get("n_envs", 1)), int(section["n_timesteps"])
    dataset = None if options.dataset is None else Path(options.dataset).absolute()  # resumable from anywhere
    if dataset is not None:
        if not dataset_made_later:
            check_dataset_task(read_info(options.dataset), task, options.dataset)
        if options.timesteps is not None:
            n_timesteps = options.timesteps
        else:  # the online run's updates: one phase of gradient_steps per rollout
            rollout = rollout_size(hyperparams.get("train_freq", DEFAULT_TRAIN_FREQ), n_envs)
            rollouts = -(-n_timesteps // rollout)
            n_timesteps = rollouts * int(hyperparams.get("gradient_steps", 100))
        n_envs = 1  # never stepped: one env gives the model its spaces and reward, and the clock its unit
    return TrainRequest(options.algo, ALGORITHMS[options.algo], task, conf, name, hyperparams, n_envs,
                        n_timesteps, options.seed, dataset)


def offline_variant(options: TrainOptions) -> str | None:
    """The run's variant: ``--variant``, else ``offline_<kind>`` for an offline run, so that it never
    shares a directory (or a table row) with the online run of the same agent and task."""
    if options.variant is not None or options.dataset is None:
        return options.variant
    return f"offline_{read_info(options.dataset).kind}"


def request_from_config(config: Mapping[str, Any]) -> TrainRequest:
    """The request a run's ``config.yml`` records, to continue it with ``resume``."""
    algo = config.get("algo_name")
    if algo not in ALGORITHMS:
        raise ConfigError(f"config.yml names algo_name {algo!r}, not one of {sorted(ALGORITHMS)}")
    dataset = config.get("dataset")
    if dataset is not None and dataset.get("path") is None:
        raise ConfigError("config.yml names its dataset by its metadata only (a committed record's config): "
                          "make the dataset again with `sb3-stitch dataset` and set dataset.path to it")
    return TrainRequest(algo, ALGORITHMS[algo], make_task(**config["task"]),
                        recorded_config_path(config["conf"]["file"]), config["conf"]["section"],
                        dict(config["hyperparams"]), int(config["n_envs"]), int(config["n_timesteps"]),
                        int(config["seed"]), None if dataset is None else Path(dataset["path"]))


def build_model(request: TrainRequest, device: str) -> Any:
    """The request's model on its training envs (seeded by the request), not trained yet; an offline
    request's with its dataset in the replay buffer."""
    env = request.task.make_vec_env("train", n_envs=request.n_envs, seed=request.seed)
    model = request.algo_class(env=env, seed=request.seed, device=device, verbose=0, **request.hyperparams)
    if request.dataset is not None:
        dataset = read_dataset(request.dataset)
        check_dataset_task(dataset.info, request.task, request.dataset)
        model.load_dataset(dataset.episodes)
    return model


def resolve_device(device: str, notify: Notify = _silent) -> str:
    """``device``, checked: a CUDA device needs a GPU; ``auto`` says once when it falls back to the CPU."""
    if device == "auto":
        if th.cuda.is_available():
            return device
        notify("--device auto: no CUDA GPU on this machine, training on the CPU")
        return "cpu"
    try:
        th.device(device)
    except RuntimeError:  # torch's own message lists every device type it knows, cpu and cuda lost in it
        raise ConfigError(f"--device {device} is not a torch device: use auto, cpu, cuda or cuda:N") from None
    try:
        check_device(device)
    except ValueError:
        raise ConfigError(f"--device {device}: CUDA is not available on this machine (use --device cpu, or "
                          f"auto to take a GPU only where there is one)") from None
    return device


def whole_rollouts(steps: int, rollout: int, option: str, notify: Notify | None) -> int:
    """``steps`` rounded up to whole rollouts, with a notice through ``notify`` when that changes it.

    SB3 collects a whole rollout (``train_freq`` steps of every env) before it checks the total, so a
    total that is not a multiple would silently become the next one. ``notify=None`` rounds a value
    the user did not give (one derived from others) without a notice about an option never passed.
    """
    rounded = -(-steps // rollout) * rollout
    if rounded != steps and notify is not None:
        notify(f"{option} {steps:,} is rounded up to {rounded:,} env steps (whole rollouts of "
               f"{rollout:,} = train_freq x n_envs steps)")
    return rounded


def rollout_size(train_freq: Any, n_envs: int) -> int:
    """Env steps (all envs together) of one rollout: ``train_freq`` steps of every env.

    ``train_freq`` as SB3 takes it: ``n``, ``(n, "step")`` (a list in a YAML config) or a ``TrainFreq``.
    """
    frequency = getattr(train_freq, "frequency", train_freq)
    return int(frequency if isinstance(frequency, int) else frequency[0]) * int(n_envs)


def planned_budget(request: TrainRequest) -> int:
    """The budget a run of ``request`` trains to: ``n_timesteps`` rounded up to whole rollouts, as
    :meth:`Experiment.start` rounds it (without a notice), so that a sweep compares a run's recorded
    budget with the one its spec now asks for."""
    train_freq = request.hyperparams.get("train_freq", DEFAULT_TRAIN_FREQ)
    return whole_rollouts(request.n_timesteps, rounding_unit(request, train_freq), "n_timesteps", None)


def rounding_unit(request: TrainRequest, train_freq: Any) -> int:
    """What budgets are rounded up to: a whole rollout online; 1 offline, whose phases of updates end
    anywhere."""
    return 1 if request.dataset is not None else rollout_size(train_freq, request.n_envs)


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
        "conf": {"file": portable_config_path(request.conf), "section": request.section},
        "eval": {"freq": eval_freq, "episodes": eval_episodes, "seed": request.seed + EVAL_SEED_OFFSET,
                 "splits": list(eval_splits)},
        "checkpoint": checkpoint_settings(checkpoint_freq),
        "support": {"track_pairs": bool(track_pairs)},
        "device": str(model.device),
        "clock": request.clock,
        "dataset": None if request.dataset is None else {"path": str(request.dataset),
                                                        **asdict(read_info(request.dataset))},
    }


# What to do with a run whose loss became non-finite: ``--resume`` takes no config change (only the
# RESUME_OPTIONS), so it would repeat the diverging updates exactly; the run has to start again.
DIVERGED_HINT = ("--resume cannot change the config stored in the run, which diverged, so train again "
                 "with a changed config (e.g. --params learning_rate=...) and --overwrite, or into another "
                 "--run-dir")


def diverged(state: RunState | None) -> bool:
    """Whether ``state`` is a run stopped by a non-finite loss (not resumable with its own config)."""
    return (state is not None and state.state == FAILED
            and (state.error or "").startswith(TrainingDivergedError.__name__))


def prepare_run_dir(run_dir: Path, overwrite: bool) -> None:
    """An empty ``run_dir``: a directory holding a run is replaced only with ``overwrite``."""
    if run_dir.exists() and any(run_dir.iterdir()):
        if not overwrite:
            state = read_run_state(run_dir)
            if diverged(state):
                raise ConfigError(f"run directory {run_dir} holds a run that is {state.describe()}; "
                                  f"{DIVERGED_HINT}")
            if state is not None and not state.is_complete:
                raise ConfigError(f"run directory {run_dir} holds a run that is {state.describe()}; "
                                  f"continue it with `sb3-stitch train --resume {run_dir}`, or pass "
                                  f"--overwrite to replace it")
            raise ConfigError(f"run directory {run_dir} already holds a run; pass --overwrite to replace it "
                              f"or choose another --seed / --run-dir")
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)


def check_resume_options(options: TrainOptions) -> None:
    """Refuse options beside ``resume`` that would change the experiment (ConfigError naming one)."""
    defaults = TrainOptions()
    for option in fields(TrainOptions):
        name = option.name
        if name not in RESUME_OPTIONS and getattr(options, name) != getattr(defaults, name):
            raise ConfigError(
                f"--resume continues the run with the config stored in it; "
                f"--{name.replace('_', '-')} would change the experiment (only "
                f"{', '.join('--' + o.replace('_', '-') for o in sorted(RESUME_OPTIONS - {'resume'}))} "
                f"may be given)")


def _cannot_continue(run_dir: Path, error: CheckpointError) -> CheckpointError:
    """Why a run with an unusable checkpoint cannot be resumed, keeping the run (never overwrite)."""
    return CheckpointError(f"run {run_dir} cannot continue: {error}. The run is kept as it is (sb3-stitch "
                           f"eval reads its newest model); train again into another --run-dir or --seed")


@dataclass(frozen=True)
class Outcome:
    """How :meth:`Experiment.run` ended.

    ``state`` is the run state it wrote: ``complete``, ``interrupted`` (a stop request, ``signal`` says
    which) or ``failed`` (a loss became non-finite; ``error`` says where the last finite checkpoint is).
    ``results`` is the last stitching evaluation (:func:`sb3_stitch.evaluate_stitching`'s form).
    """

    state: str
    num_timesteps: int
    n_timesteps: int
    seconds: float
    results: dict[str, Any] = field(default_factory=dict)
    error: str | None = None
    signal: int | None = None


@dataclass
class Experiment:
    """A model ready to train into its run directory, with the callbacks that make up the run.

    Build one with :meth:`prepare` (or :meth:`start` / :meth:`resume`), then :meth:`run` it::

        experiment = Experiment.prepare(TrainOptions(algo="crl", timesteps=200_000))
        outcome = experiment.run()  # SIGINT / SIGTERM: a checkpoint, then state "interrupted"
        Experiment.prepare(TrainOptions(resume=experiment.run_dir)).run()  # goes on exactly
    """

    model: Any
    request: TrainRequest
    config: dict[str, Any]
    run_dir: Path
    evaluation: StitchingEvalCallback
    support: SupportTracker
    checkpointer: RunCheckpointer
    resumed_from: Checkpoint | None = None
    progress_bar: bool = True

    @classmethod
    def prepare(cls, options: TrainOptions, notify: Notify = _silent) -> Experiment:
        """A new run, or the run ``options.resume`` names; ``notify`` hears how options were applied."""
        th.set_num_threads(options.num_threads)
        return cls.resume(options, notify) if options.resume is not None else cls.start(options, notify)

    @classmethod
    def start(cls, options: TrainOptions, notify: Notify = _silent) -> Experiment:
        """A new run: resolved, built and its run directory written (``config.yml``), not trained yet."""
        check_options(options)
        output_dir(options.run_dir, "--run-dir")
        device = resolve_device(options.device, notify)
        request = resolve(options)
        variant = offline_variant(options)
        model = build_model(request, device)
        rollout = rounding_unit(request, model.train_freq)
        option = "--timesteps" if options.timesteps is not None else "n_timesteps"
        request.n_timesteps = whole_rollouts(request.n_timesteps, rollout, option, notify)
        eval_freq = options.eval_freq or max(request.n_timesteps // N_EVALUATIONS, 1)
        checkpoint_freq = eval_freq if options.checkpoint_freq is None else options.checkpoint_freq
        if checkpoint_freq:
            checkpoint_freq = whole_rollouts(checkpoint_freq, rollout, "--checkpoint-freq",
                                             notify if options.checkpoint_freq is not None else None)
        config = run_config(request, model, eval_freq, options.eval_episodes, checkpoint_freq,
                            options.track_pairs, variant, check_splits(options.eval_splits))
        run_dir = runs.run_dir_of(options.run_dir, config["algo"], request.task, request.seed, variant)
        prepare_run_dir(run_dir, options.overwrite)
        runs.write_config(run_dir, config)
        return cls._build(request, config, run_dir, device, not options.no_progress_bar, model=model)

    @classmethod
    def resume(cls, options: TrainOptions, notify: Notify = _silent) -> Experiment:
        """Continue (or extend, with ``timesteps``) the run in ``options.resume`` from its latest complete
        checkpoint, with the config stored in it."""
        check_options(options)
        check_resume_options(options)
        run_dir = Path(options.resume)
        config = runs.read_run_config(run_dir)
        state = read_run_state(run_dir)
        if state is not None and state.state == RUNNING:
            raise ConfigError(f"run {run_dir} is {state.describe()}: it cannot be resumed while it runs")
        if diverged(state):
            raise ConfigError(f"run {run_dir} is {state.describe()}. {DIVERGED_HINT}")
        device = resolve_device(options.device, notify)
        request = request_from_config(config)
        try:
            checkpoint = latest_checkpoint(run_dir / CHECKPOINT_DIR, strict=True)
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
            for name in (EVALUATIONS_FILE, PROGRESS_FILE):
                (run_dir / name).unlink(missing_ok=True)
        rollout = rounding_unit(request, config["hyperparams"]["train_freq"])
        if options.timesteps is not None:
            request.n_timesteps = whole_rollouts(options.timesteps, rollout, "--timesteps", notify)
        if request.n_timesteps <= done and (state is None or state.is_complete):
            raise ConfigError(f"run {run_dir} is complete at {done:,} {request.clock}; pass --timesteps "
                              f"with a larger total to extend it")
        if request.n_timesteps < done:
            raise ConfigError(f"--timesteps {request.n_timesteps:,} is below the {done:,} {request.clock} "
                              f"the run has done")
        if options.checkpoint_freq is not None:
            freq = options.checkpoint_freq and whole_rollouts(options.checkpoint_freq, rollout,
                                                              "--checkpoint-freq", notify)
            config["checkpoint"] = checkpoint_settings(freq)
        config["n_timesteps"] = request.n_timesteps
        try:  # a state.pkl that matches its manifest but not the format fails as it loads
            experiment = cls._build(request, config, run_dir, device, not options.no_progress_bar,
                                    model=model, checkpoint=checkpoint)
        except CheckpointError as error:
            raise _cannot_continue(run_dir, error) from None
        runs.write_config(run_dir, config)
        return experiment

    @classmethod
    def _build(cls, request: TrainRequest, config: dict[str, Any], run_dir: Path, device: str,
               progress_bar: bool, model: Any = None, checkpoint: Checkpoint | None = None) -> Experiment:
        """The run's callbacks and, from ``checkpoint`` when resuming, the model and their states."""
        evaluation = StitchingEvalCallback(request.task,
                                           eval_freq=max(config["eval"]["freq"] // request.n_envs, 1),
                                           n_eval_episodes=config["eval"]["episodes"],
                                           seed=config["eval"]["seed"],
                                           log_path=run_dir / EVALUATIONS_FILE,
                                           splits=config["eval"].get("splits", SPLITS))
        support = SupportTracker(run_dir, track_pairs=config["support"]["track_pairs"])
        log = RunLogState(run_dir)
        parts = {"evaluation": evaluation, "support": support, "log": log}
        if checkpoint is not None:
            model = checkpoint.load_model(request.algo_class, device, parts)
        log.attach(model)

        def record_progress(saved: Checkpoint) -> None:
            write_run_state(run_dir, RUNNING, saved.num_timesteps, request.n_timesteps)

        checkpointer = RunCheckpointer(run_dir / CHECKPOINT_DIR,
                                       save_freq=config["checkpoint"]["freq"] or None,
                                       max_interval=config["checkpoint"]["max_interval_s"], parts=parts,
                                       on_save=record_progress)
        return cls(model, request, config, run_dir, evaluation, support, checkpointer, checkpoint,
                   progress_bar)

    @property
    def title(self) -> str:
        """``<algo label> on <task id>``, how the run is named in messages."""
        return f"{self.config['algo']} on {self.request.task.task_id}"

    @property
    def checkpoints_enabled(self) -> bool:
        return bool(self.config["checkpoint"]["freq"])

    def run(self, signals: StopOnSignals | None = None) -> Outcome:
        """Train to the request's ``n_timesteps``, then write the model, the run state and a checkpoint.

        SIGINT and SIGTERM (through ``signals``, else handlers installed while this runs) and
        ``model.request_stop()`` stop training at the next safe point with a checkpoint and the model so
        far: the outcome is ``interrupted`` and :meth:`resume` goes on from there. A non-finite loss
        ends the run ``failed`` without saving the NaN weights; any other error marks it ``failed`` and
        propagates.
        """
        if signals is None:
            with StopOnSignals() as own:
                return self.run(own)
        model, run_dir, total = self.model, self.run_dir, self.request.n_timesteps
        signals.bind(model)
        seconds = 0.0
        if signals.received is None:
            write_run_state(run_dir, RUNNING, model.num_timesteps, total)
            start = time.perf_counter()
            try:
                with warnings.catch_warnings():  # SB3's progress bar uses tqdm.rich,
                                                 # which warns that it is experimental
                    warnings.simplefilter("ignore", TqdmExperimentalWarning)
                    self._train(total - model.num_timesteps)
            except TrainingDivergedError as error:
                return self._diverged(error)
            except Exception as error:
                write_run_state(run_dir, FAILED, model.num_timesteps, total,
                                error=f"{type(error).__name__}: {error}")
                raise
            seconds = time.perf_counter() - start
        if model.num_timesteps < total and (signals.received is not None or model.stop_requested):
            return self._stop(signals.received)
        if model.logger.name_to_value:  # the final evaluation, recorded after the last periodic dump
            model.logger.record("time/total_timesteps", model.num_timesteps)  # so the row says its step
            model.logger.dump(model.num_timesteps)
        if self.checkpoints_enabled:  # so that resume with a larger total can extend the finished run
            self.checkpointer.save()
        model.logger.close()
        model.save(run_dir / MODEL_FILE)
        write_run_state(run_dir, COMPLETE, model.num_timesteps, total)
        return Outcome(COMPLETE, model.num_timesteps, total, seconds, self.evaluation.last_results)

    def _train(self, steps: int) -> None:
        """``learn()`` online; offline, ``learn_offline()`` on the buffer holding the dataset, whose
        states are the run's training support (no rollout visits any other)."""
        model, fresh = self.model, self.resumed_from is None
        if self.request.dataset is None:
            model.learn(steps, callback=[self.evaluation, self.support, self.checkpointer],
                        progress_bar=self.progress_bar, reset_num_timesteps=fresh)
            return
        if fresh:
            self.support.record_states(model.replay_buffer.stored_states(),
                                       self.request.task.train.grid_size)
        model.learn_offline(steps, callback=[self.evaluation, self.checkpointer],
                            progress_bar=self.progress_bar, reset_num_timesteps=fresh)
        self.support.save()

    def _diverged(self, error: TrainingDivergedError) -> Outcome:
        """A run whose loss became non-finite: marked failed, pointing to its last finite checkpoint.

        The NaN weights are not saved (no ``model.zip``, no new checkpoint): the last checkpoint is the
        newest finite model. Resuming would diverge again with the same config.
        """
        last = self.checkpointer.last or self.resumed_from
        where = (f"the last finite checkpoint is {last.path} at {last.num_timesteps:,} env steps"
                 if last is not None else "no checkpoint was written before it")
        message = f"{error}; {where}"
        steps, total = self.model.num_timesteps, self.request.n_timesteps
        write_run_state(self.run_dir, FAILED, steps, total, error=f"{type(error).__name__}: {message}")
        self.model.logger.close()
        return Outcome(FAILED, steps, total, 0.0, self.evaluation.last_results, error=message)

    def _stop(self, signum: int | None) -> Outcome:
        """After a stop request (a signal, or ``model.request_stop()`` from a script): checkpoint and model
        so far, and the run state."""
        steps, total = self.model.num_timesteps, self.request.n_timesteps
        if steps > 0:
            self.checkpointer.save()
            self.model.save(self.run_dir / MODEL_FILE)
        self.model.logger.close()
        write_run_state(self.run_dir, INTERRUPTED, steps, total)
        return Outcome(INTERRUPTED, steps, total, 0.0, self.evaluation.last_results, signal=signum)
