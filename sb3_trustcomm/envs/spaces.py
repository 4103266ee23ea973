"""The Dict observation space of the communication contract (``docs/ARCHITECTURE.md``), in one place.

Every env the policies train on (the driving scenarios' :class:`~sb3_trustcomm.envs.centralised.CentralisedEnv` and
the :class:`~sb3_trustcomm.envs.toy.CommRelayEnv` toy) builds its observation space here, so the keys and shapes the
policies validate cannot drift apart.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

__all__ = ["BINARY_OBS_KEYS", "POSE_DIM", "comm_observation_space"]

#: observation keys holding 0/1 masks and labels (``VecNormalize`` must leave them alone: the attack reads
#: ``attacker`` and the scheduler thresholds ``comm_mask``)
BINARY_OBS_KEYS = ("comm_mask", "alive", "attacker")

POSE_DIM = 4
"""``[x, y, heading, speed]``, normalised."""


def comm_observation_space(n_agents: int, obs_dim: int, history_length: int, pose_bound: float = 1.0) -> spaces.Dict:
    """``obs`` (N, obs_dim) in [-1, 1], ``pose`` (N, 4) and ``pose_history`` (N, H, 4) in [-pose_bound, pose_bound],
    ``comm_mask`` (N, N), ``alive`` (N,) and ``attacker`` (N,) in [0, 1]; all float32."""
    n, h, p = int(n_agents), int(history_length), float(pose_bound)
    return spaces.Dict(
        {
            "obs": spaces.Box(-1.0, 1.0, (n, int(obs_dim)), np.float32),
            "pose": spaces.Box(-p, p, (n, POSE_DIM), np.float32),
            "pose_history": spaces.Box(-p, p, (n, h, POSE_DIM), np.float32),
            "comm_mask": spaces.Box(0.0, 1.0, (n, n), np.float32),
            "alive": spaces.Box(0.0, 1.0, (n,), np.float32),
            "attacker": spaces.Box(0.0, 1.0, (n,), np.float32),
        }
    )
