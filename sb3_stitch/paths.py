"""Output paths checked before any work: a run, a report or a GIF that cannot be written fails at once.

Shared by the experiment layer (run directories), the CLI (GIFs, sweep roots) and the analysis
package (report folders), so that each refuses a bad path with the same words.
"""

from __future__ import annotations

import os
from pathlib import Path

from sb3_stitch.errors import ConfigError


def output_dir(path: Path, option: str) -> Path:
    """``path``, checked to be a directory that exists or can be created and written into.

    Raises
    ------
    ConfigError
        Naming ``option`` when ``path`` is a file, lies under a file, or its nearest existing
        ancestor is not writable: found before any work, not when the first file is written.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{option} {path} is a file, not a directory")
    ancestor = path
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ConfigError(f"{option} {path} cannot be created: {ancestor} is a file, not a directory")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise ConfigError(f"{option} {path} cannot be written: no write permission in {ancestor}")
    return path


def output_file(path: Path, option: str, suffix: str) -> Path:
    """``path``, checked to be a writable file path ending in ``suffix`` (ConfigError naming ``option``)."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{option} {path} is a directory; give a file path ending in {suffix}")
    if path.suffix.lower() != suffix:
        raise ConfigError(f"{option} {path} must end in {suffix} (the file format), got "
                          f"{path.suffix or 'no extension'}")
    output_dir(path.parent, f"{option} {path}: folder")
    return path
