"""Give the committed Quarters records the id of the task they trained on, the filtered one (issue 30).

Until issue 30, ``make_task("quarters", ...)`` always truncated a training episode when the agent left
the two quarters' bounding rectangle. That filter is now the option ``quarter_filter``, off by default
(the paper's authors ran without it), and a filtered task's id ends in ``-filtered``. Every Quarters
record under docs/results/ was made with the filter on, so under its old id it would now claim the
unfiltered task. This rewrites each of them, once, to the filtered id:

- ``config.yml``: ``task_id``, and ``quarter_filter: true`` in the ``task`` section;
- ``record.json``: ``run.task_id``;
- the record folders ``<sweep>/<algo>/<task id>/``;
- the tables beside the records (``<sweep>/*.csv``: the summaries, ``episode_lengths.csv``).

``python docs/make_results.py`` then rebuilds docs/results.md's tables and the figures. A record that
already names its filter setting is left alone, so a second run changes nothing.

Run (from the repository root): ``python docs/migrations/quarters_filtered_ids.py [RESULTS_DIR]``
(default docs/results/).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path
from typing import Any

import yaml

from envs import make_task, task_from_id

RESULTS = Path(__file__).resolve().parents[1] / "results"
# A Quarters task id written before the filter had a name: parts g, b, q, T and nothing after them.
LEGACY_ID = re.compile(r"\bquarters(?:-[gbqT]\d+)+\b(?!-)")


def filtered_id(task_id: str) -> str:
    """The id of ``task_id``'s task with the training filter on (``quarters-g6-b4-filtered``)."""
    return make_task(**{"regime": "quarters", **dict(task_from_id(task_id).params),
                        "quarter_filter": True}).task_id


def legacy_task_id(config: dict[str, Any]) -> str | None:
    """The old task id of a Quarters config without ``quarter_filter``, else None."""
    task = config.get("task") or {}
    if task.get("regime") != "quarters" or "quarter_filter" in task:
        return None
    return str(config["task_id"])


def migrate_config(path: Path) -> str | None:
    """Rewrite a legacy ``config.yml`` (and its ``record.json``) to the filtered task; the old id, or None.

    The file keeps its key order, ``quarter_filter`` goes last in the task section (where ``sb3-stitch
    train`` writes it), and the new id is the one the rewritten section builds.
    """
    config = yaml.safe_load(path.read_text())
    old = legacy_task_id(config)
    if old is None:
        return None
    config["task"]["quarter_filter"] = True
    config["task_id"] = make_task(**config["task"]).task_id
    if config["task_id"] != filtered_id(old):
        raise ValueError(f"{path}: task_id {old!r} does not name its task section {config['task']}")
    path.write_text(yaml.safe_dump(config, sort_keys=False))
    record = path.parent / "record.json"
    if record.is_file():
        content = json.loads(record.read_text())
        content["run"]["task_id"] = config["task_id"]
        record.write_text(json.dumps(content, indent=1) + "\n")
    return old


def task_folder(config: Path, old: str) -> Path:
    """The ``<algo>/<task id>`` folder above ``config`` named by the old id."""
    return next(folder for folder in config.parents if folder.name == old)


def migrate_table(path: Path) -> bool:
    """Rewrite the legacy Quarters ids in a CSV table; whether it changed."""
    text = path.read_text()
    new = LEGACY_ID.sub(lambda match: filtered_id(match.group(0)), text)
    if new != text:
        path.write_text(new)
    return new != text


def migrate(results: Path) -> list[str]:
    """Rewrite every legacy Quarters record under ``results``; what was changed, one line each."""
    folders: dict[Path, str] = {}
    for config in sorted(results.rglob("config.yml")):
        old = migrate_config(config)
        if old is not None:
            folders.setdefault(task_folder(config, old), old)
    changed = [f"{len(folders)} task folders renamed:"] if folders else []
    for folder, old in sorted(folders.items()):
        target = folder.with_name(filtered_id(old))
        if target.exists():
            raise FileExistsError(f"{target} exists: cannot rename {folder} onto it")
        folder.rename(target)
        changed.append(f"  {folder.relative_to(results)} -> {target.name}")
    changed += [f"table rewritten: {path.relative_to(results)}"
                for path in sorted(results.glob("*/*.csv")) if migrate_table(path)]
    return changed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("results", nargs="?", type=Path, default=RESULTS,
                        help="the records' root (docs/results/ of this repository)")
    args = parser.parse_args(argv)
    if not args.results.is_dir():
        parser.error(f"{args.results} is not a directory")
    changed = migrate(args.results)
    print("\n".join(changed) if changed else "nothing to rewrite: every Quarters record names its filter")
    return 0


if __name__ == "__main__":
    sys.exit(main())
