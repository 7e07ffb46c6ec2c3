"""Tests of the learned-distance asymmetry measures (analysis.asymmetry) and the MRN terms they split."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import torch

from algo_fixtures import tiny_task
from analysis.asymmetry import (PAIR_COLUMNS, asymmetry_summary, failure_association, learned_distances,
                                pair_distances, sample_support_pairs)
from analysis.planner import optimal_lengths_from
from envs.codes import IS_CARRYING
from sb3_stitch import CMD, CRL, GCDQN
from sb3_stitch.common.quasimetrics import mrn_distance, mrn_parts
from sb3_stitch.common.rollouts import rollout
from sb3_stitch.common.support import SupportIndex

pytestmark = pytest.mark.usefixtures("one_torch_thread")
SMALL_CMD = {"buffer_size": 1000, "seed": 0, "policy_kwargs": {"repr_dim": 16, "n_components": 4,
                                                              "n_critics": 2}}


def test_mrn_parts_sum_to_the_distance_and_only_the_asymmetric_part_changes_with_direction():
    rng = np.random.default_rng(0)
    x, y = (torch.as_tensor(rng.normal(size=(n, 16))) for n in (3, 5))
    symmetric, asymmetric = mrn_parts(x, y, n_components=4)
    torch.testing.assert_close(symmetric + asymmetric, mrn_distance(x, y, n_components=4))
    back_symmetric, back_asymmetric = mrn_parts(y, x, n_components=4)
    torch.testing.assert_close(back_symmetric, symmetric.T)
    assert (asymmetric >= 0).all() and not torch.allclose(back_asymmetric, asymmetric.T)


@pytest.fixture(scope="module")
def states() -> SupportIndex:
    """Distinct states of the tiny task's training split, from random-policy rollouts."""
    config = tiny_task().config("train")
    rng = np.random.default_rng(0)
    support = SupportIndex(config.grid_size)
    support.add(rollout(lambda obs: rng.integers(6, size=len(obs["observation"])), config, 20, seed=0).states)
    return support


def test_learned_distance_is_minus_the_best_action_logit_and_the_asymmetric_term_bounded_by_it(env, states):
    model = CMD("MultiInputPolicy", env, **SMALL_CMD)
    first, second = sample_support_pairs(states, 50, seed=0)
    distance, symmetric, asymmetric = learned_distances(model, first, second)
    with torch.no_grad():
        logits = model.policy.action_logits(torch.as_tensor(first), torch.as_tensor(second)).numpy()
        energies = model.policy.action_energies(torch.as_tensor(first), torch.as_tensor(second)).numpy()
    np.testing.assert_allclose(distance, -logits.max(axis=1), rtol=1e-5)
    # The terms at the best action sum to the members' mean MRN distance there.
    best_action = logits.argmax(axis=1)
    member_mean = -energies[:, np.arange(len(first)), best_action].mean(axis=0)
    np.testing.assert_allclose(symmetric + asymmetric, member_mean, rtol=1e-4)
    assert np.all(asymmetric >= 0) and np.all(symmetric >= 0) and np.any(asymmetric > 0)


def test_crl_has_learned_distances_but_no_mrn_split(env, states):
    model = CRL("MultiInputPolicy", env, buffer_size=1000, seed=0, policy_kwargs={"energy": "l2"})
    distance, symmetric, asymmetric = learned_distances(model, *sample_support_pairs(states, 10, seed=1))
    assert np.all(distance >= 0) and np.isnan(asymmetric).all() and np.isnan(symmetric).all()


def test_support_pairs_are_distinct_training_states(states):
    first, second = sample_support_pairs(states, 200, seed=3)
    assert states.contains(first).all() and states.contains(second).all()
    assert not (IS_CARRYING[first].any() or IS_CARRYING[second].any())
    assert not np.any(np.all(first == second, axis=1))


def test_pair_distances_hold_the_exact_lengths_both_ways(env, states):
    first, second = sample_support_pairs(states, 40, seed=2)
    pairs = pair_distances(CMD("MultiInputPolicy", env, **SMALL_CMD), first, second)
    assert tuple(pairs.columns) == PAIR_COLUMNS and len(pairs) == 40
    np.testing.assert_array_equal(pairs["exact_forward"], optimal_lengths_from(first, second))
    np.testing.assert_array_equal(pairs["exact_backward"], optimal_lengths_from(second, first))


def test_summary_of_a_symmetric_distance_and_of_a_hand_built_asymmetric_one():
    exact = np.array([1.0, 2.0, 3.0, 4.0])
    symmetric = pd.DataFrame({"forward": exact, "backward": exact, "forward_symmetric": exact,
                              "backward_symmetric": exact, "forward_asymmetric": np.zeros(4),
                              "backward_asymmetric": np.zeros(4), "exact_forward": exact,
                              "exact_backward": exact})
    summary = asymmetry_summary(symmetric)
    assert summary["learned_asymmetry"] == summary["exact_asymmetry"] == summary["asymmetric_share"] == 0
    assert summary["rank_correlation"] == pytest.approx(1.0) and np.isnan(summary["asymmetry_correlation"])
    skewed = symmetric.assign(forward=exact + 1, forward_asymmetric=np.ones(4),
                              exact_forward=exact + [0, 1, 2, 3])
    summary = asymmetry_summary(skewed)
    # |f - b| = 1 everywhere, mean (f + b) / 2 = 3; asymmetric terms 4 of an MRN total 4 + 20.
    assert summary["learned_asymmetry"] == pytest.approx(1 / 3)
    assert summary["asymmetric_share"] == pytest.approx(4 / 24)
    assert np.isnan(summary["asymmetry_correlation"])  # a constant learned asymmetry has no ranks


def test_failure_association_separates_groups_and_refuses_mismatched_lengths(env, states):
    model = CMD("MultiInputPolicy", env, **SMALL_CMD)
    first, second = sample_support_pairs(states, 30, seed=4)
    forward = learned_distances(model, first, second).distance
    backward = learned_distances(model, second, first).distance
    asymmetry = (forward - backward) / (np.abs(forward + backward) / 2)
    failed = asymmetry > np.median(asymmetry)  # the most asymmetric half fails
    result = failure_association(model, first, second, ~failed)
    assert result["failure_auc"] == pytest.approx(1.0) and result["failures"] == failed.sum()
    assert result["asymmetry_failed"] > result["asymmetry_solved"]
    assert np.isnan(failure_association(model, first, second, np.ones(30, bool))["failure_auc"])
    with pytest.raises(ValueError, match="one entry per start"):
        failure_association(model, first, second, np.ones(29, bool))


def test_non_contrastive_models_and_bad_shapes_are_refused(env, states):
    with pytest.raises(TypeError, match="contrastive agent"):
        learned_distances(GCDQN("MultiInputPolicy", env, buffer_size=1000),
                          *sample_support_pairs(states, 2, seed=0))
    model = CMD("MultiInputPolicy", env, **SMALL_CMD)
    with pytest.raises(ValueError, match="same shape"):
        learned_distances(model, np.zeros((3, 9), np.uint8), np.zeros((2, 9), np.uint8))
    with pytest.raises(ValueError, match="n_pairs"):
        sample_support_pairs(states, 0, seed=0)


def test_cli_measures_a_run_directory_and_refuses_bad_input(tmp_path, capsys):
    """End to end on a briefly trained CMD run: one row per run, written to the CSV asked for."""
    from analysis.asymmetry import main
    from sb3_stitch.experiment import Experiment, TrainOptions

    experiment = Experiment.prepare(TrainOptions(algo="cmd", task="no_stitching", grid_size=3, n_boxes=1,
                                                 timesteps=1280, n_envs=4, eval_freq=1280, eval_episodes=4,
                                                 run_dir=tmp_path / "runs", no_progress_bar=True))
    experiment.run()
    run_dir = experiment.run_dir
    assert main([str(run_dir), "--pairs", "20", "--episodes", "8", "--out", str(tmp_path / "a.csv")]) == 0
    table = pd.read_csv(tmp_path / "a.csv")
    assert len(table) == 1 and table.loc[0, "pairs"] == 20 and table.loc[0, "episodes"] == 8
    assert 0 <= table.loc[0, "asymmetric_share"] <= 1
    assert main([str(tmp_path / "missing")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main([str(run_dir), "--pairs", "0"]) == 2
    assert "pairs" in capsys.readouterr().err
