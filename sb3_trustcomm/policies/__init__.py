"""SB3 policies over the communication networks (TrustComm, MAGIC, IC3Net, no-comm, AME)."""

from sb3_trustcomm.policies.ame import AMENetwork, certified_radius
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
    AMEPolicy,
    CommActorCriticPolicy,
    IC3NetPolicy,
    MagicPolicy,
    NoCommPolicy,
    TrustCommPolicy,
)

__all__ = [
    "POLICY_ALIASES",
    "AMENetwork",
    "AMEPolicy",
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
    "certified_radius",
]
