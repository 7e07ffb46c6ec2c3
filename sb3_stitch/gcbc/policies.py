"""GCBC policies: a goal-conditioned policy network whose logits are the action distribution."""

from __future__ import annotations

from typing import Any, ClassVar

import torch as th

from sb3_stitch.common.policies import GoalConditionedPolicy
from sb3_stitch.errors import ConfigError


class GCBCPolicy(GoalConditionedPolicy):
    """pi(. | s, g) = softmax(logits(s, g, .) / alpha), with ``alpha`` fixed at ``init_alpha``.

    The network is trained by cross-entropy, so its logits already are the cloned distribution: there
    is no entropy to tune, and the temperature stays at ``init_alpha`` (1: sample the cloned policy;
    below 1 sharpens it). ``target_entropy`` is therefore unused and ``temperature_lr`` refused.

    Parameters
    ----------
    n_critics : int
        Ensemble size of the policy network (default 1; members' logits are averaged).
    Other parameters: see :class:`~sb3_stitch.common.policies.GoalConditionedPolicy`.
    """

    has_value_function: ClassVar[bool] = False  # its logits rank actions, they value no state

    def __init__(self, *args: Any, n_critics: int = 1, **kwargs: Any) -> None:
        if kwargs.get("temperature_lr") is not None:
            raise ConfigError(f"temperature_lr must be None for GCBC, whose temperature is fixed at "
                              f"init_alpha (its logits are trained to be the action distribution), got "
                              f"{kwargs['temperature_lr']!r}")
        super().__init__(*args, n_critics=n_critics, **kwargs)
        self.temperature.requires_grad_(False)

    def _build_critic(self) -> None:
        # GCBC's one network is the policy itself (logits per action), with no target copy.
        self.actor = self.make_network(2 * self.grid_features, self.n_actions)

    def action_logits(self, observation: th.Tensor, goal: th.Tensor) -> th.Tensor:
        return self.member_logits(observation, goal).mean(dim=0)

    def member_logits(self, observation: th.Tensor, goal: th.Tensor) -> th.Tensor:
        """Per-member logits (n_critics, B, n_actions)."""
        return self.actor(self.network_input(observation, goal))


MultiInputPolicy = GCBCPolicy
