from sb3_stitch.crl.crl import CRL
from sb3_stitch.crl.policies import ContrastivePolicy, MultiInputPolicy

__all__ = ["CRL", "ContrastivePolicy", "MultiInputPolicy"]
