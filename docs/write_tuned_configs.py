"""Write a folder of tuned configs from its committed tuning studies: the sections the chosen trials trained.

Run (from the repository root), once the studies' records are committed:

    python docs/write_tuned_configs.py tuned             # zoo_configs/cpu/tuned/, from tuning_few_to_many
    python docs/write_tuned_configs.py tuned_quarters    # from tuning_quarters, then its 4x4 proxy

``TUNED_CONFIGS`` of ``docs/results_page.py`` says, per folder, which studies choose its settings (most
preferred first), the experiment's budget and the sweeps that use it. An agent keeps the choice of the
first study where one of its trials clears chance level (:func:`analysis.experiments.choose_settings`);
``zoo_configs/cpu/<folder>/<agent>.yml`` is :func:`results_page.tuned_section` of that choice with
``n_timesteps`` set to the budget. tests/test_experiments.py checks the committed files.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from pathlib import Path

import yaml

from analysis.experiments import choose_settings
from sb3_stitch.config import CONFIG_DIR, DEFAULT_SECTION

from results_page import TUNED_CONFIGS, tuned_section  # beside this script

ROOT = CONFIG_DIR.parent


def header(row, conf: Path, used_by: str) -> str:
    """The comment that says where a tuned config comes from and what uses it."""
    spec = Path(row.spec).relative_to(ROOT).as_posix()
    text = (f"{row.agent} with the setting its tuning study chose: {row.setting}, final train success "
            f"{row.final_train_success:.3f} after {row.timesteps:,} env steps, scored on the train split "
            f"only ({spec}; docs/results.md). Everything else is {conf.relative_to(ROOT).as_posix()}. "
            f"Written by docs/write_tuned_configs.py; used by {used_by}.")
    return "".join(f"# {line}\n" for line in textwrap.wrap(text, 100)) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", choices=sorted(TUNED_CONFIGS), help="zoo_configs/cpu/<folder>/ to write")
    args = parser.parse_args(argv)
    tuned = TUNED_CONFIGS[args.folder]
    out = CONFIG_DIR / "cpu" / args.folder
    out.mkdir(parents=True, exist_ok=True)
    for row in choose_settings(tuned.study_paths()).itertuples(index=False):
        conf, section = tuned_section(row.spec, row.agent, row.setting)
        section["n_timesteps"] = tuned.timesteps
        body = yaml.safe_dump({DEFAULT_SECTION: section}, sort_keys=False, default_flow_style=None, width=110)
        path = out / f"{row.agent}.yml"
        path.write_text(header(row, conf, tuned.used_by) + body)
        print(f"wrote {path.relative_to(ROOT)} ({row.setting}, from {Path(row.study).name})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
