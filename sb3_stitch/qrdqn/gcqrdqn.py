"""Goal-conditioned QR-DQN: a distributional TD critic with hindsight relabeling."""

from __future__ import annotations

from typing import Any, ClassVar

import torch as th
from sb3_contrib.common.utils import quantile_huber_loss

from sb3_stitch.common.buffers import GoalReplaySamples
from sb3_stitch.common.off_policy import CriticLoss, GoalConditionedAlgorithm, explicit_signature
from sb3_stitch.qrdqn.policies import GCQRDQNPolicy, MultiInputPolicy


@explicit_signature
class GCQRDQN(GoalConditionedAlgorithm):
    """Goal-conditioned QR-DQN (GC-QR-DQN): GCDQN's TD target with a quantile critic.

    Every ensemble member (default 2) regresses the ``n_quantiles`` quantiles (a policy keyword, as in
    sb3-contrib's QR-DQN) of the taken action towards

        ``r + gamma * (1 - done) * Z_target(s', a*, g)``,  ``a* = argmax_a' mean Q_target(s', a', g)``,

    where ``Z_target`` is the ensemble mean of the target critic's quantiles and ``Q`` their mean over
    quantiles; the loss is sb3-contrib's quantile Huber loss summed over quantiles, averaged over rows
    and members. The agent acts, like the others, by Boltzmann over the ensemble-mean Q with the
    learned temperature.

    There is no Monte-Carlo target: quantiles regressed on relabeled returns would describe the returns
    of the data's own behaviour, whose mean GCDQN-MC already learns for the TD-vs-MC question; this
    agent's point is the distributional TD target.

    Parameters
    ----------
    See :class:`sb3_stitch.common.off_policy.GoalConditionedAlgorithm`; ``policy_kwargs`` add
    ``n_quantiles`` (:class:`~sb3_stitch.qrdqn.policies.GCQRDQNPolicy`).
    """

    policy_aliases: ClassVar[dict[str, type[GCQRDQNPolicy]]] = {"MultiInputPolicy": MultiInputPolicy}
    default_goal_mixture: ClassVar[dict[str, float]] = {"future": 0.5, "random": 0.5}
    policy: GCQRDQNPolicy

    def __init__(self, policy: str | type[GCQRDQNPolicy], env, **kwargs: Any) -> None:
        # Takes the base's parameters by keyword only, as the other algorithms do (see explicit_signature).
        super().__init__(policy, env, **kwargs)

    def target_quantiles(self, batch: GoalReplaySamples) -> th.Tensor:
        """Target quantiles (B, n_quantiles) of the batch, without gradient."""
        with th.no_grad():
            next_quantiles = self.policy.quantiles(batch.next_observations["observation"],
                                                   batch.next_observations["desired_goal"],
                                                   target=True).mean(dim=0)
            greedy = next_quantiles.mean(dim=1).argmax(dim=1)
            index = greedy.view(-1, 1, 1).expand(-1, next_quantiles.shape[1], 1)
            bootstrap = next_quantiles.gather(2, index).squeeze(2)
            return batch.rewards.view(-1, 1) + self.gamma * (1.0 - batch.dones.view(-1, 1)) * bootstrap

    def critic_loss(self, batch: GoalReplaySamples) -> CriticLoss:
        targets = self.target_quantiles(batch)
        quantiles = self.policy.quantiles(batch.observations["observation"],
                                          batch.observations["desired_goal"])
        n_members, _, n_quantiles, _ = quantiles.shape
        actions = batch.actions.long().view(1, -1, 1, 1).expand(n_members, -1, n_quantiles, 1)
        taken = quantiles.gather(3, actions).squeeze(3)
        # Members are extra rows: the loss's mean over rows is then the mean of the members' losses.
        loss = quantile_huber_loss(taken.reshape(-1, n_quantiles),
                                   targets.expand(n_members, -1, -1).reshape(-1, n_quantiles),
                                   sum_over_quantiles=True)
        random_rows = batch.goal_rows("random").to(quantiles.device, non_blocking=True)
        q_values = quantiles.detach().mean(dim=2).mean(dim=0)
        random_goal_logits = q_values[random_rows] if len(random_rows) else None
        return CriticLoss(loss, {"q_mean": taken.detach().mean(), "target_mean": targets.mean()},
                          random_goal_logits)
