"""Rewrite the committed records' ``conf.file`` as a path relative to the config folder, once.

Records written before run configs stored portable paths (:func:`sb3_stitch.config.portable_config_path`)
hold the absolute path of the checkout that trained them (``/work/main/zoo_configs/cpu/tuned/crl.yml``)
or one relative to it (``zoo_configs/cpu/tuned/crl.yml``): both become ``cpu/tuned/crl.yml``. Only the
``file:`` line of the ``conf:`` mapping changes, as text, so that nothing else in a record moves; a
record whose path is already portable is left as it is, so running the script again changes nothing.

Run: ``python docs/migrations/relative_conf_paths.py [RECORDS_ROOT]`` (default ``docs/results``).
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

CONFIG_FOLDER = "zoo_configs/"
# The ``file:`` line inside the top-level ``conf:`` mapping of a config.yml written by yaml.safe_dump.
CONF_FILE = re.compile(r"^(conf:\n(?:  .*\n)*?  file: )(.+)$", re.MULTILINE)


def portable(path: str) -> str:
    """``path`` relative to the config folder (the part after its last ``zoo_configs/``)."""
    if path.startswith("/") or path.startswith(CONFIG_FOLDER):
        if CONFIG_FOLDER not in path:
            raise ValueError(f"{path!r} is not a file of the config folder {CONFIG_FOLDER}")
        return path.rpartition(CONFIG_FOLDER)[2]
    return path


def rewrite(text: str) -> str:
    """``text`` of a config.yml with its ``conf.file`` made portable."""
    return CONF_FILE.sub(lambda match: match.group(1) + portable(match.group(2)), text, count=1)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("root", type=Path, nargs="?", default=Path(__file__).resolve().parents[1] / "results")
    args = parser.parse_args(argv)
    changed = 0
    for path in sorted(args.root.rglob("config.yml")):
        text = path.read_text()
        new = rewrite(text)
        if new != text:
            path.write_text(new)
            changed += 1
    print(f"{changed} records rewritten under {args.root}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
