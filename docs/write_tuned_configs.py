"""Write each agent's tuned config from committed tuning studies: the section its chosen trial trained.

Run (from the repository root), once the studies' records are committed:

    python docs/write_tuned_configs.py zoo_configs/cpu/tuned --timesteps 800000 \\
        --study zoo_configs/sweeps/tuning_few_to_many.yml docs/results/tuning_few_to_many \\
        --used-by "zoo_configs/sweeps/few_to_many_cpu.yml and mc_vs_td_few_to_many_5x5_cpu.yml"
    python docs/write_tuned_configs.py zoo_configs/cpu/tuned_quarters --timesteps 2000000 \\
        --study zoo_configs/sweeps/tuning_quarters.yml docs/results/tuning_quarters \\
        --study zoo_configs/sweeps/tuning_quarters_4x4.yml docs/results/tuning_quarters_4x4 \\
        --used-by zoo_configs/sweeps/quarters_6x6_cpu.yml

With several ``--study`` (in order of preference: the experiment's own task, then a cheaper proxy), an
agent keeps the choice of the first study where one of its trials clears chance level
(:func:`analysis.experiments.choose_settings`); ``<out>/<agent>.yml`` is
:func:`analysis.experiments.tuned_section` of that choice, with ``n_timesteps`` set to the experiment's
budget (the sweeps pass ``--timesteps`` anyway). tests/test_experiments.py checks the committed files
against the committed studies.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from pathlib import Path

import yaml

from analysis.experiments import choose_settings, tuned_section
from sb3_stitch.config import CONFIG_DIR, DEFAULT_SECTION

ROOT = CONFIG_DIR.parent


def header(row, conf: Path, used_by: str) -> str:
    """The comment that says where a tuned config comes from and what uses it."""
    text = (f"{row.agent} with the setting its tuning study chose: {row.setting}, final train success "
            f"{row.final_train_success:.3f} after {row.timesteps:,} env steps, scored on the train split only "
            f"({row.spec}; docs/results.md). Everything else is {conf.relative_to(ROOT).as_posix()}. "
            f"Written by docs/write_tuned_configs.py; used by {used_by}.")
    return "".join(f"# {line}\n" for line in textwrap.wrap(text, 100)) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="folder of the tuned configs, one <agent>.yml each")
    parser.add_argument("--study", nargs=2, action="append", required=True, metavar=("SPEC", "RECORDS"),
                        help="a tuning study's sweep spec and committed records; repeat, most preferred first")
    parser.add_argument("--timesteps", type=int, required=True, help="n_timesteps of the experiment")
    parser.add_argument("--used-by", required=True, help="the experiment's sweep spec, for the header")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    for row in choose_settings(args.study).itertuples(index=False):
        conf, section = tuned_section(row.spec, row.agent, row.setting)
        section["n_timesteps"] = args.timesteps
        body = yaml.safe_dump({DEFAULT_SECTION: section}, sort_keys=False, default_flow_style=None, width=110)
        path = args.out / f"{row.agent}.yml"
        path.write_text(header(row, conf, args.used_by) + body)
        print(f"wrote {path} ({row.setting}, from {row.study})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
