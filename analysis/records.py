"""Compact run records: what a finished run leaves behind for the results, without models or buffers.

A run directory holds megabytes to gigabytes (``model.zip``, checkpoints with replay buffers, the
support index, tensorboard events). The results of docs/results.md need far less, and must survive a
fresh machine, so they are committed as records: per run, a folder with

- ``config.yml``, ``evaluations.csv`` and ``run_state.json``, copied unchanged (so a record is a run
  directory without a model, and :func:`analysis.runs.load_runs` reads it as one), except an offline
  run's dataset path: an absolute path on the machine that trained it, so the record keeps the
  dataset's metadata beside it (task, kind, epsilon, seed, planner version), which names it, and a
  null path (:func:`portable_config`);
- ``record.json``: figures measured once, at export time, from the model and the training support:
  greedy success per split and the share of greedy failures stuck in a loop, the support's size and
  coverage, the closed / open label of the test split, the off-support statistics of the test
  rollouts, and per split the rank correlation of the critic's values with the exact optimal distance
  (:func:`critic_probe`, the ground truth only the planner gives), and what the training cost
  (:func:`training_cost`, from ``progress.csv``, which is not copied);
- ``episodes.csv``: one row per rolled-out episode (split, success, off-support fraction, first step
  off support, first solved step, optimal solution length), for the off-support and length figures;
- ``examples.npz`` (runs evaluated on the test split): a few whole test episodes, the first of each
  kind of :data:`analysis.measures.EXAMPLE_KINDS`, for pictures of what an agent did off support.

``python -m analysis.records RUN_ROOT --out docs/results/<experiment>`` exports every complete run
under ``RUN_ROOT``, keeping its path below the root.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from functools import partial
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from tqdm import tqdm

from analysis.measures import (EXAMPLE_FIELDS, OffSupport, closed_vs_open, coverage, critic_rank_correlation,
                               episode_table, example_episodes, failures_looping, left_while_solving,
                               off_support, visited_pairs)
from analysis.planner import optimal_lengths, optimal_lengths_from
from analysis.playback import TrainedRun
from analysis.runs import RUN_KEYS, complete_run_dirs, find_run_dirs, incomplete_runs, run_key
from sb3_stitch.common.rollouts import Rollouts, rollout
from sb3_stitch.common.support import SupportIndex
from sb3_stitch.layout import CONFIG_FILE, EVALUATIONS_FILE, PROGRESS_FILE, RUN_STATE_FILE, SUPPORT_FILE
from sb3_stitch.runs import read_run_config, write_config

RECORD_FILE = "record.json"
EPISODES_FILE = "episodes.csv"
EXAMPLES_FILE = "examples.npz"
COPIED_FILES = (CONFIG_FILE, EVALUATIONS_FILE, RUN_STATE_FILE)
DEFAULT_EPISODES = 200  # per split, as the training-time evaluation of the results
DEFAULT_SEED = 20_000  # a layout stream that neither training (seed) nor its evaluation (seed + 10,000) uses
PROBE_PAIRS = 500  # (state, goal) pairs per split where the critic meets the exact distance
NO_VALUE_FUNCTION = ("no value function: GCBC's logits are the cloned policy's action log-probabilities, "
                     "which rank actions in one state, not states by their distance to the goal (or a "
                     "scripted policy without a critic)")


def critic_probe(run: TrainedRun, played: dict[str, Rollouts], n_pairs: int = PROBE_PAIRS,
                 seed: int = DEFAULT_SEED) -> dict[str, float | None]:
    """Per split, the Spearman rank correlation of the critic's values with minus the exact optimal
    distance, on up to ``n_pairs`` (state, goal) pairs of the split's rollouts
    (:func:`~analysis.measures.visited_pairs`); None for an agent without a value function.

    It asks whether a critic orders the test pairs it never trained on as well as the train pairs,
    apart from whether its policy then succeeds; a constant distance (every pair solved) gives NaN.
    """
    probe: dict[str, float | None] = {}
    for split, rollouts in played.items():
        states, goals = visited_pairs(rollouts, n_pairs, seed)
        values = run.critic_values(states, goals)
        probe[split] = (None if values is None
                        else _rank_correlation(values, optimal_lengths_from(states, goals)))
    return probe


def _rank_correlation(values: np.ndarray, distances: np.ndarray) -> float:
    """:func:`~analysis.measures.critic_rank_correlation`, NaN where it is undefined (a constant)."""
    if len(values) < 2 or np.ptp(distances) == 0 or np.ptp(values) == 0:
        return float("nan")
    return critic_rank_correlation(values, distances)


def measure_run(run_dir: str | Path, n_episodes: int = DEFAULT_EPISODES, seed: int = DEFAULT_SEED
                ) -> tuple[dict[str, Any], pd.DataFrame, dict[str, np.ndarray] | None]:
    """The record figures of one run (``record.json``), its per-episode table (``episodes.csv``) and its
    example test episodes (``examples.npz``; None when the run has no test split).

    Boltzmann rollouts (the paper's metric) give the per-episode table and the off-support figures;
    greedy rollouts (``deterministic=True``, the same layouts) give greedy success and the share of
    greedy failures stuck in a loop (:func:`~analysis.measures.failures_looping`). Both are
    :meth:`~analysis.playback.TrainedRun.roll_out`'s: only the splits the run evaluated during training
    are measured, so a tuning run's record never sees the test split.
    """
    run = TrainedRun.load(run_dir)
    support = SupportIndex.load(run.run_dir / SUPPORT_FILE)
    sampled = run.roll_out(n_episodes, seed)
    greedy = run.roll_out(n_episodes, seed, play=partial(rollout, deterministic=True))
    probe = critic_probe(run, sampled, seed=seed)
    episodes, per_split, closed, examples = [], {}, None, None
    for split, rollouts in sampled.items():
        off = off_support(rollouts, support)
        per_split[split] = {**_split_figures(rollouts, greedy[split], off),
                            "critic_rank_correlation": probe[split]}
        episodes.append(episode_table(split, rollouts, off, optimal_lengths(rollouts.init_grids)))
        if split == "test":
            closed = closed_vs_open(rollouts.init_grids, support)
            examples = example_episodes(rollouts, off)
    covered = coverage(support, run.task.config("train"))
    record = {
        "run": {key: run.config.get(key) for key in ("algo", "task_id", "variant", "seed", "n_timesteps")},
        "episodes_per_split": n_episodes, "seed": seed,
        "support": {"n_states": len(support), "coverage": covered.fraction,
                    "n_reachable": covered.n_reachable},
        "test_setup": None if closed is None else {"label": closed.label,
                                                   "closed_fraction": closed.closed_fraction},
        "critic_probe": {"pairs_per_split": PROBE_PAIRS,
                         "values": "max_a Q(s, a, g)" if run.has_value_function else None,
                         "why_none": None if run.has_value_function else NO_VALUE_FUNCTION},
        "training": training_cost(run.run_dir),
        "splits": per_split,
    }
    return _json_ready(record), pd.concat(episodes, ignore_index=True), examples


def training_cost(run_dir: str | Path) -> dict[str, float | int | None] | None:
    """Wall-clock seconds the run's kept training took, from SB3's ``time/time_elapsed`` in ``progress.csv``.

    Each process (a start or a resume) logs its own elapsed time from 0, and a resume cuts the log back
    to its checkpoint, so the sum of every process's last kept reading is what the run's work cost from
    its first rollout to its last logged one (evaluations included; a killed process's time after its
    last checkpoint is not counted: it is not part of the run, and a run that nobody stops does not pay
    it). Rows are assigned to processes by ``time/process_start``
    (:meth:`~sb3_stitch.common.off_policy.GoalConditionedAlgorithm.dump_logs`); logs written before
    that column by where the elapsed time drops. ``processes`` is the number of processes with kept
    rows; ``timesteps`` the run's clock at its end (SB3's ``num_timesteps``: env steps online, gradient
    updates offline) and ``timesteps_per_s`` that over the wall time (None for a run too short to
    time). None when the run left no timed row (a run made before progress logs, or a record).
    """
    path = Path(run_dir) / PROGRESS_FILE
    if not path.is_file() or path.stat().st_size == 0:
        return None
    columns = ("time/time_elapsed", "time/total_timesteps", "time/process_start")
    progress = pd.read_csv(path, usecols=lambda name: name in columns)
    if any(column not in progress for column in columns[:2]):
        return None
    timed = progress.dropna(subset=["time/time_elapsed"])
    if timed.empty:
        return None
    elapsed = timed["time/time_elapsed"].to_numpy(dtype=float)
    if "time/process_start" in timed and timed["time/process_start"].notna().all():
        new_process = np.diff(timed["time/process_start"].to_numpy()) != 0
    else:
        new_process = np.diff(elapsed) < 0
    ends = np.append(np.flatnonzero(new_process), elapsed.size - 1)  # each process's last kept row
    wall = float(elapsed[ends].sum())
    steps = int(progress["time/total_timesteps"].max())
    return {"wall_s": wall, "processes": int(ends.size), "timesteps": steps,
            "timesteps_per_s": steps / wall if wall > 0 else None}


def _split_figures(rollouts: Rollouts, greedy: Rollouts, off: OffSupport) -> dict[str, float]:
    """One split's record figures from its Boltzmann rollouts, their off-support statistics and the
    greedy rollouts of the same layouts."""
    return {
        "success": float(rollouts.success.mean()),
        "left_support": float((~off.stayed).mean()),
        "off_support_fraction": float(off.off_fraction.mean()),
        "success_stayed": off.success_stayed, "success_left": off.success_left,
        "greedy_success": float(greedy.success.mean()),
        "greedy_failures_looping": failures_looping(greedy),
    }


def _json_ready(value: Any) -> Any:
    """``value`` with numpy scalars as Python numbers and NaN as None (JSON has no NaN)."""
    if isinstance(value, dict):
        return {key: _json_ready(item) for key, item in value.items()}
    if isinstance(value, (float, np.floating)):
        return None if np.isnan(value) else float(value)
    if isinstance(value, np.integer):
        return int(value)
    return value


def portable_config(config: dict[str, Any]) -> dict[str, Any]:
    """``config`` as a record keeps it: an offline run's dataset without its absolute path (the
    metadata beside it, from the dataset's own, says which dataset it was and how to make it again)."""
    dataset = config.get("dataset")
    if not dataset or dataset.get("path") is None or not Path(dataset["path"]).is_absolute():
        return config
    return {**config, "dataset": {**dataset, "path": None}}


def export_record(run_dir: str | Path, record_dir: str | Path, n_episodes: int = DEFAULT_EPISODES,
                  seed: int = DEFAULT_SEED) -> Path:
    """Write the record of the complete run ``run_dir`` into ``record_dir`` (replacing an older one)."""
    run_dir, record_dir = Path(run_dir), Path(record_dir)
    status = dict(incomplete_runs([run_dir]))
    if run_dir in status:
        raise ValueError(f"{run_dir} is {status[run_dir]}: only complete runs are recorded")
    record, episodes, examples = measure_run(run_dir, n_episodes, seed)
    if record_dir.exists():
        shutil.rmtree(record_dir)
    record_dir.mkdir(parents=True)
    for name in COPIED_FILES:
        shutil.copy2(run_dir / name, record_dir / name)
    config = read_run_config(run_dir)
    portable = portable_config(config)
    if portable != config:
        write_config(record_dir, portable)
    (record_dir / RECORD_FILE).write_text(json.dumps(record, indent=1) + "\n")
    episodes.to_csv(record_dir / EPISODES_FILE, index=False)
    if examples is not None:
        np.savez_compressed(record_dir / EXAMPLES_FILE, **examples)
    return record_dir


def export_records(root: str | Path, out: str | Path, n_episodes: int = DEFAULT_EPISODES,
                   seed: int = DEFAULT_SEED, skip_existing: bool = False) -> list[Path]:
    """Record every complete run under ``root`` into ``out``, keeping its path below ``root``.

    Incomplete runs are listed on stderr and left out; ``skip_existing`` keeps records already written
    (a sweep's records can be exported as its runs finish).
    """
    root, out = Path(root), Path(out)
    written = []
    for run_dir in tqdm(complete_run_dirs(root, "not recorded"), desc="records", unit="run"):
        target = out / run_dir.relative_to(root)
        if skip_existing and (target / RECORD_FILE).is_file():
            continue
        written.append(export_record(run_dir, target, n_episodes, seed))
    return written


def _check_current(record_dir: Path, fields: Iterable[str], required: Iterable[str]) -> None:
    """Refuse a record exported before ``required`` fields were measured, rather than fail on a KeyError."""
    missing = sorted(set(required) - set(fields))
    if missing:
        raise ValueError(f"{record_dir} lacks {missing}: it was exported by an older version; re-export it "
                         f"from its run with python -m analysis.records")


def _record_dirs(paths: str | Path | Sequence[str | Path]) -> list[Path]:
    """The record folders under ``paths``, each checked to hold ``record.json`` and ``episodes.csv``."""
    record_dirs = find_run_dirs(paths)
    for record_dir in record_dirs:
        for name in (RECORD_FILE, EPISODES_FILE):
            if not (record_dir / name).is_file():
                raise FileNotFoundError(f"{record_dir} is not a record: missing {record_dir / name} "
                                        f"(export it with python -m analysis.records)")
    return record_dirs


def load_records(paths: str | Path | Sequence[str | Path]) -> pd.DataFrame:
    """The ``record.json`` figures of every record under ``paths``: one row per (record, split).

    Columns: the run's identity (:meth:`analysis.runs.RunKey.columns`, as :func:`analysis.runs.load_runs`
    has it: ``algo`` is the agent shown, e.g. ``crl[dot]`` for a named variant), ``split``, the per-split
    figures, the support's size and coverage, the test set-up's label and closed fraction, the training's
    wall time ``train_wall_s`` (NaN for records exported before it was kept) and ``record_dir``.
    """
    rows = []
    for record_dir in _record_dirs(paths):
        record = json.loads((record_dir / RECORD_FILE).read_text())
        identity, setup = run_key(record_dir).columns(), record["test_setup"] or {}
        for split, figures in record["splits"].items():
            _check_current(record_dir, figures, ("greedy_success", "greedy_failures_looping"))
            rows.append({**identity, "split": split, **figures,
                         "support_states": record["support"]["n_states"],
                         "support_coverage": record["support"]["coverage"],
                         "test_label": setup.get("label"),
                         "test_closed_fraction": setup.get("closed_fraction"),
                         "train_wall_s": (record.get("training") or {}).get("wall_s", np.nan),
                         "record_dir": str(record_dir)})
    table = pd.DataFrame(rows)
    if "critic_rank_correlation" not in table:  # every record exported before the critic probe
        table["critic_rank_correlation"] = np.nan
    return table.astype({"success_stayed": float, "success_left": float, "greedy_failures_looping": float,
                         "critic_rank_correlation": float, "train_wall_s": float})


def load_episodes(paths: str | Path | Sequence[str | Path]) -> pd.DataFrame:
    """The ``episodes.csv`` rows of every record under ``paths``, with the run's identity.

    Columns: the run's identity (as :func:`load_records` has it), then the episode columns
    (:func:`analysis.measures.episode_table`), ``left_support`` (the episode visited a state off the
    training support) and ``left_before_solved`` (:func:`~analysis.measures.left_while_solving`).
    """
    tables = []
    for record_dir in _record_dirs(paths):
        episodes = pd.read_csv(record_dir / EPISODES_FILE)
        _check_current(record_dir, episodes.columns, ("first_off_step", "first_success_step"))
        left_before_solved = left_while_solving(episodes["first_off_step"], episodes["first_success_step"])
        tables.append(episodes.assign(**run_key(record_dir).columns(),
                                      left_support=episodes["first_off_step"] >= 0,
                                      left_before_solved=left_before_solved))
    table = pd.concat(tables, ignore_index=True)
    return table[[*RUN_KEYS, *(column for column in table.columns if column not in RUN_KEYS)]]


def load_examples(paths: str | Path | Sequence[str | Path]) -> pd.DataFrame:
    """The ``examples.npz`` episodes of every record under ``paths``: one row per example.

    Columns: the run's identity (as :func:`load_records` labels it), then the example's fields
    (:func:`analysis.measures.example_episodes`); ``states``, ``on_support`` and ``targets`` hold one
    array per row. Every record must have been exported with its test split by this version.
    """
    rows = []
    for record_dir in _record_dirs(paths):
        path = record_dir / EXAMPLES_FILE
        if not path.is_file():
            raise FileNotFoundError(f"{record_dir} lacks {EXAMPLES_FILE}: it was exported by an older "
                                    f"version or without the test split; re-export it from its run with "
                                    f"python -m analysis.records")
        identity = run_key(record_dir).columns()
        with np.load(path) as examples:
            fields = {key: examples[key] for key in examples.files}
        for i in range(len(fields["kind"])):
            rows.append({**identity, **{key: value[i] for key, value in fields.items()}})
    return pd.DataFrame(rows, columns=[*RUN_KEYS, *EXAMPLE_FIELDS]).astype({"kind": str})


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m analysis.records", description=__doc__.splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("root", type=Path, help="root of run directories (e.g. a sweep's --out)")
    parser.add_argument("--out", type=Path, required=True,
                        help="root of the records (e.g. docs/results/<name>)")
    parser.add_argument("--episodes", type=int, default=DEFAULT_EPISODES, help="rollout episodes per split")
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED, help="seed of the rollouts")
    parser.add_argument("--skip-existing", action="store_true", help="keep records already written")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be a positive integer, got {args.episodes}")
    try:
        written = export_records(args.root, args.out, args.episodes, args.seed, args.skip_existing)
    except (FileNotFoundError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(f"{len(written)} record(s) written under {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
