"""Communication modules of TrustCommNet, one per box of Fig. 2/3 (pure torch, no SB3)."""

from sb3_trustcomm.comm.corruption import CORRUPTION_KINDS, MessageCorruption
from sb3_trustcomm.comm.encoder import MessageHead, ObservationEncoder
from sb3_trustcomm.comm.gat import GraphAttention
from sb3_trustcomm.comm.ic3net import GatedMeanComm
from sb3_trustcomm.comm.losses import recon_mse, tom_kl, trust_bce
from sb3_trustcomm.comm.reconstruction import Reconstructor, apply_trust_gate
from sb3_trustcomm.comm.sanitize import MESSAGE_BOUND, sanitize_messages
from sb3_trustcomm.comm.scheduler import HardAttentionScheduler, hashed_gumbel, observation_key, straight_through_gumbel
from sb3_trustcomm.comm.tom import ToMPredictor
from sb3_trustcomm.comm.trust import TrustNet

__all__ = [
    "CORRUPTION_KINDS",
    "MESSAGE_BOUND",
    "GatedMeanComm",
    "GraphAttention",
    "HardAttentionScheduler",
    "MessageCorruption",
    "MessageHead",
    "ObservationEncoder",
    "Reconstructor",
    "ToMPredictor",
    "TrustNet",
    "apply_trust_gate",
    "hashed_gumbel",
    "observation_key",
    "recon_mse",
    "sanitize_messages",
    "straight_through_gumbel",
    "tom_kl",
    "trust_bce",
]
