"""How asymmetric is a learned distance, where the environment's shortest paths are (nearly) symmetric?

The paper explains CMD's weaker stitching by the box-moving dynamics being symmetric: every move can
be undone, so the asymmetric part of a quasimetric is a bias the task does not need. These measures
test that explanation directly. A contrastive critic scores a state-action against a goal; its distance
from state ``s`` to state ``t`` is minus the best action's energy, ``d(s, t) = -max_a e(phi(s, a), psi(t))``
(an ensemble's energies are averaged in log-sum-exp, as when acting). Goals are states here (the
relabeled goals of training are future observations), so ``d(s, t)`` and ``d(t, s)`` are both defined,
and both are compared with the exact shortest-path lengths of :func:`analysis.planner.optimal_lengths_from`
(which moves the boxes into the other state's layout; the agent's own cell is free at the end, so the
two exact lengths can differ by the agent's walk, never by the boxes' moves).

For CMD the distance splits into the MRN quasimetric's symmetric and asymmetric terms
(:func:`sb3_stitch.common.quasimetrics.mrn_parts`); CRL's energies (two different encoders) are
asymmetric too, without such a split, which makes CRL the baseline for the learned asymmetry itself.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pandas as pd
import torch as th
from scipy.stats import mannwhitneyu, spearmanr
from tqdm import tqdm

from analysis.planner import optimal_lengths_from
from analysis.playback import TrainedRun
from analysis.runs import find_run_dirs
from envs.codes import IS_CARRYING
from envs.keys import decode_keys
from envs.validation import check_positive_int
from sb3_stitch.common.quasimetrics import mrn_parts
from sb3_stitch.common.support import SupportIndex
from sb3_stitch.crl.policies import ContrastivePolicy
from sb3_stitch.layout import SUPPORT_FILE
from sb3_stitch.paths import output_file

PAIR_COLUMNS = ("forward", "backward", "forward_symmetric", "backward_symmetric", "forward_asymmetric",
                "backward_asymmetric", "exact_forward", "exact_backward")


class LearnedDistances(NamedTuple):
    """``d(s, g)`` per row, and the MRN terms at the best action (NaN without the MRN energy)."""

    distance: np.ndarray  # minus the best action's logit (ensemble averaged in log-sum-exp)
    symmetric: np.ndarray  # the MRN symmetric term, ensemble mean
    asymmetric: np.ndarray  # the MRN asymmetric term, ensemble mean


def _contrastive_policy(model: Any) -> ContrastivePolicy:
    policy = getattr(model, "policy", model)
    if not isinstance(policy, ContrastivePolicy):
        raise TypeError(f"model must be a contrastive agent (CRL or CMD) or its policy, whose energies "
                        f"define a distance between states; got {type(policy).__name__}")
    return policy


def learned_distances(model: Any, observations: np.ndarray, goals: np.ndarray) -> LearnedDistances:
    """``d(s, g)`` of each row and its MRN terms (NaN without the MRN energy), float64 ``(N,)`` each.

    The terms are taken at the action that attains ``max_a`` and averaged over the ensemble, so their
    sum is the members' mean MRN distance there (``distance`` averages in log-sum-exp, as acting does).

    Parameters
    ----------
    model : CRL, CMD or their policy
    observations, goals : np.ndarray
        uint8 observations ``(N, C)``, the goals as states ``(N, C)``.
    """
    policy = _contrastive_policy(model)
    observations, goals = np.asarray(observations), np.asarray(goals)
    if observations.shape != goals.shape or observations.ndim != 2:
        raise ValueError(f"observations and goals must both be (N, cells) arrays of the same shape, got "
                         f"{observations.shape} and {goals.shape}")
    with th.no_grad():
        obs = th.as_tensor(observations, device=policy.device)
        goal = th.as_tensor(goals, device=policy.device)
        if policy.energy == "mrn":  # the terms give the energies too: the embeddings are computed once
            phi = policy.embed_every_action(obs)  # (E, N, A, d)
            psi = policy.embed_goals(goal).unsqueeze(2)  # (E, N, 1, d)
            terms = [term[..., 0] for term in mrn_parts(phi.float(), psi.float(), policy.n_components)]
            energies = -(terms[0] + terms[1])  # (E, N, A)
        else:
            energies = policy.action_energies(obs, goal)
        logits = policy.logits_of_energies(energies)  # (N, A)
        best = logits.argmax(dim=-1)
        distance = -logits.gather(1, best[:, None])[:, 0]
        if policy.energy == "mrn":
            rows = th.arange(len(best), device=best.device)
            parts = [term[:, rows, best].mean(dim=0) for term in terms]  # at the best action, (N,)
        else:
            parts = [th.full_like(distance, float("nan"))] * 2
    return LearnedDistances(*(value.double().cpu().numpy() for value in (distance, *parts)))


def sample_support_pairs(support: SupportIndex, n_pairs: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``n_pairs`` pairs of distinct training states, uniform over the support's states not carrying a box.

    A state whose agent carries a box has one box fewer on the grid, so its layout is no goal for a state
    with all of them down (the planner refuses it); such states are left out on both sides.
    """
    if n_pairs < 1:
        raise ValueError(f"n_pairs must be a positive integer, got {n_pairs}")
    states = decode_keys(support.states.keys, support.grid_size)
    states = states[~IS_CARRYING[states].any(axis=1)]
    if len(states) < 2:
        raise ValueError(f"the support holds {len(states)} state(s) not carrying a box; pairs need at "
                         f"least 2")
    rng = np.random.default_rng(seed)
    first = rng.integers(len(states), size=n_pairs)
    second = (first + rng.integers(1, len(states), size=n_pairs)) % len(states)  # never the same state
    return states[first], states[second]


def pair_distances(model: Any, states: np.ndarray, others: np.ndarray) -> pd.DataFrame:
    """Learned and exact distances both ways between ``states`` and ``others`` ``(N, C)``.

    Columns: :data:`PAIR_COLUMNS`.
    """
    forward, backward = learned_distances(model, states, others), learned_distances(model, others, states)
    return pd.DataFrame({"forward": forward.distance, "backward": backward.distance,
                         "forward_symmetric": forward.symmetric, "backward_symmetric": backward.symmetric,
                         "forward_asymmetric": forward.asymmetric, "backward_asymmetric": backward.asymmetric,
                         "exact_forward": optimal_lengths_from(states, others).astype(float),
                         "exact_backward": optimal_lengths_from(others, states).astype(float)})


def _relative_gap(a: pd.Series, b: pd.Series) -> float:
    """Mean ``|a - b|`` relative to the mean of ``(a + b) / 2``: 0 for a symmetric distance."""
    scale = float(((a + b) / 2).abs().mean())
    return float((a - b).abs().mean() / scale) if scale > 0 else float("nan")


def _spearman(a: pd.Series, b: pd.Series) -> float:
    if a.nunique() < 2 or b.nunique() < 2:
        return float("nan")
    return float(spearmanr(a, b).statistic)


def asymmetry_summary(pairs: pd.DataFrame) -> dict[str, float | int]:
    """One row of figures from :func:`pair_distances`.

    - ``asymmetric_share``: the MRN asymmetric term's share of the MRN distance (NaN without MRN);
    - ``learned_asymmetry`` / ``exact_asymmetry``: mean ``|d(s, t) - d(t, s)|`` over the mean distance;
    - ``rank_correlation``: Spearman of the learned with the exact distance (both directions pooled);
    - ``asymmetry_correlation``: Spearman of ``d(s, t) - d(t, s)`` with its exact counterpart, i.e.
      whether the learned asymmetry follows the agent's walk, the only asymmetry the task has.
    """
    asymmetric = pairs["forward_asymmetric"] + pairs["backward_asymmetric"]
    total = asymmetric + pairs["forward_symmetric"] + pairs["backward_symmetric"]
    learned = pd.concat([pairs["forward"], pairs["backward"]], ignore_index=True)
    exact = pd.concat([pairs["exact_forward"], pairs["exact_backward"]], ignore_index=True)
    return {"pairs": len(pairs),
            "asymmetric_share": float(asymmetric.sum() / total.sum()) if total.sum() > 0 else float("nan"),
            "learned_asymmetry": _relative_gap(pairs["forward"], pairs["backward"]),
            "exact_asymmetry": _relative_gap(pairs["exact_forward"], pairs["exact_backward"]),
            "rank_correlation": _spearman(learned, exact),
            "asymmetry_correlation": _spearman(pairs["forward"] - pairs["backward"],
                                               pairs["exact_forward"] - pairs["exact_backward"])}


def failure_association(model: Any, starts: np.ndarray, goals: np.ndarray,
                        success: np.ndarray) -> dict[str, float | int]:
    """Whether episodes whose (start, goal) distance is more asymmetric fail more often.

    ``asymmetry`` of an episode is ``(d(s0, g) - d(g, s0)) / ((d(s0, g) + d(g, s0)) / 2)`` (the goal, the
    solved grid with the agent on its start cell, is a state). Returns its mean over successful and
    failed episodes and the probability that a failed episode's asymmetry exceeds a successful one's
    (Mann-Whitney AUC; 0.5 means no association, NaN when either group is empty).
    """
    success = np.asarray(success, dtype=bool)
    if len(success) != len(starts):
        raise ValueError(f"success must have one entry per start state, got {len(success)} and {len(starts)}")
    forward = learned_distances(model, starts, goals).distance
    backward = learned_distances(model, goals, starts).distance
    scale = np.abs(forward + backward) / 2
    asymmetry = np.divide(forward - backward, scale, out=np.zeros_like(scale), where=scale > 0)
    failed, solved = asymmetry[~success], asymmetry[success]
    auc = (float(mannwhitneyu(failed, solved).statistic / (len(failed) * len(solved)))
           if len(failed) and len(solved) else float("nan"))
    return {"episodes": len(success), "failures": len(failed),
            "asymmetry_solved": float(solved.mean()) if len(solved) else float("nan"),
            "asymmetry_failed": float(failed.mean()) if len(failed) else float("nan"),
            "failure_auc": auc}


def measure_run(run_dir: str | Path, n_pairs: int = 2000, n_episodes: int = 200,
                seed: int = 0) -> dict[str, Any]:
    """The asymmetry figures of one run directory.

    :func:`asymmetry_summary` on ``n_pairs`` pairs of its training support and :func:`failure_association`
    on ``n_episodes`` test-split rollouts (:class:`analysis.playback.TrainedRun`'s, as the records play
    them); a run that never evaluated the test split gets the pairs' figures only.
    """
    run = TrainedRun.load(run_dir)
    support = SupportIndex.load(run.run_dir / SUPPORT_FILE)
    summary = asymmetry_summary(pair_distances(run.model, *sample_support_pairs(support, n_pairs, seed)))
    row = {**run.key._asdict(), **summary}
    if "test" in run.splits:
        test = run.roll_out(n_episodes, seed)["test"]
        row.update(failure_association(run.model, test.states[:, 0], test.goals, test.success))
    return row


def main(argv: list[str] | None = None) -> int:
    """``python -m analysis.asymmetry RUN_DIR... [--out FILE.csv]``: one row of figures per run."""
    parser = argparse.ArgumentParser(prog="python -m analysis.asymmetry",
                                     description=__doc__.splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("run_dirs", nargs="+", metavar="RUN_DIR", help="run directories, or roots of them")
    parser.add_argument("--pairs", type=int, default=2000, help="pairs of training-support states per run")
    parser.add_argument("--episodes", type=int, default=200, help="test-split episodes per run")
    parser.add_argument("--seed", type=int, default=0, help="seed of the pairs and the rollouts")
    parser.add_argument("--out", help="also write the table to this CSV file")
    args = parser.parse_args(argv)
    try:
        check_positive_int(pairs=args.pairs, episodes=args.episodes)
        out = output_file(args.out, "--out", ".csv") if args.out else None
        runs = find_run_dirs(args.run_dirs)
        if not runs:
            raise FileNotFoundError(f"no run directories under {', '.join(args.run_dirs)}")
        table = pd.DataFrame([measure_run(run, args.pairs, args.episodes, args.seed)
                              for run in tqdm(runs, desc="runs", disable=None)])
    except (OSError, ValueError, TypeError) as error:
        print(f"{parser.prog}: error: {error}", file=sys.stderr)
        return 2
    print(table.to_string(index=False, float_format="{:.3f}".format))
    if out is not None:
        table.to_csv(out, index=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
