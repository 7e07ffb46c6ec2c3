"""Goal-conditioned behaviour cloning on hindsight-relabeled goals (GCBC; online, GCSL)."""

from __future__ import annotations

from typing import Any, ClassVar

import torch.nn.functional as F

from sb3_stitch.common.buffers import GoalReplaySamples
from sb3_stitch.common.off_policy import CriticLoss, GoalConditionedAlgorithm, explicit_signature
from sb3_stitch.gcbc.policies import GCBCPolicy, MultiInputPolicy


@explicit_signature
class GCBC(GoalConditionedAlgorithm):
    """Goal-conditioned behaviour cloning: the floor that needs no value function.

    The policy network pi(. | s, g) maximises the log-likelihood of the buffer's actions under goals
    relabeled from the same trajectory's future (the default mixture, 100% future, as OGBench's GCBC
    samples its goals), a cross-entropy averaged over rows and ensemble members. Offline this is
    OGBench's simplest baseline; online, acting by the policy and cloning its own relabeled
    experience, it is GCSL (Ghosh et al., 2021). Rewards, ``gamma`` beyond the goal sampling, ``tau``
    and the temperature play no part: ``predict(deterministic=False)`` samples pi, ``True`` takes its
    argmax.

    Parameters
    ----------
    See :class:`sb3_stitch.common.off_policy.GoalConditionedAlgorithm`.
    """

    policy_aliases: ClassVar[dict[str, type[GCBCPolicy]]] = {"MultiInputPolicy": MultiInputPolicy}
    default_goal_mixture: ClassVar[dict[str, float]] = {"future": 1.0}
    uses_target_network: ClassVar[bool] = False
    learns_temperature: ClassVar[bool] = False
    policy: GCBCPolicy

    def __init__(self, policy: str | type[GCBCPolicy], env, **kwargs: Any) -> None:
        # Takes the base's parameters by keyword only, as the other algorithms do (see explicit_signature).
        super().__init__(policy, env, **kwargs)

    def critic_loss(self, batch: GoalReplaySamples) -> CriticLoss:
        logits = self.policy.member_logits(batch.observations["observation"],
                                           batch.observations["desired_goal"])
        n_members, _, n_actions = logits.shape
        actions = batch.actions.long().view(1, -1).expand(n_members, -1)
        loss = F.cross_entropy(logits.reshape(-1, n_actions), actions.reshape(-1))
        accuracy = (logits.detach().mean(dim=0).argmax(dim=1) == actions[0]).float().mean()
        return CriticLoss(loss, {"accuracy": accuracy})
