from sb3_trustcomm.ppo_trustcomm.policies import (
    IC3NetPolicy,
    MagicPolicy,
    NoCommPolicy,
    TrustCommPolicy,
    TrustCommRobustPolicy,
)
from sb3_trustcomm.ppo_trustcomm.ppo_trustcomm import TrustCommPPO

__all__ = ["IC3NetPolicy", "MagicPolicy", "NoCommPolicy", "TrustCommPPO", "TrustCommPolicy", "TrustCommRobustPolicy"]
