from sb3_trustcomm.a2c_trustcomm.a2c_trustcomm import TrustCommA2C
from sb3_trustcomm.a2c_trustcomm.policies import (
    IC3NetPolicy,
    MagicPolicy,
    NoCommPolicy,
    TrustCommPolicy,
    TrustCommRobustPolicy,
)

__all__ = ["IC3NetPolicy", "MagicPolicy", "NoCommPolicy", "TrustCommA2C", "TrustCommPolicy", "TrustCommRobustPolicy"]
