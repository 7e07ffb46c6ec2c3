"""C-learning policies: a classifier-logit ensemble acted on through the Boltzmann policy."""

from sb3_stitch.common.policies import ActionValuePolicy


class CLearningPolicy(ActionValuePolicy):
    """Logits f(s, g, .) of the classifier C = sigmoid(f), one output per action, with a target copy.

    The Boltzmann logits are the ensemble-mean f: since ``C / (1 - C) = exp(f)`` estimates the
    discounted occupancy of the goal up to a goal-only factor, ranking actions by f ranks them by how
    likely they lead to the goal.
    """


MultiInputPolicy = CLearningPolicy
