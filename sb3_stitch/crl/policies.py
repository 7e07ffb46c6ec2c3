"""Contrastive critics: a state-action encoder and a goal encoder whose energy scores reachability."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3.common.type_aliases import Schedule

from envs.validation import check_positive_int
from sb3_stitch.common.networks import (
    CategoricalInput,
    EnsembleLinear,
    EnsembleMLP,
    EnsembleNetwork,
    EnsembleResidualNet,
)
from sb3_stitch.common.policies import GoalConditionedPolicy
from sb3_stitch.common.quasimetrics import euclidean_distances, mrn_distance

ENERGIES = ("dot", "l2", "cosine", "mrn")


def pairwise_energy(energy: str, x: th.Tensor, y: th.Tensor, n_components: int = 8) -> th.Tensor:
    """Energies ``(..., P, R)`` of every row of ``x`` ``(..., P, d)`` with every row of ``y`` ``(..., R, d)``.

    Parameters
    ----------
    energy : {"dot", "l2", "cosine", "mrn"}
        ``x . y / sqrt(d)`` (the paper's; the scaling keeps initial logits O(1) whatever ``d``),
        ``-||x - y||_2``, the cosine similarity (bounded in [-1, 1]) or minus the MRN quasimetric
        ``d(x, y)`` (:func:`sb3_stitch.common.quasimetrics.mrn_distance`, ``n_components`` components).
    """
    if energy == "dot":
        return x @ y.mT / math.sqrt(x.shape[-1])
    if energy == "l2":
        return -euclidean_distances(x, y)
    if energy == "cosine":
        return F.normalize(x, dim=-1) @ F.normalize(y, dim=-1).mT
    if energy == "mrn":
        return -mrn_distance(x, y, n_components)
    raise ValueError(f"energy must be one of {ENERGIES}, got {energy!r}")


def _input_layer_and_rest(network: EnsembleNetwork) -> tuple[EnsembleLinear, list[th.nn.Module]]:
    """The affine input layer of an ensemble critic body and the modules that follow it, in order.

    Lets a caller evaluate the input layer its own way (see :meth:`ContrastivePolicy.embed_every_action`)
    and then the rest of the network, without a second copy of its parameters.

    Raises
    ------
    TypeError
        If ``network`` is not one of :mod:`sb3_stitch.common.networks`' architectures.
    """
    if isinstance(network, EnsembleMLP):
        first, *rest = network.layers
    elif isinstance(network, EnsembleResidualNet):
        first, *rest = [*network.stem, network.blocks, network.head]
    else:
        raise TypeError(f"no input layer known for {type(network).__name__}")
    return first, rest


class _AtPrecisionOf(EnsembleNetwork):
    """``function`` run at the precision of ``network``, by :meth:`EnsembleNetwork.forward`.

    That method is the one place where a critic's precision is applied (bf16 autocast, float32
    outputs); a function that evaluates a network's layers in its own way goes through it too.
    """

    def __init__(self, network: EnsembleNetwork, function: Callable[[th.Tensor], th.Tensor]) -> None:
        super().__init__(network.n_members, network.precision)
        self.function = function

    def body(self, x: th.Tensor) -> th.Tensor:
        return self.function(x)


class ContrastivePolicy(GoalConditionedPolicy):
    """Boltzmann policy over a contrastive critic ``Q(s, a, g) = exp(e(phi(s, a), psi(g)))``.

    Each of the ``n_critics`` ensemble members has its own pair of encoders; both encoders are ensemble
    networks of the configured ``net_arch``, so all members are evaluated in one batched call. The
    Boltzmann logits are ``log mean_members Q`` (a logsumexp over members minus ``log E``): the
    ensemble averages Q itself (the occupancy ratio the energies estimate in log space), not the energies.

    The action enters ``phi`` as a one-hot vector concatenated to the encoded observation, the faithful
    reading of ``phi(s, a)`` (and the paper's code). Acting therefore encodes ``(s, a)`` for every action;
    as phi's input layer is affine, its output is ``W_s s + b + W_a[a]``, so the observation part is
    computed once per row and each action adds its row of ``W_a`` (the layers after it see
    ``B * n_actions`` rows); ``psi(g)`` is computed once per row.

    Parameters
    ----------
    repr_dim : int
        Width of the embeddings (64, the paper's representation dimension).
    energy : {"dot", "l2", "cosine", "mrn"}
        See :func:`pairwise_energy`.
    n_components : int
        MRN components (``energy="mrn"`` only); ``repr_dim`` must be a multiple of ``2 * n_components``.
    Other parameters: see :class:`sb3_stitch.common.policies.GoalConditionedPolicy`.
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Discrete,
        lr_schedule: Schedule,
        repr_dim: int = 64,
        energy: str = "dot",
        n_components: int = 8,
        **kwargs: Any,
    ) -> None:
        check_positive_int(repr_dim=repr_dim, n_components=n_components)
        if energy not in ENERGIES:
            raise ValueError(f"energy must be one of {ENERGIES}, got {energy!r}")
        if energy == "mrn" and repr_dim % (2 * n_components):
            raise ValueError(f"repr_dim must be a multiple of 2 * n_components = {2 * n_components} for the "
                             f"MRN energy, got repr_dim={repr_dim}")
        self.repr_dim = repr_dim
        self.energy = energy
        self.n_components = n_components
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)

    def _build_critic(self) -> None:
        self.phi = self.make_network(self.grid_features + self.n_actions, self.repr_dim)
        self.psi = self.make_network(self.grid_features, self.repr_dim)

    # ---------------------------------------------------------------------------- embeddings
    def embed_state_actions(self, observation: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """phi(s, a) ``(E, B, repr_dim)`` of uint8 observations ``(B, C)`` and actions ``(B,)``/``(B, 1)``."""
        return self.phi(self.network_input(observation, actions=actions))

    def embed_every_action(self, observation: th.Tensor) -> th.Tensor:
        """phi(s, a) ``(E, B, n_actions, repr_dim)`` of uint8 observations ``(B, C)`` and every action.

        phi's input layer is affine in ``[s, one_hot(a)]``, so its output is ``W_s s + b + W_a[a]``:
        ``W_s s + b`` is computed once per row and each action adds its row of ``W_a``, instead of
        multiplying ``n_actions`` copies of ``s`` through the layer.
        """
        first, rest = _input_layer_and_rest(self.phi)

        def body(state: th.Tensor | CategoricalInput) -> th.Tensor:
            n_features = state.n_features if isinstance(state, CategoricalInput) else state.shape[-1]
            state_part = first.forward_leading(state)
            action_rows = first.weight[:, n_features:].to(state_part.dtype)
            hidden = (state_part.unsqueeze(2) + action_rows.unsqueeze(1)).flatten(1, 2)
            for module in rest:
                hidden = module(hidden)
            return hidden

        phi = _AtPrecisionOf(self.phi, body)(self.network_input(observation))
        return phi.unflatten(1, (len(observation), self.n_actions))

    def embed_goals(self, goal: th.Tensor) -> th.Tensor:
        """psi(g) ``(E, B, repr_dim)`` of uint8 goals ``(B, C)``."""
        return self.psi(self.network_input(goal))

    # ------------------------------------------------------------------------------ energies
    def energy_matrix(self, observation: th.Tensor, actions: th.Tensor, goal: th.Tensor) -> th.Tensor:
        """Energies ``(E, B, B)`` of every (s_i, a_i) with every goal g_j; positives on the diagonal."""
        phi, psi = self.embed_state_actions(observation, actions), self.embed_goals(goal)
        return pairwise_energy(self.energy, phi, psi, self.n_components)

    def action_energies(self, observation: th.Tensor, goal: th.Tensor) -> th.Tensor:
        """Energies ``(E, B, n_actions)`` of every action at each row's (s, g)."""
        phi, psi = self.embed_every_action(observation), self.embed_goals(goal).unsqueeze(2)
        return pairwise_energy(self.energy, phi, psi, self.n_components).squeeze(-1)

    def action_logits(self, observation: th.Tensor, goal: th.Tensor) -> th.Tensor:
        return self.logits_of_energies(self.action_energies(observation, goal))

    @staticmethod
    def logits_of_energies(energies: th.Tensor) -> th.Tensor:
        """Boltzmann logits ``(B, A)`` of the members' energies ``(E, B, A)``: log of the mean Q."""
        return th.logsumexp(energies, dim=0) - math.log(energies.shape[0])

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(repr_dim=self.repr_dim, energy=self.energy, n_components=self.n_components)
        return data


MultiInputPolicy = ContrastivePolicy
