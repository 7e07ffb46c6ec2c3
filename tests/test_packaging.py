"""The wheel ships every config: a non-editable install finds ``zoo_configs/`` through importlib.resources."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from sb3_stitch.config import CONFIG_DIR

ROOT = Path(__file__).resolve().parents[1]
SOURCES = ("setup.cfg", "pyproject.toml", "README.md", "sb3_stitch", "envs", "analysis", "zoo_configs")


def test_the_config_folder_is_the_repositorys_in_a_checkout():
    assert CONFIG_DIR == ROOT / "zoo_configs" and (CONFIG_DIR / "cpu" / "gcdqn.yml").is_file()


@pytest.mark.slow
def test_the_wheel_holds_every_config(tmp_path):
    """Built from a copy of the sources (a build writes build/ and *.egg-info beside them)."""
    source = tmp_path / "source"
    source.mkdir()
    for name in SOURCES:
        path = ROOT / name
        if path.is_dir():
            shutil.copytree(path, source / name, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
        else:
            shutil.copy2(path, source / name)
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation",
                    "-w", str(tmp_path / "wheel"), str(source)], check=True, capture_output=True)
    (wheel,) = (tmp_path / "wheel").glob("*.whl")
    shipped = {name for name in zipfile.ZipFile(wheel).namelist() if name.startswith("zoo_configs/")}
    configs = {f"zoo_configs/{path.relative_to(CONFIG_DIR).as_posix()}" for path in CONFIG_DIR.rglob("*")
               if path.suffix == ".yml" or path.name == "README.md"}
    assert len(configs) > 30 and configs <= shipped
    assert "zoo_configs/__init__.py" in shipped
