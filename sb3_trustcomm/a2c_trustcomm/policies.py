"""Policy aliases for TrustCommA2C (sb3-contrib style): ``TrustCommA2C("TrustCommPolicy", env)``."""

from sb3_trustcomm.policies.policies import (
    POLICY_ALIASES,
    AMEPolicy,
    IC3NetPolicy,
    MagicPolicy,
    NoCommPolicy,
    TrustCommPolicy,
    TrustCommRobustPolicy,
)

__all__ = [
    "POLICY_ALIASES",
    "AMEPolicy",
    "IC3NetPolicy",
    "MagicPolicy",
    "NoCommPolicy",
    "TrustCommPolicy",
    "TrustCommRobustPolicy",
]
