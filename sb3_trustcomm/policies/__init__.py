"""SB3 policies over the communication networks (TrustComm, MAGIC, IC3Net, no-comm)."""

from sb3_trustcomm.policies.networks import (
    CommNetwork,
    CommObs,
    CommOutput,
    IC3NetNetwork,
    MagicNetwork,
    NoCommNetwork,
    TrustCommNetwork,
)
from sb3_trustcomm.policies.policies import (
    POLICY_ALIASES,
    CommActorCriticPolicy,
    IC3NetPolicy,
    MagicPolicy,
    NoCommPolicy,
    TrustCommPolicy,
)

__all__ = [
    "POLICY_ALIASES",
    "CommActorCriticPolicy",
    "CommNetwork",
    "CommObs",
    "CommOutput",
    "IC3NetNetwork",
    "IC3NetPolicy",
    "MagicNetwork",
    "MagicPolicy",
    "NoCommNetwork",
    "NoCommPolicy",
    "TrustCommNetwork",
    "TrustCommPolicy",
]
