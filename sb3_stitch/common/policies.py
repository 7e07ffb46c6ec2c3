"""The goal-conditioned Boltzmann policy every algorithm of the paper shares.

There is no separate actor: actions are sampled from ``softmax(logits(s, g, .) / alpha)`` where the
logits are the algorithm's action values (averaged over the critic ensemble) and ``alpha`` a learned
temperature tuned to a target entropy. Algorithms only define :meth:`action_logits` and their critic
modules; sampling, the temperature, the optimizers and save/load live here.
"""

from __future__ import annotations

from abc import abstractmethod
from contextlib import AbstractContextManager
from typing import Any, ClassVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule

from envs.validation import check_positive_int
from sb3_stitch.common.networks import (
    CategoricalInput,
    GridEncoding,
    make_ensemble_network,
    shared_weight_casts,
)
from sb3_stitch.common.spaces import check_goal_observation
from sb3_stitch.common.temperature import BoltzmannTemperature

CRITIC_SIZES = {
    # The paper's two critics: the default MLP and the scaled residual network of its scaling section.
    "small": {"arch": "mlp", "hidden_sizes": (256, 256)},
    "big": {"arch": "residual", "width": 1024, "n_blocks": 2},
}


def resolve_critic(net_arch: str | dict[str, Any] | list[int] | tuple[int, ...] | None) -> dict[str, Any]:
    """The critic spec of ``net_arch``: a preset name, SB3's list of hidden sizes, or an explicit dict.

    ``[256, 256]`` (SB3's habit) is the MLP ``{"arch": "mlp", "hidden_sizes": (256, 256)}``.
    """
    if net_arch is None:
        net_arch = "small"
    if isinstance(net_arch, str):
        if net_arch not in CRITIC_SIZES:
            raise ValueError(f"net_arch must be one of {sorted(CRITIC_SIZES)}, a list of hidden sizes or "
                             f"a dict with 'arch', got {net_arch!r}")
        return dict(CRITIC_SIZES[net_arch])
    if isinstance(net_arch, (list, tuple)):
        if not net_arch or any(isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1
                               for n in net_arch):
            raise ValueError(f"net_arch as a list must hold positive layer widths, e.g. [256, 256], "
                             f"got {net_arch!r}")
        return {"arch": "mlp", "hidden_sizes": tuple(int(n) for n in net_arch)}
    if not isinstance(net_arch, dict) or "arch" not in net_arch:
        raise ValueError(f"net_arch must be one of {sorted(CRITIC_SIZES)}, a list of hidden sizes or a dict "
                         f"with 'arch', got {net_arch!r}")
    return dict(net_arch)


class GoalConditionedPolicy(BasePolicy):
    """Boltzmann policy over a goal-conditioned critic ensemble.

    Parameters
    ----------
    observation_space : spaces.Dict
        GoalEnv dict space (``observation``, ``achieved_goal``, ``desired_goal``), uint8 grids.
    action_space : spaces.Discrete
    lr_schedule : Schedule
        Learning rate of the critic and of the temperature.
    net_arch : str, list or dict
        "small" (MLP (256, 256), the paper's default), "big" (residual, width 1024, 2 blocks), SB3's
        list of hidden sizes (``[256, 256]``: an MLP) or a dict ``{"arch": "mlp" | "residual", ...}``.
    encoding : str
        Input encoding of the grid codes: "raw" (paper default), "scaled", "onehot", "factored".
    gather_input : bool
        Evaluate the first layer of "onehot" and "factored" inputs by gathering and summing the weight
        rows of the hot features (:class:`~sb3_stitch.common.networks.CategoricalInput`): the same values
        as multiplying the dense features, which ``False`` does, at a fraction of the cost. "raw" and
        "scaled" always multiply. The parameters are the same either way.
    n_critics : int
        Ensemble size (2, the paper's).
    target_entropy : float
        Target entropy of the Boltzmann policy in nats (1.1 ~ ln(|A| / 2)).
    init_alpha : float
        Initial temperature.
    temperature_lr : float, optional
        Fixed learning rate of log_alpha; None follows the critic's learning-rate schedule. Short
        CPU-scale runs need a faster temperature than the paper's million updates do.
    precision : {"fp32", "bf16"}
        Compute dtype of the critic networks (forward and backward, training and acting), applied by
        :class:`sb3_stitch.common.networks.EnsembleNetwork`. "bf16" runs their matrix multiplies in
        bfloat16 under ``torch.autocast`` (about twice the update rate of the big critic on a CPU with
        AMX) while weights, optimizer states, the temperature, losses and targets stay float32; it raises
        a ValueError at the first forward on a device without native bfloat16.
    """

    # Whether predict_values are a critic's values of reaching the goal (what analysis probes against
    # the exact distance); GCBC's logits are log-probabilities of actions instead.
    has_value_function: ClassVar[bool] = True

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Discrete,
        lr_schedule: Schedule,
        net_arch: str | dict[str, Any] | None = None,
        encoding: str = "raw",
        gather_input: bool = True,
        n_critics: int = 2,
        target_entropy: float = 1.1,
        init_alpha: float = 1.0,
        temperature_lr: float | None = None,
        precision: str = "fp32",
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ) -> None:
        if optimizer_kwargs is None and optimizer_class is th.optim.Adam:
            # The fused kernel updates the few large ensemble tensors in one pass (~10% of an update).
            optimizer_kwargs = {"fused": True}
        super().__init__(observation_space, action_space, optimizer_class=optimizer_class,
                         optimizer_kwargs=optimizer_kwargs)
        check_positive_int(n_critics=n_critics)
        if target_entropy >= np.log(action_space.n):
            raise ValueError(f"target_entropy must be below ln(n_actions) = {np.log(action_space.n):.3f}, "
                             f"got {target_entropy}")
        self.net_arch = resolve_critic(net_arch)
        self.encoding = encoding
        self.gather_input = bool(gather_input)
        self.n_critics = n_critics
        self.n_actions = int(action_space.n)
        self.n_cells = int(np.prod(observation_space["observation"].shape))
        self.target_entropy = target_entropy
        self.init_alpha = init_alpha
        if temperature_lr is not None and temperature_lr <= 0:
            raise ValueError(f"temperature_lr must be positive or None, got {temperature_lr}")
        self.temperature_lr = temperature_lr
        self.precision = precision  # checked by the networks, which apply it
        self.grid_encoding = GridEncoding(encoding)
        self.temperature = BoltzmannTemperature(init_alpha=init_alpha, target_entropy=target_entropy)
        self._build(lr_schedule)

    # --------------------------------------------------------------------------- construction
    def _build(self, lr_schedule: Schedule) -> None:
        self._build_critic()
        critic_params = [p for name, p in self.named_parameters()
                         if not name.startswith(("temperature.", "critic_target."))]
        self.optimizer = self.optimizer_class(critic_params, lr=lr_schedule(1), **self.optimizer_kwargs)
        temperature_lr = lr_schedule(1) if self.temperature_lr is None else self.temperature_lr
        self.temperature_optimizer = self.optimizer_class(self.temperature.parameters(), lr=temperature_lr,
                                                          **self.optimizer_kwargs)

    @abstractmethod
    def _build_critic(self) -> None:
        """Create the critic modules (and ``critic_target`` where the algorithm bootstraps)."""

    def make_network(self, in_dim: int, out_dim: int) -> th.nn.Module:
        """An ensemble of ``n_critics`` networks of the configured architecture and precision."""
        kwargs = dict(self.net_arch)
        arch = kwargs.pop("arch")
        return make_ensemble_network(arch, self.n_critics, in_dim, out_dim, precision=self.precision,
                                     **kwargs)

    @property
    def grid_features(self) -> int:
        """Width of one encoded grid."""
        return self.grid_encoding.out_dim(self.n_cells)

    def encode(self, *grids: th.Tensor) -> th.Tensor:
        """Concatenated encodings of uint8 grids (B, C) each."""
        return th.cat([self.grid_encoding(g) for g in grids], dim=-1)

    def network_input(self, *grids: th.Tensor,
                      actions: th.Tensor | None = None) -> th.Tensor | CategoricalInput:
        """A critic's input: the encoded grids (B, C) each, then the one-hot ``actions`` (B,) if given.

        A :class:`CategoricalInput` where the first layer can gather it (see ``gather_input``), else the
        dense features.
        """
        if self.gather_input and self.grid_encoding.is_categorical:
            return self.grid_encoding.categorical(grids, extra=actions)
        features = self.encode(*grids)
        if actions is None:
            return features
        one_hot = th.nn.functional.one_hot(actions.long().view(-1), self.n_actions).to(features.dtype)
        return th.cat([features, one_hot], dim=-1)

    # ------------------------------------------------------------------------------- acting
    @abstractmethod
    def action_logits(self, observation: th.Tensor, goal: th.Tensor) -> th.Tensor:
        """Boltzmann logits (B, n_actions) of observations and goals (uint8 (B, C))."""

    def shared_weight_casts(self) -> AbstractContextManager:
        """:func:`~sb3_stitch.common.networks.shared_weight_casts` for the critics, on the policy's device.

        Acting evaluates the critic with fixed weights, possibly in several calls (the contrastive
        policies take their rows in blocks), so it runs in this scope; so can a loss and the temperature's
        logits of one update, as long as the optimizer steps outside it.
        """
        return shared_weight_casts(self.precision, self.device.type)

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        with self.shared_weight_casts():
            logits = self.action_logits(observation["observation"], observation["desired_goal"])
        return self.temperature.sample(logits, deterministic)

    def predict_values(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        """The critic's action values (Boltzmann logits) for a numpy dict batch, (B, n_actions)."""
        check_goal_observation(observation, self.observation_space)
        obs, _ = self.obs_to_tensor(observation)
        with th.no_grad(), self.shared_weight_casts():
            logits = self.action_logits(obs["observation"], obs["desired_goal"])
        return logits.cpu().numpy()

    def forward(self, obs: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        return self._predict(obs, deterministic)

    def set_training_mode(self, mode: bool) -> None:
        """Switch train / eval mode only when it changes.

        SB3's ``predict`` calls this at every env step, and walking the module tree costs a few percent
        of collection; the critics have no dropout or batch norm whose mode could drift behind it.
        """
        if self.training != mode:
            super().set_training_mode(mode)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(lr_schedule=self._dummy_schedule, optimizer_class=self.optimizer_class,
                    optimizer_kwargs=self.optimizer_kwargs, net_arch=self.net_arch, encoding=self.encoding,
                    gather_input=self.gather_input, n_critics=self.n_critics,
                    target_entropy=self.target_entropy, init_alpha=self.init_alpha,
                    temperature_lr=self.temperature_lr, precision=self.precision)
        return data


class ActionValuePolicy(GoalConditionedPolicy):
    """A critic ensemble with one output per action, f(s, g, .), and a Polyak-averaged target copy.

    GCDQN reads the outputs as Q-values and C-learning as classifier logits; both act on the ensemble
    mean.

    Parameters
    ----------
    target_critic : bool
        Build the target copy. The algorithm sets it: Monte-Carlo targets never read a target critic,
        so those models neither build nor save nor Polyak-update one.
    Other parameters: see :class:`GoalConditionedPolicy`.
    """

    def __init__(self, *args: Any, target_critic: bool = True, **kwargs: Any) -> None:
        self.target_critic = bool(target_critic)  # read by _build_critic, which the base __init__ calls
        super().__init__(*args, **kwargs)

    @property
    def critic_out_dim(self) -> int:
        """Outputs of one critic member: one per action (GC-QR-DQN: one per quantile and action)."""
        return self.n_actions

    def _build_critic(self) -> None:
        self.critic = self.make_network(2 * self.grid_features, self.critic_out_dim)
        self.critic_target = None
        if self.target_critic:
            self.critic_target = self.make_network(2 * self.grid_features, self.critic_out_dim)
            self.critic_target.load_state_dict(self.critic.state_dict())
            self.critic_target.requires_grad_(False)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "target_critic": self.target_critic}

    def critic_outputs(self, observation: th.Tensor, goal: th.Tensor, target: bool = False) -> th.Tensor:
        """Per-member outputs (n_critics, B, critic_out_dim) of the online or the target critic."""
        if target and self.critic_target is None:
            raise RuntimeError("this policy was built without a target critic (target_critic=False)")
        network = self.critic_target if target else self.critic
        return network(self.network_input(observation, goal))

    def action_values(self, observation: th.Tensor, goal: th.Tensor, target: bool = False) -> th.Tensor:
        """Per-member action values (n_critics, B, n_actions) of the online or the target critic."""
        return self.critic_outputs(observation, goal, target)

    def action_logits(self, observation: th.Tensor, goal: th.Tensor) -> th.Tensor:
        return self.action_values(observation, goal).mean(dim=0)
