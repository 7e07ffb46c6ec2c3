from sb3_stitch.gcbc.gcbc import GCBC
from sb3_stitch.gcbc.policies import GCBCPolicy, MultiInputPolicy

__all__ = ["GCBC", "GCBCPolicy", "MultiInputPolicy"]
