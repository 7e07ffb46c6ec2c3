"""Rebuild the figures of docs/results.md that come from committed tables (no run directories needed).

- ``results/few_to_many_1m.{png,pdf}``: learning curves (IQM over seeds, 95% bootstrap band) of
  ``results/few_to_many_1m.csv``, the 1M-step Few-to-Many follow-up
  (``sb3-stitch sweep zoo_configs/sweeps/few_to_many_1m.yml`` reruns it).

The comparison's figures (``train_vs_test.png``, ``learning_curves.png``) are drawn by
``sb3-stitch analyze`` from the runs of ``zoo_configs/sweeps/comparison.yml``.

Run: ``python docs/make_results.py``
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from analysis.plots import plot_learning_curves

RESULTS = Path(__file__).resolve().parent / "results"
TASK = "few_to_many-g4-b3-m1"


def few_to_many_1m() -> list[Path]:
    table = pd.read_csv(RESULTS / "few_to_many_1m.csv")
    df = table.rename(columns={"agent": "algo", "success": "value"}).assign(task=TASK, critic="small",
                                                                            metric="success")
    plot_learning_curves(df, path=RESULTS / "few_to_many_1m")
    return [RESULTS / "few_to_many_1m.png", RESULTS / "few_to_many_1m.pdf"]


if __name__ == "__main__":
    for path in few_to_many_1m():
        print(f"wrote {path}")
