"""check_positive_int: one rule for every count and size, wherever a user passes it."""

from __future__ import annotations

import re

import numpy as np
import pytest
import torch as th

from envs import BoxMovingVecEnv, make_task
from envs.validation import check_positive_int
from sb3_stitch import GCDQN
from sb3_stitch.common.checkpoints import RunCheckpointer
from sb3_stitch.common.evaluation import StitchingEvalCallback
from sb3_stitch.common.quasimetrics import mrn_distance


@pytest.mark.parametrize("value", [1, 7, np.int64(3), np.uint8(1)])
def test_python_and_numpy_integers_pass(value):
    check_positive_int(size=value)


@pytest.mark.parametrize("value", [0, -2, True, False, 2.5, 2.0, np.float32(3), np.bool_(True), "3", None])
def test_anything_else_is_refused_with_the_parameter_and_the_value(value):
    message = f"size must be a positive integer, got {value!r}"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        check_positive_int(size=value)


def test_the_first_bad_argument_is_the_one_named():
    with pytest.raises(ValueError, match="^b must be a positive integer, got 0$"):
        check_positive_int(a=1, b=0, c=-1)


# Call sites whose old inline checks let these values through (True as 1 env, 2.5 as a batch size)
# or refused a numpy integer a loop over an array hands them.
def test_true_is_not_one_env():
    with pytest.raises(ValueError, match="n_envs must be a positive integer, got True"):
        BoxMovingVecEnv(True, grid_size=3, n_boxes=1)


def test_a_fractional_batch_size_is_refused():
    model = GCDQN("MultiInputPolicy", BoxMovingVecEnv(2, grid_size=3, n_boxes=1, seed=0), learning_starts=10,
                  batch_size=8, buffer_size=100, train_freq=10, gradient_steps=1)
    model.learn(20)
    with pytest.raises(ValueError, match="batch_size must be a positive integer, got 2.5"):
        model.replay_buffer.sample(2.5)


@pytest.mark.parametrize("kwargs, name", [({"eval_freq": 0.5}, "eval_freq"),
                                          ({"eval_freq": True}, "eval_freq"),
                                          ({"n_eval_episodes": 2.0}, "n_eval_episodes")])
def test_the_eval_callback_takes_whole_counts(kwargs, name):
    with pytest.raises(ValueError, match=f"{name} must be a positive integer"):
        StitchingEvalCallback(make_task("no_stitching", grid_size=3, n_boxes=1), **kwargs)


def test_checkpoint_frequency_is_none_or_a_whole_number_of_steps(tmp_path):
    RunCheckpointer(tmp_path, save_freq=None)
    with pytest.raises(ValueError, match="save_freq must be a positive integer, got 10.5"):
        RunCheckpointer(tmp_path, save_freq=10.5)


def test_mrn_takes_a_numpy_component_count():
    x, y = th.randn(3, 8), th.randn(3, 8)
    th.testing.assert_close(mrn_distance(x, y, n_components=np.int64(2)), mrn_distance(x, y, n_components=2))
