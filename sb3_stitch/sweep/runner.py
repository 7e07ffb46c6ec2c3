"""Run a sweep's trials as Ray tasks, on this machine or on a Ray cluster, with a live progress table.

Why Ray core tasks and not Ray Tune: a trial is one training run whose run directory
already records whether it is complete, stopped or killed, and resumes exactly from its checkpoint.
What is left for a scheduler is placement with per-trial resources and retries that distinguish a
dead process from a failing one. A Ray task gives exactly that: ``max_retries`` re-runs a task whose
worker or node died (SIGKILL, OOM, preemption) and ``retry_exceptions=False`` reports an ordinary
exception instead of retrying it; the retried task finds the checkpoint and resumes. Tune would add
its own experiment state, result reporting and restore logic on top of what the run directories
already hold.

Ray is imported here only, never by ``import sb3_stitch`` or ``sb3-stitch train``. A Ray task gets
the trial's :class:`~sb3_stitch.experiment.TrainOptions` (a picklable dataclass), never a command line.
"""

from __future__ import annotations

import logging
import os
import signal
import time
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

from rich.console import Console
from rich.live import Live
from rich.table import Table

from sb3_stitch.common.run_state import COMPLETE, read_run_state
from sb3_stitch.layout import CONFIG_FILE
from sb3_stitch.signals import STOP_SIGNALS
from sb3_stitch.sweep.progress import TrialProgress, read_progress, time_left, time_left_summary
from sb3_stitch.sweep.trial import SKIP, attempts_so_far, planned_action, refusal_message, run_trial

if TYPE_CHECKING:
    from sb3_stitch.experiment import TrainOptions
    from sb3_stitch.sweep.spec import Sweep, Trial

REFRESH_S = 1.0
# How long an interrupted sweep waits for its trials to reach their next safe point and checkpoint: one
# rollout, which for a big critic on a loaded CPU takes minutes (100 fp32 updates of the big CRL: ~5 min).
STOP_GRACE_S = 900.0


@dataclass
class SweepResult:
    """What happened to each trial: ``complete``, ``skipped``, ``interrupted`` or ``failed`` (with the
    error)."""

    states: dict[str, str] = field(default_factory=dict)
    errors: dict[str, str] = field(default_factory=dict)
    nodes: dict[str, str] = field(default_factory=dict)
    interrupted: bool = False

    @property
    def n_failed(self) -> int:
        return sum(state == "failed" for state in self.states.values())


def existing_trials(sweep: Sweep) -> list[Trial]:
    """Trials whose run directory already holds a run."""
    return [trial for trial in sweep.trials if (trial.run_dir / CONFIG_FILE).is_file()]


def _ray_trial(options: TrainOptions, run_dir: str, num_threads: int, budget: int) -> dict[str, Any]:
    import ray

    summary = run_trial(options, run_dir, num_threads, budget)
    summary["node_id"] = ray.get_runtime_context().get_node_id()
    return summary


def init_ray(address: str | None) -> None:
    """Connect to the cluster at ``address`` (or ``RAY_ADDRESS``), else start a quiet local Ray."""
    import ray

    address = address or os.environ.get("RAY_ADDRESS") or None
    kwargs: dict[str, Any] = {"log_to_driver": False, "logging_level": logging.WARNING,
                              "configure_logging": True}
    if address is None:
        kwargs.update(num_cpus=os.cpu_count(), include_dashboard=False)
    ray.init(address=address, **kwargs)


def concurrent_slots(resources: dict[str, float], limit: int, cpus_per_trial: float,
                     gpus_per_trial: float) -> int:
    """Trials that run at once: ``limit``, or fewer where the cluster's CPUs (and GPUs, for trials that
    reserve some) hold fewer; at least 1."""
    fits = [limit, int(resources.get("CPU", 0) // cpus_per_trial)]
    if gpus_per_trial > 0:
        fits.append(int(resources.get("GPU", 0) // gpus_per_trial))
    return max(1, min(fits))


def progress_table(sweep: Sweep, result: SweepResult, progress: dict[str, TrialProgress],
                   started: float, slots: int = 1, resume_points: dict[str, int] | None = None) -> Table:
    """The live table: one row per trial, and in the caption the time left, as the dry run computes it
    (:func:`~sb3_stitch.sweep.progress.time_left`) with ``slots`` trials at a time.

    ``resume_points`` holds where each trial not yet submitted will resume (its checkpoint when the
    sweep started; read once, since it cannot move before the trial runs)."""
    table = Table(title=f"sweep {sweep.name}: {len(sweep.trials)} trials", expand=False)
    for column in ("trial", "state", "env steps", "steps/s", "train", "test", "retries"):
        table.add_column(column, justify="left" if column in ("trial", "state") else "right")
    costed = []
    for trial in sweep.trials:
        info = progress.get(trial.name) or TrialProgress()
        state = result.states.get(trial.name, info.state or "pending")
        # A running trial goes on from where it is; one this sweep is done with (complete, skipped or
        # failed: failures are reported, not retried) costs nothing more; one not submitted yet starts
        # from its resume point, whatever its run directory says of an earlier sweep.
        done = result.states.get(trial.name)
        if done == "running":
            costed.append(replace(info, resume_from=info.steps))
        elif done in ("complete", "skipped", "failed"):
            costed.append(TrialProgress(state=COMPLETE, steps=trial.n_timesteps))
        else:
            costed.append(replace(info, state=None, resume_from=(resume_points or {}).get(trial.name, 0)))
        table.add_row(trial.name, state, f"{info.steps:,} / {info.total:,}" if info.total else "-",
                      f"{info.steps_per_s:,.0f}" if info.steps_per_s else "-",
                      f"{info.train:.3f}" if info.train is not None else "-",
                      f"{info.test:.3f}" if info.test is not None else "-", str(max(info.attempts - 1, 0)))
    elapsed = time.monotonic() - started
    left = time_left_summary(time_left(sweep.trials, costed), slots)
    table.caption = f"{elapsed / 60:.1f} min elapsed; {left}"
    return table


def run_sweep(sweep: Sweep, cpus_per_trial: float = 1, gpus_per_trial: float = 0,
              max_concurrent: int | None = None, retries: int = 2, address: str | None = None,
              num_threads: int = 1, console: Console | None = None) -> SweepResult:
    """Run every trial of ``sweep`` that is not complete at its budget yet (a complete run of a smaller
    budget is extended); returns what happened to each."""
    import ray

    console = console or Console()
    result = SweepResult()
    todo: list[Trial] = []
    for trial in sweep.trials:
        state = read_run_state(trial.run_dir)
        action = planned_action(trial.run_dir, state, trial.n_timesteps)
        refusal = refusal_message(action, trial.run_dir, state, trial.n_timesteps)
        if action == SKIP:
            result.states[trial.name] = "skipped"
        elif refusal is not None:  # reported as the failure it is, without a process to find that out
            result.states[trial.name] = "failed"
            result.errors[trial.name] = refusal
        else:
            todo.append(trial)
    init_ray(address)
    resume_points = {trial.name: read_progress(trial.run_dir, resume_point=True).resume_from
                     for trial in todo}
    task = ray.remote(_ray_trial).options(num_cpus=cpus_per_trial, num_gpus=gpus_per_trial,
                                          max_retries=retries, retry_exceptions=False)
    # Ctrl-C and SIGTERM end the loop below even where the shell started the driver with SIGINT ignored.
    previous = {signum: signal.signal(signum, signal.default_int_handler) for signum in STOP_SIGNALS}
    limit = max_concurrent or len(todo) or 1
    slots = concurrent_slots(ray.cluster_resources(), limit, cpus_per_trial, gpus_per_trial)
    waiting, running = list(todo), {}
    progress: dict[str, TrialProgress] = {}
    started = time.monotonic()
    try:
        with Live(progress_table(sweep, result, progress, started, slots, resume_points),
                  console=console, refresh_per_second=2, transient=False) as live:
            while waiting or running:
                while waiting and len(running) < limit:
                    trial = waiting.pop(0)
                    running[task.remote(trial.options, str(trial.run_dir), num_threads,
                                        trial.n_timesteps)] = trial
                    result.states[trial.name] = "running"
                done, _ = ray.wait(list(running), num_returns=1, timeout=REFRESH_S)
                for ref in done:
                    trial = running.pop(ref)
                    try:
                        summary = ray.get(ref)
                        result.states[trial.name] = summary["state"]
                        result.nodes[trial.name] = summary["node_id"]
                    except (ray.exceptions.RayError, RuntimeError) as error:
                        result.states[trial.name] = "failed"
                        result.errors[trial.name] = str(error).strip().splitlines()[-1]
                for trial in sweep.trials:
                    progress[trial.name] = read_progress(trial.run_dir, attempts_so_far(trial.run_dir))
                live.update(progress_table(sweep, result, progress, started, slots, resume_points))
    except KeyboardInterrupt:
        # Trials stop at their next safe point with a checkpoint (SIGINT through ray.cancel) and
        # `sweep --resume` continues them.
        for ref in running:
            ray.cancel(ref)
        if running:
            console.print(f"waiting up to {STOP_GRACE_S / 60:.0f} min for {len(running)} running trial(s) to "
                          f"checkpoint at their next safe point (Ctrl-C again stops them now: they resume "
                          f"from their last checkpoint)", markup=False, highlight=False, soft_wrap=True)
            try:
                ray.wait(list(running), num_returns=len(running), timeout=STOP_GRACE_S)
            except KeyboardInterrupt:
                pass
        for trial in running.values():
            result.states[trial.name] = "interrupted"
        result.interrupted = True
    finally:
        ray.shutdown()
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    return result
