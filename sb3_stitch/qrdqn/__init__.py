from sb3_stitch.qrdqn.gcqrdqn import GCQRDQN
from sb3_stitch.qrdqn.policies import GCQRDQNPolicy, MultiInputPolicy

__all__ = ["GCQRDQN", "GCQRDQNPolicy", "MultiInputPolicy"]
