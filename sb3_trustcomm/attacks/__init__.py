"""Message attacks (paper section IV.A and extra attacks). Re-exports only."""

from sb3_trustcomm.attacks.adaptive import AdaptivePGDAttack, WhiteBoxAttack, check_epsilon
from sb3_trustcomm.attacks.base import (
    AttackStats,
    MessageAttack,
    VictimLogitsFn,
    attacker_mask_from_obs,
    victim_mask,
)
from sb3_trustcomm.attacks.ensemble import PAPER_PGD, WorstCaseEnsemble
from sb3_trustcomm.attacks.hybrid import HybridAttack
from sb3_trustcomm.attacks.mimic import MimicAttack, SelectiveAttack
from sb3_trustcomm.attacks.noise import (
    ConstantAttack,
    GaussianNoiseAttack,
    HugeValueAttack,
    NonFiniteAttack,
    ReplayAttack,
    SignFlipAttack,
    UniformNoiseAttack,
)
from sb3_trustcomm.attacks.pgd import PGDAttack, pgd_objective, policy_disparity, project_linf
from sb3_trustcomm.attacks.registry import (
    ATTACK_REGISTRY,
    AttackLike,
    available_attacks,
    make_attack,
    register_attack,
    resolve_attack,
)
from sb3_trustcomm.attacks.trigger import AblationTriggerAttack

__all__ = [
    "ATTACK_REGISTRY",
    "PAPER_PGD",
    "AblationTriggerAttack",
    "AdaptivePGDAttack",
    "AttackLike",
    "AttackStats",
    "ConstantAttack",
    "GaussianNoiseAttack",
    "HugeValueAttack",
    "HybridAttack",
    "MessageAttack",
    "MimicAttack",
    "NonFiniteAttack",
    "PGDAttack",
    "ReplayAttack",
    "SelectiveAttack",
    "SignFlipAttack",
    "UniformNoiseAttack",
    "VictimLogitsFn",
    "WhiteBoxAttack",
    "WorstCaseEnsemble",
    "attacker_mask_from_obs",
    "available_attacks",
    "check_epsilon",
    "make_attack",
    "pgd_objective",
    "policy_disparity",
    "project_linf",
    "register_attack",
    "resolve_attack",
    "victim_mask",
]
