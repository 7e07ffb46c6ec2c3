"""docs/results.md is what its one command rebuilds from the committed records.

The issues promise that ``python docs/make_results.py`` rebuilds every table of docs/results.md from
docs/results/ alone. This runs it on a copy of both and asserts the page comes out unchanged, so a
record committed without rebuilding the page (or a change to the analysis that moves a number) fails.
"""

from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"


def load_make_results():
    spec = importlib.util.spec_from_file_location("make_results", DOCS / "make_results.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_make_results_rebuilds_the_committed_page_unchanged(tmp_path, monkeypatch):
    make_results = load_make_results()
    results, document = tmp_path / "results", tmp_path / "results.md"
    shutil.copytree(DOCS / "results", results)
    shutil.copyfile(DOCS / "results.md", document)
    monkeypatch.setattr(make_results, "RESULTS", results)
    monkeypatch.setattr(make_results, "DOCUMENT", document)
    assert make_results.main() == 0
    assert document.read_text() == (DOCS / "results.md").read_text(), \
        "docs/results.md is out of date with docs/results/: run python docs/make_results.py"


def test_a_changed_record_changes_the_page(tmp_path, monkeypatch):
    """The comparison above can fail: one record's last train evaluation moved changes its table."""
    make_results = load_make_results()
    results, document = tmp_path / "results", tmp_path / "results.md"
    shutil.copytree(DOCS / "results", results)
    shutil.copyfile(DOCS / "results.md", document)
    evaluations = sorted((results / make_results.EXPERIMENTS_5X5 / "gcdqn_td").rglob("evaluations.csv"))
    if not evaluations:
        pytest.skip("no 5x5 DQN-TD records committed")
    lines = evaluations[0].read_text().splitlines()
    last_train = max(i for i, line in enumerate(lines) if ",train,success," in line)
    timesteps, split, metric, _ = lines[last_train].split(",")
    lines[last_train] = ",".join((timesteps, split, metric, "0.0"))
    evaluations[0].write_text("\n".join(lines) + "\n")
    monkeypatch.setattr(make_results, "RESULTS", results)
    monkeypatch.setattr(make_results, "DOCUMENT", document)
    monkeypatch.setattr(make_results, "BLOCKS", {"mc_vs_td_5x5": make_results.BLOCKS["mc_vs_td_5x5"]})
    make_results.main()
    assert document.read_text() != (DOCS / "results.md").read_text()
