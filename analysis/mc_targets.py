"""What the Monte-Carlo critics regress on: the relabeled targets of a dataset, by goal source.

An MC critic's target is the discounted sum of the relabeled goal's rewards over the rest of the stored
episode (``GCDQN(target="mc")``; the buffer computes it at sample time). Two properties of the box-moving
data shape that target, and this module measures both on a dataset, without training anything:

- **Recurring layouts.** A goal is a box layout (the agent's cell is not part of it), and a carried box
  is off the grid, so every state in which the agent carries the box of a 1-box task has the same
  layout, the empty board. A goal drawn from such a state is reached again and again in most episodes,
  and its return counts every step the layout holds: the targets above 1.
- **The small step.** A goal reached once, as an episode's own goal is, returns ``gamma ** k`` at ``k``
  steps: consecutive steps differ by a fraction ``1 - gamma`` of the value (1% at the paper's 0.99),
  which is all that separates a good action from a bad one.

Usage::

    python -m analysis.mc_targets datasets/quarters-g6-b1/noisy [--rows 20000] [--seed 0]
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from envs.codes import HAS_BOX
from envs.validation import check_positive_int
from sb3_stitch.argtypes import path_arg, positive_int, seed_int
from sb3_stitch.common.buffers import GOAL_SOURCES
from sb3_stitch.common.datasets import read_dataset
from sb3_stitch.dqn.gcdqn import GCDQN

COLUMNS = ("source", "rows", "mean_target", "max_target", "zero", "above_1", "goal_box_carried")


def mc_target_table(dataset: str | Path, goal_mixture: Mapping[str, float] | None = None, gamma: float = 0.99,
                    n_rows: int = 20_000, seed: int = 0) -> pd.DataFrame:
    """Statistics of ``n_rows`` relabeled MC targets of ``dataset``, per goal source and over all rows.

    Parameters
    ----------
    dataset : path of a dataset directory (``sb3-stitch dataset``).
    goal_mixture : the relabeling mixture; None means GCDQN's (50% future, 50% random).
    gamma : the discount of the returns.
    n_rows, seed : how many rows to sample, and the sampler's seed.

    Returns
    -------
    One row per goal source in the mixture and one ``"all"``: the share of rows, the mean and largest
    target, the share of zero targets (the goal is never reached in the rest of the episode), of targets
    above 1 (reached more than once: its layout recurs), and of goals whose layout has a box carried.
    """
    check_positive_int(n_rows=n_rows)
    offline = read_dataset(dataset)
    task = offline.info.task
    # GCDQN-MC's own loader builds the buffer its training samples from (rewards, goal keys, MC returns);
    # the dataset sets the buffer's size, so the model starts with the smallest one.
    model = GCDQN("MultiInputPolicy", task.make_vec_env(offline.info.split, n_envs=1), target="mc",
                  gamma=gamma, goal_mixture=goal_mixture, buffer_size=2, seed=seed, device="cpu")
    model.load_dataset(offline.episodes)
    batch, mixture = model.replay_buffer.sample(n_rows), model.goal_mixture
    targets = batch.mc_returns.view(-1).numpy()
    sources = np.asarray(GOAL_SOURCES)[batch.goal_sources.numpy()]
    goals = batch.observations["desired_goal"].numpy()
    carried = HAS_BOX[goals].sum(axis=1) < dict(task.params)["n_boxes"]
    frame = pd.DataFrame({"source": sources, "target": targets, "carried": carried})
    groups = [(name, frame[frame.source == name]) for name in mixture if mixture[name] > 0]
    rows = [_summary(name, part, n_rows) for name, part in [*groups, ("all", frame)]]
    return pd.DataFrame(rows, columns=list(COLUMNS))


def _summary(name: str, part: pd.DataFrame, n_rows: int) -> dict[str, object]:
    target = part.target.to_numpy()
    return {"source": name, "rows": len(part) / n_rows, "mean_target": target.mean(),
            "max_target": target.max(), "zero": (target == 0).mean(), "above_1": (target > 1).mean(),
            "goal_box_carried": part.carried.mean()}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m analysis.mc_targets",
                                     description=__doc__.splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("dataset", type=path_arg, help="dataset directory (sb3-stitch dataset)")
    parser.add_argument("--rows", type=positive_int, default=20_000, help="relabeled rows to sample")
    parser.add_argument("--gamma", type=float, default=0.99, help="discount of the returns")
    parser.add_argument("--seed", type=seed_int, default=0, help="seed of the sampler")
    args = parser.parse_args(argv)
    try:
        table = mc_target_table(args.dataset, gamma=args.gamma, n_rows=args.rows, seed=args.seed)
    except (FileNotFoundError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(table.to_string(index=False, float_format=lambda value: f"{value:.3f}"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
