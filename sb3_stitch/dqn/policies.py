"""GCDQN policies: a goal-conditioned Q-network ensemble acted on through the Boltzmann policy."""

from sb3_stitch.common.policies import ActionValuePolicy


class GCDQNPolicy(ActionValuePolicy):
    """Q(s, g, .) ensemble (one output per action) with a target copy; logits = ensemble-mean Q."""


MultiInputPolicy = GCDQNPolicy
