"""Policy aliases for TrustCommPPO (sb3-contrib style): ``TrustCommPPO("TrustCommPolicy", env)``."""

from sb3_trustcomm.policies.policies import AMEPolicy, IC3NetPolicy, MagicPolicy, NoCommPolicy, TrustCommPolicy

__all__ = ["AMEPolicy", "IC3NetPolicy", "MagicPolicy", "NoCommPolicy", "TrustCommPolicy"]
