"""sb3-stitch: goal-conditioned TD and MC critics for studying experience stitching, in SB3's style."""

import envs  # noqa: F401  (registers the BoxMoving gymnasium ids)
from sb3_stitch.clearning import CLearning
from sb3_stitch.cmd import CMD
from sb3_stitch.common.buffers import GoalRelabelingReplayBuffer
from sb3_stitch.common.evaluation import StitchingEvalCallback, evaluate_stitching
from sb3_stitch.crl import CRL
from sb3_stitch.dqn import GCDQN
from sb3_stitch.errors import (CheckpointError, ConfigError, DatasetError, SpecError, TaskError,
                               TrainingDivergedError)
from sb3_stitch.gcbc import GCBC
from sb3_stitch.qrdqn import GCQRDQN

__version__ = "0.1.0"

ALGORITHMS = {"gcdqn": GCDQN, "clearning": CLearning, "crl": CRL, "cmd": CMD, "gcqrdqn": GCQRDQN,
              "gcbc": GCBC}

__all__ = [
    "ALGORITHMS",
    "CLearning",
    "CMD",
    "CRL",
    "CheckpointError",
    "ConfigError",
    "DatasetError",
    "GCBC",
    "GCDQN",
    "GCQRDQN",
    "GoalRelabelingReplayBuffer",
    "SpecError",
    "StitchingEvalCallback",
    "TaskError",
    "TrainingDivergedError",
    "evaluate_stitching",
]
