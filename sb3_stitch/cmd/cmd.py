"""Contrastive Metric Distillation (Myers et al., 2024): contrastive RL with a quasimetric critic."""

from __future__ import annotations

from typing import ClassVar

from sb3_stitch.cmd.policies import CMDPolicy, MultiInputPolicy
from sb3_stitch.common.off_policy import explicit_signature
from sb3_stitch.crl.crl import CRL


@explicit_signature
class CMD(CRL):
    """CRL whose energy is minus the MRN quasimetric between the embeddings, ``e = -d(phi(s, a), psi(g))``.

    Training is CRL's (same contrastive losses, future goals, no target network); only the critic's
    parametrisation differs. A quasimetric obeys the triangle inequality, so the learned distances
    compose along paths, the inductive bias the paper tests for stitching (and finds unhelpful in its
    symmetric box-moving dynamics). Defaults: ``repr_dim`` 64, 8 MRN components (policy kwargs). See
    :class:`CRL` for the parameters.
    """

    policy_aliases: ClassVar[dict[str, type[CMDPolicy]]] = {"MultiInputPolicy": MultiInputPolicy}
    policy: CMDPolicy
