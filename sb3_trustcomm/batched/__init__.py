"""Batched simulator backend: B worlds of a TrustComm scenario stepped as numpy arrays, as one SB3 ``VecEnv``.

highway-env stays the reference (and the renderer): the road geometry is read from its road network, configs are
validated by its env, and ``tests/test_batched_*.py`` compare the two backends step by step. Modules:

=================  =====================================================================================
``geometry``       lanes of a highway-env road network as arrays (local coordinates, closest lane)
``state``          vehicle arrays of B worlds x V slots
``dynamics``       follow-road, steering law, speed control, IDM, kinematic bicycle
``rules``          regulated-intersection yielding, collisions (swept separating axes)
``lidar``          the ego-frame lidar for B worlds (with optional static occluder segments)
``scenario``       what the scenarios share: agent arrays, fresh-world pool, set-points, team reward, lidar, poses
``intersection``   the intersection scenario: spawning, warm-up, arrival, despawn, reward, observation
``merge``          Highway-v1 / LaneMerge-v1: lane changes, the merge-lane obstacle, merge bonus, arrival
``vec_env``        :class:`BatchedVecEnv`, the SB3 ``VecEnv`` contract of :class:`CentralisedEnv`
``convert``        one world to / from highway-env objects (rendering, equivalence tests)
``single``         :class:`SingleWorldEnv`: one world as a gymnasium-like env (``trustcomm render --backend batched``)
``factory``        :func:`make_batched_vec_env`
=================  =====================================================================================
"""

from sb3_trustcomm.batched.factory import BATCHED_ENV_IDS, HIGHWAY_ENV_ONLY_KEYS, make_batched_vec_env
from sb3_trustcomm.batched.single import SingleWorldEnv, batched_env_spec, make_single_world_env
from sb3_trustcomm.batched.vec_env import BatchedVecEnv

__all__ = [
    "BATCHED_ENV_IDS",
    "HIGHWAY_ENV_ONLY_KEYS",
    "BatchedVecEnv",
    "SingleWorldEnv",
    "batched_env_spec",
    "make_batched_vec_env",
    "make_single_world_env",
]
