"""Style rules no installed linter checks: setup.cfg's line-length limit, and first-party imports in order."""

from __future__ import annotations

import ast
import configparser
import shutil
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE_DIRS = ("envs", "sb3_stitch", "analysis", "docs", "bench", "tests")
FIRST_PARTY = ("envs", "sb3_stitch", "analysis")


def python_files() -> list[Path]:
    """The ``*.py`` files git tracks or would track (untracked, not ignored), else every ``*.py`` under the
    package directories."""
    if shutil.which("git"):
        listed = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard", "*.py"],
                                cwd=ROOT, capture_output=True, text=True)
        if listed.returncode == 0 and listed.stdout.strip():
            return sorted({ROOT / name for name in listed.stdout.splitlines() if (ROOT / name).is_file()})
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


def first_party_modules(source: str) -> list[str]:
    """The modules of the top-level imports from our own packages, in the order they appear."""
    modules = []
    for node in ast.parse(source).body:
        if isinstance(node, ast.ImportFrom) and not node.level:
            modules.append(node.module)
        elif isinstance(node, ast.Import):
            modules.append(node.names[0].name)
    return [module for module in modules if module.split(".")[0] in FIRST_PARTY]


def test_first_party_imports_are_sorted_by_module():
    assert first_party_modules("from sb3_stitch import x\nimport envs\nfrom numpy import y\n") == [
        "sb3_stitch", "envs"]
    unsorted = [f"{path.relative_to(ROOT)}: {modules}" for path in python_files()
                if (modules := first_party_modules(path.read_text(encoding="utf-8"))) != sorted(modules)]
    assert not unsorted, "first-party imports out of module order:\n" + "\n".join(unsorted)
