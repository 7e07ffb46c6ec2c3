"""The layers of the Architecture section (README) hold: imports only go down.

The CLI stands on top: nothing else imports :mod:`sb3_stitch.cli` (the experiment layer, the sweep,
analysis, the docs tooling and the benchmarks use :mod:`sb3_stitch.experiment` and
:mod:`sb3_stitch.runs`), and the library never reaches up into :mod:`analysis`. Imports are read from
the source with ``ast``, function-level ones included, so that a lazy import cannot hide a cycle.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CODE_DIRS = ("envs", "sb3_stitch", "analysis", "docs", "bench")


def imported_modules(path: Path) -> set[str]:
    """Every absolute module ``path`` imports, at any depth of its code."""
    modules = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and not node.level and node.module:
            modules.add(node.module)
            modules.update(f"{node.module}.{alias.name}" for alias in node.names)
        elif isinstance(node, ast.Import):
            modules.update(alias.name for alias in node.names)
    return modules


def modules_under(*folders: str, exclude: str | None = None) -> list[Path]:
    paths = [path for folder in folders for path in sorted((ROOT / folder).rglob("*.py"))]
    return [path for path in paths if exclude is None or not path.is_relative_to(ROOT / exclude)]


def importers(paths: list[Path], package: str) -> list[str]:
    """The files among ``paths`` that import ``package`` or a module of it, with what they import."""
    found = []
    for path in paths:
        hits = sorted(m for m in imported_modules(path) if m == package or m.startswith(package + "."))
        if hits:
            found.append(f"{path.relative_to(ROOT)}: {hits}")
    return found


def test_the_import_reader_sees_lazy_and_from_imports(tmp_path):
    source = tmp_path / "module.py"
    source.write_text("def f():\n    from sb3_stitch import cli\n    import analysis.runs\n")
    assert {"sb3_stitch", "sb3_stitch.cli", "analysis.runs"} <= imported_modules(source)


def test_nothing_outside_the_cli_imports_it():
    assert not importers(modules_under(*CODE_DIRS, exclude="sb3_stitch/cli"), "sb3_stitch.cli")


@pytest.mark.parametrize("layer", ["envs", "sb3_stitch"])
def test_the_library_never_imports_analysis_except_the_cli(layer):
    assert not importers(modules_under(layer, exclude="sb3_stitch/cli"), "analysis")
