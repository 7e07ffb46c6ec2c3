"""Write each agent's tuned config from a committed tuning study: the section its chosen trial trained.

Run (from the repository root), once a study's records are committed:

    python docs/write_tuned_configs.py zoo_configs/sweeps/tuning_few_to_many.yml \\
        docs/results/tuning_few_to_many zoo_configs/cpu/tuned --timesteps 800000 \\
        --used-by "zoo_configs/sweeps/few_to_many_cpu.yml and mc_vs_td_few_to_many_5x5_cpu.yml"
    python docs/write_tuned_configs.py zoo_configs/sweeps/tuning_quarters_4x4.yml \\
        docs/results/tuning_quarters_4x4 zoo_configs/cpu/tuned_quarters --timesteps 2000000 \\
        --used-by zoo_configs/sweeps/quarters_6x6_cpu.yml

Each agent keeps the setting :func:`analysis.experiments.tuning_table` chooses (train split only);
``<out>/<agent>.yml`` is :func:`analysis.experiments.tuned_section` of it, with ``n_timesteps`` set to
the experiment's budget (the sweeps pass ``--timesteps`` anyway). tests/test_experiments.py checks the
committed files against the committed studies.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from pathlib import Path

import yaml

from analysis.experiments import tuned_section, tuning_table
from sb3_stitch.config import CONFIG_DIR, DEFAULT_SECTION

ROOT = CONFIG_DIR.parent


def header(agent: str, row, spec: Path, conf: Path, used_by: str) -> str:
    """The comment that says where a tuned config comes from and what uses it."""
    text = (f"{agent} with the setting its tuning study chose: {row.setting}, final train success "
            f"{row.final_train_success:.3f} after {row.timesteps:,} env steps, scored on the train split only "
            f"({spec.as_posix()}; docs/results.md). Everything else is {conf.relative_to(ROOT).as_posix()}. "
            f"Written by docs/write_tuned_configs.py; used by {used_by}.")
    return "".join(f"# {line}\n" for line in textwrap.wrap(text, 100)) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("spec", type=Path, help="the study's sweep spec")
    parser.add_argument("records", type=Path, help="the study's committed records")
    parser.add_argument("out", type=Path, help="folder of the tuned configs, one <agent>.yml each")
    parser.add_argument("--timesteps", type=int, required=True, help="n_timesteps of the experiment")
    parser.add_argument("--used-by", required=True, help="the experiment's sweep spec, for the header")
    args = parser.parse_args(argv)
    table = tuning_table(args.records)
    args.out.mkdir(parents=True, exist_ok=True)
    for row in table[table["chosen"]].itertuples(index=False):
        conf, section = tuned_section(args.spec, row.agent, row.setting)
        section["n_timesteps"] = args.timesteps
        body = yaml.safe_dump({DEFAULT_SECTION: section}, sort_keys=False, default_flow_style=None,
                              width=110)
        path = args.out / f"{row.agent}.yml"
        path.write_text(header(row.agent, row, args.spec, conf, args.used_by) + body)
        print(f"wrote {path} ({row.setting})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
