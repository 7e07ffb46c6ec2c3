"""Training throughput: collection transitions/s, gradient updates/s end to end, the bare update ceiling.

Same task for every row (5x5 grid, 3 boxes, batch 256, hidden (256, 256)); stock SB3 DQN + HER over
DummyVecEnv is measured in the same run, so the ratios are on one machine state. Prints a table.

    python bench/train_throughput.py [--n-envs 256] [--rollouts 5] [--quick] [--threads 1]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch as th
from rich.console import Console
from rich.table import Table
from stable_baselines3 import DQN, HerReplayBuffer
from gymnasium import spaces
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

import envs
from sb3_stitch import ALGORITHMS

TASK = envs.make_task("no_stitching", grid_size=5, n_boxes=3)


class Timer:
    """Records the wall time of every call to a wrapped bound method."""

    def __init__(self, obj: Any, name: str) -> None:
        self.durations: list[float] = []
        method = getattr(obj, name)

        def timed(*args, **kwargs):
            start = time.perf_counter()
            try:
                return method(*args, **kwargs)
            finally:
                self.durations.append(time.perf_counter() - start)

        setattr(obj, name, timed)

    @property
    def median(self) -> float:
        """Median call duration: one call slowed by a neighbour on a shared machine does not move it."""
        return float(np.median(self.durations)) if self.durations else float("nan")


def measure_learn(model, n_envs: int, rollouts: int, steps_per_rollout: int, gradient_steps: int) -> dict[str, float]:
    """Run ``learn`` and time its collection and training phases, per rollout (median over rollouts)."""
    collect = Timer(model, "collect_rollouts")
    train = Timer(model, "train")
    model.learn(n_envs * steps_per_rollout * rollouts)
    return {"collect_tps": n_envs * steps_per_rollout / collect.median, "updates_per_s": gradient_steps / train.median}


def bare_update_rate(update: Callable[[], None], n: int = 50, repeats: int = 5) -> float:
    """Updates/s of one optimizer step on a fixed batch (no sampling, no relabeling), median of repeats."""
    for _ in range(5):
        update()
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(n):
            update()
        rates.append(n / (time.perf_counter() - start))
    return float(np.median(rates))


def ours(name: str, n_envs: int, rollouts: int, policy_kwargs: dict[str, Any], **kwargs: Any) -> dict[str, float]:
    env = TASK.make_vec_env("train", n_envs=n_envs, seed=0)
    algo = ALGORITHMS[name]
    model = algo("MultiInputPolicy", env, buffer_size=n_envs * 1000, learning_starts=0, train_freq=100,
                 gradient_steps=50, policy_kwargs=policy_kwargs, seed=0, **kwargs)
    figures = measure_learn(model, n_envs, rollouts, 100, 50)
    batch = model.replay_buffer.sample(model.batch_size)

    def update() -> None:
        loss = model.critic_loss(batch).loss
        model.policy.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        model.policy.optimizer.step()
        if model.uses_target_network:
            with th.no_grad():
                th._foreach_lerp_(model._target_params, model._online_params, model.tau)

    figures["bare_updates_per_s"] = bare_update_rate(update)
    start = time.perf_counter()
    for _ in range(200):
        model.replay_buffer.sample(model.batch_size)
    figures["sample_ms"] = (time.perf_counter() - start) / 200 * 1e3
    return figures


class PaperCriticExtractor(BaseFeaturesExtractor):
    """The hidden layers of our single critic (raw codes of observation and goal, 2 x [Linear(256) ->
    GELU -> LayerNorm]) for stock DQN, whose ``net_arch=[]`` then adds the same linear output layer:
    "the same single critic" in stock SB3."""

    def __init__(self, observation_space: spaces.Dict) -> None:
        super().__init__(observation_space, features_dim=256)
        in_dim = 2 * int(np.prod(observation_space["observation"].shape))
        self.body = th.nn.Sequential(th.nn.Linear(in_dim, 256), th.nn.GELU(), th.nn.LayerNorm(256),
                                     th.nn.Linear(256, 256), th.nn.GELU(), th.nn.LayerNorm(256))

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        return self.body(th.cat([observations["observation"], observations["desired_goal"]], dim=1))


# Stock DQN's own default critic (ReLU MLP over all three dict keys), and our critic inside stock DQN.
STOCK_CRITICS = {
    "SB3 DQN + HER": {"net_arch": [256, 256]},
    "SB3 DQN + HER, our critic": {"net_arch": [], "features_extractor_class": PaperCriticExtractor},
}


def stock_sb3(n_envs: int, rollouts: int, policy_kwargs: dict[str, Any]) -> dict[str, float]:
    env = make_vec_env(envs.BoxMovingEnv, n_envs=n_envs, env_kwargs=TASK.env_kwargs("train"), seed=0)
    model = DQN("MultiInputPolicy", env, buffer_size=n_envs * 1000, learning_starts=0, train_freq=100,
                gradient_steps=50, batch_size=256, replay_buffer_class=HerReplayBuffer,
                replay_buffer_kwargs={"n_sampled_goal": 4, "goal_selection_strategy": "future"},
                policy_kwargs=policy_kwargs, seed=0)
    figures = measure_learn(model, n_envs, rollouts, 100, 50)
    start = time.perf_counter()
    for _ in range(50):
        model.replay_buffer.sample(256, env=None)
    figures["sample_ms"] = (time.perf_counter() - start) / 50 * 1e3
    figures["bare_updates_per_s"] = float("nan")
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--n-envs", type=int, default=256)
    parser.add_argument("--rollouts", type=int, default=5, help="rollouts per row; rates are medians over them")
    parser.add_argument("--quick", action="store_true", help="GCDQN rows and stock SB3 only")
    parser.add_argument("--threads", type=int, default=1,
                        help="torch threads (more than one per core makes small updates spin, not speed up)")
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    small = {"net_arch": "small"}
    rows: list[tuple[str, dict[str, float]]] = [
        ("GCDQN-TD (ensemble 2)", ours("gcdqn", args.n_envs, args.rollouts, small, target="td")),
        ("GCDQN-TD (ensemble 1)", ours("gcdqn", args.n_envs, args.rollouts, {**small, "n_critics": 1}, target="td")),
        ("GCDQN-MC (ensemble 2)", ours("gcdqn", args.n_envs, args.rollouts, small, target="mc")),
    ]
    if not args.quick:
        for name in sorted(set(ALGORITHMS) - {"gcdqn"}):
            variants = [{"target": "td"}, {"target": "mc"}] if name == "clearning" else [{}]
            for extra in variants:
                label = f"{name}{'-' + extra['target'].upper() if extra else ''}"
                rows.append((label, ours(name, args.n_envs, args.rollouts, small, **extra)))
        rows.append(("crl, temperature_batch_size 64 (CPU configs)",
                     ours("crl", args.n_envs, args.rollouts, small, temperature_batch_size=64)))
        rows.append(("crl (big: residual 1024 x 2)", ours("crl", args.n_envs, 1, {"net_arch": "big"})))
    stock_envs = min(args.n_envs, 64)
    for label, policy_kwargs in STOCK_CRITICS.items():
        rows.append((f"{label} (DummyVecEnv x{stock_envs})", stock_sb3(stock_envs, args.rollouts, policy_kwargs)))

    table = Table(title=f"Training throughput, {TASK.task_id}, batch 256, torch threads {th.get_num_threads()}")
    for column in ("agent", "collect transitions/s", "updates/s (end to end)", "bare updates/s", "% of bare",
                   "sample(256) ms"):
        table.add_column(column, justify="right")
    for label, f in rows:
        share = 100 * f["updates_per_s"] / f["bare_updates_per_s"] if np.isfinite(f["bare_updates_per_s"]) else np.nan
        table.add_row(label, f"{f['collect_tps']:,.0f}", f"{f['updates_per_s']:,.0f}",
                      f"{f['bare_updates_per_s']:,.0f}", f"{share:.0f}%", f"{f['sample_ms']:.2f}")
    Console().print(table)
    ours_1 = dict(rows)["GCDQN-TD (ensemble 1)"]
    stock, stock_same_critic = rows[-2][1], rows[-1][1]
    Console().print(
        f"ensemble-1 GCDQN updates/s vs stock DQN+HER: {ours_1['updates_per_s'] / stock['updates_per_s']:.1f}x "
        f"(its own ReLU critic), {ours_1['updates_per_s'] / stock_same_critic['updates_per_s']:.1f}x (our critic); "
        f"collection, ensemble 2 vs stock: {rows[0][1]['collect_tps'] / stock['collect_tps']:.1f}x, "
        f"ensemble 1 vs stock with our critic: {ours_1['collect_tps'] / stock_same_critic['collect_tps']:.1f}x")


if __name__ == "__main__":
    main()
