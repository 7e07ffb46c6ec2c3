"""The paper's figures, drawn with seaborn from tidy tables and saved as PNG and PDF.

Every function takes a DataFrame (or arrays) in the formats of :mod:`analysis.runs` and
:mod:`analysis.stats`, returns the matplotlib Figure (so tests and notebooks can inspect its axes) and
writes ``<path>.png`` and ``<path>.pdf`` when given a ``path``. Each data series is labelled (e.g.
``"gcdqn_td train"``, ``"x = y"``) so that it can be found again by its label.

Figures are built on the non-interactive Agg canvas rather than through pyplot: nothing opens a
window on a headless machine, the global backend is left alone, and a report drawing dozens of
figures does not accumulate them in pyplot's figure manager.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
import scipy.stats
import seaborn as sns
from matplotlib import MatplotlibDeprecationWarning
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Patch, Rectangle
from matplotlib.ticker import EngFormatter

from analysis.runs import EVALUATION_COLUMNS, RUN_KEYS, read_analysis_config
from analysis.stats import DEFAULT_REPS, DEFAULT_SEED, final_summary, learning_curves, summarize
from envs.codes import HAS_AGENT, HAS_BOX, OBSERVATION_CODES, with_targets
from envs.generators import QuartersGenerator
from envs.render import grid_to_rgb
from envs.tasks import task_from_id

FIGURE_FORMATS = ("png", "pdf")
SPLIT_STYLES = {"train": "-", "test": "--"}
IDENTITY_LABEL = "x = y"
# The outcomes of a test episode, by success and by whether it visited a state never seen in training
# before it was solved (``left_before_solved``: episodes run on after the goal, and a visit after that
# says nothing about stitching).
OUTCOMES = ("success, on support while solving", "success, left while solving",
            "failure, on support while solving", "failure, left while solving")
OUTCOME_COLORS = dict(zip(OUTCOMES, ("#4c9f70", "#a6d8b4", "#8c8c8c", "#d1495b")))
PANEL_SIZE = (4.5, 3.6)
SPLIT_LABELS = {"train": "train", "test": "test", "gap": "gap (train - test)"}  # a series' label per split
CURVE_SIZES = 3  # critic sizes an agent needs for a capacity curve: with two it is a pair of points


def save_figure(fig: Figure, path: str | Path) -> list[Path]:
    """Save ``fig`` as ``<path>.png`` and ``<path>.pdf`` (any suffix of ``path`` is replaced).

    No creation date is written, so redrawing unchanged data leaves committed figures byte-identical.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    saved = [path.with_suffix(f".{fmt}") for fmt in FIGURE_FORMATS]
    for target in saved:
        metadata = {"CreationDate": None} if target.suffix == ".pdf" else None
        fig.savefig(target, bbox_inches="tight", dpi=150, metadata=metadata)
    return saved


def _finish(fig: Figure, path: str | Path | None) -> Figure:
    if path is not None:
        save_figure(fig, path)
    return fig


def _require(df: pd.DataFrame, columns: Sequence[str], name: str) -> None:
    missing = [column for column in columns if column not in df.columns]
    if missing:
        raise ValueError(f"{name} lacks the columns {missing} (it needs {list(columns)})")
    if df.empty:
        raise ValueError(f"{name} is empty: nothing to plot")


def _require_test_split(episodes: pd.DataFrame) -> None:
    if "split" in episodes.columns and (episodes["split"] != "test").any():
        raise ValueError(f"episodes must be test-split rows, "
                         f"got the splits {sorted(episodes['split'].unique())}")


def _figure(n_rows: int, n_cols: int, style: str = "whitegrid", **kwargs) -> tuple[Figure, np.ndarray]:
    """An Agg-backed figure with a ``(n_rows, n_cols)`` array of axes in a seaborn style."""
    fig = Figure(figsize=(PANEL_SIZE[0] * n_cols, PANEL_SIZE[1] * n_rows))
    FigureCanvasAgg(fig)
    with sns.axes_style(style):
        axes = fig.subplots(n_rows, n_cols, squeeze=False, **kwargs)
    return fig, axes


def _panels(n: int, sharey: bool = True) -> tuple[Figure, np.ndarray]:
    """A row of ``n`` panels (one per task), as a flat array of axes."""
    fig, axes = _figure(1, n, sharey=sharey)
    return fig, axes[0]


def _legend_of_all_panels(axes: Sequence[Axes], beside: bool = True) -> None:
    """One legend on the last panel (``beside`` it, or inside) with every series of every panel, in the
    order they were first drawn.

    Panels can hold different series (the tasks of an unfinished sweep, a critic size run on one task
    only), so the last panel's own legend would leave out the methods it lacks.
    """
    entries = {}
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            entries.setdefault(label, handle)
    placement = {"loc": "upper left", "bbox_to_anchor": (1.02, 1.0), "borderaxespad": 0} if beside else {}
    axes[-1].legend(list(entries.values()), list(entries), fontsize="small", **placement)


def with_method(df: pd.DataFrame) -> pd.DataFrame:
    """Add a ``method`` column: the algo, with the critic size appended once several sizes appear.

    Curves are drawn per method, so runs of one algorithm with different critics never collapse into
    one series, while single-critic studies keep short labels.
    """
    if df["critic"].nunique() > 1:
        return df.assign(method=df["algo"] + " [" + df["critic"] + "]")
    return df.assign(method=df["algo"])


def _palette(labels: Sequence[str]) -> dict[str, tuple[float, float, float]]:
    labels = sorted(set(labels))
    return dict(zip(labels, sns.color_palette("colorblind", len(labels))))


def _check_runs(df: pd.DataFrame, metric: str, splits: Sequence[str]) -> None:
    """Check ``df`` is a loaded runs table holding ``metric`` on every split of ``splits``."""
    _require(df, [*RUN_KEYS, *EVALUATION_COLUMNS], "df")
    for split in splits:
        if not ((df["metric"] == metric) & (df["split"] == split)).any():
            raise ValueError(f"df holds no {metric!r} values on the {split!r} split")


CLOCK_LABELS = {"env steps": "environment steps", "updates": "gradient updates"}


def steps_label(df: pd.DataFrame) -> str:
    """What the runs' ``timesteps`` count, from each run's ``config.yml`` ``clock``: environment steps
    online, gradient updates offline (a table without ``run_dir``, or runs older than the clock, count
    env steps); both, named as such, where online and offline runs share an axis."""
    run_dirs = df["run_dir"].unique() if "run_dir" in df.columns else []
    clocks = ({read_analysis_config(run_dir).get("clock", "env steps") for run_dir in run_dirs}
              or {"env steps"})
    if len(clocks) > 1:
        return "environment steps (online) or gradient updates (offline)"
    return CLOCK_LABELS[clocks.pop()]


def plot_learning_curves(df: pd.DataFrame, metric: str = "success", curves: pd.DataFrame | None = None,
                         path: str | Path | None = None, reps: int = DEFAULT_REPS,
                         seed: int = DEFAULT_SEED) -> Figure:
    """``metric`` vs environment steps (offline runs: gradient updates, :func:`steps_label`) on the train
    (solid) and test (dashed) split, one panel per task.

    Lines are the IQM over seeds at each evaluation step, bands its 95% stratified bootstrap CI; one
    colour per method (see :func:`with_method`).

    Parameters
    ----------
    curves : pandas.DataFrame, optional
        ``learning_curves(df, metric)``, passed by the report so the figure shows its table's numbers.
    """
    _check_runs(df, metric, tuple(SPLIT_STYLES))
    if curves is None:
        curves = learning_curves(df, metric, tuple(SPLIT_STYLES), reps=reps, seed=seed)
    curves = with_method(curves)
    tasks = sorted(curves["task"].unique())
    palette = _palette(curves["method"])
    fig, axes = _panels(len(tasks))
    xlabel = steps_label(df)
    for ax, task in zip(axes, tasks):
        for (method, split), curve in curves[curves["task"] == task].groupby(["method", "split"]):
            color = palette[method]
            ax.plot(curve["timesteps"], curve["iqm"], color=color, linestyle=SPLIT_STYLES[split],
                    label=f"{method} {split}")
            ax.fill_between(curve["timesteps"], curve["ci_low"], curve["ci_high"], color=color, alpha=0.2,
                            linewidth=0)
        ax.set(title=task, xlabel=xlabel, ylabel=f"{metric} (IQM)")
        ax.xaxis.set_major_formatter(EngFormatter(sep=""))  # 400k, 1.2M: long step counts overlap
    _legend_of_all_panels(axes)  # beside: with ten curves a legend inside hides some of them
    fig.tight_layout()
    return _finish(fig, path)


def plot_train_vs_test(df: pd.DataFrame, metric: str = "success", summary: pd.DataFrame | None = None,
                       path: str | Path | None = None, reps: int = DEFAULT_REPS,
                       seed: int = DEFAULT_SEED) -> Figure:
    """Final train vs test IQM per algorithm (colour) and critic size (marker), 95% CIs, the x = y line.

    The paper's scaling figure: a point's distance below the diagonal is its generalization gap, so a
    bigger critic that moves a point towards the line narrows the gap. One panel per task.

    Parameters
    ----------
    summary : pandas.DataFrame, optional
        ``final_summary(df)``, passed by the report so the figure shows its table's numbers.
    """
    _check_runs(df, metric, tuple(SPLIT_STYLES))
    if summary is None:
        summary = final_summary(df, reps=reps, seed=seed)
    rows = summary[(summary["metric"] == metric) & summary["split"].isin(SPLIT_STYLES)]
    points = rows.pivot_table(index=["task", "algo", "critic"], columns="split", values="iqm").reset_index()
    missing = [split for split in SPLIT_STYLES if split not in points.columns]
    if missing:
        raise ValueError(f"df holds no final {metric!r} on the split(s) {missing}")
    points = points.dropna(subset=list(SPLIT_STYLES))
    bounds = rows.pivot_table(index=["task", "algo", "critic"], columns="split", values=["ci_low", "ci_high"])
    tasks = sorted(points["task"].unique())
    palette = _palette(points["algo"])
    critics = sorted(points["critic"].unique())
    fig, axes = _panels(len(tasks))
    for ax, task in zip(axes, tasks):
        for point in points[points["task"] == task].itertuples(index=False):  # 95% CIs behind the markers
            ci = bounds.loc[(point.task, point.algo, point.critic)]
            ax.errorbar(point.train, point.test, color=palette[point.algo], alpha=0.5, linewidth=1, zorder=1,
                        xerr=[[point.train - ci["ci_low", "train"]], [ci["ci_high", "train"] - point.train]],
                        yerr=[[point.test - ci["ci_low", "test"]], [ci["ci_high", "test"] - point.test]])
        sns.scatterplot(points[points["task"] == task], x="train", y="test", hue="algo", style="critic",
                        hue_order=list(palette), style_order=critics, palette=palette, s=80, ax=ax,
                        legend=ax is axes[-1])
        ax.plot([0, 1], [0, 1], color="gray", linestyle=":", label=IDENTITY_LABEL)
        ax.set(title=task, xlabel=f"train {metric} (IQM)", ylabel=f"test {metric} (IQM)",
               xlim=(-0.05, 1.05), ylim=(-0.05, 1.05), aspect="equal")
    axes[-1].legend(fontsize="small", loc="upper left")
    fig.tight_layout()
    return _finish(fig, path)


def plot_generalization_gap(df: pd.DataFrame, summary: pd.DataFrame | None = None,
                            path: str | Path | None = None, reps: int = DEFAULT_REPS,
                            seed: int = DEFAULT_SEED) -> Figure:
    """Final generalization gap (train - test success) per algorithm: IQM bars with 95% CI error bars.

    Bars are grouped by algorithm, one colour per critic size; one panel per task.
    """
    _check_runs(df, "success", ("gap",))
    if summary is None:
        summary = final_summary(df, reps=reps, seed=seed)
    gaps = summary[(summary["split"] == "gap") & (summary["metric"] == "success")]
    tasks = sorted(gaps["task"].unique())
    algos = sorted(gaps["algo"].unique())
    critics = sorted(gaps["critic"].unique())
    palette = _palette(critics)
    width = 0.8 / len(critics)
    fig, axes = _panels(len(tasks))
    for ax, task in zip(axes, tasks):
        for i, critic in enumerate(critics):
            bars = (gaps[(gaps["task"] == task) & (gaps["critic"] == critic)]
                    .set_index("algo").reindex(algos).dropna(subset=["iqm"]))
            x = np.array([algos.index(algo) for algo in bars.index]) - 0.4 + width * (i + 0.5)
            errors = np.stack([bars["iqm"] - bars["ci_low"], bars["ci_high"] - bars["iqm"]])
            ax.bar(x, bars["iqm"], width=width, yerr=errors, capsize=3, color=palette[critic],
                   label=f"critic {critic}")
        ax.axhline(0, color="black", linewidth=0.8)
        ax.set_xticks(range(len(algos)), algos, rotation=30, ha="right")
        ax.set(title=task, xlabel="algorithm", ylabel="gap: train - test success (IQM)")
    _legend_of_all_panels(axes, beside=False)
    fig.tight_layout()
    return _finish(fig, path)


EVALUATION_FIGURES = {  # file name -> title, in the order a report shows them
    "learning_curves": "Learning curves",
    "boxes_on_target": "Boxes on target",
    "train_vs_test": "Train vs test success",
    "gap": "Generalization gap",
}


def plot_evaluations(df: pd.DataFrame, summary: pd.DataFrame | None = None,
                     curves: pd.DataFrame | None = None, reps: int = DEFAULT_REPS, seed: int = DEFAULT_SEED
                     ) -> tuple[dict[str, Figure], dict[str, str]]:
    """The figures of an experiment's ``evaluations.csv`` files, by name (:data:`EVALUATION_FIGURES`).

    One set for the analysis report and docs/results.md alike. Boxes on target tell an agent that learns
    slowly (boxes creeping onto their targets) from one that does not learn, where success is zero for
    both. A figure whose rows ``df`` lacks is left out, with the reason in the second dict.

    Parameters
    ----------
    summary, curves : pandas.DataFrame, optional
        ``final_summary(df)`` and ``learning_curves(df)`` (success), passed so the figures show the
        caller's tables' numbers.
    """
    if summary is None:
        summary = final_summary(df, reps=reps, seed=seed)
    figures = {"learning_curves": plot_learning_curves(df, curves=curves, reps=reps, seed=seed)}
    skipped = {}
    if (df["metric"] == "boxes_on_target").any():
        figures["boxes_on_target"] = plot_learning_curves(df, metric="boxes_on_target", reps=reps, seed=seed)
    else:
        skipped["boxes_on_target"] = "evaluations.csv holds no metric=boxes_on_target rows"
    figures["train_vs_test"] = plot_train_vs_test(df, summary=summary)
    if (df["split"] == "gap").any():
        figures["gap"] = plot_generalization_gap(df, summary=summary)
    else:
        skipped["gap"] = "evaluations.csv holds no split=gap rows"
    return figures, skipped


def spearman_title(x: pd.Series, y: pd.Series) -> str:
    """``"Spearman ρ = -0.83"``, or ``n/a`` where rho is undefined (under two points, a constant input)."""
    if len(x) < 2 or x.nunique() < 2 or y.nunique() < 2:
        return "Spearman ρ = n/a"
    return f"Spearman ρ = {scipy.stats.spearmanr(x, y).statistic:.2f}"


def plot_off_support_vs_success(table: pd.DataFrame, path: str | Path | None = None) -> Figure:
    """Test success vs the fraction of visited states outside the training support, per algorithm.

    ``table`` has one row per run or per episode with columns ``algo, off_support_fraction, success``
    and, optionally, ``task`` (one marker per task, e.g. per box count). The title gives Spearman's rho
    over all rows: a negative rho says failures come with leaving the support, i.e. the paper's "open"
    failure mode rather than a failure to stitch known states.
    """
    _require(table, ("algo", "off_support_fraction", "success"), "table")
    palette = _palette(table["algo"])
    style = "task" if "task" in table.columns else None
    fig, axes = _panels(1)
    ax = axes[0]
    sns.scatterplot(table, x="off_support_fraction", y="success", hue="algo", hue_order=list(palette),
                    palette=palette, style=style,
                    style_order=sorted(table[style].unique()) if style else None, alpha=0.6, s=60, ax=ax)
    ax.set(title=spearman_title(table["off_support_fraction"], table["success"]),
           xlabel="off-support fraction of visited states", ylabel="test success", xlim=(-0.05, 1.05),
           ylim=(-0.05, 1.05))
    if style:
        ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0)
    fig.tight_layout()
    return _finish(fig, path)


MIN_EPISODES_PER_LENGTH = 20  # pooled episodes a point of plot_success_by_length needs


def plot_success_by_length(episodes: pd.DataFrame, path: str | Path | None = None) -> Figure:
    """Success rate per optimal solution length, train (solid) and test (dashed), one panel per task.

    Where the test curve lies below the train curve at the same length, the gap is not a matter of the
    test tasks being longer. Episodes of all seeds are pooled; a length is drawn where a split has at
    least :data:`MIN_EPISODES_PER_LENGTH` episodes of it. ``episodes`` holds rows of
    :func:`analysis.records.load_episodes` (``task``, ``algo``, ``split``, ``success``,
    ``optimal_length``).
    """
    _require(episodes, ("task", "algo", "split", "success", "optimal_length"), "episodes")
    rates = (episodes.groupby(["task", "algo", "split", "optimal_length"])["success"]
             .agg(["mean", "size"]).reset_index())
    rates = rates[rates["size"] >= MIN_EPISODES_PER_LENGTH]
    if rates.empty:
        raise ValueError(f"no optimal length has {MIN_EPISODES_PER_LENGTH} episodes of one split")
    palette = _palette(rates["algo"])
    tasks = sorted(episodes["task"].unique())
    fig, axes = _panels(len(tasks), sharey=True)
    for ax, task in zip(axes, tasks):
        for (algo, split), curve in rates[rates["task"] == task].groupby(["algo", "split"]):
            ax.plot(curve["optimal_length"], curve["mean"], SPLIT_STYLES[split], marker="o", markersize=3,
                    color=palette[algo], label=f"{algo} {split}")
        ax.set(title=task, xlabel="optimal solution length (steps)", ylabel="success rate",
               ylim=(-0.05, 1.05))
    _legend_of_all_panels(axes)
    fig.tight_layout()
    return _finish(fig, path)


def plot_success_by_episode_length(rows: pd.DataFrame, path: str | Path | None = None,
                                   reps: int = DEFAULT_REPS, seed: int = DEFAULT_SEED) -> Figure:
    """Train (solid) and test (dashed) success against steps per episode, one panel per task.

    Lines are the IQM over seeds, bands its 95% CI. Where the dashed line climbs to the solid one, the
    gap at the task's own time limit was a lack of time, not of stitching. ``rows`` are
    :func:`analysis.horizon.success_by_episode_length`'s.
    """
    _require(rows, ("task", "algo", "seed", "episode_length", "split", "success"), "rows")
    curves = summarize(rows.rename(columns={"success": "value"}),
                       by=["task", "algo", "episode_length", "split"], reps=reps, seed=seed)
    palette = _palette(curves["algo"])
    tasks = sorted(curves["task"].unique())
    fig, axes = _panels(len(tasks))
    for ax, task in zip(axes, tasks):
        for (algo, split), curve in curves[curves["task"] == task].groupby(["algo", "split"]):
            ax.plot(curve["episode_length"], curve["iqm"], SPLIT_STYLES[split], marker="o", markersize=3,
                    color=palette[algo], label=f"{algo} {split}")
            ax.fill_between(curve["episode_length"], curve["ci_low"], curve["ci_high"], color=palette[algo],
                            alpha=0.2, linewidth=0)
        ax.set(title=task, xlabel="steps per episode", ylabel="success (IQM)", ylim=(-0.05, 1.05))
        ax.set_xticks(sorted(curves["episode_length"].unique()))
    _legend_of_all_panels(axes)
    fig.tight_layout()
    return _finish(fig, path)


def n_boxes(task_id: str) -> int:
    """The number of boxes of a task id (``quarters-g6-b3`` -> 3)."""
    return int(dict(task_from_id(task_id).params)["n_boxes"])


def _by_box_count(table: pd.DataFrame) -> pd.DataFrame:
    """``table`` with an ``n_boxes`` column, checking its tasks differ in the box count alone."""
    table = table.assign(n_boxes=table["task"].map(n_boxes))
    others = table["task"].str.replace(r"-b\d+", "", regex=True).unique()
    if len(others) != 1:
        raise ValueError(f"the tasks must differ only in their box count, "
                         f"got {sorted(table['task'].unique())}")
    return table


def plot_success_by_box_count(summary: pd.DataFrame, metric: str = "success",
                              path: str | Path | None = None) -> Figure:
    """Final train and test IQM (95% CI error bars) per box count, one panel per algorithm.

    The paper's exact-stitching figure: the gap between a box count's two bars is the generalization
    gap, and how both fall with more boxes is how far stitching scales. A box count an algorithm has
    no runs of is marked "not run", so that an empty slot never reads as zero success.

    Parameters
    ----------
    summary : pandas.DataFrame
        ``final_summary(df)`` of runs on tasks that differ only in their number of boxes.
    """
    _require(summary, ("algo", "task", "split", "metric", "iqm", "ci_low", "ci_high"), "summary")
    rows = _by_box_count(summary[(summary["metric"] == metric) & summary["split"].isin(SPLIT_STYLES)])
    if rows.empty:
        raise ValueError(f"summary holds no final {metric!r} on the train or test split")
    if rows.duplicated(["algo", "n_boxes", "split"]).any():
        raise ValueError("summary has several rows per (algo, box count, split), e.g. two critic sizes: "
                         "draw one critic size at a time")
    algos, counts = sorted(rows["algo"].unique()), sorted(rows["n_boxes"].unique())
    palette = dict(zip(SPLIT_STYLES, sns.color_palette("colorblind", 2)))
    fig, axes = _panels(len(algos))
    width = 0.4
    for ax, algo in zip(axes, algos):
        for i, split in enumerate(SPLIT_STYLES):
            bars = (rows[(rows["algo"] == algo) & (rows["split"] == split)]
                    .set_index("n_boxes").reindex(counts))
            x = np.arange(len(counts)) - width / 2 + i * width
            errors = np.stack([bars["iqm"] - bars["ci_low"], bars["ci_high"] - bars["iqm"]])
            ax.bar(x, bars["iqm"], width=width, yerr=errors, capsize=3, color=palette[split], label=split)
        ran = set(rows.loc[rows["algo"] == algo, "n_boxes"])
        for position, count in enumerate(counts):
            if count not in ran:
                ax.text(position, 0.02, "not run", ha="center", va="bottom", rotation=90, color="grey",
                        bbox={"facecolor": "white", "edgecolor": "none"})
        ax.set_xticks(range(len(counts)), [str(count) for count in counts])
        ax.set_xlim(-0.6, len(counts) - 0.4)
        ax.set(title=algo, xlabel="boxes", ylabel=f"{metric} (IQM)", ylim=(0, 1.05))
    axes[-1].legend(fontsize="small", loc="upper right")
    fig.tight_layout()
    return _finish(fig, path)


def plot_failure_causes(episodes: pd.DataFrame, path: str | Path | None = None) -> Figure:
    """Test episodes by outcome per box count, one panel per algorithm: the measured ood_example.

    Each bar splits the pooled test episodes of a box count into successes and failures that stayed on
    the training support until solved or left it while solving (``OUTCOMES``). Red is the paper's
    explanation of failed exact stitching (rollouts drift into states never seen in training); grey is
    a failure on known states.

    Parameters
    ----------
    episodes : pandas.DataFrame
        Test-split rows of :func:`analysis.records.load_episodes` (``algo, task, success,
        left_before_solved``) on tasks that differ only in their number of boxes.
    """
    _require(episodes, ("algo", "task", "success", "left_before_solved"), "episodes")
    _require_test_split(episodes)
    table = _by_box_count(episodes)
    success, left = table["success"].astype(bool), table["left_before_solved"].astype(bool)
    outcome = np.select([success & ~left, success & left, ~success & ~left], OUTCOMES[:3], OUTCOMES[3])
    shares = (table.assign(outcome=outcome).groupby(["algo", "n_boxes"])["outcome"]
              .value_counts(normalize=True).unstack(fill_value=0.0)
              .reindex(columns=list(OUTCOMES), fill_value=0.0))
    algos, counts = sorted(table["algo"].unique()), sorted(table["n_boxes"].unique())
    fig, axes = _panels(len(algos))
    for ax, algo in zip(axes, algos):
        panel = shares.loc[algo].reindex(counts, fill_value=0.0)
        bottom = np.zeros(len(counts))
        for name in OUTCOMES:
            ax.bar(range(len(counts)), panel[name], bottom=bottom, color=OUTCOME_COLORS[name], label=name)
            bottom += panel[name].to_numpy()
        ax.set_xticks(range(len(counts)), [str(count) for count in counts])
        ax.set(title=algo, xlabel="boxes", ylabel="share of test episodes", ylim=(0, 1.0))
    axes[-1].legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0)
    fig.tight_layout()
    return _finish(fig, path)


def plot_first_off_support(episodes: pd.DataFrame, path: str | Path | None = None) -> Figure:
    """When test episodes first leave the training support while solving, per box count and algorithm.

    Box plots of the first off-support step (0 = the start state) of the episodes that left before
    they were solved (``left_before_solved``: episodes run on after the goal is reached, and a visit
    after that says nothing about stitching), successes and failures side by side in their
    :func:`plot_failure_causes` colours. A box count where no episode of an algorithm left while
    solving has no box in its panel.

    Parameters
    ----------
    episodes : pandas.DataFrame
        Test-split rows of :func:`analysis.records.load_episodes` (``algo, task, success,
        first_off_step, left_before_solved``) on tasks that differ only in their number of boxes.
    """
    _require(episodes, ("algo", "task", "success", "first_off_step", "left_before_solved"), "episodes")
    _require_test_split(episodes)
    table = _by_box_count(episodes)
    left = table[table["left_before_solved"].astype(bool)]
    if left.empty:
        raise ValueError("no episode left the training support before it was solved: "
                         "there is no first off-support step to plot")
    outcomes = list(OUTCOMES[1::2])  # the successes and the failures that left while solving
    left = left.assign(outcome=np.where(left["success"].astype(bool), *outcomes))
    algos, counts = sorted(table["algo"].unique()), sorted(table["n_boxes"].unique())
    fig, axes = _panels(len(algos))
    for ax, algo in zip(axes, algos):
        panel = left[left["algo"] == algo]
        if not panel.empty:
            sns.boxplot(panel, x="n_boxes", y="first_off_step", hue="outcome", order=counts,
                        hue_order=outcomes, palette=OUTCOME_COLORS, fliersize=2, legend=False, ax=ax)
        # How many episodes each box summarises: a box of two episodes looks like one of two hundred.
        for (count, outcome), steps in panel.groupby(["n_boxes", "outcome"])["first_off_step"]:
            x = counts.index(count) + (-0.2 if outcome == outcomes[0] else 0.2)
            ax.text(x, steps.max() + 2, f"n={len(steps)}", ha="center", va="bottom", fontsize="x-small")
        ax.set_xticks(range(len(counts)), [str(count) for count in counts])
        ax.set_xlim(-0.5, len(counts) - 0.5)
        ax.set(title=algo, xlabel="boxes", ylabel="first off-support step, before solved")
    # Built by hand: a panel without failures (or successes) would leave an outcome out of seaborn's.
    handles = [Patch(facecolor=OUTCOME_COLORS[name], label=name) for name in outcomes]
    axes[-1].legend(handles=handles, fontsize="small", loc="upper left", bbox_to_anchor=(1.02, 1.0),
                    borderaxespad=0)
    fig.tight_layout()
    return _finish(fig, path)


EXAMPLE_TITLES = {"failure_left": OUTCOMES[3], "failure_on_support": OUTCOMES[2], "success_left": OUTCOMES[1]}


def example_steps(length: int, first_off_step: int, first_success_step: int) -> dict[int, str]:
    """The steps an example episode is drawn at, each with what happens there.

    The start and the end; the last state on the support and the first off it, when the episode left
    it; the first solved state, when it was solved; for an episode that never left, its middle and the
    state before the end (a failure on known states usually ends in a loop, which these two show).
    Labels of one step are joined (``"start, first off support"``).
    """
    labels: dict[int, list[str]] = {}
    marks = [(0, "start")]
    if first_off_step >= 0:
        if first_off_step > 0:
            marks.append((first_off_step - 1, "last on support"))
        marks.append((first_off_step, "first off support"))
    else:
        marks += [(length // 2, ""), (length - 1, "")]
    if first_success_step >= 0:
        marks.append((first_success_step, "solved"))
    marks.append((length, "end"))
    for step, label in marks:
        labels.setdefault(step, []).append(label)
    return {step: ", ".join(filter(None, labels[step])) for step in sorted(labels)}


def quarter_corners(task_id: str) -> list[tuple[int, int, int]]:
    """``(row, column, size)`` of each quarter of a Quarters task (none for other regimes), for outlines.

    The quarter size is the task's generator's (which resolves its default), not worked out again here.
    """
    level = task_from_id(task_id).config("test").level
    if not isinstance(level, QuartersGenerator):
        return []
    n, q = level.grid_size, level.quarter_size
    return [(row, col, q) for row in (0, n - q) for col in (0, n - q)]


def plot_example_episodes(examples: pd.DataFrame, path: str | Path | None = None) -> Figure:
    """Whole test episodes as frames, one row per example: what an agent did where it left the support.

    The paper shows this as one picture (figure ood_example). Frames show the grid with its targets
    (yellow), boxes (brown) and the agent (red disc); a frame whose state training never visited has a
    red border and says so; on Quarters tasks the quarters are outlined. ``examples`` holds rows of
    :func:`analysis.records.load_examples`.
    """
    _require(examples, ("algo", "task", "seed", "kind", "episode", "states", "on_support", "targets",
                        "length", "first_off_step", "first_success_step"), "examples")
    rows = [(row, example_steps(int(row.length), int(row.first_off_step), int(row.first_success_step)))
            for row in examples.itertuples()]
    n_cols = max(len(steps) for _, steps in rows)
    fig = Figure(figsize=(1.9 * n_cols, 2.3 * len(rows)))
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(rows), n_cols, squeeze=False)
    off_color = OUTCOME_COLORS["failure, left while solving"]
    cell = 16  # pixels
    for ax_row, (row, steps) in zip(axes, rows):
        size = int(round(np.sqrt(row.states.shape[-1])))
        corners, boxes = quarter_corners(row.task), n_boxes(row.task)
        for ax, (step, what) in zip(ax_row, steps.items()):
            ax.imshow(grid_to_rgb(with_targets(row.states[step], row.targets).reshape(size, size), cell))
            for top, left, q in corners:
                ax.add_patch(Rectangle((left * cell - 0.5, top * cell - 0.5), q * cell, q * cell, fill=False,
                                       edgecolor="#505050", linewidth=1.5))
            off = not row.on_support[step]
            label = what
            if off and "off support" not in what:
                label = ", ".join(filter(None, (what, "off support")))
            ax.set_title(f"t = {step}\n{label}", fontsize="small", color=off_color if off else "black")
            ax.set_xticks([]), ax.set_yticks([])
            for spine in ax.spines.values():
                spine.set(color=off_color if off else "#a0a0a0", linewidth=3 if off else 1)
        for ax in ax_row[len(steps):]:
            ax.set_axis_off()
        ax_row[0].set_ylabel(f"{row.algo}, {boxes} box{'es' if boxes > 1 else ''}\n"
                             f"seed {row.seed}, episode {row.episode}\n{EXAMPLE_TITLES[row.kind]}",
                             fontsize="small")
    fig.tight_layout()
    return _finish(fig, path)


def visitation(observations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-cell agent visitation and box occupancy frequencies of observations ``(..., C)``.

    Returns two ``(n, n)`` arrays: the fraction of observations with the agent on each cell (sums to 1)
    and the fraction with a box lying on each cell (a carried box is not on the grid). Observation
    codes hide targets, so the box codes are {1, 5, 11} and the agent codes {3, 4, 5, 11}.
    """
    observations = np.asarray(observations)
    n_cells = observations.shape[-1] if observations.ndim else 0
    grid_size = int(round(np.sqrt(n_cells)))
    if observations.ndim < 2 or observations.size == 0 or grid_size ** 2 != n_cells:
        raise ValueError(f"observations must be a non-empty (..., C) array with C a square number of cells, "
                         f"got shape {observations.shape}")
    flat = observations.reshape(-1, n_cells)
    invalid = np.setdiff1d(np.unique(flat), OBSERVATION_CODES)
    if invalid.size:
        raise ValueError(f"observations hold codes {invalid.tolist()} outside the observation codes "
                         f"{OBSERVATION_CODES.tolist()}")
    codes = flat.astype(np.intp)
    agent = HAS_AGENT[codes].mean(axis=0).reshape(grid_size, grid_size)
    box = HAS_BOX[codes].mean(axis=0).reshape(grid_size, grid_size)
    return agent, box


def plot_visitation(observations: Mapping[str, np.ndarray], path: str | Path | None = None) -> Figure:
    """Agent visitation and box occupancy heatmaps on the grid, one row per split (train, test).

    Both splits share each column's colour scale, so a cell the test rollouts visit and the training
    rollouts never do stands out as bright in the bottom row only.

    Parameters
    ----------
    observations : mapping of str to numpy.ndarray
        Split name to observations ``(..., C)`` uint8 of that split's rollouts.
    """
    if not observations:
        raise ValueError("observations must map at least one split to its observations, got none")
    maps = {split: visitation(obs) for split, obs in observations.items()}
    vmax = [max(m[k].max() for m in maps.values()) for k in range(2)]
    fig, axes = _figure(len(maps), 2, style="white")
    for row, (split, split_maps) in zip(axes, maps.items()):
        for ax, grid, what, top in zip(row, split_maps, ("agent visitation", "box occupancy"), vmax):
            annotate = grid.shape[0] <= 8
            sns.heatmap(grid, vmin=0, vmax=top, cmap="rocket_r", annot=annotate, fmt=".2f", square=True,
                        ax=ax)
            ax.set(title=f"{split}: {what}", xlabel="column", ylabel="row")
    fig.tight_layout()
    return _finish(fig, path)


def plot_value_vs_distance(table: pd.DataFrame, path: str | Path | None = None) -> Figure:
    """Critic value per optimal distance to the goal: box plots, Spearman's rho in each title.

    A critic that ranks states by how far they are from the goal has rho near -1 (values fall with
    distance); ``table`` has columns ``optimal_distance`` and ``value`` (e.g. ``max_a Q(s, a, g)``),
    and optionally ``algo`` for one panel per algorithm. Unreachable (non-finite) distances are dropped.
    """
    _require(table, ("optimal_distance", "value"), "table")
    table = table[np.isfinite(table["optimal_distance"].astype(float))]
    if table.empty:
        raise ValueError("table holds no finite optimal_distance")
    table = table.assign(optimal_distance=table["optimal_distance"].astype(int))
    groups = list(table.groupby("algo")) if "algo" in table.columns else [("critic", table)]
    fig, axes = _panels(len(groups), sharey=False)
    for ax, (name, group) in zip(axes, groups):
        with warnings.catch_warnings():
            # seaborn 0.13 passes matplotlib >= 3.11 the deprecated ``vert``; nothing to fix on our side.
            warnings.simplefilter("ignore", MatplotlibDeprecationWarning)
            sns.boxplot(group, x="optimal_distance", y="value", color="C0", fliersize=2, ax=ax)
        ax.set(title=f"{name}: {spearman_title(group['optimal_distance'], group['value'])}",
               xlabel="optimal distance to the goal (steps)", ylabel="critic value")
    fig.tight_layout()
    return _finish(fig, path)


def _interval(ax: Axes, x: pd.Series, rows: pd.DataFrame, color: tuple[float, float, float], label: str,
              **kwargs) -> None:
    """IQM points of ``rows`` at ``x``, joined by a line, with their 95% CIs as error bars."""
    errors = np.stack([rows["iqm"] - rows["ci_low"], rows["ci_high"] - rows["iqm"]])
    ax.errorbar(x, rows["iqm"], yerr=errors, color=color, marker="o", capsize=3, label=label, **kwargs)


def plot_small_vs_big(summary: pd.DataFrame, small: str = "small", big: str = "big",
                      path: str | Path | None = None) -> Figure:
    """The paper's scaling figure: per agent, the final IQM with the ``small`` critic (x) against the
    ``big`` one (y), 95% CIs as error bars both ways, one panel for test success and one for the gap.

    Above the x = y line on test success (below it on the gap), the bigger critic stitched better.

    Parameters
    ----------
    summary : pandas.DataFrame
        :func:`analysis.scaling.size_summary` (``critic`` holds the size); agents that lack either size
        are left out.
    """
    _require(summary, ("algo", "critic", "split", "iqm", "ci_low", "ci_high"), "summary")
    sizes = summary[summary["critic"].isin((small, big))].set_index(["split", "algo", "critic"])
    algos = sorted(algo for algo, group in summary.groupby("algo") if {small, big} <= set(group["critic"]))
    if not algos:
        raise ValueError(f"no agent has records of both the {small!r} and the {big!r} critic")
    palette = _palette(algos)
    fig, axes = _panels(2, sharey=False)
    for ax, (split, what) in zip(axes, (("test", "test success"), ("gap", "gap: train - test success"))):
        for algo in algos:
            x, y = sizes.loc[(split, algo, small)], sizes.loc[(split, algo, big)]
            ax.errorbar(x["iqm"], y["iqm"], color=palette[algo], marker="o", capsize=3, label=algo,
                        xerr=[[x["iqm"] - x["ci_low"]], [x["ci_high"] - x["iqm"]]],
                        yerr=[[y["iqm"] - y["ci_low"]], [y["ci_high"] - y["iqm"]]])
        low = -1.05 if split == "gap" else -0.05
        ax.plot([low, 1.05], [low, 1.05], color="gray", linestyle=":", label=IDENTITY_LABEL)
        ax.set(title=what, xlabel=f"{small} critic (IQM)", ylabel=f"{big} critic (IQM)", xlim=(low, 1.05),
               ylim=(low, 1.05), aspect="equal")
    _legend_of_all_panels(axes)
    fig.tight_layout()
    return _finish(fig, path)


def plot_capacity_curve(summary: pd.DataFrame, min_sizes: int = CURVE_SIZES,
                        path: str | Path | None = None) -> Figure:
    """Final test success and gap (IQM, 95% CI error bars) against the critic's parameter count (log
    scale), one panel per agent with at least ``min_sizes`` sizes: a curve, not two points.

    Parameters
    ----------
    summary : pandas.DataFrame
        :func:`analysis.scaling.size_summary`, with its ``parameters`` column.
    """
    _require(summary, ("algo", "critic", "parameters", "split", "iqm", "ci_low", "ci_high"), "summary")
    algos = sorted(algo for algo, group in summary.groupby("algo") if group["critic"].nunique() >= min_sizes)
    if not algos:
        raise ValueError(f"no agent has records of {min_sizes} critic sizes or more")
    palette = dict(zip(("test", "gap"), sns.color_palette("colorblind", 2)))
    fig, axes = _panels(len(algos))
    for ax, algo in zip(axes, algos):
        for split, color in palette.items():
            rows = summary[(summary["algo"] == algo) & (summary["split"] == split)].sort_values("parameters")
            _interval(ax, rows["parameters"], rows, color, SPLIT_LABELS[split])
        ax.axhline(0, color="black", linewidth=0.8)
        ax.set_xscale("log")
        ax.set(title=algo, xlabel="critic parameters", ylabel="success (IQM)")
    _legend_of_all_panels(axes)
    fig.tight_layout()
    return _finish(fig, path)


def plot_by_n_on_target(summary: pd.DataFrame, path: str | Path | None = None) -> Figure:
    """Final train and test success and the gap (IQM, 95% CI error bars) against the boxes on their
    targets in training, one panel per (grid size, agent): the paper's box-count figure, where a gap
    that widens with more boxes on target is stitching getting harder.

    Parameters
    ----------
    summary : pandas.DataFrame
        :func:`analysis.box_count.box_count_summary` (``grid_size`` and ``n_on_target`` columns).
    """
    _require(summary, ("algo", "grid_size", "n_on_target", "split", "iqm", "ci_low", "ci_high"), "summary")
    panels = sorted(summary.groupby(["grid_size", "algo"]).groups)
    palette = dict(zip(("train", "test", "gap"), sns.color_palette("colorblind", 3)))
    fig, axes = _panels(len(panels))
    counts = sorted(summary["n_on_target"].unique())
    for ax, (grid_size, algo) in zip(axes, panels):
        for split, color in palette.items():
            rows = summary[(summary["algo"] == algo) & (summary["grid_size"] == grid_size)
                           & (summary["split"] == split)].sort_values("n_on_target")
            _interval(ax, rows["n_on_target"], rows, color, SPLIT_LABELS[split])
        ax.axhline(0, color="black", linewidth=0.8)
        ax.set_xticks(counts, [str(count) for count in counts])
        ax.set(title=f"{algo}, {grid_size}x{grid_size}", xlabel="boxes on target in training",
               ylabel="success (IQM)")
    _legend_of_all_panels(axes)
    fig.tight_layout()
    return _finish(fig, path)
