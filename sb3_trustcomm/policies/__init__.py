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
    CommActorCriticPolicy,
    IC3NetPolicy,
    MagicPolicy,
    NoCommPolicy,
    TrustCommPolicy,
)

POLICY_ALIASES = {
    "TrustCommPolicy": TrustCommPolicy,
    "MagicPolicy": MagicPolicy,
    "IC3NetPolicy": IC3NetPolicy,
    "NoCommPolicy": NoCommPolicy,
}
"""Policy names usable as strings by the algorithms (``TrustCommPPO("TrustCommPolicy", env)``)."""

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
