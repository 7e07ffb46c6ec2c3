"""Issue 29's tables: success per critic size, next to the critic's parameter count, and the bf16 check.

The small side is a sweep's default-variant records (``few_to_many_cpu``'s small critics), the larger
sizes the variants of ``zoo_configs/sweeps/scaling_few_to_many_cpu.yml`` that name them (``middle``,
``big``); a run's size is its variant, or its critic label for the default variant, read from its
:class:`analysis.runs.RunKey` (never from a folder name).

- :func:`sized_runs`: the runs with their size and parameter count (what learning curves per size draw);
- :func:`size_summary`: final IQM [95% CI] per (task, agent, size, split), with the parameter count;
- :func:`scaling_table`: that summary laid out one row per (agent, size), with the hours a run cost;
- :func:`scale_against_td_mc`: the paper's comparison, "scale narrows the gap more than TD vs MC": the
  big-minus-small change per agent beside the TD-minus-MC difference per family and size, with CIs;
- :func:`precision_check`: fp32 against bf16 per seed and IQM, and whether the difference is within
  seed noise.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterable, Mapping
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from analysis.records import RECORD_FILE, training_cost
from analysis.runs import final_values, load_runs, read_analysis_config, run_key, seed_values
from analysis.stats import DEFAULT_REPS, DEFAULT_SEED, interval_cells, iqm, iqm_difference_ci, summarize
from sb3_stitch.experiment import build_model, request_from_config
from sb3_stitch.runs import DEFAULT_VARIANT

SPLITS = ("train", "test", "gap")
PRECISIONS = {"check_fp32": "fp32", "check_bf16": "bf16"}  # the bf16 check's variants, by precision
# The agents the paper pairs as one method's TD and MC versions, by family.
TD_MC_PAIRS = {"DQN": ("gcdqn_td", "gcdqn_mc"), "C-learning": ("clearning_td", "clearning_mc")}
SMALL, BIG = "small", "big"
# The config keys that decide a critic's shape: its algorithm, task (the input and output sizes) and
# hyperparameters; conf is what request_from_config needs to read them.
SHAPE_KEYS = ("algo_name", "task", "hyperparams", "conf")


def critic_parameters(config: Mapping[str, Any]) -> int:
    """The number of parameters a run's critic trains (its ensemble's, every network the optimizer steps).

    The model is built from the run's ``config.yml`` as training built it, on one env; built once per
    shape (:data:`SHAPE_KEYS`), so the seeds of a size cost one build.
    """
    return _count_parameters(json.dumps({key: config[key] for key in SHAPE_KEYS}, sort_keys=True))


@lru_cache(maxsize=None)
def _count_parameters(shape: str) -> int:
    config = json.loads(shape)
    request = request_from_config({**config, "n_envs": 1, "n_timesteps": 1, "seed": 0})
    hyperparams = dict(request.hyperparams)
    # The count does not depend on the precision, and fp32 builds on any CPU (bf16 needs AVX512-BF16).
    hyperparams["policy_kwargs"] = {**hyperparams.get("policy_kwargs", {}), "precision": "fp32"}
    model = build_model(dataclasses.replace(request, hyperparams=hyperparams), "cpu")
    return sum(p.numel() for group in model.policy.optimizer.param_groups for p in group["params"])


def sized_runs(records: str | Path | Iterable[str | Path]) -> pd.DataFrame:
    """:func:`analysis.runs.load_runs` of ``records`` with ``algo`` the plain algorithm, ``critic`` the
    run's size (variant, or critic label for the default variant), its ``parameters`` and
    ``train_hours``, what its training cost."""
    df = load_runs(records)
    keys = {run_dir: run_key(run_dir) for run_dir in df["run_dir"].unique()}
    size = {run_dir: key.critic if key.variant == DEFAULT_VARIANT else key.variant
            for run_dir, key in keys.items()}
    parameters = {run_dir: critic_parameters(read_analysis_config(run_dir)) for run_dir in keys}
    return df.assign(algo=df["run_dir"].map(lambda d: keys[d].algo), critic=df["run_dir"].map(size),
                     parameters=df["run_dir"].map(parameters),
                     train_hours=df["run_dir"].map({run_dir: _training_hours(run_dir) for run_dir in keys}))


def _training_hours(run_dir: str | Path) -> float:
    """The training's wall time in hours: a record's ``record.json``, a run directory's own log
    (:func:`analysis.records.training_cost`), NaN for a record exported before the cost was kept."""
    path = Path(run_dir) / RECORD_FILE
    training = json.loads(path.read_text()).get("training") if path.is_file() else training_cost(run_dir)
    return training["wall_s"] / 3600 if training else float("nan")


def size_summary(df: pd.DataFrame, reps: int = DEFAULT_REPS, seed: int = DEFAULT_SEED) -> pd.DataFrame:
    """Final success per (task, agent, size, split) of :func:`sized_runs` ``df``: IQM, 95% stratified
    bootstrap CI, seeds, parameters.

    Rows come per agent in order of parameter count, so a table or curve reads from small to big. Each
    size is one shape: seeds of a size whose critics differ are refused, as they could not share a point
    of the capacity curve.
    """
    success = final_values(df[(df["metric"] == "success") & df["split"].isin(SPLITS)])
    shapes = success.groupby(["task", "algo", "critic"])["parameters"].nunique()
    if (shapes > 1).any():
        task, algo, critic = shapes[shapes > 1].index[0]
        raise ValueError(f"{algo} on {task}: the runs of size {critic!r} have critics of "
                         f"{shapes.max()} different parameter counts")
    summary = summarize(success, reps=reps, seed=seed)
    counts = success.groupby(["task", "algo", "critic"])["parameters"].first()
    summary = summary.join(counts, on=["task", "algo", "critic"])
    return summary.sort_values(["task", "algo", "parameters", "split"], kind="stable").reset_index(drop=True)


def scaling_table(summary: pd.DataFrame, hours: pd.DataFrame | None = None) -> pd.DataFrame:
    """:func:`size_summary` as a table: one row per (task, agent, size), from small to big, with the
    parameter count, train, test and gap as IQM [95% CI], and the seeds; given the :func:`sized_runs`
    table as ``hours``, also the median wall time of a run, over the runs whose cost is known (NaN where
    none is: records that predate it)."""
    keys = ["task", "algo", "critic"]
    cells = interval_cells(summary, keys)[list(SPLITS)]
    rows = summary.groupby(keys).agg(parameters=("parameters", "first"), n_seeds=("n_seeds", "min"))
    table = rows.join(cells).reset_index()
    if hours is not None:
        per_run = hours.drop_duplicates("run_dir").groupby(keys)["train_hours"].median()
        table = table.join(per_run.rename("hours per run"), on=keys)
    table = table.sort_values(["task", "algo", "parameters"], kind="stable").reset_index(drop=True)
    return table[["task", "algo", "critic", "parameters", *SPLITS, "n_seeds",
                  *(["hours per run"] if hours is not None else [])]]


def scale_against_td_mc(df: pd.DataFrame, splits: Iterable[str] = ("test", "gap"), reps: int = DEFAULT_REPS,
                        seed: int = DEFAULT_SEED) -> pd.DataFrame:
    """The two effects the paper compares, on the same scale: what a bigger critic changes, and what TD
    instead of MC changes.

    Rows of two kinds per (task, split): ``big - small``, IQM(big) - IQM(small) of one agent (every
    agent with both sizes), and ``TD - MC``, IQM(TD) - IQM(MC) of one family of :data:`TD_MC_PAIRS` at
    one size (every size both of its agents have). Each difference comes with the 95% bootstrap CI of
    :func:`analysis.stats.iqm_difference_ci` (seeds resampled per group) and both groups' seed counts.
    "Scale narrows the gap more than TD vs MC does" reads off the ``gap`` rows: the ``big - small``
    differences below zero and larger in size than the ``TD - MC`` ones, with CIs that do not overlap
    (a conservative reading rule, not a test: the two kinds of rows share groups). Missing values are
    dropped per group, as :func:`analysis.stats.summarize` drops them.

    Parameters
    ----------
    df : pandas.DataFrame
        :func:`sized_runs` of the records of both sizes.
    """
    splits = list(splits)
    final = final_values(df[(df["metric"] == "success") & df["split"].isin(splits)])
    values = seed_values(final, ["task", "algo", "critic", "split"])
    comparisons = [("big - small", algo, "", (task, algo, BIG, split), (task, algo, SMALL, split))
                   for task, algo in sorted({(task, algo) for task, algo, _, _ in values})
                   for split in splits]
    comparisons += [("TD - MC", family, size, (task, td, size, split), (task, mc, size, split))
                    for family, (td, mc) in TD_MC_PAIRS.items()
                    for task, size in sorted({(task, critic) for task, _, critic, _ in values})
                    for split in splits]
    rows = []
    for comparison, subject, size, first, second in comparisons:
        if first not in values or second not in values:
            continue
        difference, low, high = iqm_difference_ci(values[first], values[second], reps, seed)
        rows.append({"task": first[0], "split": first[3], "comparison": comparison, "subject": subject,
                     "critic": size, "difference": difference, "ci_low": low, "ci_high": high,
                     "n_seeds": f"{len(values[first])} / {len(values[second])}"})
    columns = ["task", "split", "comparison", "subject", "critic", "difference", "ci_low", "ci_high",
               "n_seeds"]
    table = pd.DataFrame(rows, columns=columns)
    table["split"] = pd.Categorical(table["split"], categories=splits)
    return table.sort_values(["task", "split"], kind="stable").reset_index(drop=True)


def precision_check(records: str | Path | Iterable[str | Path]) -> pd.DataFrame:
    """fp32 against bf16 (the variants of :data:`PRECISIONS`), per (task, agent, split).

    Columns: final success per seed and precision (``fp32 seed 0``, ...), each precision's IQM, the
    difference (bf16 - fp32), the seed noise (the widest spread, max - min, among one precision's
    seeds) and ``within seed noise``: whether the difference is at most that spread. With two seeds per
    precision no bootstrap CI is meaningful; the spread between seeds trained alike is the yardstick.
    """
    df = load_runs(records)
    keys = {run_dir: run_key(run_dir) for run_dir in df["run_dir"].unique()}
    unknown = sorted({key.variant for key in keys.values()} - set(PRECISIONS))
    if unknown:
        raise ValueError(f"the bf16 check reads the variants {sorted(PRECISIONS)} only, got {unknown}")
    df = df.assign(algo=df["run_dir"].map(lambda d: keys[d].algo),
                   precision=df["variant"].map(PRECISIONS))
    final = final_values(df[(df["metric"] == "success") & df["split"].isin(("train", "test"))])
    final = final.assign(split=pd.Categorical(final["split"], categories=["train", "test"]))  # train first
    rows = []
    for (task, algo, split), group in final.groupby(["task", "algo", "split"], sort=True, observed=True):
        row: dict[str, Any] = {"task": task, "algo": algo, "split": split}
        values = {precision: group[group["precision"] == precision].sort_values("seed")
                  for precision in PRECISIONS.values()}
        for precision, runs in values.items():
            if runs.empty:
                raise ValueError(f"{algo} on {task}: no {precision} run; the check needs both precisions")
            row.update({f"{precision} seed {s}": v for s, v in zip(runs["seed"], runs["value"])})
        row.update({f"{precision} IQM": iqm(runs["value"].to_numpy()) for precision, runs in values.items()})
        row["difference"] = row["bf16 IQM"] - row["fp32 IQM"]
        row["seed noise"] = max(float(np.ptp(runs["value"].to_numpy())) for runs in values.values())
        row["within seed noise"] = bool(abs(row["difference"]) <= row["seed noise"])
        rows.append(row)
    return pd.DataFrame(rows)
