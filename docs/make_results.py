"""Rebuild every table and figure of docs/results.md from the committed records under docs/results/.

Run: ``python docs/make_results.py`` (no run directories, models or GPU needed; about a minute).

Each experiment's records were exported from its sweep's runs with
``python -m analysis.records runs/<sweep> --out docs/results/<sweep>``; this script then

- writes the tables into docs/results.md between ``<!-- results:NAME -->`` markers (the prose around
  them is left alone), and as CSV next to the records; :data:`BLOCKS` says, as data
  (:class:`results_page.Block`), which drawer builds each block from which records;
- draws the figures into ``docs/results/<sweep>/figures/<block>/`` (PNG + PDF).

An experiment whose records are not there yet is reported and skipped.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pandas as pd

from analysis import plots
from analysis.box_count import box_count_ranking, box_count_summary, box_count_table
from analysis.experiments import (LENGTH_COLUMNS, SUPPORT_COLUMNS, choose_settings, experiment_table,
                                  first_failures, length_table, offline_table, support_table, tuning_table)
from analysis.horizon import episode_length_table
from analysis.records import load_episodes, load_examples
from analysis.runs import find_run_dirs, load_runs, run_key
from analysis.scaling import (PRECISIONS, precision_check, scale_against_td_mc, scaling_table, size_summary,
                              sized_runs)
from analysis.stats import final_summary, learning_curves, markdown_table
from analysis.train_matched import train_matched_table
from envs.tasks import FILTERED_SUFFIX
from sb3_stitch.runs import DEFAULT_VARIANT

from results_page import Block, replace_block, study_paths  # beside this script

DOCS = Path(__file__).resolve().parent
RESULTS = DOCS / "results"
DOCUMENT = DOCS / "results.md"

TUNING = "tuning_few_to_many"  # zoo_configs/sweeps/tuning_few_to_many.yml
EXPERIMENTS = "few_to_many_cpu"  # zoo_configs/sweeps/few_to_many_cpu.yml: experiments 1, 2 and the 5x5 probe
EXPERIMENTS_5X5 = "mc_vs_td_few_to_many_5x5_cpu"  # zoo_configs/sweeps/mc_vs_td_few_to_many_5x5_cpu.yml
QUASIMETRIC = "quasimetric_few_to_many_cpu"  # zoo_configs/sweeps/quasimetric_few_to_many_cpu.yml: CMD
# zoo_configs/sweeps/quasimetric_few_to_many_long_cpu.yml: CMD and CRL to 2.4M env steps
QUASIMETRIC_LONG = "quasimetric_few_to_many_long_cpu"
TUNING_QUARTERS = "tuning_quarters"  # zoo_configs/sweeps/tuning_quarters.yml (Quarters 6x6, 1 box)
TUNING_QUARTERS_4X4 = "tuning_quarters_4x4"  # zoo_configs/sweeps/tuning_quarters_4x4.yml (the proxy)
PROBE_QUARTERS = "probe_quarters_6x6"  # DQN-TD on Quarters 6x6, 1-4 boxes
                                       # (docs/results.md gives the commands)
EXACT = "quarters_6x6_cpu"  # zoo_configs/sweeps/quarters_6x6_cpu.yml: issue 13's experiments 1 and 2
EXACT_UNFILTERED = "quarters_6x6_unfiltered_cpu"  # zoo_configs/sweeps/quarters_6x6_unfiltered_cpu.yml
EXACT_LONG = "quarters_6x6_b4_long_cpu"  # zoo_configs/sweeps/quarters_6x6_b4_long_cpu.yml: DQN-TD, 6M steps
# zoo_configs/sweeps/quarters_6x6_unfiltered_b4_long_cpu.yml: DQN-TD, 6M steps, no training filter
EXACT_UNFILTERED_LONG = "quarters_6x6_unfiltered_b4_long_cpu"
OFFLINE = "offline_td_vs_mc_cpu"  # zoo_configs/sweeps/offline_td_vs_mc_cpu.yml: issue 32, data held fixed
OFFLINE_ENV_GOALS = "offline_env_goals_cpu"  # zoo_configs/sweeps/offline_env_goals_cpu.yml
TASK_4X4 = "few_to_many-g4-b3-m1"
TASK_5X5 = "few_to_many-g5-b3-m1"
QUARTERS_6X6 = "quarters-g6-b?-filtered"  # the records of issue 13, made with the training filter
SCALING = "scaling_few_to_many_cpu"  # zoo_configs/sweeps/scaling_few_to_many_cpu.yml: issue 29
BOX_COUNT = "box_count_few_to_many_cpu"  # zoo_configs/sweeps/box_count_few_to_many_cpu.yml: issue 31, part 2
EPISODE_LENGTHS = "episode_lengths.csv"  # python -m analysis.horizon (docs/results.md gives the command)


def sweep_dir(roots: list[Path]) -> Path:
    """The folder of the sweep whose records ``roots`` are (``docs/results/<sweep>``)."""
    return RESULTS / roots[0].relative_to(RESULTS).parts[0]


def one_task_less(table: pd.DataFrame) -> pd.DataFrame:
    """``table`` without its ``task`` column when every row has the same task (the section names it)."""
    return table.drop(columns="task") if table["task"].nunique() == 1 else table


def figure_dir(name: str, roots: list[Path]) -> Path:
    """``figures/<name>/`` of the records' sweep, emptied: everything in it is this block's to draw, so a
    figure the records no longer call for (an agent left without failures) does not linger."""
    out = sweep_dir(roots) / "figures" / name
    if out.is_dir():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    return out


def figures(name: str, roots: list[Path], by_box_count: bool = False) -> list[Path]:
    """:func:`analysis.plots.plot_evaluations` of one experiment's records (the figures a report draws).

    ``by_box_count`` adds the paper's exact-stitching bars (train and test per box count), for an
    experiment whose tasks differ only in their number of boxes.
    """
    df = load_runs(roots)
    out = figure_dir(name, roots)
    summary = final_summary(df[df["metric"] == "success"])
    drawn, _ = plots.plot_evaluations(df, summary=summary, curves=learning_curves(df))
    if by_box_count:
        drawn["by_box_count"] = plots.plot_success_by_box_count(summary)
    return [plots.save_figure(fig, out / figure)[0] for figure, fig in drawn.items()]


def tuning_block(name: str, roots: list[Path]) -> str:
    """The tuning study's table (and ``tuning.csv``)."""
    table = tuning_table(roots)
    table.to_csv(sweep_dir(roots) / "tuning.csv", index=False)
    shown = table.assign(chosen=table["chosen"].map({True: "**chosen**", False: ""}))
    return markdown_table(shown.drop(columns="timesteps").rename(columns={
        "final_train_success": "final train success", "mean_train_success": "mean over evaluations"}))


def choice_block(name: str, roots: list[Path]) -> str:
    """The settings of a tuned config folder: each agent's choice over its tuning studies (``roots``, the
    studies' records, preferred first)."""
    table = choose_settings(study_paths([root.name for root in roots], RESULTS)).assign(
        study=lambda t: t["study"].map(lambda path: Path(path).name))
    return markdown_table(table[["agent", "setting", "study", "final_train_success"]].rename(
        columns={"final_train_success": "final train success there"}))


def experiment_block(name: str, roots: list[Path], labels: dict[str, str] | None = None,
                     by_box_count: bool = False) -> str:
    """An experiment's table (and ``<name>_summary.csv``) and its figures in ``figures/<name>/``.

    ``labels`` renames agents in the table, e.g. to say which energy experiment 1's CRL used;
    ``by_box_count``: see :func:`figures`.
    """
    table = experiment_table(roots).replace({"algo": labels or {}})
    table.to_csv(sweep_dir(roots) / f"{name}_summary.csv", index=False)
    figures(name, roots, by_box_count)
    return markdown_table(one_task_less(table).rename(columns={
        "algo": "agent", "train": "train success", "test": "test success", "gap": "gap (train - test)",
        "retained": "test / train", "n_seeds": "seeds", "train_at_80": "train at 80%",
        "greedy test stuck": "greedy test failures stuck in a loop"}))


def curve_block(name: str, roots: list[Path], splits: tuple[str, ...] = ("train",)) -> str:
    """A probe's training curves as a table: success per evaluation, one column per run and split.

    Columns are named by what varies among the runs (agent, task, seed, split), so no two runs share a
    column; with one agent and task, several seeds and one split, the IQM over seeds is added.
    """
    df = load_runs(roots)
    plots.plot_learning_curves(df, path=figure_dir(name, roots) / "learning_curves")
    rows = df[df["split"].isin(splits) & (df["metric"] == "success")]
    rows = rows.assign(seed="seed " + rows["seed"].astype(str),
                       split=pd.Categorical(rows["split"], categories=list(splits)))  # train before test
    varying = ([column for column in ("algo", "task", "seed", "split") if rows[column].nunique() > 1]
               or ["seed"])
    wide = rows.pivot(index="timesteps", columns=varying, values="value")  # raises if two runs share a column
    wide.columns = [" ".join(key) if isinstance(key, tuple) else key for key in wide.columns]
    if varying == ["seed"] and len(splits) == 1:
        wide["IQM"] = learning_curves(df, splits=splits).set_index("timesteps")["iqm"]
    return markdown_table(wide.reset_index().rename(columns={"timesteps": "env steps"}))


# The support table's columns (analysis.experiments.SUPPORT_COLUMNS) shown as two tables, each
# narrow enough to read without scrolling: whether test episodes leave the support, then how the
# episodes that leave while solving differ from those that do not.
SUPPORT_PARTS = {
    "leaving the support": ("support_coverage", "test_label", "test_closed_fraction", "success",
                            "left_support", "failures_left", "successes_left_solving"),
    "while solving": ("success_stayed_solving", "success_left_solving", "off_fraction_successes",
                      "off_fraction_failures", "first_off_step_failures", "first_off_step_successes"),
}


def support_block(name: str, roots: list[Path], with_figures: bool = True) -> str:
    """Where test rollouts leave the training support, per task and agent (issue 13's experiment 2).

    The table comes as the two parts of :data:`SUPPORT_PARTS`, one below the other. Writes
    ``<name>.csv`` (all columns) and, ``with_figures``, the figures ``failure_causes`` (test episodes
    by outcome per box count), ``first_off_support`` (when the episodes that left first did, by outcome),
    ``off_support_vs_success`` (per run: mean off-support share of states against test success) and
    ``example_failures_<agent>`` (per box count, the agent's first test failure drawn as frames) into
    ``figures/<name>/``.
    """
    table = support_table(roots)
    out = sweep_dir(roots)
    table.to_csv(out / f"{name}.csv", index=False)
    if with_figures:
        drawn = figure_dir(name, roots)
        test = load_episodes(roots).query("split == 'test'")
        plots.plot_failure_causes(test, path=drawn / "failure_causes")
        plots.plot_first_off_support(test, path=drawn / "first_off_support")
        per_run = test.groupby(["task", "algo", "seed"],
                               as_index=False)[["off_support_fraction", "success"]].mean()
        plots.plot_off_support_vs_success(per_run, path=drawn / "off_support_vs_success")
        for algo, examples in first_failures(load_examples(roots)).groupby("algo"):
            plots.plot_example_episodes(examples, path=drawn / f"example_failures_{algo}")
    shown = one_task_less(table).rename(columns={"algo": "agent"})
    identity = [column for column in ("task", "agent") if column in shown.columns]
    parts = [f"*{part}:*\n\n"
             + markdown_table(shown[[*identity, *(SUPPORT_COLUMNS[key] for key in keys)]])
             for part, keys in SUPPORT_PARTS.items()]
    return "\n\n".join(parts)


def length_block(name: str, roots: list[Path]) -> str:
    """The gap before and after matching task lengths (``<name>.csv``), and the figure
    ``figures/<name>/success_by_length`` (success per optimal solution length, per split)."""
    table = length_table(roots)
    out = sweep_dir(roots)
    table.to_csv(out / f"{name}.csv", index=False)
    plots.plot_success_by_length(load_episodes(roots), path=figure_dir(name, roots) / "success_by_length")
    shown = table[["task", "algo", *LENGTH_COLUMNS]].rename(columns={"algo": "agent", **LENGTH_COLUMNS})
    return markdown_table(one_task_less(shown))


def horizon_block(name: str, roots: list[Path]) -> str:
    """Train and test success at longer episodes (IQM [95% CI] over seeds), from the per-run rows of
    ``python -m analysis.horizon`` (``roots``: that CSV); the table also goes to ``<name>.csv``, the
    figure ``success_by_episode_length`` to ``figures/<name>/``."""
    (csv,) = roots
    per_run = pd.read_csv(csv)
    plots.plot_success_by_episode_length(per_run, path=figure_dir(name, roots) / "success_by_episode_length")
    table = episode_length_table(per_run)
    table = table[["task", *table.columns.drop("task")]]  # as every other table: task, then agent
    if (table["variant"] == DEFAULT_VARIANT).all():
        table = table.drop(columns="variant")
    table.to_csv(csv.parent / f"{name}.csv", index=False)
    return markdown_table(table.rename(columns={
        "algo": "agent", "episode_length": "steps per episode", "train": "train success",
        "test": "test success", "gap": "gap (train - test)"}))


def filter_block(name: str, roots: list[Path]) -> str:
    """:func:`experiment_block` of unfiltered Quarters records beside the filtered records of the same agent
    and box count (task id ``...-filtered``): the training filter's ablation, row by row."""
    def agent_task(root: Path) -> tuple[str, str]:
        algo, task = root.relative_to(RESULTS).parts[1:3]
        return algo, task.removesuffix(f"-{FILTERED_SUFFIX}")

    own = sweep_dir(roots)
    unfiltered = {agent_task(root) for root in roots if root.is_relative_to(own)}
    return experiment_block(name, [root for root in roots if agent_task(root) in unfiltered])


SCALING_COLUMNS = {"algo": "agent", "critic": "critic", "parameters": "critic parameters",
                   "train": "train success", "test": "test success", "gap": "gap (train - test)",
                   "n_seeds": "seeds"}


def difference_cells(differences: pd.DataFrame) -> pd.DataFrame:
    """A table of group differences (``difference``, ``ci_low``, ``ci_high``, ``n_seeds``) with each
    difference and its CI in one signed cell, as the page shows them."""
    cells = differences.assign(difference=[f"{row.difference:+.3f} [{row.ci_low:+.3f}, {row.ci_high:+.3f}]"
                                           for row in differences.itertuples()])
    return cells.drop(columns=["ci_low", "ci_high"]).rename(columns={
        "difference": "difference [95% CI]", "n_seeds": "seeds (first / second)"})


def scaling_block(name: str, roots: list[Path]) -> str:
    """Success per critic size, small to big, with the critic's parameter count (``<name>_summary.csv``),
    and the figures ``learning_curves`` and ``boxes_on_target`` (one curve per agent and size),
    ``small_vs_big`` (the paper's: test success and gap, small against big, per agent) and, once an
    agent has a middle size, ``capacity`` (test success and gap against parameters); then
    :func:`~analysis.scaling.scale_against_td_mc`, the big-minus-small and TD-minus-MC differences with
    CIs (``<name>_effects.csv``)."""
    runs = sized_runs(roots)
    summary = size_summary(runs)
    table = scaling_table(summary, hours=runs)
    table.to_csv(sweep_dir(roots) / f"{name}_summary.csv", index=False)
    out = figure_dir(name, roots)
    plots.plot_learning_curves(runs, path=out / "learning_curves")
    plots.plot_learning_curves(runs, metric="boxes_on_target", path=out / "boxes_on_target")
    plots.plot_small_vs_big(summary, path=out / "small_vs_big")
    if summary.groupby("algo")["critic"].nunique().max() >= plots.CURVE_SIZES:
        plots.plot_capacity_curve(summary, path=out / "capacity")
    shown = table.assign(parameters=table["parameters"].map("{:,}".format),  # 17,631,244: digits grouped
                         **{"hours per run": table["hours per run"].map(
                             lambda h: "not kept" if pd.isna(h) else f"{h:.2f}")})
    effects = scale_against_td_mc(runs)
    effects.to_csv(sweep_dir(roots) / f"{name}_effects.csv", index=False)
    effect_cells = difference_cells(effects).rename(columns={"critic": "at critic"})
    sizes = markdown_table(one_task_less(shown).rename(columns=SCALING_COLUMNS))
    if effects.empty:  # no agent has both sizes yet
        return sizes
    return (f"{sizes}\n\nScale against TD vs MC (`{name}_effects.csv`): IQM differences of final success, "
            f"each group's seeds resampled on their own.\n\n{markdown_table(one_task_less(effect_cells))}")


def precision_block(name: str, roots: list[Path]) -> str:
    """fp32 against bf16 per seed and IQM, with whether the difference is within seed noise
    (``<name>.csv``); while one precision has no record yet, which runs are in."""
    keys = sorted(run_key(root) for root in find_run_dirs(roots))
    if len({key.variant for key in keys}) < len(PRECISIONS):
        runs = ", ".join(f"{key.algo} {PRECISIONS.get(key.variant, key.variant)} seed {key.seed}"
                         for key in keys)
        return f"*The check needs both precisions; in so far: {runs}.*"
    table = precision_check(roots)
    table.to_csv(sweep_dir(roots) / f"{name}.csv", index=False)
    return markdown_table(one_task_less(table).rename(columns={"algo": "agent"}))


BOX_COUNT_COLUMNS = {"algo": "agent", "grid_size": "grid", "n_boxes": "boxes",
                     "n_on_target": "boxes on target in training", "train": "train success",
                     "test": "test success", "gap": "gap (train - test)", "n_seeds": "seeds",
                     "test_label": "test set-up", "test_closed_fraction": "test episodes closed",
                     "support_coverage": "train support coverage"}


def box_count_block(name: str, roots: list[Path]) -> str:
    """Train, test and gap per agent and boxes on target (``<name>_summary.csv``), with each setting's
    closed/open label and coverage, and the figure ``figures/<name>/by_n_on_target``; then DQN-TD's lead
    over each other agent with CIs (:func:`~analysis.box_count.box_count_ranking`, ``<name>_ranking.csv``)."""
    summary = box_count_summary(roots)
    table = box_count_table(roots, summary)
    table.to_csv(sweep_dir(roots) / f"{name}_summary.csv", index=False)
    plots.plot_by_n_on_target(summary, path=figure_dir(name, roots) / "by_n_on_target")
    shown = markdown_table(table[list(BOX_COUNT_COLUMNS)].rename(columns=BOX_COUNT_COLUMNS))
    ranking = box_count_ranking(roots)
    ranking.to_csv(sweep_dir(roots) / f"{name}_ranking.csv", index=False)
    if ranking.empty:  # DQN-TD alone so far
        return shown
    cells = difference_cells(ranking).rename(columns=BOX_COUNT_COLUMNS)
    return (f"{shown}\n\nDQN-TD against the others (`{name}_ranking.csv`): IQM differences of final "
            f"success, each agent's seeds resampled on their own.\n\n{markdown_table(cells)}")


def train_matched_block(name: str, roots: list[Path]) -> str:
    """Each agent read where its train success first reaches 0.25 and 0.5, interpolated between
    evaluations (``<name>.csv``; :func:`analysis.train_matched.train_matched_table`): test success at
    equal train success."""
    table = train_matched_table(roots)
    table.to_csv(sweep_dir(roots) / f"{name}.csv", index=False)
    return markdown_table(one_task_less(table).rename(columns={
        "algo": "agent", "level": "train success reached", "reached": "runs that reach it",
        "timesteps": "env steps (median)", "train": "train success there", "test": "test success there"}))


def offline_block(name: str, roots: list[Path]) -> str:
    """Offline runs per task, dataset kind and agent: success on train, test and the gap, and each
    split's critic rank correlation with the exact distance (``<name>.csv``;
    :func:`analysis.experiments.offline_table`)."""
    table = offline_table(roots)
    table.to_csv(sweep_dir(roots) / f"{name}.csv", index=False)
    return markdown_table(table.rename(columns={
        "train": "train success", "test": "test success", "gap": "gap (train - test)", "n_seeds": "seeds",
        "rank train": "critic rank, train", "rank test": "critic rank, test"}))


# The drawers of the blocks, by the names the blocks give (Block.draw).
DRAWERS = {"tuning": tuning_block, "choice": choice_block, "experiment": experiment_block,
           "filter": filter_block, "curves": curve_block, "support": support_block, "length": length_block,
           "horizon": horizon_block, "scaling": scaling_block, "precision": precision_block,
           "box_count": box_count_block, "offline": offline_block, "train_matched": train_matched_block}
RECORDS_4X4, RECORDS_5X5 = f"*/{TASK_4X4}/default", f"*/{TASK_5X5}/default"
RECORDS_EXACT = f"*/{QUARTERS_6X6}/default"
RECORDS_UNFILTERED = "*/quarters-g6-b?/default"
ENERGY = {"labels": {"crl": "crl (l2, tuned)"}}  # the energy experiments' CRL is the tuned l2 one
BOTH_SPLITS = {"splits": ("train", "test")}  # a probe's curves on both splits
ENCODINGS = "gcdqn_td/quarters-g6-b4/*"  # the default (one-hot) variant and the raw one
ONE_HOT = {"labels": {"gcdqn_td": "gcdqn_td (one-hot)"}}  # the default variant's encoding, named
BLOCKS = {
    "tuning": Block("tuning", TUNING),
    "mc_vs_td": Block("experiment", EXPERIMENTS, RECORDS_4X4),
    "support": Block("support", EXPERIMENTS, RECORDS_4X4, options={"with_figures": False}),
    "length": Block("length", EXPERIMENTS, RECORDS_4X4),
    "energy": Block("experiment", EXPERIMENTS, f"crl/{TASK_4X4}/*", options=ENERGY),
    "mc_vs_td_5x5": Block("experiment", EXPERIMENTS_5X5, RECORDS_5X5),
    "support_5x5": Block("support", EXPERIMENTS_5X5, RECORDS_5X5, options={"with_figures": False}),
    "length_5x5": Block("length", EXPERIMENTS_5X5, RECORDS_5X5),
    "energy_5x5": Block("experiment", EXPERIMENTS_5X5, f"crl/{TASK_5X5}/*", options=ENERGY),
    "probe_5x5": Block("curves", EXPERIMENTS, f"*/{TASK_5X5}/*"),
    "quasimetric": Block("experiment", QUASIMETRIC, RECORDS_4X4,
                         beside=((EXPERIMENTS, f"crl/{TASK_4X4}/default"),)),
    "quasimetric_long": Block("experiment", QUASIMETRIC_LONG, RECORDS_4X4),
    # CMD's long runs beside CRL's experiment-1 runs, which pass both levels within their 800k steps.
    "quasimetric_train_matched": Block("train_matched", QUASIMETRIC_LONG, f"cmd/{TASK_4X4}/default",
                                       beside=((EXPERIMENTS, f"crl/{TASK_4X4}/default"),)),
    "tuning_quarters": Block("tuning", TUNING_QUARTERS),
    "tuning_quarters_4x4": Block("tuning", TUNING_QUARTERS_4X4),
    "tuned_quarters": Block("choice", tuned="tuned_quarters"),
    "probe_quarters": Block("curves", PROBE_QUARTERS, f"*/{QUARTERS_6X6}", options=BOTH_SPLITS),
    "exact_unfiltered": Block("experiment", EXACT_UNFILTERED, RECORDS_UNFILTERED,
                              options={"by_box_count": True}),
    "filter_ablation": Block("filter", EXACT_UNFILTERED, RECORDS_UNFILTERED,
                             beside=((EXACT, RECORDS_EXACT),)),
    "exact": Block("experiment", EXACT, RECORDS_EXACT, options={"by_box_count": True}),
    "probe_quarters_support": Block("support", PROBE_QUARTERS, f"*/{QUARTERS_6X6}"),
    "exact_support": Block("support", EXACT, RECORDS_EXACT),
    "exact_length": Block("length", EXACT, RECORDS_EXACT),
    "exact_horizon": Block("horizon", EXACT, EPISODE_LENGTHS),
    "exact_unfiltered_long": Block("filter", EXACT_UNFILTERED_LONG, RECORDS_UNFILTERED,
                                   beside=((EXACT_LONG, RECORDS_EXACT),)),
    "exact_unfiltered_long_horizon": Block("horizon", EXACT_UNFILTERED_LONG, EPISODE_LENGTHS),
    # Issue 30's encoding ablation: DQN-TD's unfiltered 4-box runs with one-hot cells and with raw codes,
    # at 2M env steps and extended to 6M.
    "encoding": Block("experiment", EXACT_UNFILTERED, ENCODINGS, options=ONE_HOT),
    "encoding_long": Block("experiment", EXACT_UNFILTERED_LONG, ENCODINGS, options=ONE_HOT),
    "exact_long": Block("curves", EXACT_LONG, RECORDS_EXACT, options=BOTH_SPLITS),
    "exact_long_horizon": Block("horizon", EXACT_LONG, EPISODE_LENGTHS),
    # Issue 29: the big critic's records, the middle size's and the small-critic records of experiment 1.
    "scaling": Block("scaling", SCALING, f"*/{TASK_4X4}/big",
                     beside=((SCALING, f"*/{TASK_4X4}/middle"), (EXPERIMENTS, RECORDS_4X4))),
    "scaling_precision": Block("precision", SCALING, f"*/{TASK_4X4}/check_*"),
    "box_count": Block("box_count", BOX_COUNT, "*/*/default"),
    "box_count_horizon": Block("horizon", BOX_COUNT, EPISODE_LENGTHS),
    "offline_td_vs_mc": Block("offline", OFFLINE, "*/*/offline_*"),
    "offline_env_goals": Block("offline", OFFLINE_ENV_GOALS, "*/*/offline_*"),
}


def main() -> int:
    text = DOCUMENT.read_text()
    for name, block in BLOCKS.items():
        roots = block.roots(RESULTS)  # record folders, or a table (the horizon blocks)
        if not roots:
            print(f"skipped {name}: no records yet", file=sys.stderr)
            continue
        text = replace_block(text, name, DRAWERS[block.draw](name, roots, **block.options))
        print(f"rebuilt {name} from {len(roots)} record folder(s) or table(s)")
    DOCUMENT.write_text(text)
    return 0


if __name__ == "__main__":
    pd.set_option("display.width", 200)
    sys.exit(main())
