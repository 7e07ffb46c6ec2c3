from sb3_stitch.cmd.cmd import CMD
from sb3_stitch.cmd.policies import CMDPolicy, MultiInputPolicy

__all__ = ["CMD", "CMDPolicy", "MultiInputPolicy"]
