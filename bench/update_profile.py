"""Where one critic update goes: a profile by kind of work, against the machine's matrix-multiply limit.

For each agent, one rollout fills the replay buffer, then ``train()`` runs on one fixed batch under
``torch.profiler`` and the self time of every operator is put into one of these kinds:

- matrix multiplies (``bmm``/``baddbmm``/``mm``: the dense layers, forward and backward);
- first layer (gather / scatter): the gathered one-hot first layer (``embedding_bag``, the sparse
  weight gradient, building the gathered rows);
- LayerNorm and activations (with LayerNorm's per-member affine map);
- weight casts (bf16 copies of the float32 weights, made per forward under autocast);
- optimizer (Adam over every critic parameter, ``zero_grad``) and the Polyak update of the target critic;
- everything else (losses, targets, the temperature's own arithmetic, Python dispatch).

The temperature step (its logits, measured on extra forwards for CRL and CMD) and batch sampling are timed
on their own. The limit: the profiler's FLOP count of the update's matrix multiplies divided by the rate
``bmm`` reaches on this machine at the critic's shapes and dtype (measured in the same run), as a share
of the update's time: how close the update is to what the machine can do.

    python bench/update_profile.py [--agents gcdqn-td crl] [--critic big] [--precision bf16] [--updates 3]
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict

import numpy as np
import torch as th
from rich.console import Console
from rich.table import Table
from torch.profiler import ProfilerActivity, profile

from train_throughput import BATCH_SIZE, TASK, Timer, ours

AGENTS = {"gcdqn-td": ("gcdqn", {"target": "td"}), "gcdqn-mc": ("gcdqn", {"target": "mc"}),
          "clearning-td": ("clearning", {"target": "td"}), "crl": ("crl", {}), "cmd": ("cmd", {})}
MATMULS = {"aten::bmm", "aten::baddbmm", "aten::mm", "aten::matmul"}
KINDS = (
    ("matrix multiplies", lambda name: name in MATMULS),
    ("first layer (gather / scatter)", lambda name: name in {
        "aten::embedding_bag", "aten::_embedding_bag", "aten::_embedding_bag_forward_only", "aten::addmm",
        "aten::_sparse_mm", "aten::nonzero", "aten::index", "aten::repeat_interleave", "aten::remainder",
        "_GatherSum", "_GatherSumBackward"}),
    ("LayerNorm and activations", lambda name: any(word in name for word in (
        "layer_norm", "silu", "gelu", "addcmul"))),
    ("weight casts", lambda name: name in {"aten::copy_", "aten::_to_copy"}),
    ("optimizer", lambda name: "adam" in name.lower() or name.startswith("Optimizer.")),
    ("Polyak update", lambda name: name in {"aten::lerp_", "aten::_foreach_lerp_"}),
)


def kind_of(name: str) -> str:
    return next((kind for kind, matches in KINDS if matches(name)), "everything else")


def gemm_rate(n_members: int, width: int, dtype: th.dtype, seconds: float = 1.0) -> float:
    """FLOP/s of ``bmm`` at the critic's hidden shape ``(E, 256, width) @ (E, width, width)``."""
    x, w = th.randn(n_members, BATCH_SIZE, width, dtype=dtype), th.randn(n_members, width, width, dtype=dtype)
    th.bmm(x, w)
    calls, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        th.bmm(x, w)
        calls += 1
    return calls * 2 * n_members * BATCH_SIZE * width * width / (time.perf_counter() - start)


def profile_agent(agent: str, critic: str, precision: str, n_updates: int, n_envs: int) -> dict[str, float]:
    name, kwargs = AGENTS[agent]
    model = ours(name, n_envs, {"net_arch": critic, "precision": precision}, **kwargs)
    model.learn(n_envs * 100)
    buffer = model.replay_buffer
    start = time.perf_counter()
    for _ in range(10):
        batch = buffer.sample(BATCH_SIZE, env=None)
    sample_s = (time.perf_counter() - start) / 10
    buffer.sample = lambda *args, **kw: batch
    temperature = Timer(model, "_temperature_logits")
    model.train(2, BATCH_SIZE)  # warm-up
    temperature.durations.clear()
    start = time.perf_counter()
    with profile(activities=[ProfilerActivity.CPU], with_flops=True) as prof:
        model.train(n_updates, BATCH_SIZE)
    update_s = (time.perf_counter() - start) / n_updates
    seconds: dict[str, float] = defaultdict(float)
    flops = 0.0
    for event in prof.key_averages():
        seconds[kind_of(event.key)] += event.self_cpu_time_total / 1e6 / n_updates
        if event.key in MATMULS:
            flops += event.flops / n_updates
    profiled_s = sum(seconds.values())
    width = 1024 if critic == "big" else 256
    rate = gemm_rate(model.policy.n_critics, width, th.bfloat16 if precision == "bf16" else th.float32)
    kinds = {kind: 1e3 * s * update_s / profiled_s for kind, s in seconds.items()}
    return {"update ms": update_s * 1e3, **kinds,
            "temperature logits ms": 1e3 * float(np.mean(temperature.durations)),
            "sample(256) ms": sample_s * 1e3, "GFLOP per update": flops / 1e9, "GEMM GFLOP/s": rate / 1e9,
            "share of the GEMM limit": flops / rate / update_s}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--agents", nargs="+", choices=sorted(AGENTS), default=["gcdqn-td", "crl"])
    parser.add_argument("--critic", choices=["small", "big"], default="big")
    parser.add_argument("--precision", choices=["fp32", "bf16"], default="bf16")
    parser.add_argument("--updates", type=int, default=3, help="profiled updates per agent")
    parser.add_argument("--n-envs", type=int, default=64)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    columns = {agent: profile_agent(agent, args.critic, args.precision, args.updates, args.n_envs)
               for agent in args.agents}
    table = Table(title=f"One update, {TASK.task_id}, {args.critic} critic, {args.precision}, "
                        f"batch {BATCH_SIZE}, torch threads {th.get_num_threads()} (kinds: ms of the update, "
                        f"profiler self time "
                        f"scaled to the unprofiled wall time)")
    table.add_column("")
    for agent in columns:
        table.add_column(agent, justify="right")
    rows = ["update ms", *(kind for kind, _ in KINDS), "everything else", "temperature logits ms",
            "sample(256) ms", "GFLOP per update", "GEMM GFLOP/s", "share of the GEMM limit"]
    for row in rows:
        cells = [columns[agent].get(row, 0.0) for agent in columns]
        table.add_row(row, *(f"{value:.0%}" if row.startswith("share") else f"{value:,.1f}"
                             for value in cells))
    Console(width=160).print(table)


if __name__ == "__main__":
    main()
