"""CRL / CMD kernels: the distances, acting's Boltzmann logits and one critic update, in ms per call.

At the shapes of ``bench/train_throughput.py`` (5x5 grid, 3 boxes, 2 critics of hidden (256, 256),
64-dimensional embeddings, batch 256, 256 envs): the pairwise distances of a training batch (forward,
and forward plus backward), the acting distances (6 actions of 256 rows against each row's goal), and
for CRL (dot energy) and CMD (MRN) the logits of 256 rows (one acting step at 256 envs, or the
temperature step) and one update on a fixed batch (loss, backward, Adam). The end-to-end rates are
``bench/train_throughput.py``'s; this script isolates what the CRL and CMD code controls, quickly
enough to repeat on a shared machine.

Times are the CPU time of this (single-threaded) process, so that other processes on a shared machine
inflate them far less than wall time; each figure is the median over ``--repeats`` repeats. A fresh
process returns freed multi-MiB tensors to the system, and page faults then slow code that allocates
them (as one acting block of 256 rows does) by up to 30%; inside ``learn()`` the allocator is warm. To
time that state, raise glibc's thresholds:

    MALLOC_MMAP_THRESHOLD_=268435456 MALLOC_TRIM_THRESHOLD_=1073741824 \
        python bench/cmd_crl_kernels.py [--repeats 7] [--encoding raw]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np
import torch as th
from rich.console import Console
from rich.table import Table

import envs
from sb3_stitch import ALGORITHMS
from sb3_stitch.common.quasimetrics import euclidean_distances, mrn_distance

TASK = envs.make_task("no_stitching", grid_size=5, n_boxes=3)
N_CRITICS, BATCH, REPR_DIM, N_ACTIONS = 2, 256, 64, 6


def median_ms(step: Callable[[], None], calls: int, repeats: int) -> float:
    """Median over ``repeats`` of the mean CPU time of ``calls`` calls of ``step``, in ms, after a warm-up."""
    for _ in range(3):
        step()
    times = []
    for _ in range(repeats):
        start = time.process_time()
        for _ in range(calls):
            step()
        times.append((time.process_time() - start) / calls * 1e3)
    return float(np.median(times))


def kernel_rows(repeats: int) -> list[tuple[str, float]]:
    """The distances at the training (B x B pairs) and acting (B x 6 against 1) shapes."""
    generator = th.Generator().manual_seed(0)
    x = th.randn(N_CRITICS, BATCH, REPR_DIM, generator=generator, requires_grad=True)
    y = th.randn(N_CRITICS, BATCH, REPR_DIM, generator=generator, requires_grad=True)
    acting_x = th.randn(N_CRITICS, BATCH, N_ACTIONS, REPR_DIM, generator=generator)
    acting_y = th.randn(N_CRITICS, BATCH, 1, REPR_DIM, generator=generator)
    rows = []
    for name, distance in (("mrn", mrn_distance), ("l2", euclidean_distances)):
        def forward(distance=distance) -> None:
            with th.no_grad():
                distance(x, y)

        def forward_backward(distance=distance) -> None:
            x.grad = y.grad = None
            distance(x, y).sum().backward()

        def acting(distance=distance) -> None:
            with th.no_grad():
                distance(acting_x, acting_y)

        shape = f"({N_CRITICS}, {BATCH}, {BATCH})"
        rows += [(f"{name} distances {shape}: forward", median_ms(forward, 10, repeats)),
                 (f"{name} distances {shape}: forward + backward", median_ms(forward_backward, 10, repeats)),
                 (f"{name} distances ({N_CRITICS}, {BATCH}, {N_ACTIONS}, 1): acting",
                  median_ms(acting, 50, repeats))]
    return rows


def agent_rows(name: str, encoding: str, repeats: int) -> list[tuple[str, float]]:
    """Acting logits of 256 rows and one update of ``name`` ("crl" or "cmd") on a stored batch."""
    env = TASK.make_vec_env("train", n_envs=16, seed=0)
    model = ALGORITHMS[name]("MultiInputPolicy", env, buffer_size=4000, learning_starts=4000, seed=0,
                             policy_kwargs={"net_arch": "small", "encoding": encoding})
    model.learn(2000)  # uniform actions below learning_starts: fills the buffer, no update
    batch = model.replay_buffer.sample(BATCH)
    observations, goals = batch.observations["observation"], batch.observations["desired_goal"]

    def logits() -> None:
        with th.no_grad():
            model.policy.action_logits(observations, goals)

    def update() -> None:
        loss = model.critic_loss(batch).loss
        model.policy.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        model.policy.optimizer.step()

    return [(f"{name}: logits of {BATCH} rows (acting, temperature)", median_ms(logits, 10, repeats)),
            (f"{name}: update on a batch of {BATCH}", median_ms(update, 5, repeats))]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=7, help="each figure is a median over this many")
    parser.add_argument("--encoding", default="raw", help="grid encoding of the agents (raw: the bench's)")
    args = parser.parse_args()
    th.set_num_threads(1)
    table = Table(title=f"CRL / CMD kernels, encoding {args.encoding!r}, torch threads 1, CPU ms per call")
    table.add_column("kernel")
    table.add_column("ms", justify="right")
    for label, ms in [*kernel_rows(args.repeats), *agent_rows("crl", args.encoding, args.repeats),
                      *agent_rows("cmd", args.encoding, args.repeats)]:
        table.add_row(label, f"{ms:.2f}")
    Console().print(table)


if __name__ == "__main__":
    main()
