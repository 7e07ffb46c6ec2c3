"""What a sweep on local Ray costs over running the same trials by hand.

- **Per-trial overhead**: the wall time of one trial under ``run_sweep`` (scheduling, a Ray worker's
  start-up, imports, training) minus the same experiment run in a fresh process started by
  hand, one at a time. Ray's own start (``ray.init``, once per sweep) is reported separately.
- **Throughput**: env steps per second of 2 concurrent trials on local Ray with 2 CPUs, against 2
  processes started by hand at the same time (each with one torch thread), Ray's start excluded.

Trials are the main job's GCDQN-TD on Quarters 4x4 for ``--timesteps`` env steps.

Run: ``python bench/sweep_overhead.py``
"""

from __future__ import annotations

import argparse
import multiprocessing
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from rich.console import Console
from rich.table import Table

from sb3_stitch.common.run_state import COMPLETE
from sb3_stitch.experiment import Experiment, TrainOptions
from sb3_stitch.sweep.spec import expand


def spec(timesteps: int, seeds: list[int]) -> dict:
    return {"name": "bench", "base": {"timesteps": timesteps, "eval_freq": timesteps, "eval_episodes": 50},
            "axes": {"algo": ["gcdqn_td"], "task": ["quarters-g4-b1"], "seed": seeds}}


def train(options: TrainOptions) -> None:
    """One trial's experiment, in the process it is called in; exit status 1 unless it completes."""
    if Experiment.prepare(options).run().state != COMPLETE:
        raise SystemExit(1)


def by_hand(trials, root: Path) -> float:
    """Wall seconds of the trials started together as fresh Python processes (spawned: Python's start-up
    and imports included, as for a command started by hand)."""
    start = time.perf_counter()
    spawn = multiprocessing.get_context("spawn")
    processes = [spawn.Process(target=train, args=(replace(trial.options, no_progress_bar=True,
                                                           run_dir=root / f"hand_{i}"),))
                 for i, trial in enumerate(trials)]
    for process in processes:
        process.start()
    for process in processes:
        process.join()
        if process.exitcode != 0:
            raise RuntimeError(f"a trial started by hand exited with {process.exitcode}")
    return time.perf_counter() - start


def on_ray(trials_spec: dict, out: Path) -> tuple[float, float]:
    """(ray.init seconds, wall seconds of the sweep's trials) on a local Ray with 2 CPUs."""
    import ray

    from sb3_stitch.sweep import runner

    sweep = expand(trials_spec, out=out)
    start = time.perf_counter()
    runner.init_ray(None)
    init = time.perf_counter() - start
    original, runner.init_ray = runner.init_ray, lambda address: None  # already started: time the trials only
    try:
        start = time.perf_counter()
        result = runner.run_sweep(sweep, console=Console(quiet=True))
        wall = time.perf_counter() - start
    finally:
        runner.init_ray = original
        if ray.is_initialized():
            ray.shutdown()
    if result.errors or set(result.states.values()) != {"complete"}:
        raise RuntimeError(f"the sweep did not complete: {result.states} {result.errors}")
    return init, wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=25_600, help="env steps per trial")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(dir=".") as tmp:
        root = Path(tmp)
        one = expand(spec(args.timesteps, [0]), out=root / "x").trials
        hand_one = by_hand(one, root / "one")
        init, ray_one = on_ray(spec(args.timesteps, [0]), root / "ray_one")
        two = expand(spec(args.timesteps, [0, 1]), out=root / "x").trials
        hand_two = by_hand(two, root / "two")
        _, ray_two = on_ray(spec(args.timesteps, [0, 1]), root / "ray_two")
    table = Table(title=f"sweep overhead on local Ray, 2 CPUs ({args.timesteps:,}-step trials)")
    for column in ("measure", "by hand", "on Ray", "Ray vs by hand"):
        table.add_column(column, justify="right")
    table.add_row("ray.init (once per sweep)", "", f"{init:.1f} s", "")
    table.add_row("one trial, wall", f"{hand_one:.1f} s", f"{ray_one:.1f} s", f"{ray_one - hand_one:+.1f} s")
    steps = 2 * args.timesteps
    table.add_row("2 concurrent trials, env steps/s", f"{steps / hand_two:,.0f}", f"{steps / ray_two:,.0f}",
                  f"{hand_two / ray_two:.0%}")
    Console().print(table)


if __name__ == "__main__":
    main()
