"""Success with more time per episode: how much of a generalization gap goes with the time limit?

Quarters' test tasks take longer than its training tasks (half as long again with 3-4 boxes) while every
episode ends at the same step, so a test split can fail for lack of time alone. The policy sees no
clock, so the same model can be run on the same start states (the record's) with a longer time limit.
A gap that closes with time was the time limit's; one that stays is a failure to solve the test tasks
that time does not mend (to stitch, or to train enough).

Run: ``python -m analysis.horizon RUN_DIR_OR_ROOT... --out CSV [--lengths 100 200 400]``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path

import pandas as pd
from tqdm import tqdm

from analysis.playback import TrainedRun
from analysis.records import DEFAULT_EPISODES, DEFAULT_SEED
from analysis.runs import complete_run_dirs
from analysis.stats import DEFAULT_REPS, interval_cells, summarize
from envs import SPLITS
from envs.validation import check_positive_int
from sb3_stitch.argtypes import positive_int

DEFAULT_LENGTHS = (100, 200, 400)
KEYS = ("algo", "task", "variant", "episode_length")
COLUMNS = (*KEYS, "seed", "split", "success")


def success_by_episode_length(paths: str | Path | Iterable[str | Path],
                              lengths: Sequence[int] = DEFAULT_LENGTHS, n_episodes: int = DEFAULT_EPISODES,
                              seed: int = DEFAULT_SEED) -> pd.DataFrame:
    """Sampled-policy success of every complete run under ``paths`` at each episode length.

    The episodes are :meth:`analysis.playback.TrainedRun.roll_out`'s at each length: with the defaults the
    record's episodes (:func:`analysis.records.measure_run`), so the rows at the task's own length repeat
    the record's success, on the splits the run evaluated; incomplete runs are listed on stderr.

    Returns
    -------
    pandas.DataFrame
        One row per run, length and split: :data:`COLUMNS`.
    """
    check_positive_int(n_episodes=n_episodes)
    if not lengths:
        raise ValueError("lengths must name at least one episode length")
    for length in lengths:
        check_positive_int(episode_length=length)
    rows = []
    for run_dir in tqdm(complete_run_dirs(paths, "left out"), desc="episode lengths", unit="run"):
        run = TrainedRun.load(run_dir)
        identity = run.key.columns()
        for length in lengths:
            for split, episodes in run.roll_out(n_episodes, seed, episode_length=length).items():
                rows.append({**identity, "episode_length": length, "split": split,
                             "success": float(episodes.success.mean())})
    return pd.DataFrame(rows, columns=list(COLUMNS))


def episode_length_table(df: pd.DataFrame, reps: int = DEFAULT_REPS) -> pd.DataFrame:
    """IQM [95% CI] over seeds of train success, test success and the gap, per agent, task, variant and
    episode length (the rows of :func:`success_by_episode_length`).

    The gap is taken per seed, so every run needs both splits; two rows of one run and split (two
    critic sizes, a probe passed with its sweep) would be averaged into one seed, and are refused.
    """
    missing = [column for column in COLUMNS if column not in df.columns]
    if missing:
        raise ValueError(f"df lacks the columns {missing}; build it with success_by_episode_length()")
    run = [*KEYS, "seed"]
    twice = df[df.duplicated([*run, "split"], keep=False)]
    if not twice.empty:
        raise ValueError(f"df has several rows of one run and split, e.g. {twice.iloc[0][run].to_dict()}: "
                         "pass one critic size and one copy of each run")
    per_seed = df.pivot(index=run, columns="split", values="success")
    lacking = [split for split in SPLITS if split not in per_seed.columns or per_seed[split].isna().any()]
    if lacking:
        raise ValueError(f"every run needs both splits for its gap; some lack {lacking} (a tuning run?)")
    per_seed = per_seed.assign(gap=per_seed["train"] - per_seed["test"]).reset_index()
    tidy = per_seed.melt(id_vars=run, value_vars=["train", "test", "gap"], var_name="split")
    summary = summarize(tidy, by=[*KEYS, "split"], reps=reps)
    table = interval_cells(summary, KEYS)[["train", "test", "gap"]]
    table["seeds"] = summary[summary["split"] == "gap"].set_index(list(KEYS))["n_seeds"]
    return table.reset_index()


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m analysis.horizon", description=__doc__.splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("paths", type=Path, nargs="+", help="run directories or roots holding runs")
    parser.add_argument("--out", type=Path, required=True, help="CSV of the per-run rows")
    parser.add_argument("--lengths", type=positive_int, nargs="+", default=list(DEFAULT_LENGTHS),
                        help="episode lengths (steps) to play")
    parser.add_argument("--episodes", type=positive_int, default=DEFAULT_EPISODES,
                        help="episodes per split (the records')")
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
