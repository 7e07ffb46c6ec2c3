from sb3_stitch.clearning.clearning import CLearning
from sb3_stitch.clearning.policies import CLearningPolicy, MultiInputPolicy

__all__ = ["CLearning", "CLearningPolicy", "MultiInputPolicy"]
