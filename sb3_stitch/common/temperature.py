"""Boltzmann action selection with a learned temperature.

The paper's agents have no actor: they act with ``softmax(logits / alpha)`` over the critic's action
values. A fixed ``alpha`` would make exploration depend on the (changing) scale of the critic, so
``alpha`` is tuned instead, SAC-style, to keep the policy's entropy near a target; the paper's target
is ``ln(|A| / 2)``, about 1.1 nats for the six actions of the box-moving env.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn
from torch.distributions import Categorical


class BoltzmannTemperature(nn.Module):
    """Learned temperature ``alpha = exp(log_alpha)`` of a Boltzmann policy over critic logits.

    ``alpha`` is parametrised by its logarithm so that gradient steps can never make it negative and
    act multiplicatively, which suits a quantity whose useful range spans orders of magnitude.

    The entropy of ``softmax(logits / alpha)`` grows with ``alpha`` from (about) 0 towards
    ``ln(n_actions)``, the entropy of the uniform policy, which it only reaches in the limit. A target
    entropy is therefore reachable only when ``target_entropy < ln(n_actions)``; :meth:`loss` refuses
    logits with too few actions rather than letting ``log_alpha`` drift to infinity.

    Parameters
    ----------
    init_alpha : float
        Initial temperature, > 0.
    target_entropy : float
        Mean policy entropy (nats) that :meth:`loss` steers towards, > 0; the default 1.1 is
        ``ln(6 / 2)`` rounded, the paper's choice for six actions.

    Raises
    ------
    ValueError
        If ``init_alpha`` or ``target_entropy`` is not a finite positive number.
    """

    def __init__(self, init_alpha: float = 1.0, target_entropy: float = 1.1) -> None:
        super().__init__()
        for name, value in (("init_alpha", init_alpha), ("target_entropy", target_entropy)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        self.target_entropy = float(target_entropy)
        self.log_alpha = nn.Parameter(torch.tensor(math.log(init_alpha), dtype=torch.float32))

    @property
    def alpha(self) -> torch.Tensor:
        """The temperature as a 0-d tensor, differentiable with respect to ``log_alpha``."""
        return self.log_alpha.exp()

    def entropy(self, logits: torch.Tensor) -> torch.Tensor:
        """Entropy (nats) of ``softmax(logits / alpha)`` for every row of ``logits`` ``(..., n_actions)``.

        Computed from ``log_softmax`` so that large logits or a small ``alpha`` cannot overflow; the
        logits must be finite (a ``-inf`` logit would give ``0 * -inf``).
        """
        log_probs = F.log_softmax(logits / self.alpha, dim=-1)
        return -(log_probs.exp() * log_probs).sum(dim=-1)

    def loss(self, logits: torch.Tensor) -> torch.Tensor:
        """Squared gap between the batch-mean policy entropy and ``target_entropy``.

        ``logits`` are detached, so the loss trains ``log_alpha`` only and can never reshape the
        critic to meet the entropy target.

        Raises
        ------
        ValueError
            If ``target_entropy >= ln(n_actions)``, which no temperature can reach.
        """
        n_actions = logits.shape[-1]
        if self.target_entropy >= math.log(n_actions):
            raise ValueError(
                f"target_entropy must be < ln(n_actions) = {math.log(n_actions):.4f} for {n_actions} actions,"
                f" got {self.target_entropy}"
            )
        return (self.entropy(logits.detach()).mean() - self.target_entropy) ** 2

    def distribution(self, logits: torch.Tensor) -> Categorical:
        """The policy ``softmax(logits / alpha)`` over the last dimension.

        ``alpha`` is detached: only :meth:`loss` moves the temperature, while gradients may still flow
        into ``logits`` for callers that need them (e.g. an expectation of values under the policy).
        """
        return Categorical(logits=logits / self.alpha.detach())

    @torch.no_grad()
    def sample(self, logits: torch.Tensor, deterministic: bool = False) -> torch.Tensor:
        """Actions (int64, ``logits.shape[:-1]``): the argmax if ``deterministic``, else a policy sample.

        Sampling uses the Gumbel-max trick, ``argmax(logits / alpha + Gumbel noise)``, which draws
        from ``softmax(logits / alpha)`` for any number of leading dimensions in one vectorised call.
        The Gumbel noise is written ``-log(-log(U))`` with ``U ~ U[0, 1)``: uniform draws cost a fifth of
        exponential ones, and this runs at every env step.
        """
        if deterministic:
            return logits.argmax(dim=-1)
        noise = torch.rand_like(logits).log_().neg_().log_().neg_()
        return (logits / self.alpha + noise).argmax(dim=-1)

    def extra_repr(self) -> str:
        return f"target_entropy={self.target_entropy}"
