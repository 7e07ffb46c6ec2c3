"""The machinery of docs/results.md: its blocks as data, splicing them in, and where tuned configs come from.

The tables themselves are :mod:`analysis.experiments`'s; this module is the page's bookkeeping, used by
``docs/make_results.py`` (which draws the blocks) and ``docs/write_tuned_configs.py``:

- :class:`Block`: one ``<!-- results:NAME -->`` block, as data: which drawer builds it, with which
  options, from which committed records;
- :func:`replace_block`: put a drawn block between its markers, so rebuilding never touches the prose;
- :data:`TUNED_CONFIGS` and :func:`tuned_section`: the tuning studies behind each committed
  ``zoo_configs/cpu/tuned*/`` folder, and the config section a study's chosen trial trained.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

from sb3_stitch.config import CONFIG_DIR
from sb3_stitch.experiment import resolve_section
from sb3_stitch.sweep.spec import load_spec

RESULTS = CONFIG_DIR.parent / "docs" / "results"  # the committed records, one folder per sweep


def study_paths(studies: Iterable[str], results: Path = RESULTS) -> list[tuple[Path, Path]]:
    """Each tuning study's (spec, committed records): ``zoo_configs/sweeps/<study>.yml`` and
    ``<results>/<study>/``, in the given order (what :func:`analysis.experiments.choose_settings`
    takes)."""
    return [(CONFIG_DIR / "sweeps" / f"{study}.yml", results / study) for study in studies]


class TunedConfigs(NamedTuple):
    """A folder of tuned configs (``zoo_configs/cpu/<folder>/``) and where its settings come from."""

    studies: tuple[str, ...]  # zoo_configs/sweeps/<name>.yml with docs/results/<name>/, preferred first
    timesteps: int  # the experiment's budget, the configs' n_timesteps
    used_by: str  # the experiments' sweep specs

    def study_paths(self) -> list[tuple[Path, Path]]:
        """:func:`study_paths` of this folder's studies, preferred first."""
        return study_paths(self.studies)


# The committed tuned configs (docs/write_tuned_configs.py writes them, a test checks them).
TUNED_CONFIGS = {
    "tuned": TunedConfigs(("tuning_few_to_many",), 800_000,
                          "zoo_configs/sweeps/few_to_many_cpu.yml, mc_vs_td_few_to_many_5x5_cpu.yml and "
                          "the Few-to-Many sweeps after them (quasimetric_*, scaling_*, box_count_*)"),
    "tuned_quarters": TunedConfigs(("tuning_quarters", "tuning_quarters_4x4"), 2_000_000,
                                   "zoo_configs/sweeps/quarters_6x6_unfiltered_cpu.yml and, with the "
                                   "training filter, quarters_6x6_cpu.yml"),
}


def tuned_section(spec_path: str | Path, agent: str, setting: str) -> tuple[Path, dict[str, Any]]:
    """The config file a tuning study's trial started from, and the section that trial trained.

    The trial of ``agent`` (a sweep label: ``crl``, ``gcdqn_td``) with variant ``setting`` is expanded
    from the spec and resolved as every training run is (its conf's section for the task,
    the target of the label, the variant's overrides), so a tuned config is exactly what its trial
    trained, ``n_timesteps`` included (the caller sets the experiment's budget).
    """
    trials = [trial for trial in load_spec(spec_path).trials
              if trial.algo_label == agent and trial.variant == setting]
    if not trials:
        raise ValueError(f"{spec_path} has no trial of agent {agent!r} with setting {setting!r}")
    _, conf, _, section = resolve_section(trials[0].options)
    return conf, section


@dataclass(frozen=True)
class Block:
    """One ``<!-- results:NAME -->`` block of the page: the drawer that builds it, from which records.

    The records are, below ``results`` (``docs/results/``), the folders of ``sweep`` that match the
    glob ``records`` (record folders, or a table such as ``episode_lengths.csv``), or the sweep's folder
    itself when ``records`` is None; or, with ``tuned`` instead of a sweep, the record folders of every
    tuning study of ``zoo_configs/cpu/<tuned>/`` (:data:`TUNED_CONFIGS`), and none until all exist.
    ``beside`` adds other sweeps' records, ``(sweep, records)`` pairs, after the sweep's own (an
    ablation beside the runs it varies); the block's tables and figures stay in ``sweep``'s folder, and
    it is drawn once ``sweep`` has records.
    """

    draw: str  # the drawer's name (docs/make_results.py's DRAWERS), called (name, roots, **options)
    sweep: str | None = None
    records: str | None = None
    tuned: str | None = None
    options: Mapping[str, Any] = field(default_factory=dict)
    beside: tuple[tuple[str, str], ...] = ()

    def __post_init__(self) -> None:
        if (self.sweep is None) == (self.tuned is None) or (self.tuned is not None and (self.records or
                                                                                         self.beside)):
            raise ValueError(f"a block reads one sweep's records or one tuned folder's studies, got {self}")

    def roots(self, results: Path) -> list[Path]:
        """The block's existing record folders (or tables) under ``results``, sorted; none: not drawn."""
        if self.tuned is not None:
            roots = [records for _, records in study_paths(TUNED_CONFIGS[self.tuned].studies, results)]
            return roots if all(root.is_dir() for root in roots) else []
        own = self._found(results, self.sweep, self.records)
        if not own:
            return []
        beside = [root for sweep, records in self.beside for root in self._found(results, sweep, records)]
        return [*own, *beside]

    @staticmethod
    def _found(results: Path, sweep: str, records: str | None) -> list[Path]:
        folder = results / sweep
        found = [folder] if records is None else sorted(folder.glob(records))
        return [root for root in found if root.exists()]


def replace_block(text: str, name: str, content: str) -> str:
    """``text`` with the lines between ``<!-- results:name -->`` and ``<!-- /results:name -->`` replaced.

    Raises ValueError when the markers are missing, so a renamed section is noticed, not skipped.
    """
    pattern = re.compile(rf"(<!-- results:{re.escape(name)} -->\n).*?(<!-- /results:{re.escape(name)} -->)",
                         re.DOTALL)
    if not pattern.search(text):
        raise ValueError(f"no '<!-- results:{name} -->' ... '<!-- /results:{name} -->' block in the document")
    return pattern.sub(lambda match: match.group(1) + content.rstrip("\n") + "\n" + match.group(2), text)
