"""Goal-conditioned DQN with TD or Monte-Carlo targets and hindsight relabeling."""

from __future__ import annotations

from typing import Any, ClassVar

import torch as th
import torch.nn.functional as F

from sb3_stitch.common.buffers import GoalReplaySamples
from sb3_stitch.common.off_policy import TARGETS, CriticLoss, GoalConditionedAlgorithm, explicit_signature
from sb3_stitch.dqn.policies import GCDQNPolicy, MultiInputPolicy



@explicit_signature
class GCDQN(GoalConditionedAlgorithm):
    """Goal-conditioned DQN (the paper's DQN-TD / DQN-MC).

    The critic Q(s, g, .) is an ensemble (default 2) trained with MSE on every member towards

    - ``target="td"``: ``r + gamma * (1 - done) * max_a' mean_members Q_target(s', a', g)``; ``done``
      marks terminal transitions (``terminate_on_success=True``; truncations bootstrap, and the paper's
      tasks never terminate);
    - ``target="mc"``: the discounted return under the relabeled goal, to the end of the stored
      episode.

    Rewards are sparse (1 when every box is on a target) and recomputed for relabeled goals; the
    default goals are 50% future (geometric) and 50% random stored states, as in the paper.

    Parameters
    ----------
    target : {"td", "mc"}
    Other parameters: see :class:`sb3_stitch.common.off_policy.GoalConditionedAlgorithm`.
    """

    policy_aliases: ClassVar[dict[str, type[GCDQNPolicy]]] = {"MultiInputPolicy": MultiInputPolicy}
    default_goal_mixture: ClassVar[dict[str, float]] = {"future": 0.5, "random": 0.5}
    policy: GCDQNPolicy

    def __init__(self, policy: str | type[GCDQNPolicy], env, target: str = "td", **kwargs: Any) -> None:
        if target not in TARGETS:
            raise ValueError(f"target must be one of {TARGETS}, got {target!r}")
        self.target = target
        super().__init__(policy, env, **kwargs)

    @property
    def needs_mc_returns(self) -> bool:
        return self.target == "mc"

    @property
    def uses_target_network(self) -> bool:  # type: ignore[override]
        # Monte-Carlo targets never read the target critic, so it is not Polyak-updated either.
        return self.target == "td"

    def td_targets(self, batch: GoalReplaySamples) -> th.Tensor:
        """Regression targets (B,) for the batch, without gradient."""
        with th.no_grad():
            if self.target == "mc":
                return batch.mc_returns.view(-1)
            next_q = self.policy.action_values(batch.next_observations["observation"],
                                               batch.next_observations["desired_goal"], target=True)
            bootstrap = (1.0 - batch.dones.view(-1)) * next_q.mean(dim=0).max(dim=1).values
            return batch.rewards.view(-1) + self.gamma * bootstrap

    def critic_loss(self, batch: GoalReplaySamples) -> CriticLoss:
        targets = self.td_targets(batch)
        q_values = self.policy.action_values(batch.observations["observation"],
                                             batch.observations["desired_goal"])
        actions = batch.actions.view(1, -1, 1).expand(q_values.shape[0], -1, 1)
        q_taken = q_values.gather(2, actions.long()).squeeze(2)
        loss = F.mse_loss(q_taken, targets.expand_as(q_taken))
        # Rows relabeled with random goals are the temperature's (observation, random goal) pairs.
        random_rows = batch.goal_rows("random").to(q_values.device, non_blocking=True)
        random_goal_logits = q_values.detach().mean(dim=0)[random_rows] if len(random_rows) else None
        return CriticLoss(loss, {"q_mean": q_taken.detach().mean(), "target_mean": targets.mean()},
                          random_goal_logits)
