"""C-learning (Eysenbach et al., 2021): goal reaching as classifying future states, with TD or MC targets."""

from __future__ import annotations

from typing import Any, ClassVar

import torch as th
import torch.nn.functional as F

from sb3_stitch.clearning.policies import CLearningPolicy, MultiInputPolicy
from sb3_stitch.common.buffers import GoalReplaySamples
from sb3_stitch.common.off_policy import TARGETS, CriticLoss, GoalConditionedAlgorithm, explicit_signature

WEIGHTINGS = ("self_normalized", "ratio")
# The positives each target trains on: TD bootstraps from the next state, MC reads future states directly.
GOAL_MIXTURES: dict[str, dict[str, float]] = {"td": {"next": 1.0}, "mc": {"future": 1.0}}
# Target logits are clipped before exponentiating so that one confident critic cannot overflow exp().
LOGIT_CLIP = (-10.0, 20.0)


def taken_action_values(values: th.Tensor, actions: th.Tensor) -> th.Tensor:
    """Per-member values ``(E, N)`` at each row's action, from ``(E, N, A)`` values and ``(N,)`` actions."""
    index = actions.long().view(1, -1, 1).expand(values.shape[0], -1, 1)
    return values.gather(2, index).squeeze(2)


@explicit_signature
class CLearning(GoalConditionedAlgorithm):
    """C-learning: a classifier C(s, a, g) = sigmoid(f(s, a, g)) of whether g is a future state of (s, a).

    At the optimum ``C / (1 - C) = exp(f)`` is the discounted occupancy of g under the policy divided by
    the marginal density of the negatives, so the logits rank actions like Q-values and the policy is
    the Boltzmann policy over the ensemble-mean f. Reward-free: the buffer's rewards are not used.

    Negatives g- are the batch's next states rolled by one row (each row gets another row's next state).
    With log-sigmoid terms summed per row, the loss of every ensemble member (averaged over members and
    rows) is

    - ``target="mc"``: ``-[log s(f(s, a, g+)) + log s(-f(s, a, g-))]``, with g+ a future state drawn from
      the geometric law (goal mixture ``{"future": 1}``);
    - ``target="td"``: ``-[(1 - gamma) log s(f(s, a, s')) + log s(-f(s, a, g-))
      + gamma * w * log s(f(s, a, g-))]``: the next state is a positive of weight ``1 - gamma``, and a
      random goal is a bootstrapped positive in proportion to how reachable the target critic finds it
      from the next state (goal mixture ``{"next": 1}``).

    The TD weight ``w`` is computed without gradient at ``(s', a', g-)``, ``a'`` drawn from the
    Boltzmann policy at ``(s', g-)``, from the target critic's logits clipped to [-10, 20] and minimised
    over the ensemble (against over-estimation). ``weighting="self_normalized"`` (the paper's code)
    divides ``exp(logits)`` by its batch mean, so the bootstrapped positives carry weight ``gamma`` per
    row on average, whatever the critic's scale; ``"ratio"`` (the original C-learning) uses the odds
    ``C / (1 - C) = exp(logits)`` themselves, clipped to ``[0, 1 / (1 - gamma)]``.

    The positive goal is the batch's relabeled goal, so a ``goal_mixture`` other than the target's
    default changes what counts as a positive. MC does not bootstrap and skips the Polyak update (its
    policy's target copy stays unused).

    Parameters
    ----------
    target : {"td", "mc"}
    weighting : {"self_normalized", "ratio"}
        Weight of the bootstrapped positives (TD only).
    Other parameters: see :class:`sb3_stitch.common.off_policy.GoalConditionedAlgorithm`.
    """

    policy_aliases: ClassVar[dict[str, type[CLearningPolicy]]] = {"MultiInputPolicy": MultiInputPolicy}
    policy: CLearningPolicy

    def __init__(self, policy: str | type[CLearningPolicy], env, target: str = "td",
                 weighting: str = "self_normalized", **kwargs: Any) -> None:
        if target not in TARGETS:
            raise ValueError(f"target must be one of {TARGETS}, got {target!r}")
        if weighting not in WEIGHTINGS:
            raise ValueError(f"weighting must be one of {WEIGHTINGS}, got {weighting!r}")
        self.target = target
        self.weighting = weighting
        super().__init__(policy, env, **kwargs)

    @property
    def default_goal_mixture(self) -> dict[str, float]:  # type: ignore[override]
        return GOAL_MIXTURES[self.target]

    @property
    def uses_target_network(self) -> bool:  # type: ignore[override]
        return self.target == "td"

    @th.no_grad()
    def negative_weights(self, next_observations: th.Tensor, negative_goals: th.Tensor) -> th.Tensor:
        """TD weights ``w`` (B,) of the bootstrapped positives (see the class docstring)."""
        policy_logits = self.policy.action_logits(next_observations, negative_goals)
        next_actions = self.policy.temperature.sample(policy_logits)
        target_values = self.policy.action_values(next_observations, negative_goals, target=True)
        logits = taken_action_values(target_values, next_actions).clamp(*LOGIT_CLIP)
        odds = logits.amin(dim=0).exp()
        if self.weighting == "self_normalized":
            return odds / odds.mean()
        return odds.clamp(max=1.0 / (1.0 - self.gamma))

    def classifier_terms(self, batch: GoalReplaySamples) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """Positive and negative log-likelihood terms ``(E, B)``, and the negatives' detached logits.

        The loss is minus the mean sum of the two terms; only the positive term depends on ``target``.
        The third output, the ensemble-mean logits ``(B, n_actions)`` of the observations paired with
        their negative goals (other rows' next states, i.e. random stored states), is what the
        temperature step measures the policy's entropy on.
        """
        observations = batch.observations["observation"]
        negative_goals = th.roll(batch.next_observations["achieved_goal"], shifts=1, dims=0)
        # Positive and negative goals go through the critic in one call.
        values = self.policy.action_values(observations.repeat(2, 1),
                                           th.cat([batch.observations["desired_goal"], negative_goals]))
        negative_goal_logits = values.detach()[:, len(observations):].mean(dim=0)
        actions = batch.actions.view(-1).repeat(2)
        positive_logits, negative_logits = taken_action_values(values, actions).chunk(2, dim=1)
        negative = F.logsigmoid(-negative_logits)
        if self.target == "mc":
            return F.logsigmoid(positive_logits), negative, negative_goal_logits
        weights = self.negative_weights(batch.next_observations["observation"], negative_goals)
        bootstrapped = self.gamma * weights * F.logsigmoid(negative_logits)
        return ((1.0 - self.gamma) * F.logsigmoid(positive_logits) + bootstrapped, negative,
                negative_goal_logits)

    def critic_loss(self, batch: GoalReplaySamples) -> CriticLoss:
        positive, negative, negative_goal_logits = self.classifier_terms(batch)
        loss = -(positive + negative).mean()
        logs = {"positive_term": positive.detach().mean(), "negative_term": negative.detach().mean()}
        return CriticLoss(loss, logs, negative_goal_logits)
