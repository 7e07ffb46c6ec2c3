"""Tests of CMD, the contrastive critic on the MRN quasimetric (the distance itself: test_quasimetrics)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from algo_fixtures import (BRIEF_TRAINING, LINEAR, SMALL, assert_learns_tiny_task, assert_round_trip,
                           linear_embeddings, numpy_contrastive_loss)
from sb3_stitch import CMD, CRL
from sb3_stitch.crl.crl import contrastive_loss
from test_quasimetrics import numpy_mrn

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_cmd_is_crl_with_the_mrn_energy_and_its_loss(env):
    """CMD trains with CRL's loss on e = -d(phi(s, a), psi(g)); checked against numpy with linear encoders."""
    model = CMD("MultiInputPolicy", env, loss="infonce", logsumexp_penalty=0.1, **SMALL,
                policy_kwargs={**LINEAR, "repr_dim": 8, "n_components": 2})
    assert CMD.critic_loss is CRL.critic_loss and model.policy.energy == "mrn"
    rng = np.random.default_rng(1)
    obs, goals = rng.integers(0, 12, size=(2, 5, 9), dtype=np.uint8)
    actions = rng.integers(0, 6, size=5)
    with torch.no_grad():
        logits = model.policy.energy_matrix(*map(torch.as_tensor, (obs, actions, goals)))
        loss = contrastive_loss(logits, "infonce", 0.1)
    phi, psi = linear_embeddings(model, obs, actions, goals)
    expected = -np.stack([numpy_mrn(phi[e], psi[e], 2)[0] for e in range(2)])
    np.testing.assert_allclose(logits.numpy(), expected, rtol=1e-4, atol=1e-5)
    assert loss.item() == pytest.approx(numpy_contrastive_loss(expected, "infonce", 0.1), rel=1e-4)


def test_cmd_policy_rejects_non_quasimetric_energy_and_bad_split(env):
    with pytest.raises(ValueError, match="energy"):
        CMD("MultiInputPolicy", env, buffer_size=1000, policy_kwargs={"energy": "dot"})
    with pytest.raises(ValueError, match="repr_dim"):
        CMD("MultiInputPolicy", env, buffer_size=1000, policy_kwargs={"repr_dim": 20, "n_components": 4})


def test_cmd_save_load_round_trip(env, tmp_path):
    model = CMD("MultiInputPolicy", env, **BRIEF_TRAINING, policy_kwargs={"repr_dim": 16, "n_components": 4})
    model.learn(100)
    loaded = assert_round_trip(model, env, tmp_path / "cmd")
    assert (loaded.policy.repr_dim, loaded.policy.n_components) == (16, 4)


@pytest.mark.slow
def test_cmd_learns_the_tiny_task():
    """With its default MRN energy."""
    assert_learns_tiny_task(CMD, 12_000)
