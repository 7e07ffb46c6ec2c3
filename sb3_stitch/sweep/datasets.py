"""A sweep spec's offline datasets: what each one must hold, where it lives, and whether it is there yet.

A spec's ``datasets`` section names datasets by what they hold, and its ``dataset`` axis picks them::

    datasets:                      # one dataset per (name, task of the trials that use it)
      expert: {kind: expert, episodes: 2_000}
      noisy: {kind: noisy, episodes: 2_000, epsilon: 0.2, seed: 0}
    axes:
      dataset: [expert, noisy]

Each entry has a ``kind`` (``expert``, ``noisy``, ``explore``), ``episodes``, ``epsilon`` (noisy only,
and required there: the spec states the data it holds fixed), ``seed`` (default 0) and ``path``, a
template with ``{task}`` (the task id) and ``{name}`` (the entry's name), relative to the directory
the sweep starts in, like ``runs/`` (default :data:`DEFAULT_PATH`; ``datasets/`` is git-ignored: data
are made, never committed). Every seed of a trial reads the same dataset. ``sb3-stitch sweep`` makes
the missing ones before any trial starts (``--dry-run`` lists them with the ``sb3-stitch dataset``
command that makes each); one already there must hold what its entry says, else the spec is refused.
The generator lives in :mod:`analysis`, which only :mod:`sb3_stitch.cli` may import: this module plans
and checks, the command makes.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sb3_stitch.common.datasets import DATA_DIR, KINDS, read_info
from sb3_stitch.errors import DatasetError, SpecError
from sb3_stitch.runs import check_path_part

DEFAULT_PATH = "datasets/{task}/{name}"
ENTRY_KEYS = ("kind", "episodes", "epsilon", "seed", "path")
FIXED_EPSILON = {"expert": 0.0, "explore": 1.0}  # what the generator records for the kinds without one


@dataclass(frozen=True)
class DatasetEntry:
    """One entry of a spec's ``datasets`` section: what its datasets hold, for any task."""

    name: str
    kind: str
    episodes: int
    epsilon: float
    seed: int
    path: str  # template: {task}, {name}

    def planned(self, task_id: str, where: str) -> PlannedDataset:
        """The entry's dataset of ``task_id``."""
        try:
            path = Path(self.path.format(task=task_id, name=self.name))
        except (KeyError, IndexError, ValueError) as error:
            raise SpecError(f"{where}.path: {self.path!r} is not a valid template ({error!r}); it may use "
                            f"{{task}} (the task id) and {{name}} ({self.name!r})") from None
        return PlannedDataset(self.name, task_id, self.kind, self.episodes, self.epsilon, self.seed, path)


@dataclass(frozen=True)
class PlannedDataset:
    """A dataset a sweep trains on: the task it is of, what it holds and its directory."""

    name: str
    task_id: str
    kind: str
    episodes: int
    epsilon: float
    seed: int
    path: Path

    @property
    def exists(self) -> bool:
        return (self.path / DATA_DIR / "metadata.json").is_file()

    def command(self) -> str:
        """The ``sb3-stitch dataset`` command that makes it, as the sweep does."""
        epsilon = f" --epsilon {self.epsilon:g}" if self.kind == "noisy" else ""
        return (f"sb3-stitch dataset {self.task_id} --kind {self.kind} --episodes {self.episodes}{epsilon} "
                f"--seed {self.seed} --out {self.path}")

    def check(self, where: str) -> None:
        """Refuse (SpecError naming both) a dataset already at the path that holds something else:
        another task's episodes, another kind, epsilon, seed or number of episodes."""
        if not self.exists:
            return
        try:
            info = read_info(self.path)
        except DatasetError as error:
            raise SpecError(f"{where}: {error}") from None
        if info.task_id != self.task_id:
            raise SpecError(f"{where}: dataset {self.path} holds episodes of {info.task_id}, but the trials "
                            f"that read it train on {self.task_id}; put {{task}} in its path or choose "
                            f"another one")
        metadata = json.loads((self.path / DATA_DIR / "metadata.json").read_text())
        found = {"kind": info.kind, "epsilon": info.epsilon, "seed": info.seed,
                 "episodes": metadata.get("total_episodes")}
        wanted = {"kind": self.kind, "epsilon": self.epsilon, "seed": self.seed, "episodes": self.episodes}
        differ = {key: (found[key], value) for key, value in wanted.items() if found[key] != value}
        if differ:
            said = ", ".join(f"{key} {have!r} (the spec says {want!r})"
                             for key, (have, want) in differ.items())
            raise SpecError(f"{where}: dataset {self.path} already exists with {said}; remove it to make it "
                            f"again, or give the entry another path")


def _count(entry: Mapping[str, Any], key: str, low: int, where: str, default: int | None = None) -> int:
    value = entry.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        kind = "a positive integer" if low else "a non-negative integer"
        raise SpecError(f"{where}.{key} must be {kind}, got {value!r}")
    return value


def parse_datasets(section: Any, where: str) -> dict[str, DatasetEntry]:
    """The entries of a spec's ``datasets`` section, by name (SpecError naming the key on any problem)."""
    if section is None:
        return {}
    if not isinstance(section, Mapping) or not section:
        raise SpecError(f"{where} must map dataset names to {{kind, episodes, ...}}, got {section!r}")
    entries = {}
    for name, entry in section.items():
        at = f"{where}.{name}"
        check_path_part(name, f"{where}: a dataset name", SpecError)
        if not isinstance(entry, Mapping):
            raise SpecError(f"{at} must be a mapping with keys {list(ENTRY_KEYS)}, got {entry!r}")
        unknown = sorted(set(entry) - set(ENTRY_KEYS))
        if unknown:
            raise SpecError(f"{at}: unknown keys {unknown}; valid keys: {list(ENTRY_KEYS)}")
        kind = entry.get("kind")
        if kind not in KINDS:
            raise SpecError(f"{at}.kind must be one of {list(KINDS)}, got {kind!r}")
        epsilon = entry.get("epsilon")
        if kind == "noisy":
            if isinstance(epsilon, bool) or not isinstance(epsilon, (int, float)) or not 0 <= epsilon <= 1:
                raise SpecError(f"{at}.epsilon: a noisy dataset needs its probability of a random action, "
                                f"in [0, 1], got {epsilon!r}")
        elif epsilon is not None:
            raise SpecError(f"{at}.epsilon applies to kind noisy only, not {kind}")
        path = entry.get("path", DEFAULT_PATH)
        if not isinstance(path, str) or not path:
            raise SpecError(f"{at}.path must be a path template, got {path!r}")
        entries[name] = DatasetEntry(name, kind, _count(entry, "episodes", 1, at),
                                     float(FIXED_EPSILON.get(kind, epsilon)), _count(entry, "seed", 0, at, 0),
                                     path)
    return entries
