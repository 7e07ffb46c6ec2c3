"""The tables of docs/results.md, computed from committed run records (:mod:`analysis.records`) alone.

- :func:`tuning_table`: a tuning study (train split only), one row per (agent, setting), with the
  setting each agent keeps;
- :func:`experiment_table`: an experiment's final IQM [95% CI] per agent on train, test and the gap,
  greedy success next to it, and whether the training curve had stopped rising;
- :func:`support_table`: where test rollouts leave the training support, per task and agent, and how
  that splits successes from failures; :func:`first_failures`: the example failure drawn for each;
- :func:`length_table`: the train/test gap next to the gap left at equal optimal solution lengths
  (whether test tasks fail because they are longer);
- :func:`offline_table`: offline runs (issue 32) per task, dataset kind and agent: success on train,
  test and the gap, and how each critic orders the states of either split against the exact distance;
- :func:`choose_settings`: each agent's choice over one or more tuning studies, from which the
  committed ``zoo_configs/cpu/tuned*/`` files are written (``docs/write_tuned_configs.py``; the page's
  own machinery, which studies and how its blocks are spliced in, is ``docs/results_page.py``).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pandas as pd

from analysis.records import load_episodes, load_records
from analysis.runs import (RunKey, final_values, find_run_dirs, load_runs, read_analysis_config,
                           retained_values, run_key)
from analysis.stats import (DEFAULT_REPS, DEFAULT_SEED, format_interval, interval_cells, iqm, iqm_ci,
                            summarize)

# A training curve counts as converged when its IQM at the end is at most this much above its IQM at
# the evaluation closest to 80% of the budget (the protocol: "no longer rising over the last 20%").
CONVERGENCE_TOLERANCE = 0.02
CONVERGENCE_POINT = 0.8
# A curve whose IQM never exceeds this is "never learned" rather than converged: the budget rule says
# nothing about a curve flat at zero.
NEVER_LEARNED = 0.02


def tuning_table(records: str | Path | Iterable[str | Path]) -> pd.DataFrame:
    """One row per tuning trial: final train success, its mean over evaluations, and the choice.

    Each agent keeps the setting with the highest final train success; ties go to the higher mean over
    the evaluations (the faster learner), then to the first setting in the table. Only the train split
    exists in a tuning record, so the test split cannot influence the choice.
    """
    df = load_runs(records)
    if (df["split"] != "train").any():
        raise ValueError("tuning records must hold the train split only (train --eval-splits train); found "
                         f"splits {sorted(df['split'].unique())}")
    success = df[df["metric"] == "success"]
    rows = []
    for _, run in success.groupby("run_dir", sort=False):
        run = run.sort_values("timesteps")
        key = run_key(run["run_dir"].iloc[0])
        rows.append({"agent": key.algo, "setting": key.variant,
                     "final_train_success": run["value"].iloc[-1], "mean_train_success": run["value"].mean(),
                     "timesteps": int(run["timesteps"].iloc[-1])})
    table = pd.DataFrame(rows).sort_values(["agent", "setting"], kind="stable").reset_index(drop=True)
    runs = table.groupby(["agent", "setting"]).size()
    if (runs > 1).any():
        (agent, setting), count = next(iter(runs[runs > 1].items()))
        raise ValueError(f"a tuning study scores one seed per trial (the table has one row per trial); "
                         f"{agent}[{setting}] has {count} seeds")
    trials = table.groupby("agent").size()
    if trials.nunique() > 1:
        raise ValueError(f"agents must have the same number of trials (equal tuning effort); found "
                         f"{trials.to_dict()} (an incomplete trial is left out: finish it with --resume)")
    order = table.sort_values(["final_train_success", "mean_train_success"], ascending=False, kind="stable")
    chosen = order.groupby("agent", sort=False).head(1).index
    return table.assign(chosen=table.index.isin(chosen))


def converged(df: pd.DataFrame) -> pd.DataFrame:
    """Per (task, agent): train-success IQM at 80% of the budget and at the end; has it stopped rising?

    ``converged`` is ``"yes"`` or ``"no"`` by the protocol's rule, or ``"never learned"`` when the IQM
    stayed at most :data:`NEVER_LEARNED` at every evaluation. Only the IQM over seeds at each evaluation
    is needed, so no bootstrap is drawn.
    """
    train = df[(df["split"] == "train") & (df["metric"] == "success")]
    curves = train.groupby(["task", "algo", "timesteps"])["value"].agg(iqm).reset_index(name="iqm")
    rows = []
    for (task, algo), curve in curves.groupby(["task", "algo"], sort=True):
        end = curve["timesteps"].iloc[-1]
        at = curve.iloc[int(np.argmin(np.abs(curve["timesteps"].to_numpy() - CONVERGENCE_POINT * end)))]
        final = curve["iqm"].iloc[-1]
        if curve["iqm"].max() <= NEVER_LEARNED:
            verdict = "never learned"
        else:
            verdict = "yes" if final - at["iqm"] <= CONVERGENCE_TOLERANCE else "no"
        rows.append({"task": task, "algo": algo, "train_at_80": at["iqm"], "train_final": final,
                     "converged": verdict})
    return pd.DataFrame(rows)


def experiment_table(records: str | Path | Iterable[str | Path], reps: int = DEFAULT_REPS,
                     seed: int = DEFAULT_SEED) -> pd.DataFrame:
    """Final success per (task, agent): IQM [95% stratified bootstrap CI] on train, test, gap and the share
    of train success kept at test (``retained``, :func:`analysis.runs.retained_values`; over the seeds
    that learned anything); greedy too.

    Boltzmann success (the paper's metric) is the last training-time evaluation of ``evaluations.csv``;
    greedy success is the records' ``greedy_success`` (same number of episodes, measured at export),
    and ``greedy test stuck`` the mean over seeds of the share of greedy test failures stuck in a loop
    (``greedy_failures_looping``): where greedy success falls far below Boltzmann success, it says
    whether the greedy policy freezes rather than wanders.
    """
    keys = ["task", "algo"]
    records = find_run_dirs(records)  # a list: read twice below
    df = load_runs(records)
    critics = df.groupby(keys)["critic"].nunique()
    if (critics > 1).any():
        task, algo = critics[critics > 1].index[0]
        raise ValueError(f"the table has one row per (task, agent), but {algo} on {task} has records of "
                         f"{critics.max()} critic sizes: pass the records of one critic size at a time")
    final = final_values(df[df["metric"] == "success"])
    summary = summarize(final, reps=reps, seed=seed)
    # A bootstrap of its own: rliable draws column after column, so a share column in the same matrix
    # would move the other columns' intervals.
    retained = summarize(retained_values(final), reps=reps, seed=seed)
    wide = interval_cells(pd.concat([summary, retained]), keys)[["train", "test", "gap", "retained"]]
    table = wide.join(summary.groupby(keys)["n_seeds"].min())
    greedy = load_records(records).rename(columns={"greedy_success": "value"})
    greedy_iqm = summarize(greedy.assign(critic="-", metric="-"), by=[*keys, "split"], reps=reps, seed=seed)
    for split in ("train", "test"):
        rows = greedy_iqm[greedy_iqm["split"] == split].set_index(keys)
        table[f"greedy {split}"] = rows["iqm"].reindex(table.index).round(3)
    stuck = greedy[greedy["split"] == "test"].groupby(keys)["greedy_failures_looping"].mean()
    table["greedy test stuck"] = stuck.reindex(table.index).round(3)
    table = table.join(converged(df).set_index(keys)[["train_at_80", "converged"]])
    table["train_at_80"] = table["train_at_80"].round(3)
    return table.reset_index()


OFFLINE_KEYS = ["task", "dataset", "agent"]


def _offline_identity(run_dir: Path) -> dict[str, str]:
    """A record's row identity in :func:`offline_table`: its dataset's kind from ``config.yml`` and its
    algorithm label (the variant, ``offline_<name>``, only restates the dataset)."""
    config = read_analysis_config(run_dir)
    if not config.get("dataset"):
        raise ValueError(f"{run_dir} is an online run (its config.yml names no dataset): the offline table "
                         f"compares runs trained on fixed datasets")
    key = RunKey.of(config)
    return {"run_dir": str(run_dir), "dataset": config["dataset"]["kind"], "agent": key.algo,
            "variant": key.variant}


def offline_table(records: str | Path | Iterable[str | Path], reps: int = DEFAULT_REPS,
                  seed: int = DEFAULT_SEED) -> pd.DataFrame:
    """Final success per (task, dataset kind, agent) of offline runs, and how well their critics rank.

    Success is IQM [95% stratified bootstrap CI] over seeds of the last training-time evaluation on
    train, test and the gap (as :func:`experiment_table`). ``rank train`` and ``rank test`` are the
    records' ``critic_rank_correlation`` (Spearman, critic value against minus the exact distance, on
    pairs of the record's rollouts of that split), IQM [CI] over seeds; ``n/a`` for an agent without a
    value function (GCBC). A critic that stitches should order the test pairs it never trained on about as
    well as the train pairs, whether or not its policy then succeeds. Each row must be one variant.
    """
    records = find_run_dirs(records)
    identity = pd.DataFrame([_offline_identity(path) for path in records])
    variants = identity.groupby(["dataset", "agent"])["variant"].nunique()
    if (variants > 1).any():
        dataset, agent = variants[variants > 1].index[0]
        raise ValueError(f"the offline table has one row per (task, dataset, agent), but {agent} on the "
                         f"{dataset} datasets has records of {variants.max()} variants: pass one at a time")
    identity = identity.drop(columns="variant")
    by = [*OFFLINE_KEYS, "split"]
    runs = load_runs(records).merge(identity, on="run_dir")
    summary = summarize(final_values(runs[runs["metric"] == "success"]), by=by, reps=reps, seed=seed)
    table = interval_cells(summary, OFFLINE_KEYS)[["train", "test", "gap"]]
    table = table.join(summary.groupby(OFFLINE_KEYS)["n_seeds"].min())
    ranks = load_records(records).merge(
        identity.rename(columns={"run_dir": "record_dir"}), on="record_dir")
    ranks = summarize(ranks.rename(columns={"critic_rank_correlation": "value"}), by=by, reps=reps, seed=seed)
    for split in ("train", "test"):
        rows = ranks[ranks["split"] == split].set_index(OFFLINE_KEYS)
        table[f"rank {split}"] = rows.apply(format_interval, axis=1).reindex(table.index)
    return table.reset_index()


# A study informs an agent's choice when the agent's best trial clears this train success: below it,
# every trial is at chance level (Quarters 6x6 with 1 box: a random policy solves 1-5% of episodes) and
# the choice would be a tie-break.
INFORMATIVE_SUCCESS = 0.1


def choose_settings(studies: Iterable[tuple[str | Path, str | Path]],
                    informative: float = INFORMATIVE_SUCCESS) -> pd.DataFrame:
    """Per agent, the chosen setting of the first of ``studies`` whose trials tell its settings apart.

    ``studies`` are (spec, records) pairs in order of preference, e.g. the experiment's own task first
    and a cheaper proxy second. Every agent has the same trials in every study (equal effort); the
    agent keeps :func:`tuning_table`'s choice in the first study where its best final train success
    reaches ``informative``, else in the last study. Returns the chosen rows with ``spec`` and ``study``
    (the records folder) added.
    """
    tables = [(Path(spec), Path(records), tuning_table(records)) for spec, records in studies]
    if not tables:
        raise ValueError("studies must name at least one (spec, records) pair")
    agents = [set(table["agent"]) for _, _, table in tables]
    if any(names != agents[0] for names in agents):
        raise ValueError(f"every study must tune the same agents, got {[sorted(names) for names in agents]}")
    rows = []
    for agent in sorted(agents[0]):
        for i, (spec, records, table) in enumerate(tables):
            trials = table[table["agent"] == agent]
            if trials["final_train_success"].max() >= informative or i == len(tables) - 1:
                rows.append(trials[trials["chosen"]].assign(spec=str(spec), study=str(records)))
                break
    return pd.concat(rows, ignore_index=True).drop(columns="chosen")


SUPPORT_COLUMNS = {
    "support_coverage": "train support coverage",
    "test_label": "test set-up",
    "test_closed_fraction": "test episodes closed",
    "success": "test success",
    "left_support": "test episodes leaving support",
    "failures_left": "failures that left support",
    "successes_left_solving": "successes that left support before solved",
    "success_stayed_solving": "test success, stayed while solving",
    "success_left_solving": "test success, left while solving",
    "off_fraction_successes": "off-support share of states, successes",
    "off_fraction_failures": "off-support share of states, failures",
    "first_off_step_failures": "first off-support step of failures (median)",
    "first_off_step_successes": "first off-support step of successes, while solving (median)",
}


def common_label(labels: pd.Series) -> str:
    """The seeds' common closed / open label, or ``mixed`` when they disagree."""
    return labels.iloc[0] if labels.nunique() == 1 else "mixed"


def support_table(records: str | Path | Iterable[str | Path]) -> pd.DataFrame:
    """Per (task, agent), where the test rollouts of the records leave the training support.

    The paper's explanation of failed exact stitching, as a measurement: a failure either stays on states
    seen in training (the critic did not compose known pieces) or leaves them (the rollout drifted into
    an unseen state, the "open" failure mode). Columns (``SUPPORT_COLUMNS``): the support's coverage of
    the training task (mean over seeds); the test set-up's label (closed when an optimal solution of
    nearly every test episode stays on the run's support; ``mixed`` when seeds disagree) and its closed
    fraction; then, over the test episodes of all seeds pooled (the records' rollouts of the final
    model, so the success rate can differ slightly from the last training-time evaluation), the success
    rate, the share that visit a state never seen in training, that share among failures, the share of
    successes that did so before they were first solved (episodes run on after solving, and a visit
    after the task was done says nothing about stitching), the success rate of the episodes that stayed
    on the support until solved and of those that left it while solving, the mean share of an
    episode's states that are off support for successes and for failures (where every episode leaves,
    as in Quarters with several boxes, how far it strays is what separates them), and the median first
    off-support step (from 0) of the failures and of the successes that left before they were solved
    (whether failures leave the support earlier).
    """
    records = find_run_dirs(records)  # a list: read twice below
    figures = load_records(records)
    test = figures[figures["split"] == "test"]
    if test.empty:
        raise ValueError("the records hold no test split (tuning records have none)")
    episodes = load_episodes(records)
    episodes = episodes[episodes["split"] == "test"]
    rows = []
    for (task, algo), group in episodes.groupby(["task", "algo"], sort=True):
        runs = test[(test["task"] == task) & (test["algo"] == algo)]
        success, left = group["success"].astype(bool), group["left_support"]
        while_solving = group["left_before_solved"]
        rows.append({
            "task": task, "algo": algo,
            "support_coverage": runs["support_coverage"].mean(),
            "test_label": common_label(runs["test_label"]),
            "test_closed_fraction": runs["test_closed_fraction"].mean(),
            "success": success.mean(), "left_support": left.mean(),
            "failures_left": left[~success].mean(),
            "successes_left_solving": while_solving[success].mean(),
            "success_stayed_solving": success[~while_solving].mean(),
            "success_left_solving": success[while_solving].mean(),
            "off_fraction_successes": group.loc[success, "off_support_fraction"].mean(),
            "off_fraction_failures": group.loc[~success, "off_support_fraction"].mean(),
            "first_off_step_failures": group.loc[while_solving & ~success, "first_off_step"].median(),
            "first_off_step_successes": group.loc[while_solving & success, "first_off_step"].median(),
        })
    table = pd.DataFrame(rows)
    numbers = [column for column in SUPPORT_COLUMNS if column != "test_label"]
    table[numbers] = table[numbers].astype(float).round(3)
    return table.rename(columns=SUPPORT_COLUMNS)


LENGTH_COLUMNS = {
    "gap": "gap (train - test)", "train_length": "train optimal length (median)",
    "test_length": "test optimal length (median)", "shared": "test episodes at shared lengths",
    "matched_gap": "gap at matched lengths (train's mix)",
    "matched_gap_test_mix": "gap at matched lengths (test's mix)",
    "matched_gap_seeds": "gap at matched lengths, per seed (IQM [95% CI])",
}
MIN_CELL_EPISODES = 10  # pooled episodes a length needs on each split to count as shared


def _standardized(rates: pd.DataFrame, weights: pd.Series) -> tuple[float, float]:
    """Train and test success, each averaged over lengths with ``weights``; lengths where a split has
    no episode (one seed's thinner cells) are left out and the weights renormalised."""
    both = rates.reindex(weights.index).dropna()
    if both.empty:
        return float("nan"), float("nan")
    w = weights.reindex(both.index)
    return float(np.average(both["train"], weights=w)), float(np.average(both["test"], weights=w))


def length_matched(episodes: pd.DataFrame, reps: int = DEFAULT_REPS, seed: int = DEFAULT_SEED
                   ) -> pd.DataFrame:
    """Per (task, agent), the train/test gap before and after matching the splits' task lengths.

    A test split whose tasks take more steps (Quarters' diagonal transfers against its adjacent ones)
    could fail more for that reason alone. Matching is direct standardization: the success rate of each
    optimal solution length, on each split, averaged with the same weights over the lengths both splits
    have (at least :data:`MIN_CELL_EPISODES` pooled episodes each); the gap that remains is not a
    horizon effect. The weights are the train split's length mix, and as a check the test split's. The
    pooled figures treat every episode alike (each seed rolls out as many); the per-seed one computes
    the train-mix gap per seed, on the same lengths and weights, and gives its IQM over seeds with a 95%
    stratified bootstrap CI, as the experiment tables do.

    Parameters
    ----------
    episodes : pandas.DataFrame
        Rows of :func:`analysis.records.load_episodes` with both splits and ``optimal_length``.

    Returns
    -------
    pandas.DataFrame
        ``task``, ``algo``, ``train`` and ``test`` (pooled success), ``gap``, the median lengths, ``shared``
        (the share of test episodes at shared lengths), ``matched_train`` / ``matched_test`` / ``matched_gap``
        (train's mix), ``matched_gap_test_mix``, ``matched_gap_seeds`` (the IQM [CI] string) and
        ``n_seeds``. The matched figures are NaN (n/a) where no length is shared.
    """
    missing = {"task", "algo", "seed", "split", "success", "optimal_length"} - set(episodes.columns)
    if missing:
        raise ValueError(f"episodes lack the columns {sorted(missing)}; records exported before optimal "
                         f"lengths were measured need a re-export (python -m analysis.records)")
    rows = []
    for (task, algo), group in episodes.groupby(["task", "algo"], sort=True):
        if set(group["split"]) < {"train", "test"}:
            raise ValueError(f"{algo} on {task}: length matching needs episodes of both splits")
        cells = group.groupby(["optimal_length", "split"])["success"].agg(["mean", "size"]).unstack("split")
        counts = cells["size"].reindex(columns=["train", "test"]).fillna(0)
        shared = counts.index[(counts >= MIN_CELL_EPISODES).all(axis=1)]
        rates = cells["mean"].reindex(index=shared, columns=["train", "test"])
        matched = {mix: _standardized(rates, counts.loc[shared, mix]) for mix in ("train", "test")}
        seed_rates = (part.groupby(["optimal_length", "split"])["success"].mean().unstack("split")
                      .reindex(columns=["train", "test"]) for _, part in group.groupby("seed"))
        per_seed = [float(np.subtract(*_standardized(r, counts.loc[shared, "train"]))) for r in seed_rates]
        per_seed = [value for value in per_seed if not np.isnan(value)]
        interval = (dict(zip(("iqm", "ci_low", "ci_high"), iqm_ci(per_seed, reps, seed))) if per_seed
                    else {"iqm": float("nan")})
        train, test = (group.loc[group["split"] == split, "success"] for split in ("train", "test"))
        lengths = {split: group.loc[group["split"] == split, "optimal_length"] for split in ("train", "test")}
        (matched_train, matched_test), test_mix = matched["train"], matched["test"]
        rows.append({"task": task, "algo": algo, "train": train.mean(), "test": test.mean(),
                     "gap": train.mean() - test.mean(), "train_length": float(lengths["train"].median()),
                     "test_length": float(lengths["test"].median()),
                     "shared": float(lengths["test"].isin(shared).mean()),
                     "matched_train": matched_train, "matched_test": matched_test,
                     "matched_gap": matched_train - matched_test,
                     "matched_gap_test_mix": float(np.subtract(*test_mix)),
                     "matched_gap_seeds": format_interval(pd.Series(interval)), "n_seeds": len(per_seed)})
    return pd.DataFrame(rows)


def length_table(records: str | Path | Iterable[str | Path]) -> pd.DataFrame:
    """:func:`length_matched` of the records' episodes, rounded (the CSV keeps every column)."""
    table = length_matched(load_episodes(find_run_dirs(records)))
    numbers = [column for column in table.columns
               if column not in ("task", "algo", "matched_gap_seeds", "n_seeds")]
    table[numbers] = table[numbers].astype(float).round(3)
    return table


def first_failures(examples: pd.DataFrame) -> pd.DataFrame:
    """Per (agent, task), the first failed test episode of the lowest seed that has one.

    ``examples`` holds rows of :func:`analysis.records.load_examples`, which keep the first failure of
    each kind; taking the first of those leaves no room to pick a telling one. Rows come sorted by
    agent, then task.
    """
    failures = examples[~examples["success"].astype(bool)]
    return (failures.sort_values(["algo", "task", "seed", "episode"]).groupby(["algo", "task"]).head(1)
            .reset_index(drop=True))
