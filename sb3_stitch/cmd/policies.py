"""CMD policies: the contrastive critic with a quasimetric energy."""

from __future__ import annotations

from typing import Any

from gymnasium import spaces
from stable_baselines3.common.type_aliases import Schedule

from sb3_stitch.crl.policies import ContrastivePolicy

QUASIMETRIC_ENERGIES = ("mrn",)


class CMDPolicy(ContrastivePolicy):
    """:class:`ContrastivePolicy` whose energy is minus a quasimetric, ``e = -d(phi(s, a), psi(g))``.

    The default is the MRN distance with 8 components (64 dimensions: 8 components of 8, each half
    symmetric, half asymmetric; see :func:`sb3_stitch.common.quasimetrics.mrn_distance`). Non-quasimetric
    energies are refused: they would make CMD silently equal to CRL.
    """

    def __init__(self, observation_space: spaces.Dict, action_space: spaces.Discrete, lr_schedule: Schedule,
                 energy: str = "mrn", **kwargs: Any) -> None:
        if energy not in QUASIMETRIC_ENERGIES:
            raise ValueError(f"energy must be one of {QUASIMETRIC_ENERGIES} for CMD, got {energy!r}")
        super().__init__(observation_space, action_space, lr_schedule, energy=energy, **kwargs)


MultiInputPolicy = CMDPolicy
