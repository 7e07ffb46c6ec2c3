"""Fixed-batch critic updates per CPU second of one agent: the number to compare two commits by.

It uses only the public API (``ALGORITHMS``, ``make_task``, ``learn``, ``train``), so the same script
runs on any checkout, e.g. an old commit in a worktree, and the two figures compare the code, not the
script:

    git worktree add ../before 7de157d
    (cd ../before && PYTHONPATH=. python ../sb3-stitch/bench/update_rate.py gcdqn --target td)
    python bench/update_rate.py gcdqn --target td

Few-to-Many 5x5 (3 boxes, 1 on target), one-hot cells, 64 envs, batch 256, one torch thread; one
rollout fills the buffer, then ``train()`` runs on one fixed batch (no sampling). Per CPU second of
this process, so a neighbour taking the core does not lower it; the median of the repeats is printed.

    python bench/update_rate.py ALGO [--target td|mc] [--critic small|big] [--precision fp32|bf16]
                                [--temperature-batch-size N] [--n-quantiles N] [--repeats 5]
                                [--finite-check] [--compile loss|bodies]

``--n-quantiles`` sets GC-QR-DQN's quantiles per action (its policy's default otherwise).
``--finite-check`` prices the divergence stop (``_check_finite_losses``: one finiteness test of the
phase's mean losses, which the log reads anyway): repeats with the check and with it replaced by a no-op
take turns, and the check's own CPU time per call is timed on its own.
``--compile`` prices ``torch.compile`` (inductor) on this machine: of the algorithm's ``critic_loss``
(``loss``) or of every critic network's body (``bodies``, the layers behind the input encoding); eager
and compiled repeats take turns after one compiled warm-up, whose wall time is printed.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch as th

import envs
from sb3_stitch import ALGORITHMS
from sb3_stitch.common.networks import EnsembleNetwork


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("algo", choices=sorted(ALGORITHMS))
    parser.add_argument("--target", choices=["td", "mc"], default=None)
    parser.add_argument("--critic", choices=["small", "big"], default="small")
    parser.add_argument("--precision", choices=["fp32", "bf16"], default="fp32")
    parser.add_argument("--temperature-batch-size", type=int, default=None)
    parser.add_argument("--n-quantiles", type=int, default=None)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--finite-check", action="store_true",
                        help="also time train() without the per-phase finiteness check, turn about")
    parser.add_argument("--compile", choices=["loss", "bodies"], default=None,
                        help="also time train() with torch.compile on the loss or the networks' bodies")
    args = parser.parse_args()
    th.set_num_threads(1)
    kwargs = {} if args.target is None else {"target": args.target}
    if args.temperature_batch_size is not None:
        kwargs["temperature_batch_size"] = args.temperature_batch_size
    policy_kwargs = {"encoding": "onehot", "net_arch": args.critic, "precision": args.precision}
    if args.n_quantiles is not None:
        policy_kwargs["n_quantiles"] = args.n_quantiles
    task = envs.make_task("few_to_many", grid_size=5, n_boxes=3, n_on_target=1)
    model = ALGORITHMS[args.algo]("MultiInputPolicy", task.make_vec_env("train", n_envs=64, seed=0),
                                  buffer_size=64_000, learning_starts=0, train_freq=100, gradient_steps=2,
                                  batch_size=256, seed=0, policy_kwargs=policy_kwargs, **kwargs)
    model.learn(6400)
    batch = model.replay_buffer.sample(256, env=None)
    model.replay_buffer.sample = lambda *a, **k: batch
    n_updates = 10 if args.critic == "small" else 2
    model.train(n_updates, 256)  # warm-up
    rates = []
    for _ in range(args.repeats):
        rates.append(update_rate(model, n_updates))
    quantiles = None if args.n_quantiles is None else f"{args.n_quantiles} quantiles"
    parts = (args.algo, args.target, quantiles, args.critic, args.precision)
    label = " ".join(part for part in parts if part)
    print(f"{label}: "
          f"{np.median(rates):.2f} updates per CPU second")
    if args.finite_check:
        finite_check_cost(model, n_updates, args.repeats)
    if args.compile:
        compile_gain(model, args.compile, n_updates, args.repeats)


def update_rate(model, n_updates: int) -> float:
    """Fixed-batch updates per CPU second of one ``train()`` call."""
    start = time.process_time()
    model.train(n_updates, 256)
    return n_updates / (time.process_time() - start)


def finite_check_cost(model, n_updates: int, repeats: int) -> None:
    """Print the update rate with and without ``_check_finite_losses`` (taking turns, so that a load
    change hits both) and the check's own CPU time per call."""
    check = model._check_finite_losses
    with_check, without_check = [], []
    for _ in range(repeats):
        with_check.append(update_rate(model, n_updates))
        model._check_finite_losses = lambda means, gradient_steps: None
        without_check.append(update_rate(model, n_updates))
        del model._check_finite_losses  # back to the class's method
    means = {"loss": 0.5, "temperature_loss": 0.1, "q_mean": 1.0}
    calls = 100_000
    start = time.process_time()
    for _ in range(calls):
        check(means, n_updates)
    per_call = (time.process_time() - start) / calls
    phase = n_updates / float(np.median(with_check))
    rate_with, rate_without = np.median(with_check), np.median(without_check)
    print(f"finiteness check: {rate_with:.2f} updates per CPU second with it, {rate_without:.2f} without "
          f"(ratio {rate_with / rate_without:.3f}); "
          f"{per_call * 1e6:.2f} us per call, once per train() of {n_updates} updates "
          f"({per_call / phase:.1e} of its time)")


def compile_gain(model, part: str, n_updates: int, repeats: int) -> None:
    """Print the update rate eager and under ``torch.compile`` of ``part`` (taking turns)."""
    owners = ([model] if part == "loss"
              else [module for module in model.policy.modules() if isinstance(module, EnsembleNetwork)])
    name = "critic_loss" if part == "loss" else "body"
    compiled = {id(owner): th.compile(getattr(owner, name)) for owner in owners}

    def use(compile_it: bool) -> None:
        for owner in owners:
            if compile_it:
                setattr(owner, name, compiled[id(owner)])
            else:
                delattr(owner, name)  # back to the class's method

    use(True)
    start = time.perf_counter()
    model.train(n_updates, 256)
    warm_up = time.perf_counter() - start
    use(False)
    eager, fused = [], []
    for _ in range(repeats):
        eager.append(update_rate(model, n_updates))
        use(True)
        fused.append(update_rate(model, n_updates))
        use(False)
    print(f"torch.compile of the {part}: {np.median(fused):.2f} updates per CPU second compiled, "
          f"{np.median(eager):.2f} eager (ratio {np.median(fused) / np.median(eager):.2f}); "
          f"first compiled train() {warm_up:.1f} s")


if __name__ == "__main__":
    main()
