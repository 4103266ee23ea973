"""SB3 policies over the communication networks (TrustComm, TrustCommRobust, MAGIC, IC3Net, no-comm, AME)."""

from sb3_trustcomm.policies.ame import AMEConfig, AMENetwork, certified_radius
from sb3_trustcomm.policies.configs import CommNetConfig, MagicConfig, TrustCommConfig, TrustCommRobustConfig
from sb3_trustcomm.policies.networks import (
    CommNetwork,
    CommObs,
    CommOutput,
    IC3NetNetwork,
    MagicNetwork,
    MessageAttackLike,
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
    TrustCommRobustPolicy,
)
from sb3_trustcomm.policies.robust import TrustCommRobustNetwork

__all__ = [
    "POLICY_ALIASES",
    "AMEConfig",
    "AMENetwork",
    "AMEPolicy",
    "CommActorCriticPolicy",
    "CommNetConfig",
    "CommNetwork",
    "CommObs",
    "CommOutput",
    "IC3NetNetwork",
    "IC3NetPolicy",
    "MagicConfig",
    "MagicNetwork",
    "MagicPolicy",
    "MessageAttackLike",
    "NoCommNetwork",
    "NoCommPolicy",
    "TrustCommConfig",
    "TrustCommNetwork",
    "TrustCommPolicy",
    "TrustCommRobustConfig",
    "TrustCommRobustNetwork",
    "TrustCommRobustPolicy",
    "certified_radius",
]
