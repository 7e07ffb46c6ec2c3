"""Rebuild every table and figure of docs/results.md from the committed records under docs/results/.

Run: ``python docs/make_results.py`` (no run directories, models or GPU needed; about a minute).

Each experiment's records were exported from its sweep's runs with
``python -m analysis.records runs/<sweep> --out docs/results/<sweep>``; this script then

- writes the tables into docs/results.md between ``<!-- results:NAME -->`` markers (the prose around
  them is left alone), and as CSV next to the records;
- draws the figures into ``docs/results/<sweep>/figures/`` (PNG + PDF).

An experiment whose records are not there yet is reported and skipped.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd

from analysis import plots
from analysis.experiments import experiment_table, markdown, replace_block, tuning_table
from analysis.runs import load_runs
from analysis.stats import final_summary, learning_curves

DOCS = Path(__file__).resolve().parent
RESULTS = DOCS / "results"
DOCUMENT = DOCS / "results.md"

TUNING = "tuning_few_to_many"
MC_VS_TD = "mc_vs_td_few_to_many_4x4"
ENERGY = "crl_energy_few_to_many_4x4"
PROBE_5X5 = "few_to_many_5x5_probe"


def figures(name: str, roots: list[Path]) -> list[Path]:
    """Learning curves, train vs test (with x = y) and the gap bars of one experiment's records."""
    df = load_runs(roots)
    out = RESULTS / name / "figures"
    summary = final_summary(df[df["metric"] == "success"])
    curves = learning_curves(df)
    plots.plot_learning_curves(df, curves=curves, path=out / "learning_curves")
    plots.plot_train_vs_test(df, summary=summary, path=out / "train_vs_test")
    plots.plot_generalization_gap(df, summary=summary, path=out / "gap")
    return [out / f"{figure}.png" for figure in ("learning_curves", "train_vs_test", "gap")]


def tuning_block() -> str:
    table = tuning_table(RESULTS / TUNING)
    table.to_csv(RESULTS / TUNING / "tuning.csv", index=False)
    shown = table.assign(chosen=table["chosen"].map({True: "**chosen**", False: ""}))
    return markdown(shown.drop(columns="timesteps"))


def experiment_block(name: str, roots: list[Path]) -> str:
    table = experiment_table(roots)
    table.to_csv(RESULTS / name / "summary.csv", index=False)
    figures(name, roots)
    return markdown(table.rename(columns={"algo": "agent", "train": "train success", "test": "test success",
                                          "gap": "gap (train - test)", "n_seeds": "seeds",
                                          "train_at_80": "train at 80%"}))


def curve_block(name: str) -> str:
    """The learning curve of a probe, as a small table (IQM over its seeds at every evaluation)."""
    df = load_runs(RESULTS / name)
    curves = learning_curves(df, splits=("train",))
    figures_dir = RESULTS / name / "figures"
    plots.plot_learning_curves(df[df["split"].isin(["train", "test"])], path=figures_dir / "learning_curves")
    wide = curves.pivot_table(index="timesteps", columns="algo", values="iqm").reset_index()
    return markdown(wide.rename(columns={"timesteps": "env steps"}))


BLOCKS = {
    "tuning": (TUNING, tuning_block),
    "mc_vs_td": (MC_VS_TD, lambda: experiment_block(MC_VS_TD, [RESULTS / MC_VS_TD])),
    "energy": (ENERGY, lambda: experiment_block(ENERGY, [RESULTS / ENERGY, *sorted((RESULTS / MC_VS_TD / "crl")
                                                                                     .glob("*"))])),
    "probe_5x5": (PROBE_5X5, lambda: curve_block(PROBE_5X5)),
}


def main() -> int:
    text = DOCUMENT.read_text()
    for block, (records, build) in BLOCKS.items():
        if not (RESULTS / records).is_dir():
            print(f"skipped {block}: no records in {RESULTS / records}", file=sys.stderr)
            continue
        text = replace_block(text, block, build())
        print(f"rebuilt {block} from {RESULTS / records}")
    DOCUMENT.write_text(text)
    return 0


if __name__ == "__main__":
    pd.set_option("display.width", 200)
    sys.exit(main())
