"""Fabricated records of offline runs (``config.yml`` with a dataset, ``evaluations.csv``, ``record.json``
with critic ranks, ``episodes.csv``): what the offline table and the results page's offline block read,
without training."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from sb3_stitch.common.run_state import COMPLETE, write_run_state
from sb3_stitch.runs import write_config

TASK = "few_to_many-g4-b3-m1"


def fake_offline_record(root: Path, algo: str, kind: str, seed: int, success: dict[str, float],
                        ranks: dict[str, float | None]) -> Path:
    """A record of an offline run on a ``kind`` dataset: its final success and critic rank per split."""
    run_dir = root / algo / TASK / f"offline_{kind}" / f"seed_{seed}"
    run_dir.mkdir(parents=True)
    run = {"algo": algo, "task_id": TASK, "variant": f"offline_{kind}", "seed": seed, "n_timesteps": 200}
    write_config(run_dir, {**run, "critic": "small", "clock": "updates",
                           "dataset": {"path": f"datasets/{TASK}/{kind}", "task_id": TASK, "kind": kind}})
    curve = {**success, "gap": success["train"] - success["test"]}  # as the evaluation callback logs it
    pd.DataFrame([{"timesteps": steps, "split": split, "metric": "success", "value": value * steps / 200}
                  for steps in (100, 200) for split, value in curve.items()]
                 ).to_csv(run_dir / "evaluations.csv", index=False)
    write_run_state(run_dir, COMPLETE, 200, 200)
    figures = {"left_support": 0.0, "off_support_fraction": 0.0, "success_stayed": None, "success_left": None,
               "greedy_success": 0.0, "greedy_failures_looping": None}
    (run_dir / "record.json").write_text(json.dumps({
        "run": run, "support": {"n_states": 10, "coverage": 0.5, "n_reachable": 20},
        "test_setup": {"label": "open", "closed_fraction": 0.0},
        "splits": {split: {"success": value, **figures, "critic_rank_correlation": ranks[split]}
                   for split, value in success.items()}}))
    pd.DataFrame({"split": ["train", "test"], "episode": [0, 0], "success": [1, 0],
                  "off_support_fraction": [0.0, 0.0], "first_off_step": [-1, -1],
                  "first_success_step": [3, -1]}).to_csv(run_dir / "episodes.csv", index=False)
    return run_dir


def offline_records(root: Path) -> Path:
    """DQN-MC on expert and noisy datasets (three seeds each) and GCBC, without a value function."""
    for seed, (train, rank) in enumerate([(0.9, 0.8), (0.7, 0.6), (0.8, 0.7)]):
        fake_offline_record(root, "gcdqn_mc", "expert", seed, {"train": train, "test": train / 2},
                            {"train": rank, "test": rank - 0.5})
        fake_offline_record(root, "gcdqn_mc", "noisy", seed, {"train": 1.0, "test": 0.5},
                            {"train": 0.9, "test": 0.9})
    fake_offline_record(root, "gcbc", "expert", 0, {"train": 0.5, "test": 0.1}, {"train": None, "test": None})
    return root
