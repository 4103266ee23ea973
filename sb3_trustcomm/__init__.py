"""sb3-trustcomm: TrustCommNet (trust-based defence of multi-agent RL communication) as a Stable-Baselines3 extension.

Importing the package registers the gymnasium ids ``TrustComm/Highway-v1``, ``TrustComm/Intersection-v1``,
``TrustComm/Intersection8-v1``, ``TrustComm/LaneMerge-v1`` (the defaults), their ``-v0`` versions (bit-identical to
before, for RESULTS.md) and the toy ``TrustComm/CommRelay-v0``.
"""

import os

from sb3_trustcomm import envs  # noqa: F401  (registers the TrustComm/* ids)
from sb3_trustcomm.a2c_trustcomm import TrustCommA2C
from sb3_trustcomm.attacks import MessageAttack, PGDAttack, make_attack
from sb3_trustcomm.batched import BatchedVecEnv, make_batched_vec_env
from sb3_trustcomm.callbacks import AttackCallback
from sb3_trustcomm.envs import CentralisedEnv, ConfigError, ParallelView
from sb3_trustcomm.envs.toy import CommRelayEnv, register_toy
from sb3_trustcomm.evaluation import evaluate
from sb3_trustcomm.policies import (
    AMEPolicy,
    IC3NetPolicy,
    MagicPolicy,
    NoCommPolicy,
    TrustCommPolicy,
    TrustCommRobustPolicy,
)
from sb3_trustcomm.ppo_trustcomm import TrustCommPPO

register_toy()

with open(os.path.join(os.path.dirname(__file__), "version.txt")) as _f:
    __version__ = _f.read().strip()

__all__ = [
    "AMEPolicy",
    "AttackCallback",
    "BatchedVecEnv",
    "CentralisedEnv",
    "CommRelayEnv",
    "ConfigError",
    "IC3NetPolicy",
    "MagicPolicy",
    "MessageAttack",
    "NoCommPolicy",
    "PGDAttack",
    "ParallelView",
    "TrustCommA2C",
    "TrustCommPPO",
    "TrustCommPolicy",
    "TrustCommRobustPolicy",
    "__version__",
    "evaluate",
    "make_attack",
    "make_batched_vec_env",
]
