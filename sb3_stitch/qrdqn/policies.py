"""GC-QR-DQN policies: a goal-conditioned quantile-network ensemble acted on through the Boltzmann policy."""

from __future__ import annotations

from typing import Any

import torch as th

from sb3_stitch.common.policies import ActionValuePolicy
from sb3_stitch.errors import ConfigError


class GCQRDQNPolicy(ActionValuePolicy):
    """Quantiles of the return Z(s, g, .) per action, with a target copy; logits = mean quantiles.

    As in sb3-contrib's ``QRDQNPolicy``, ``n_quantiles`` is a policy keyword and the network's
    ``n_quantiles * n_actions`` outputs are read as ``(batch, n_quantiles, n_actions)``. The critic is
    the project's ensemble network (MLP or residual, any encoding, the gathered first layer), so every
    member's quantiles come from one batched call.

    Parameters
    ----------
    n_quantiles : int
        Quantiles per action, >= 1 (QR-DQN's default, 200).
    Other parameters: see :class:`~sb3_stitch.common.policies.ActionValuePolicy`.
    """

    def __init__(self, *args: Any, n_quantiles: int = 200, **kwargs: Any) -> None:
        if isinstance(n_quantiles, bool) or not isinstance(n_quantiles, int) or n_quantiles < 1:
            raise ConfigError(f"n_quantiles must be an integer >= 1 (QR-DQN uses 200), got {n_quantiles!r}")
        self.n_quantiles = n_quantiles  # read by _build_critic, which the base __init__ calls
        super().__init__(*args, **kwargs)

    @property
    def critic_out_dim(self) -> int:
        return self.n_quantiles * self.n_actions

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "n_quantiles": self.n_quantiles}

    def quantiles(self, observation: th.Tensor, goal: th.Tensor, target: bool = False) -> th.Tensor:
        """Per-member quantiles (n_critics, B, n_quantiles, n_actions) of the online or the target critic."""
        outputs = self.critic_outputs(observation, goal, target)
        return outputs.view(*outputs.shape[:-1], self.n_quantiles, self.n_actions)

    def action_values(self, observation: th.Tensor, goal: th.Tensor, target: bool = False) -> th.Tensor:
        """Per-member Q-values (n_critics, B, n_actions): the mean quantile, QR-DQN's Q."""
        return self.quantiles(observation, goal, target).mean(dim=2)


MultiInputPolicy = GCQRDQNPolicy
