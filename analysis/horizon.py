"""Success with more time per episode: is a generalization gap the time limit's?

Quarters' test tasks take longer than its training tasks (half as long again with 3-4 boxes) while every
episode ends at the same step, so a test split can fail for lack of time alone. The policy sees no
clock, so the same model can be run on the same start states (the record's) with a longer time limit:
a gap that closes with time is the horizon's, one that stays is a failure to stitch.

Run: ``python -m analysis.horizon RUN_DIR_OR_ROOT... --out CSV [--lengths 100 200 400]``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path

import pandas as pd
from tqdm import tqdm

from analysis.records import DEFAULT_EPISODES, DEFAULT_SEED
from analysis.runs import find_run_dirs, incomplete_runs, load_model, read_config
from analysis.stats import DEFAULT_REPS, format_interval, summarize
from envs import SPLITS
from envs.tasks import task_from_id
from envs.validation import check_positive_int
from sb3_stitch.common.evaluation import split_seed
from sb3_stitch.common.rollouts import rollout
from sb3_stitch.runs import DEFAULT_VARIANT

DEFAULT_LENGTHS = (100, 200, 400)
KEYS = ("task", "algo", "variant", "episode_length")
COLUMNS = (*KEYS, "seed", "split", "success")


def success_by_episode_length(paths: str | Path | Iterable[str | Path],
                              lengths: Sequence[int] = DEFAULT_LENGTHS, n_episodes: int = DEFAULT_EPISODES,
                              seed: int = DEFAULT_SEED) -> pd.DataFrame:
    """Sampled-policy success of every complete run under ``paths`` at each episode length.

    The episodes are the record's (:func:`analysis.records.measure_run`: as many, with the same split
    seeds), so the rows at the task's own length repeat the record's success. Incomplete runs are
    listed on stderr and left out.

    Returns
    -------
    pandas.DataFrame
        One row per run, length and split: :data:`COLUMNS`.
    """
    check_positive_int(n_episodes=n_episodes)
    if not lengths:
        raise ValueError("lengths must name at least one episode length")
    for length in lengths:
        check_positive_int(lengths=length)
    run_dirs = find_run_dirs(paths)
    left_out = dict(incomplete_runs(run_dirs))
    for run_dir, status in left_out.items():
        print(f"left out: {run_dir} is {status}", file=sys.stderr)
    rows = []
    for run_dir in tqdm([d for d in run_dirs if d not in left_out], desc="episode lengths", unit="run"):
        config = read_config(run_dir)
        task, model = task_from_id(config["task_id"]), load_model(run_dir)
        run = {"task": config["task_id"], "algo": config["algo"],
               "variant": config.get("variant") or DEFAULT_VARIANT, "seed": config["seed"]}
        for length in lengths:
            longer = task.with_episode_length(length)
            for split in SPLITS:
                episodes = rollout(model, longer.config(split), n_episodes, split_seed(seed, split))
                rows.append({**run, "episode_length": length, "split": split,
                             "success": float(episodes.success.mean())})
    return pd.DataFrame(rows, columns=list(COLUMNS))


def episode_length_table(df: pd.DataFrame, reps: int = DEFAULT_REPS) -> pd.DataFrame:
    """IQM [95% CI] over seeds of train success, test success and the gap, per task, agent, variant and
    episode length (the rows of :func:`success_by_episode_length`)."""
    missing = [column for column in COLUMNS if column not in df.columns]
    if missing:
        raise ValueError(f"df lacks the columns {missing}; build it with success_by_episode_length()")
    per_seed = df.pivot_table(index=[*KEYS, "seed"], columns="split", values="success").reset_index()
    per_seed["gap"] = per_seed["train"] - per_seed["test"]
    tidy = per_seed.melt(id_vars=[*KEYS, "seed"], value_vars=["train", "test", "gap"], var_name="split")
    summary = summarize(tidy, by=[*KEYS, "split"], reps=reps)
    summary["cell"] = summary.apply(format_interval, axis=1)
    table = summary.pivot(index=list(KEYS), columns="split", values="cell").reset_index()
    seeds = summary[summary["split"] == "gap"].set_index(list(KEYS))["n_seeds"]
    table["seeds"] = seeds.reindex(pd.MultiIndex.from_frame(table[list(KEYS)])).to_numpy()
    return table[[*KEYS, "train", "test", "gap", "seeds"]].sort_values(list(KEYS), ignore_index=True)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m analysis.horizon", description=__doc__.splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("paths", type=Path, nargs="+", help="run directories or roots holding runs")
    parser.add_argument("--out", type=Path, required=True, help="CSV of the per-run rows")
    parser.add_argument("--lengths", type=int, nargs="+", default=list(DEFAULT_LENGTHS),
                        help="episode lengths (steps) to evaluate")
    parser.add_argument("--episodes", type=int, default=DEFAULT_EPISODES, help="episodes per split")
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED, help="seed of the episodes (the records')")
    args = parser.parse_args(argv)
    try:
        df = success_by_episode_length(args.paths, args.lengths, args.episodes, args.seed)
    except (FileNotFoundError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    args.out.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(args.out, index=False)
    print(episode_length_table(df).to_string(index=False))
    print(f"{len(df)} row(s) written to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
