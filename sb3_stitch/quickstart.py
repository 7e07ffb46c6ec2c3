"""The main job: train GCDQN-TD on Quarters 4x4 with one box, then print train and test success.

This is the paper's first finding: a TD critic stitches the diagonal transfer (never seen in
training) from adjacent-quarter experience.
"""

from __future__ import annotations

import argparse
import time

from rich.console import Console
from rich.table import Table

from envs import make_task
from sb3_stitch import GCDQN, evaluate_stitching

DEFAULTS = {"n_envs": 64, "timesteps": 400_000, "eval_episodes": 200, "seed": 0}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    for name, default in DEFAULTS.items():
        parser.add_argument(f"--{name.replace('_', '-')}", type=int, default=default)
    args = parser.parse_args(argv)
    task = make_task("quarters", grid_size=4, n_boxes=1)
    env = task.make_vec_env("train", n_envs=args.n_envs, seed=args.seed)
    model = GCDQN("MultiInputPolicy", env, target="td", buffer_size=args.n_envs * 1000, train_freq=100,
                  gradient_steps=100, seed=args.seed, verbose=0)
    start = time.perf_counter()
    model.learn(args.timesteps, progress_bar=True)
    train_seconds = time.perf_counter() - start
    results = evaluate_stitching(model, task, n_episodes=args.eval_episodes, seed=args.seed + 1000)
    table = Table(title=f"GCDQN-TD on {task.task_id}: {args.timesteps:,} env steps in {train_seconds:.0f} s")
    for column in ("split", "success (end)", "success (any step)", "boxes on target", "steps to success"):
        table.add_column(column, justify="right")
    for split in ("train", "test"):
        r = results[split]
        table.add_row(split, f"{r.success:.3f}", f"{r.success_any:.3f}", f"{r.boxes_on_target:.2f}",
                      f"{r.first_success_step:.1f}")
    Console().print(table)
    Console().print(f"generalization gap (train - test success): {results['gap']:+.3f}")


if __name__ == "__main__":
    main()
