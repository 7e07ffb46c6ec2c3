"""Contrastive RL (Eysenbach et al., 2022): a Monte-Carlo critic learned by classifying future goals."""

from __future__ import annotations

import math
from typing import Any, ClassVar

import torch as th
import torch.nn.functional as F

from sb3_stitch.common.buffers import GoalReplaySamples
from sb3_stitch.common.off_policy import CriticLoss, GoalConditionedAlgorithm, explicit_signature
from sb3_stitch.crl.policies import ContrastivePolicy, MultiInputPolicy

LOSSES = ("sigmoid_bce", "infonce")


def contrastive_loss(logits: th.Tensor, loss: str = "sigmoid_bce",
                     logsumexp_penalty: float = 0.0) -> th.Tensor:
    """Contrastive loss of ``(E, B, B)`` logits pairing (s_i, a_i) with goal g_j, positives on the diagonal.

    Parameters
    ----------
    logits : th.Tensor
        One ``B x B`` matrix per ensemble member; the loss is averaged over members.
    loss : {"sigmoid_bce", "infonce"}
        ``"sigmoid_bce"`` (the paper's): binary cross-entropy of every entry against the identity, mean
        over the ``B x B`` entries. ``"infonce"``: forward InfoNCE, a cross-entropy of each row (one
        state-action against all goals) with its diagonal entry as the label.
    logsumexp_penalty : float
        Coefficient of ``mean_i (logsumexp_j logits_ij) ** 2``, which pins the free per-row offset that
        InfoNCE leaves undetermined (so that exp(logits) stays on a comparable scale across states).
    """
    n_members, batch_size = logits.shape[:2]
    if loss == "sigmoid_bce":
        eye = th.eye(batch_size, dtype=logits.dtype, device=logits.device)
        value = F.binary_cross_entropy_with_logits(logits, eye.expand_as(logits))
    elif loss == "infonce":
        labels = th.arange(batch_size, device=logits.device).repeat(n_members)
        value = F.cross_entropy(logits.flatten(0, 1), labels)
    else:
        raise ValueError(f"loss must be one of {LOSSES}, got {loss!r}")
    if logsumexp_penalty:
        value = value + logsumexp_penalty * th.logsumexp(logits, dim=-1).square().mean()
    return value


@explicit_signature
class CRL(GoalConditionedAlgorithm):
    """Contrastive RL: the critic ``exp(e(phi(s, a), psi(g)))`` learns the discounted goal occupancy.

    Every batch pairs each (s_i, a_i) with its own future goal g_i (the positive, drawn from the
    geometric law: goal mixture ``{"future": 1}``) and with the other rows' goals (negatives). The loss
    classifies the pairs of the ``B x B`` energy matrix (:func:`contrastive_loss`) for each ensemble
    member. The critic is a Monte-Carlo estimate: nothing bootstraps, so there is no target network.
    Reward-free: the buffer's rewards are not used.

    Parameters
    ----------
    loss : {"sigmoid_bce", "infonce"}
    logsumexp_penalty : float
        Non-negative coefficient of the logsumexp regulariser (0 by default).
    Other parameters: see :class:`sb3_stitch.common.off_policy.GoalConditionedAlgorithm`; the energy
    and the representation size are policy kwargs (:class:`sb3_stitch.crl.policies.ContrastivePolicy`).
    """

    policy_aliases: ClassVar[dict[str, type[ContrastivePolicy]]] = {"MultiInputPolicy": MultiInputPolicy}
    default_goal_mixture: ClassVar[dict[str, float]] = {"future": 1.0}
    uses_target_network: ClassVar[bool] = False
    policy: ContrastivePolicy

    def __init__(self, policy: str | type[ContrastivePolicy], env, loss: str = "sigmoid_bce",
                 logsumexp_penalty: float = 0.0, **kwargs: Any) -> None:
        if loss not in LOSSES:
            raise ValueError(f"loss must be one of {LOSSES}, got {loss!r}")
        if not (math.isfinite(logsumexp_penalty) and logsumexp_penalty >= 0):
            raise ValueError(f"logsumexp_penalty must be a finite number >= 0, got {logsumexp_penalty!r}")
        self.loss = loss
        self.logsumexp_penalty = logsumexp_penalty
        super().__init__(policy, env, **kwargs)

    def critic_loss(self, batch: GoalReplaySamples) -> CriticLoss:
        logits = self.policy.energy_matrix(batch.observations["observation"], batch.actions,
                                           batch.observations["desired_goal"])
        loss = contrastive_loss(logits, self.loss, self.logsumexp_penalty)
        with th.no_grad():
            n_members, batch_size = logits.shape[:2]
            diagonal = logits.diagonal(dim1=1, dim2=2)
            rows = th.arange(batch_size, device=logits.device)
            logs = {
                "logits_pos": diagonal.mean(),
                "logits_neg": (logits.sum() - diagonal.sum()) / (n_members * batch_size * (batch_size - 1)),
                "categorical_accuracy": (logits.mean(dim=0).argmax(dim=1) == rows).float().mean(),
            }
        return CriticLoss(loss, logs)
