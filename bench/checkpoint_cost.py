"""What checkpoints cost: write time and size, and their share of training time at the default frequency.

Two set-ups:

- the CPU main job (``sb3-stitch train`` defaults: GCDQN-TD, Quarters 4x4, 64 envs, 400k env steps,
  a checkpoint at each of its 10 evaluations plus one at the end), with a full replay buffer; its
  training time per env step is measured on the first ``--train-steps`` steps and extrapolated;
- a paper-scale buffer: 1024 envs x 10,000 transitions of 5x5 grids (``zoo_configs/gcdqn.yml``).

Buffers are filled with ``add`` calls of random transitions (the bytes written do not depend on their
content: nothing is compressed). Write times are medians over ``--repeats`` writes to local disk, fsync
included.

Run: ``python bench/checkpoint_cost.py`` (``--skip-paper-scale`` for the CPU figures only).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import torch as th
from rich.console import Console
from rich.table import Table

from envs import make_task
from sb3_stitch import GCDQN
from sb3_stitch.common.checkpoints import write_checkpoint
from sb3_stitch.config import CONFIG_DIR, load_config_file, model_kwargs, select_section
from sb3_stitch.experiment import TrainOptions, build_model, resolve

MAIN_JOB_CHECKPOINTS = 11  # one per evaluation (10) and one at the end


def fill_buffer(model, rng: np.random.Generator) -> None:
    """Write random transitions into every slot of the model's buffer."""
    buffer, env = model.replay_buffer, model.get_env()
    n_envs, n_cells = env.num_envs, env.observation_space["observation"].shape[0]
    obs = {key: rng.integers(0, 12, (n_envs, n_cells), dtype=np.uint8)
           for key in env.observation_space.spaces}
    actions = rng.integers(0, 6, (n_envs, 1))
    rewards, dones = np.zeros(n_envs, np.float32), np.zeros(n_envs, bool)
    infos = [{} for _ in range(n_envs)]
    for _ in range(buffer.buffer_size):
        buffer.add(obs, obs, actions, rewards, dones, infos)


def time_writes(model, repeats: int) -> tuple[float, int]:
    """Median seconds of ``write_checkpoint`` and the checkpoint's size in bytes."""
    with tempfile.TemporaryDirectory(dir=".") as tmp:
        seconds = []
        for _ in range(repeats):
            start = time.perf_counter()
            checkpoint = write_checkpoint(Path(tmp) / "checkpoint", model)
            seconds.append(time.perf_counter() - start)
        size = sum(path.stat().st_size for path in checkpoint.path.iterdir())
    return float(np.median(seconds)), size


def main_job(repeats: int, train_steps: int) -> tuple[float, int, float]:
    """Write time, size and the share of training time of the main job's checkpoints."""
    request = resolve(TrainOptions())
    model = build_model(request, "cpu")
    start = time.perf_counter()
    model.learn(train_steps)
    per_step = (time.perf_counter() - start) / model.num_timesteps
    fill_buffer(model, np.random.default_rng(0))
    seconds, size = time_writes(model, repeats)
    share = MAIN_JOB_CHECKPOINTS * seconds / (per_step * request.n_timesteps)
    return seconds, size, share


def paper_scale(repeats: int) -> tuple[float, int]:
    task = make_task("few_to_many", grid_size=5, n_boxes=3, n_on_target=1)
    path = CONFIG_DIR / "gcdqn.yml"
    _, section = select_section(load_config_file(path), "BoxMoving-few_to_many-g5-b3-m1-train-v0", path)
    env = task.make_vec_env("train", n_envs=int(section["n_envs"]), seed=0)
    model = GCDQN(env=env, seed=0, device="cpu", policy=section.get("policy", "MultiInputPolicy"),
                  **model_kwargs(section))
    fill_buffer(model, np.random.default_rng(0))
    return time_writes(model, repeats)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="writes per set-up (median reported)")
    parser.add_argument("--train-steps", type=int, default=32_000,
                        help="main-job env steps trained to measure its time per step")
    parser.add_argument("--skip-paper-scale", action="store_true", help="only the CPU main job")
    args = parser.parse_args()
    th.set_num_threads(1)
    table = Table(title="checkpoint cost (one torch thread, local disk)")
    for column in ("set-up", "write (median)", "size", "share of training"):
        table.add_column(column, justify="right")
    seconds, size, share = main_job(args.repeats, args.train_steps)
    table.add_row("CPU main job (64 envs, 64k buffer, 11 checkpoints)", f"{seconds * 1e3:.0f} ms",
                  f"{size / 2**20:.1f} MiB", f"{share:.2%}")
    if not args.skip_paper_scale:
        seconds, size = paper_scale(max(1, args.repeats // 2))
        table.add_row("paper scale (1024 envs x 10,000 transitions)", f"{seconds:.1f} s",
                      f"{size / 2**30:.2f} GiB", "")
    Console().print(table)


if __name__ == "__main__":
    main()
