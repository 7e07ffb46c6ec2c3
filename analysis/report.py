"""Write the analysis of a set of runs: CSV tables, every figure (PNG + PDF) and ``report.md``.

The part of the report read from ``evaluations.csv`` (success tables, learning curves, train vs test,
generalization gap) always runs. The part that needs the trained models (off-support fraction of test
rollouts, visitation heatmaps, critic value vs optimal distance, closed/open labels) also needs
``model.zip`` and ``train_support.npz`` in the run directories and the rollout, support, planner and
measures modules of this package; when either is missing the report says which sections it skipped
and why instead of failing, so a quick look at curves never waits on models.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from rich.console import Console
from rich.markup import escape
from tqdm import tqdm

from analysis import plots
from analysis.measures import closed_vs_open, episode_table, off_support, visited_pairs
from analysis.planner import optimal_lengths_from
from analysis.playback import TrainedRun, critic_values
from analysis.runs import find_run_dirs, incomplete_runs, load_runs
from analysis.stats import (CONFIDENCE, DEFAULT_REPS, DEFAULT_SEED, final_summary, learning_curves,
                            markdown_table, print_table, save_table, success_overview)
from envs.validation import check_positive_int
from sb3_stitch.common.rollouts import rollout
from sb3_stitch.common.support import SupportIndex
from sb3_stitch.layout import MODEL_FILE, SUPPORT_FILE

DEFAULT_EPISODES = 20
DEFAULT_VALUE_STATES = 500
INCOMPLETE_SUFFIX = " (incomplete)"  # the label of incomplete runs kept by include_incomplete
REPORT_FILE = "report.md"
FIGURES_DIR = "figures"
ROLLOUT_SECTIONS = ("closed/open labels", "off-support fraction vs test success", "visitation heatmaps",
                    "critic value vs optimal distance")
TEST_SECTIONS = tuple(section for section in ROLLOUT_SECTIONS if section != "visitation heatmaps")


@dataclass(frozen=True)
class RolloutAPI:
    """The calls into the rollout, support, planner and measures modules that the report makes.

    Gathered in one place so the report reaches those modules through these five functions only (and
    tests can stand in for them):

    - ``load_support(path)``: :meth:`sb3_stitch.common.support.SupportIndex.load`;
    - ``rollout(policy, env_config, n_episodes, seed)``: :func:`sb3_stitch.common.rollouts.rollout`, whose
      ``Rollouts`` give ``states`` (E, T + 1, C), ``goals`` (E, C), ``success`` (E,), ``init_grids``
      and ``step_mask()``;
    - ``off_support(rollouts, support)``: :func:`analysis.measures.off_support` (``off_fraction`` and
      ``first_off_step``, (E,) each);
    - ``closed_vs_open(init_grids, support)``: :func:`analysis.measures.closed_vs_open` (``label``,
      ``closed_fraction``);
    - ``optimal_distances(observations, goals)``: :func:`analysis.planner.optimal_lengths_from`.
    """

    load_support: Callable[[Path], Any]
    rollout: Callable[[Any, Any, int, int], Any]
    off_support: Callable[[Any, Any], Any]
    closed_vs_open: Callable[[np.ndarray, Any], Any]
    optimal_distances: Callable[[np.ndarray, np.ndarray], np.ndarray]


def rollout_api() -> RolloutAPI:
    """The functions the model-based sections call (a seam for tests that fake them)."""
    return RolloutAPI(SupportIndex.load, rollout, off_support, closed_vs_open, optimal_lengths_from)


@dataclass
class Report:
    """Markdown sections, the files written and the sections skipped, as the report is built."""

    out_dir: Path
    lines: list[str] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)

    def table(self, table: pd.DataFrame, name: str) -> None:
        self.files.append(save_table(table, self.out_dir / f"{name}.csv"))

    def figure(self, fig: Figure, name: str, caption: str) -> None:
        paths = plots.save_figure(fig, self.out_dir / FIGURES_DIR / slug(name))
        self.files.extend(paths)
        self.lines += [f"![{caption}]({paths[0].relative_to(self.out_dir).as_posix()})", ""]


def slug(name: str) -> str:
    """A file-name-safe version of a label such as ``"gcdqn_td [big]"`` (no dots: suffixes are added)."""
    return re.sub(r"[^A-Za-z0-9_-]+", "_", name).strip("_")


def _evaluation_sections(report: Report, df: pd.DataFrame, reps: int, seed: int, console: Console) -> None:
    """The final-success table, the learning curves and :func:`analysis.plots.plot_evaluations`' figures,
    from evaluations.csv alone."""
    summary = final_summary(df, reps=reps, seed=seed)
    curves = learning_curves(df, reps=reps, seed=seed)
    report.table(summary, "final_summary")
    report.table(curves, "learning_curves")
    overview = success_overview(summary)
    print_table(overview, title=f"Final success: IQM [{CONFIDENCE:.0%} CI] over seeds", console=console)
    report.lines += ["## Final success", "",
                     f"IQM over seeds of the last evaluation, {CONFIDENCE:.0%} stratified bootstrap CI "
                     f"({reps} replications, seed {seed}); gap = train - test. Every metric is in "
                     "`final_summary.csv`, the curves in `learning_curves.csv`.", "",
                     markdown_table(overview), ""]
    figures, skipped = plots.plot_evaluations(df, summary=summary, curves=curves, reps=reps, seed=seed)
    for name, title in plots.EVALUATION_FIGURES.items():
        if name in figures:
            report.lines += [f"## {title}", ""]
            report.figure(figures[name], name, title.lower())
        else:
            report.skipped.append(f"{title.lower()}: {skipped[name]}")


@dataclass
class RunRollouts:
    """What the model-based sections need from one run's rollouts; the test split's figures are None
    for a run that did not evaluate it (a tuning run)."""

    episodes: pd.DataFrame  # one row per episode: split, episode, success, off_support_fraction
    observations: dict[str, np.ndarray]  # split -> every state visited within its episode, (N, C)
    values: pd.DataFrame | None  # optimal_distance, value of sampled test states
    label: str | None  # closed / open, from the test start states
    closed_fraction: float | None  # test episodes with an optimal solution on the training support


def roll_out_run(run_dir: Path, api: RolloutAPI, n_episodes: int, seed: int, value_states: int
                 ) -> RunRollouts:
    """Roll out a run's model on the splits it evaluated, measure its support and critic values.

    The episodes are :meth:`analysis.playback.TrainedRun.roll_out`'s (``api.rollout`` plays them); the
    closed/open label and the critic probe, on up to ``value_states`` states of the test rollouts, are
    about the test split, and left out for a run that never evaluated it.
    """
    run = TrainedRun.load(run_dir)
    support = api.load_support(run_dir / SUPPORT_FILE)
    played = run.roll_out(n_episodes, seed, play=api.rollout)
    episodes = [episode_table(split, rollouts, api.off_support(rollouts, support))
                for split, rollouts in played.items()]
    observations = {split: rollouts.states[rollouts.step_mask()] for split, rollouts in played.items()}
    if "test" not in played:
        return RunRollouts(pd.concat(episodes, ignore_index=True), observations, None, None, None)
    test = played["test"]
    states, goals = visited_pairs(test, value_states, seed)
    values = pd.DataFrame({"optimal_distance": np.asarray(api.optimal_distances(states, goals), dtype=float),
                           "value": critic_values(run.model, states, goals)})
    closed = api.closed_vs_open(test.init_grids, support)
    return RunRollouts(pd.concat(episodes, ignore_index=True), observations, values, str(closed.label),
                       float(closed.closed_fraction))


@dataclass
class RolloutTables:
    """The rollouts of every run with a model, labelled by run (algo, task, critic, seed); ``values`` and
    ``labels`` are empty when no run evaluated the test split."""

    episodes: pd.DataFrame  # one row per (run, split, episode)
    values: pd.DataFrame  # one row per probed state, with a ``method`` label for the figures
    labels: pd.DataFrame  # one row per run: closed / open
    observations: dict[tuple[str, str], dict[str, np.ndarray]]  # (task, method) -> split -> pooled states


def roll_out_runs(df: pd.DataFrame, run_dirs: list[Path], api: RolloutAPI, n_episodes: int, seed: int,
                  value_states: int) -> RolloutTables:
    """:func:`roll_out_run` for every run (with a progress bar), gathered into labelled tables."""
    identity = plots.with_method(df[["run_dir", "algo", "task", "critic", "seed"]].drop_duplicates())
    identity = identity.set_index("run_dir")
    episodes, values, labels, pooled = [], [], [], {}
    for run_dir in tqdm(run_dirs, desc="rolling out models", unit="run"):
        run = roll_out_run(run_dir, api, n_episodes, seed, value_states)
        who = identity.loc[str(run_dir)]
        keys = {"algo": who["algo"], "task": who["task"], "critic": who["critic"], "seed": who["seed"]}
        episodes.append(run.episodes.assign(**keys))
        if run.values is not None:
            values.append(run.values.assign(**keys, method=who["method"]))
            labels.append({**keys, "label": run.label, "closed_fraction": run.closed_fraction})
        for split, obs in run.observations.items():
            pooled.setdefault((who["task"], who["method"]), {}).setdefault(split, []).append(obs)
    observations = {group: {split: np.concatenate(obs) for split, obs in splits.items()}
                    for group, splits in sorted(pooled.items())}
    return RolloutTables(pd.concat(episodes, ignore_index=True),
                         pd.concat(values, ignore_index=True) if values else pd.DataFrame(),
                         pd.DataFrame(labels), observations)


def _model_figures(report: Report, tables: RolloutTables, n_episodes: int, value_states: int) -> None:
    """The visitation figures and, where some run evaluated the test split, the closed/open table and
    the off-support and critic figures, from the rollout tables."""
    if tables.labels.empty:
        report.skipped.append(f"{', '.join(TEST_SECTIONS)}: no run evaluated the test split (eval.splits)")
        _visitation_figures(report, tables)
        return
    labels = tables.labels.groupby(["task", "algo", "critic", "label"]).size().rename("runs").reset_index()
    report.lines += ["## Closed vs open", "",
                     "A run is *closed* when (nearly) every test episode has an optimal solution on the "
                     "run's training support, *open* otherwise (`stitching_labels.csv`: per run, with the "
                     "closed fraction of its test episodes).", "",
                     markdown_table(labels), ""]
    report.lines += ["## Off-support fraction vs test success", "",
                     f"Per run: mean over {n_episodes} test episodes (`rollout_episodes.csv`).", ""]
    test = tables.episodes[tables.episodes["split"] == "test"]
    per_run = test.groupby(["task", "algo", "critic", "seed"], as_index=False)[
        ["off_support_fraction", "success"]].mean()
    # The figures colour by their "algo" column: give them the method label (algo [critic]).
    per_run = plots.with_method(per_run).drop(columns="algo").rename(columns={"method": "algo"})
    for task, group in per_run.groupby("task"):
        report.lines += [f"### {task}", ""]
        report.figure(plots.plot_off_support_vs_success(group), f"off_support_{task}",
                      f"off-support fraction vs test success, {task}")
    _visitation_figures(report, tables)
    report.lines += ["## Critic value vs optimal distance", "",
                     f"Up to {value_states} test states per run, `max_a Q(s, a, g)` against the planner's "
                     "fewest steps to the goal (`critic_values.csv`).", ""]
    for task, group in tables.values.groupby("task"):
        report.lines += [f"### {task}", ""]
        panels = group.drop(columns="algo").rename(columns={"method": "algo"})
        report.figure(plots.plot_value_vs_distance(panels), f"critic_value_{task}",
                      f"critic value vs optimal distance, {task}")


def _visitation_figures(report: Report, tables: RolloutTables) -> None:
    """Per task and method, where the rollouts of each evaluated split went."""
    report.lines += ["## Visitation", "", "Agent visitation and box occupancy of the rollouts, pooled over "
                     "seeds; the rows share each column's colour scale.", ""]
    for (task, method), observations in tables.observations.items():
        report.lines += [f"### {task}, {method}", ""]
        report.figure(plots.plot_visitation(observations), f"visitation_{task}_{method}",
                      f"visitation, {task}, {method}")


def _model_sections(report: Report, df: pd.DataFrame, run_dirs: list[Path], n_episodes: int, seed: int,
                    value_states: int) -> None:
    """Roll out the runs that have a model and a support, or record why these sections are skipped."""
    ready = [d for d in run_dirs if (d / MODEL_FILE).is_file() and (d / SUPPORT_FILE).is_file()]
    if not ready:
        report.skipped.append(f"{', '.join(ROLLOUT_SECTIONS)}: no run directory holds both {MODEL_FILE} and "
                              f"{SUPPORT_FILE}")
        return
    api = rollout_api()  # our own modules: an ImportError here is a bug to report, not a section to skip
    if len(ready) < len(run_dirs):
        report.skipped.append(f"rollouts of {len(run_dirs) - len(ready)} of {len(run_dirs)} runs: they lack "
                              f"{MODEL_FILE} or {SUPPORT_FILE}")
    tables = roll_out_runs(df, ready, api, n_episodes, seed, value_states)
    report.table(tables.episodes, "rollout_episodes")
    if not tables.labels.empty:  # both are about the test split
        report.table(tables.values, "critic_values")
        report.table(tables.labels, "stitching_labels")
    _model_figures(report, tables, n_episodes, value_states)


def _apart_if_incomplete(df: pd.DataFrame) -> pd.DataFrame:
    """``df`` with the ``algo`` of incomplete runs suffixed by ``INCOMPLETE_SUFFIX``.

    An interrupted run's last evaluation comes from an earlier step than a complete run's, so pooling
    the two would put an early value into a "final" IQM; as an agent of their own, incomplete runs
    are summarised and drawn apart from the complete ones, by every table and figure alike.
    """
    return df.assign(algo=df["algo"].where(df["complete"], df["algo"] + INCOMPLETE_SUFFIX))


def write_report(run_dirs: str | Path | Iterable[str | Path], out_dir: str | Path,
                 rollout_episodes: int = DEFAULT_EPISODES, seed: int = DEFAULT_SEED, reps: int = DEFAULT_REPS,
                 value_states: int = DEFAULT_VALUE_STATES, include_incomplete: bool = False,
                 console: Console | None = None) -> Path:
    """Analyse the runs under ``run_dirs`` and write tables, figures and ``report.md`` to ``out_dir``.

    Parameters
    ----------
    run_dirs : path or iterable of paths
        Run directories and/or roots holding them (see :func:`analysis.runs.find_run_dirs`).
    out_dir : path
        Created if needed; receives ``*.csv``, ``figures/*.png|pdf`` and ``report.md``.
    rollout_episodes : int
        Episodes per split and run for the model-based sections.
    seed : int
        Seeds both the bootstrap and the rollouts, so a report is reproducible.
    reps : int
        Bootstrap replications of every confidence interval.
    value_states : int
        Test states per run on which the critic is compared with the optimal distance.
    include_incomplete : bool
        Analyse interrupted, failed and running runs too, each as the agent ``<algo> (incomplete)``
        so that no statistic pools them with complete runs; by default they are left out and only
        listed.
    console : rich.console.Console, optional
        Where the tables are printed (stdout by default).

    Returns
    -------
    pathlib.Path
        The written ``report.md``.
    """
    check_positive_int(rollout_episodes=rollout_episodes, value_states=value_states)
    console = console or Console()
    run_dirs = find_run_dirs(run_dirs)  # a list: an iterable argument is read more than once below
    incomplete = incomplete_runs(run_dirs)
    df = _apart_if_incomplete(load_runs(run_dirs, include_incomplete=include_incomplete))
    paths = [Path(d) for d in df["run_dir"].unique()]
    report = Report(Path(out_dir))
    report.out_dir.mkdir(parents=True, exist_ok=True)
    _evaluation_sections(report, df, reps, seed, console)
    _model_sections(report, df, paths, rollout_episodes, seed, value_states)

    def listed(column: str) -> str:
        return ", ".join(sorted(df[column].unique()))

    header = ["# sb3-stitch report", "",
              f"{len(paths)} runs: algorithms {listed('algo')}; tasks {listed('task')}; critics "
              f"{listed('critic')}; {df['seed'].nunique()} seed(s).", ""]
    if incomplete:
        verb = f"included as agents of their own, `<algo>{INCOMPLETE_SUFFIX}`, in every table and figure" \
            if include_incomplete else \
            "left out (`--include-incomplete` keeps them)"
        header += [f"**Incomplete runs** ({verb})", "",
                   *[f"- `{d}`: {status}" for d, status in incomplete], ""]
        for run_dir, status in incomplete:
            console.print(f"[yellow]incomplete[/yellow] {escape(str(run_dir))}: {escape(status)}"
                          f"{'' if include_incomplete else ' (left out)'}")
    if report.skipped:
        header += ["**Skipped sections**", "", *[f"- {reason}" for reason in report.skipped], ""]
        for reason in report.skipped:
            console.print(f"[yellow]skipped[/yellow] {escape(reason)}")
    files = ["## Files", "", *(f"- `{path.relative_to(report.out_dir).as_posix()}`" for path in report.files),
             ""]
    path = report.out_dir / REPORT_FILE
    path.write_text("\n".join(header + report.lines + files))
    console.print(f"report written to {path}")
    return path
