from sb3_stitch.dqn.gcdqn import GCDQN
from sb3_stitch.dqn.policies import GCDQNPolicy, MultiInputPolicy

__all__ = ["GCDQN", "GCDQNPolicy", "MultiInputPolicy"]
