"""``python -m analysis RUN_DIR... --out report/``: write the analysis report of a set of runs.

``sb3-stitch analyze`` forwards its command line here, so both offer exactly the same interface.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from analysis.report import DEFAULT_EPISODES, DEFAULT_VALUE_STATES, write_report
from analysis.stats import DEFAULT_REPS, DEFAULT_SEED
from sb3_stitch.argtypes import path_arg, positive_int, seed_int
from sb3_stitch.paths import output_dir


def add_analyze_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the analyze arguments to ``parser`` (use ``ArgumentDefaultsHelpFormatter`` to show defaults)."""
    parser.add_argument("run_dirs", nargs="+", metavar="RUN_DIR",
                        help="run directories (holding config.yml and evaluations.csv) or roots holding them")
    parser.add_argument("--out", type=path_arg, default="report",
                        help="output folder for the tables, figures and report.md")
    parser.add_argument("--episodes", type=positive_int, default=DEFAULT_EPISODES,
                        help="rollout episodes per split and run for the model-based sections")
    parser.add_argument("--seed", type=seed_int, default=DEFAULT_SEED,
                        help="seed of the bootstrap and the rollouts")
    parser.add_argument("--reps", type=positive_int, default=DEFAULT_REPS,
                        help="bootstrap replications per confidence interval")
    parser.add_argument("--value-states", type=positive_int, default=DEFAULT_VALUE_STATES,
                        help="test states per run on which critic values are compared with optimal distances")
    parser.add_argument("--include-incomplete", action="store_true",
                        help="also analyse interrupted, failed and running runs, as agents "
                             "'<algo> (incomplete)' apart from the complete runs; by default they are listed "
                             "and left out")
    return parser


def run_analyze(args: argparse.Namespace) -> int:
    """Write the report for parsed arguments; returns the exit status (2 on bad input, with a message)."""
    try:
        output_dir(Path(args.out), "--out")
        write_report(args.run_dirs, args.out, rollout_episodes=args.episodes, seed=args.seed, reps=args.reps,
                     value_states=args.value_states, include_incomplete=args.include_incomplete)
    except (FileNotFoundError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 0


def main(argv: Sequence[str] | None = None, prog: str = "python -m analysis") -> int:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    return run_analyze(add_analyze_arguments(parser).parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
