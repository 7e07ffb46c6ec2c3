"""Support and optimality diagnostics of stitching experiments.

- :mod:`envs.keys`: exact integer keys of states, goals and (state, goal) pairs;
- :mod:`sb3_stitch.common.support`: the training support (distinct states with visit counts), saved per run;
- :mod:`sb3_stitch.common.tracker`: the SB3 callback that records it during ``learn()``;
- :mod:`sb3_stitch.common.rollouts`: recorded test rollouts;
- :mod:`analysis.planner`: exact optimal plans, and the breadth-first search that certifies them;
- :mod:`analysis.measures`: coverage, off-support statistics, closed vs open, optimality;
- :mod:`analysis.runs`, :mod:`analysis.stats`: run directories as one tidy table keyed by ``RunKey``, IQM
  with bootstrap CIs;
- :mod:`analysis.playback`: a run's final model rolled out on the splits it evaluated (``TrainedRun``);
- :mod:`analysis.plots`, :mod:`analysis.report`: the figures and ``report.md`` (imported on demand:
  they load matplotlib and seaborn, which training processes do not need).
"""

from analysis.measures import (CLOSED_THRESHOLD, ClosedOpen, Coverage, OffSupport, PairNovelty,
                               closed_vs_open, coverage, critic_rank_correlation, ends_in_loop,
                               failures_looping, off_support, optimality_ratio, pair_novelty,
                               reachable_state_count, reachable_states, state_count, state_distances)
from analysis.planner import (Plans, bfs_lengths, optimal_lengths, optimal_lengths_from, optimal_plans,
                              optimal_plans_from)
from analysis.playback import TrainedRun
from analysis.runs import RunKey, final_values, find_run_dirs, load_model, load_runs
from analysis.stats import final_summary, iqm, iqm_ci, learning_curves, print_summary, save_table, summarize
from envs.keys import decode_keys, goal_keys, key_layout, pair_keys, state_keys
from sb3_stitch.common.rollouts import Rollouts, rollout
from sb3_stitch.common.support import KeyCounts, SupportIndex
from sb3_stitch.common.tracker import SupportTracker

__all__ = [
    "CLOSED_THRESHOLD", "ClosedOpen", "Coverage", "KeyCounts", "OffSupport", "PairNovelty", "Plans",
    "Rollouts", "RunKey", "SupportIndex", "SupportTracker", "TrainedRun", "bfs_lengths", "closed_vs_open",
    "coverage", "critic_rank_correlation", "decode_keys", "ends_in_loop", "failures_looping", "final_summary",
    "final_values", "find_run_dirs",
    "goal_keys", "iqm", "iqm_ci", "key_layout", "learning_curves", "load_model", "load_runs",
    "off_support", "optimal_lengths", "print_summary", "save_table", "summarize",
    "optimal_lengths_from", "optimal_plans", "optimal_plans_from", "optimality_ratio", "pair_keys",
    "pair_novelty", "reachable_state_count", "reachable_states", "rollout", "state_count",
    "state_distances", "state_keys",
]
