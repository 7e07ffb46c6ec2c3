"""TD targets and terminal states; target critics exist only where a loss reads them."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from envs import BoxMovingVecEnv
from sb3_stitch import GCDQN, CLearning

KWARGS = {"learning_starts": 20, "batch_size": 16, "buffer_size": 400, "train_freq": 10, "gradient_steps": 2,
          "seed": 0}


@pytest.mark.parametrize("algorithm", [GCDQN, CLearning])
@pytest.mark.parametrize("target", ["td", "mc"])
def test_only_td_critics_build_a_target_network(algorithm, target, tmp_path):
    model = algorithm("MultiInputPolicy", BoxMovingVecEnv(2, grid_size=3, n_boxes=1, seed=0), target=target,
                      **KWARGS)
    model.learn(60)
    has_target = target == "td"
    assert (model.policy.critic_target is not None) == has_target
    assert any(k.startswith("critic_target.") for k in model.policy.state_dict()) == has_target
    model.save(tmp_path / "model")
    loaded = algorithm.load(tmp_path / "model")
    assert (loaded.policy.critic_target is not None) == has_target
    assert "target_critic" not in model.policy_kwargs or model.policy_kwargs["target_critic"] == has_target


def test_the_td_target_does_not_bootstrap_through_terminal_states():
    env = BoxMovingVecEnv(4, grid_size=3, n_boxes=1, seed=0, terminate_on_success=True)
    model = GCDQN("MultiInputPolicy", env, target="td", **KWARGS)
    model.learn(400)
    batch = model.replay_buffer.sample(256)
    terminal = batch.dones.view(-1) > 0
    assert terminal.any() and (~terminal).any(), "the sample needs terminal and non-terminal transitions"
    targets = model.td_targets(batch)
    torch.testing.assert_close(targets[terminal], batch.rewards.view(-1)[terminal])
    with torch.no_grad():
        next_q = model.policy.action_values(batch.next_observations["observation"],
                                            batch.next_observations["desired_goal"], target=True)
    bootstrapped = batch.rewards.view(-1) + model.gamma * next_q.mean(dim=0).max(dim=1).values
    torch.testing.assert_close(targets[~terminal], bootstrapped[~terminal])
    assert np.isfinite(targets.numpy()).all()
