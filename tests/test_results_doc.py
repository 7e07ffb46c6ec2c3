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


@pytest.fixture
def make_results(tmp_path, monkeypatch):
    """docs/make_results.py, pointed at a copy of docs/results/ and docs/results.md under ``tmp_path``."""
    spec = importlib.util.spec_from_file_location("make_results", DOCS / "make_results.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    shutil.copytree(DOCS / "results", tmp_path / "results")
    shutil.copyfile(DOCS / "results.md", tmp_path / "results.md")
    monkeypatch.setattr(module, "RESULTS", tmp_path / "results")
    monkeypatch.setattr(module, "DOCUMENT", tmp_path / "results.md")
    return module


def test_make_results_rebuilds_the_committed_page_unchanged(make_results):
    assert make_results.main() == 0
    assert make_results.DOCUMENT.read_text() == (DOCS / "results.md").read_text(), \
        "docs/results.md is out of date with docs/results/: run python docs/make_results.py"


def test_a_changed_record_changes_the_page(make_results, monkeypatch):
    """The comparison above can fail: one record's last train evaluation moved changes its table."""
    evaluations = sorted((make_results.RESULTS / make_results.EXPERIMENTS_5X5 / "gcdqn_td")
                         .rglob("evaluations.csv"))
    assert evaluations, "the 5x5 DQN-TD records are committed under docs/results/"
    lines = evaluations[0].read_text().splitlines()
    last_train = max(i for i, line in enumerate(lines) if ",train,success," in line)
    timesteps, split, metric, _ = lines[last_train].split(",")
    lines[last_train] = ",".join((timesteps, split, metric, "0.0"))
    evaluations[0].write_text("\n".join(lines) + "\n")
    monkeypatch.setattr(make_results, "BLOCKS", {"mc_vs_td_5x5": make_results.BLOCKS["mc_vs_td_5x5"]})
    make_results.main()
    assert make_results.DOCUMENT.read_text() != (DOCS / "results.md").read_text()


def test_the_support_tables_parts_show_every_column_once(make_results):
    from analysis.experiments import SUPPORT_COLUMNS

    shown = [key for keys in make_results.SUPPORT_PARTS.values() for key in keys]
    assert sorted(shown) == sorted(SUPPORT_COLUMNS) and len(shown) == len(set(shown))


def test_a_figure_the_records_no_longer_call_for_is_removed(make_results, monkeypatch):
    figures = make_results.RESULTS / make_results.EXACT / "figures"
    stale = figures / "exact_length" / "drawn_by_an_older_version.pdf"
    stale.write_bytes(b"not a figure")
    monkeypatch.setattr(make_results, "BLOCKS", {"exact_length": make_results.BLOCKS["exact_length"]})
    assert make_results.main() == 0
    assert not stale.exists() and (figures / "exact_length" / "success_by_length.png").is_file()
    # Only the block's own folder is emptied: the other blocks' figures of the sweep stay.
    assert (figures / "exact_support" / "failure_causes.png").is_file()
    assert (figures / "exact" / "learning_curves.png").is_file()


def test_every_block_has_its_markers_in_the_page(make_results):
    """A block without records yet is skipped, so its markers are checked here rather than on rebuild."""
    text = (DOCS / "results.md").read_text()
    for name in make_results.BLOCKS:
        assert f"<!-- results:{name} -->\n" in text and f"<!-- /results:{name} -->" in text, name


def test_the_scaling_blocks_draw_the_big_critics_beside_the_committed_small_ones(make_results, monkeypatch):
    from test_scaling import sized_record

    sweep = make_results.RESULTS / make_results.SCALING
    shutil.rmtree(sweep, ignore_errors=True)  # the committed records of this sweep, replaced by these
    for seed in range(2):
        for variant in ("big", "middle", "check_fp32", "check_bf16"):
            sized_record(sweep, "crl", variant, seed, train=0.9, test=0.85 + 0.01 * seed)
    monkeypatch.setattr(make_results, "BLOCKS", {name: make_results.BLOCKS[name]
                                                 for name in ("scaling", "scaling_precision")})
    assert make_results.main() == 0
    page = make_results.DOCUMENT.read_text()
    scaling = page.split("<!-- results:scaling -->")[1].split("<!-- /results:scaling -->")[0]
    crl = [line.split(" | ")[1] for line in scaling.splitlines() if line.startswith("| crl |")]
    assert crl == ["small", "middle", "big"]
    assert "| gcdqn_td | small |" in scaling  # the other agents' small critics, before their big runs
    assert "| gap | big - small | crl |" in scaling  # the effects: only CRL has both sizes here
    assert "| gap | TD - MC | C-learning | small |" in scaling and "| TD - MC | DQN | big |" not in scaling
    assert (sweep / "scaling_effects.csv").is_file()
    precision = page.split("<!-- results:scaling_precision -->")[1]
    assert "| crl | test | 0.850 | 0.860 | 0.850 | 0.860 |" in precision
    figures = sweep / "figures" / "scaling"
    for figure in ("learning_curves", "boxes_on_target", "small_vs_big", "capacity"):
        assert (figures / f"{figure}.png").is_file(), figure


def test_the_offline_block_is_drawn_from_the_offline_sweeps_records(make_results, monkeypatch):
    from offline_records import offline_records

    monkeypatch.setattr(make_results, "BLOCKS", {"offline_td_vs_mc": make_results.BLOCKS["offline_td_vs_mc"]})
    before = make_results.DOCUMENT.read_text()
    assert make_results.main() == 0 and make_results.DOCUMENT.read_text() == before  # no records: skipped
    offline_records(make_results.RESULTS / make_results.OFFLINE)
    assert make_results.main() == 0
    page = make_results.DOCUMENT.read_text()
    block = page.split("<!-- results:offline_td_vs_mc -->")[1].split("<!-- /results:offline_td_vs_mc -->")[0]
    assert "critic rank, test" in block and "No records yet" not in block
    rows = [line for line in block.splitlines() if "few_to_many-g4-b3-m1" in line]
    assert len(rows) == 3 and any("gcbc" in row and row.count("n/a") == 2 for row in rows)
    assert page.replace(block, "") == before.split("<!-- results:offline_td_vs_mc -->")[0] + \
        "<!-- results:offline_td_vs_mc --><!-- /results:offline_td_vs_mc -->" + \
        before.split("<!-- /results:offline_td_vs_mc -->")[1]  # the prose around it is left alone
    assert (make_results.RESULTS / make_results.OFFLINE / "offline_td_vs_mc.csv").is_file()
