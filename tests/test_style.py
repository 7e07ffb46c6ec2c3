"""setup.cfg declares the line-length limit; no linter is installed, so this test holds the code to it."""

from __future__ import annotations

import configparser
import shutil
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE_DIRS = ("envs", "sb3_stitch", "analysis", "docs", "bench", "tests")


def python_files() -> list[Path]:
    """The tracked ``*.py`` files (git ls-files), else every ``*.py`` under the package directories."""
    if shutil.which("git"):
        listed = subprocess.run(["git", "ls-files", "*.py"], cwd=ROOT, capture_output=True, text=True)
        if listed.returncode == 0 and listed.stdout.strip():
            return [ROOT / name for name in listed.stdout.splitlines()]
    return sorted(path for folder in PACKAGE_DIRS for path in (ROOT / folder).rglob("*.py"))


def test_no_line_is_longer_than_the_flake8_limit():
    config = configparser.ConfigParser()
    config.read(ROOT / "setup.cfg")
    limit = config.getint("flake8", "max-line-length")
    too_long = [f"{path.relative_to(ROOT)}:{number} ({len(line)} characters)"
                for path in python_files()
                for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1)
                if len(line) > limit]
    assert not too_long, f"lines longer than setup.cfg's max-line-length = {limit}:\n" + "\n".join(too_long)
