"""Records and run configs that travel: config paths relative to the config folder, none absolute.

A committed record (``docs/results/``) read on another machine must name its config as that machine
has it; a run directory written before portable paths (an absolute ``conf.file``) must still resume.
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest
import yaml

from sb3_stitch.config import CONFIG_DIR, portable_config_path, recorded_config_path
from sb3_stitch.experiment import request_from_config

ROOT = Path(__file__).resolve().parents[1]
RECORDS = ROOT / "docs" / "results"
TEXT_SUFFIXES = (".yml", ".json", ".csv", ".md")
# An absolute POSIX path at the start of a value: after a line start, a blank, a quote, = : , ( or [.
ABSOLUTE_PATH = re.compile(r"""(?:^|[\s"'=:,(\[])(/(?:[\w.+-]+/)+[\w.+-]*)""", re.MULTILINE)


def migration():
    spec = importlib.util.spec_from_file_location("relative_conf_paths",
                                                  ROOT / "docs" / "migrations" / "relative_conf_paths.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_no_committed_record_holds_an_absolute_path():
    found = [f"{path.relative_to(ROOT)}: {match.group(1)}" for path in sorted(RECORDS.rglob("*"))
             if path.suffix in TEXT_SUFFIXES and path.is_file()
             for match in ABSOLUTE_PATH.finditer(path.read_text(encoding="utf-8"))]
    assert not found, "absolute paths in committed records:\n" + "\n".join(found[:20])


def test_every_committed_record_names_a_shipped_config():
    configs = sorted(RECORDS.rglob("config.yml"))
    assert configs
    files = {path: yaml.safe_load(path.read_text())["conf"]["file"] for path in configs}
    missing = [f"{path.relative_to(ROOT)}: {file}" for path, file in files.items()
               if not recorded_config_path(file).is_file()]
    assert not missing, "\n".join(missing)


def test_config_paths_are_recorded_relative_to_the_config_folder_and_read_back(tmp_path):
    shipped = CONFIG_DIR / "cpu" / "gcdqn.yml"
    assert portable_config_path(shipped) == "cpu/gcdqn.yml"
    assert recorded_config_path("cpu/gcdqn.yml") == shipped
    own = tmp_path / "mine.yml"
    assert portable_config_path(own) == str(own) and recorded_config_path(str(own)) == own


def test_a_run_config_with_an_old_absolute_path_still_resumes():
    config = yaml.safe_load(next(RECORDS.rglob("config.yml")).read_text())
    old = {**config, "conf": {**config["conf"], "file": str(recorded_config_path(config["conf"]["file"]))}}
    assert Path(old["conf"]["file"]).is_absolute()
    assert request_from_config(old).conf == request_from_config(config).conf


@pytest.mark.parametrize("old, new", [
    ("/work/main/zoo_configs/cpu/tuned/crl.yml", "cpu/tuned/crl.yml"),
    ("zoo_configs/compare/gcdqn.yml", "compare/gcdqn.yml"),
    ("cpu/tuned/crl.yml", "cpu/tuned/crl.yml"),  # already portable: unchanged
])
def test_the_migration_rewrites_only_the_conf_file_line(old, new):
    text = f"algo: crl\nfile: /elsewhere/x.yml\nconf:\n  file: {old}\n  section: default\neval:\n  freq: 1\n"
    assert migration().rewrite(text) == text.replace(f"  file: {old}", f"  file: {new}")


def test_a_record_keeps_an_offline_runs_dataset_by_its_metadata_without_the_machines_path():
    from analysis.records import portable_config
    from sb3_stitch.errors import ConfigError

    metadata = {"task_id": "quarters-g6-b1", "kind": "noisy", "epsilon": 0.2, "seed": 0}
    config = {"algo": "gcdqn_td", "dataset": {"path": "/home/someone/datasets/noisy", **metadata}}
    assert portable_config(config) == {"algo": "gcdqn_td", "dataset": {"path": None, **metadata}}
    assert config["dataset"]["path"] == "/home/someone/datasets/noisy"  # the run's own config is left alone
    for kept in ({"algo": "crl", "dataset": None}, {"dataset": {"path": "datasets/noisy", **metadata}}):
        assert portable_config(kept) == kept
    with pytest.raises(ConfigError, match="names its dataset by its metadata only"):
        request_from_config({"algo_name": "gcdqn", "dataset": {"path": None, **metadata}})
