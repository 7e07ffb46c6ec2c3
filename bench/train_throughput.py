"""Training throughput: env steps/s of ``learn()``, collection, updates/s in ``train()``, the update ceiling.

Same task for every row (Few-to-Many 5x5, 3 boxes, 1 on target: the CPU configs' 5x5 task; batch 256,
``train_freq`` 100 and 50 gradient steps per rollout) and, as in every CPU config, one-hot cells unless a
row says "raw codes"; stock SB3 DQN + HER over DummyVecEnv is measured in the same run with the same
number of envs, the same replay ratio and, in its "our critic" row, the same network (raw codes), so the
ratios are on one machine state. A row "..., dense first layer" multiplies the one-hot features
through the first layer (``gather_input=False``, the path before the gathered first layer) and takes
turns with the row without it, the gathered first layer; the two compute the same values. Columns:

- env steps/s of learn(): transitions collected divided by the wall time of the whole ``learn()`` call
  (collection, updates, logging): what a training run gets;
- collect transitions/s: ``collect_rollouts`` alone;
- updates/s in train(): gradient steps divided by the time of ``train()`` (batch sampling and goal
  relabeling, the critic and temperature steps, the Polyak update);
- updates/s, fixed batch: the algorithm's own ``train()`` with the replay buffer's ``sample`` replaced by
  one fixed batch, i.e. the update ceiling without sampling; also per CPU second of this process, which a
  neighbour taking the core (time-slicing on a shared machine) does not lower;
- sample(256) ms: one batch from the replay buffer.

Rates of learn() phases are medians over rollouts, fixed-batch rates medians over repeats: one call slowed
by a neighbour on a shared machine does not move them. ``--only`` selects rows whose label contains any
of the given words (e.g. ``--only big`` for the fp32 / bf16 pair of each big critic).

    python bench/train_throughput.py [--n-envs 256] [--rollouts 5] [--quick] [--threads 1] [--only WORD ...]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from rich.console import Console
from rich.table import Table
from stable_baselines3 import DQN, HerReplayBuffer
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

import envs
from sb3_stitch import ALGORITHMS

TASK = envs.make_task("few_to_many", grid_size=5, n_boxes=3, n_on_target=1)
STEPS_PER_ROLLOUT = 100  # train_freq, in steps of every env
GRADIENT_STEPS = 50  # per rollout
BATCH_SIZE = 256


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


class Figures(NamedTuple):
    learn_tps: float  # env steps/s of the whole learn() calls
    collect_tps: float
    train_ups: float  # updates/s in train()
    fixed_ups: float  # updates/s of train() on a fixed batch
    fixed_cpu_ups: float  # the same per CPU second of this process: immune to a neighbour taking the core
    sample_ms: float


def measure(models: dict[str, OffPolicyAlgorithm], n_envs: int, rollouts: int, repeats: int = 5,
            seconds: float = 1.0) -> dict[str, Figures]:
    """Time ``learn`` (whole and per phase), ``sample``, then ``train`` on a fixed batch, for each model.

    The models of a group (e.g. one critic in fp32 and in bf16) take turns: one ``learn`` call of one
    rollout each, then one fixed-batch pass each, so their ratios compare runs under the same load of a
    shared machine. The fixed-batch rate calls the algorithm's own ``train`` (its loss, temperature and
    Polyak code, not a copy of them) with the buffer's ``sample`` returning one batch; each pass makes as
    many updates as fit in about ``seconds`` (at least 3), so fast and slow critics are timed about
    equally long.
    """
    timers = {label: (Timer(model, "collect_rollouts"), Timer(model, "train"))
              for label, model in models.items()}
    learn_seconds = dict.fromkeys(models, 0.0)
    for rollout in range(rollouts):
        for label, model in models.items():
            start = time.perf_counter()
            model.learn(n_envs * STEPS_PER_ROLLOUT, reset_num_timesteps=rollout == 0)
            learn_seconds[label] += time.perf_counter() - start
    phases = {label: (n_envs * STEPS_PER_ROLLOUT / collect.median, GRADIENT_STEPS / train.median)
              for label, (collect, train) in timers.items()}  # before the fixed-batch calls add to them
    sample_ms, n_updates = {}, {}
    rates: dict[str, list[tuple[float, float]]] = {label: [] for label in models}  # (wall, CPU time)
    for label, model in models.items():
        buffer = model.replay_buffer
        start = time.perf_counter()
        for _ in range(20):
            batch = buffer.sample(BATCH_SIZE, env=None)
        sample_ms[label] = (time.perf_counter() - start) / 20 * 1e3
        buffer.sample = lambda *args, batch=batch, **kwargs: batch
        start = time.perf_counter()
        model.train(3, BATCH_SIZE)  # warm-up, and a first estimate of the rate
        n_updates[label] = max(3, round(seconds * 3 / (time.perf_counter() - start)))
    for _ in range(repeats):
        for label, model in models.items():
            start, start_cpu = time.perf_counter(), time.process_time()
            model.train(n_updates[label], BATCH_SIZE)
            rates[label].append((n_updates[label] / (time.perf_counter() - start),
                                 n_updates[label] / (time.process_time() - start_cpu)))
    return {label: Figures(n_envs * STEPS_PER_ROLLOUT * rollouts / learn_seconds[label], *phases[label],
                           *np.median(rates[label], axis=0).tolist(), sample_ms[label]) for label in models}


def ours(name: str, n_envs: int, policy_kwargs: dict[str, Any], device: str = "cpu",
         **kwargs: Any) -> OffPolicyAlgorithm:
    env = TASK.make_vec_env("train", n_envs=n_envs, seed=0)
    return ALGORITHMS[name]("MultiInputPolicy", env, buffer_size=n_envs * 1000, learning_starts=0,
                            train_freq=STEPS_PER_ROLLOUT, gradient_steps=GRADIENT_STEPS,
                            batch_size=BATCH_SIZE, policy_kwargs={"encoding": "onehot", **policy_kwargs},
                            seed=0, device=device, **kwargs)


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
# What stays different in the stock rows however they are configured.
STOCK_DIFFERENCES = (
    "Stock rows differ by design: SB3's DummyVecEnv steps one gymnasium env per Python call (ours: "
    "BoxMovingVecEnv, one array step); epsilon-greedy acting (ours: Boltzmann with a learned temperature, "
    "no temperature step); HER 'future' goals with 4 relabeled per real one (ours: 50% future, 50% random "
    "stored states); a hard target copy every 10k steps (ours: Polyak every update). Same otherwise: envs, "
    "train_freq, gradient steps, batch 256, buffer size, one critic (compare with GCDQN ensemble 1), and "
    "in 'our critic' the same layers.")


def stock_sb3(n_envs: int, policy_kwargs: dict[str, Any]) -> DQN:
    env = make_vec_env(envs.BoxMovingEnv, n_envs=n_envs, env_kwargs=TASK.env_kwargs("train"), seed=0)
    return DQN("MultiInputPolicy", env, buffer_size=n_envs * 1000, learning_starts=0,
               train_freq=STEPS_PER_ROLLOUT, gradient_steps=GRADIENT_STEPS, batch_size=BATCH_SIZE,
               replay_buffer_class=HerReplayBuffer,
               replay_buffer_kwargs={"n_sampled_goal": 4, "goal_selection_strategy": "future"},
               policy_kwargs=policy_kwargs, seed=0)


Group = dict[str, Callable[[], OffPolicyAlgorithm]]  # label -> model builder; a group's models take turns


def with_dense_twin(label: str, build: Callable[[dict[str, Any]], OffPolicyAlgorithm]) -> Group:
    """The row ``label`` (gathered first layer) and its twin "..., dense first layer", taking turns."""
    return {label: lambda: build({}), dense_twin(label): lambda: build({"gather_input": False})}


def groups_to_run(args: argparse.Namespace) -> list[tuple[int, Group]]:
    """(rollouts, group) in table order; builders run only for the rows ``--only`` keeps.

    Twins share a group, so their ratio compares runs under the same load: a bf16 row and its fp32 row
    (see :func:`fp32_twin`), a gathered first layer and its dense one (:func:`dense_twin`), GCDQN
    ensemble 1 on raw codes and the
    stock SB3 rows.
    """
    n, r = args.n_envs, args.rollouts
    small, big = {"net_arch": "small"}, {"net_arch": "big"}
    bf16 = {"precision": "bf16"}
    raw = {"encoding": "raw"}

    def build(name: str, policy_kwargs: dict[str, Any], **kwargs: Any) -> OffPolicyAlgorithm:
        return ours(name, n, policy_kwargs, device=args.device, **kwargs)

    def agent(name: str, policy_kwargs: dict[str, Any], **kwargs: Any):
        return lambda extra: build(name, {**policy_kwargs, **extra}, **kwargs)

    groups: list[tuple[int, Group]] = [
        (r, {**with_dense_twin("GCDQN-TD (ensemble 2)", agent("gcdqn", small, target="td")),
             "GCDQN-TD (ensemble 2, raw codes)": lambda: build("gcdqn", {**small, **raw}, target="td"),
             "GCDQN-TD (ensemble 2, bf16)": lambda: build("gcdqn", {**small, **bf16}, target="td")}),
        (r, {"GCDQN-TD (ensemble 1, raw codes)": lambda: build("gcdqn", {**small, **raw, "n_critics": 1},
                                                              target="td"),
             **{f"{label} (DummyVecEnv x{n})": lambda p=policy_kwargs: stock_sb3(n, p)
                for label, policy_kwargs in STOCK_CRITICS.items()}}),
        (r, {"GCDQN-MC (ensemble 2)": lambda: build("gcdqn", small, target="mc")}),
    ]
    if not args.quick:
        groups += [
            (r, with_dense_twin("clearning-TD", agent("clearning", small, target="td"))),
            (r, {"clearning-MC": lambda: build("clearning", small, target="mc")}),
            (r, {"cmd": lambda: build("cmd", small)}),
            (r, {**with_dense_twin("crl", agent("crl", small)),
                 "crl (bf16)": lambda: build("crl", {**small, **bf16})}),
            (r, with_dense_twin("crl (temperature_batch_size 64, CPU configs)",
                                agent("crl", small, temperature_batch_size=64))),
            # The big critic over one rollout: minutes in fp32.
            (1, {**with_dense_twin("GCDQN-TD (big critic, bf16)",
                                   agent("gcdqn", {**big, **bf16}, target="td")),
                 "GCDQN-TD (big critic)": lambda: build("gcdqn", big, target="td")}),
            (1, {**with_dense_twin("crl (big critic, bf16)", agent("crl", {**big, **bf16})),
                 "crl (big critic)": lambda: build("crl", big)}),
            (1, {"crl (big critic, temperature_batch_size 64)":
                 lambda: build("crl", big, temperature_batch_size=64),
                 "crl (big critic, temperature_batch_size 64, bf16)":
                 lambda: build("crl", {**big, **bf16}, temperature_batch_size=64)}),
        ]
    if args.only:
        groups = [(rollouts, {label: build for label, build in group.items()
                              if any(word in label for word in args.only)}) for rollouts, group in groups]
    return [(rollouts, group) for rollouts, group in groups if group]


def fp32_twin(label: str) -> str | None:
    """The fp32 row a bf16 row is compared with: "crl (big critic, bf16)" -> "crl (big critic)"."""
    if label.endswith("(bf16)"):
        return label.removesuffix(" (bf16)")
    if label.endswith(", bf16)"):
        return label.removesuffix(", bf16)") + ")"
    return None


def dense_twin(label: str) -> str:
    """The row of ``label`` with a dense first layer: "crl (bf16)" -> "crl (bf16, dense first layer)"."""
    if label.endswith(")"):
        return f"{label.removesuffix(')')}, dense first layer)"
    return f"{label} (dense first layer)"


def report(rows: dict[str, Figures]) -> None:
    console = Console(width=200)
    table = Table(title=f"Training throughput, {TASK.task_id}, batch {BATCH_SIZE}, torch threads "
                        f"{th.get_num_threads()}", caption=STOCK_DIFFERENCES)
    for column in ("agent", "env steps/s of learn()", "collect transitions/s", "updates/s in train()",
                   "updates/s, fixed batch", "per CPU s", "% of fixed batch", "sample(256) ms"):
        table.add_column(column, justify="right")
    for label, f in rows.items():
        table.add_row(label, f"{f.learn_tps:,.0f}", f"{f.collect_tps:,.0f}", f"{f.train_ups:,.1f}",
                      f"{f.fixed_ups:,.1f}", f"{f.fixed_cpu_ups:,.1f}",
                      f"{100 * f.train_ups / f.fixed_ups:.0f}%", f"{f.sample_ms:.2f}")
    console.print(table)
    for label in rows:
        pairs = [(dense_twin(label), "gathered / dense first layer"), (fp32_twin(label), "bf16 / fp32")]
        for baseline, what in [(baseline, what) for baseline, what in pairs if baseline in rows]:
            new, old = rows[label], rows[baseline]
            console.print(f"{label}: {what} = {new.fixed_ups / old.fixed_ups:.2f}x fixed-batch updates/s "
                          f"({new.fixed_cpu_ups / old.fixed_cpu_ups:.2f}x per CPU s), "
                          f"{new.train_ups / old.train_ups:.2f}x in train(), "
                          f"{new.learn_tps / old.learn_tps:.2f}x env steps/s of learn()")
    stock = [label for label in rows if label.startswith("SB3")]
    if "GCDQN-TD (ensemble 1, raw codes)" in rows and len(stock) == 2:
        ours_1 = rows["GCDQN-TD (ensemble 1, raw codes)"]
        stock_own, stock_ours = rows[stock[0]], rows[stock[1]]
        console.print(
            f"GCDQN ensemble 1 vs stock DQN + HER with our critic: "
            f"{ours_1.learn_tps / stock_ours.learn_tps:.1f}x env steps/s of learn(), "
            f"{ours_1.train_ups / stock_ours.train_ups:.1f}x updates/s in train(), "
            f"{ours_1.collect_tps / stock_ours.collect_tps:.1f}x collection; vs stock's own ReLU critic: "
            f"{ours_1.learn_tps / stock_own.learn_tps:.1f}x env steps/s of learn()")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--n-envs", type=int, default=256, help="envs of every row, stock SB3's included")
    parser.add_argument("--rollouts", type=int, default=5,
                        help="rollouts per row; rates are medians over them")
    parser.add_argument("--quick", action="store_true", help="GCDQN rows and stock SB3 only")
    parser.add_argument("--threads", type=int, default=1,
                        help="torch threads (more than one per core makes small updates spin, not speed up)")
    parser.add_argument("--only", nargs="+", metavar="WORD", help="rows whose label contains one of these")
    parser.add_argument("--device", default="cpu",
                        help="torch device of our rows (stock SB3 stays on the CPU)")
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    rows: dict[str, Figures] = {}
    for rollouts, group in groups_to_run(args):
        rows.update(measure({label: build() for label, build in group.items()}, args.n_envs, rollouts))
    report(rows)


if __name__ == "__main__":
    main()
