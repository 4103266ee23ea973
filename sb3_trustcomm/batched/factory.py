"""``make_batched_vec_env``: the batched backend's public constructor.

Config handling keeps the two backends from drifting apart: the config is validated by building the highway-env
backend's own :class:`~sb3_trustcomm.envs.centralised.CentralisedEnv` with it (so every key or value the
highway-env backend rejects is rejected here with the same :class:`ConfigError`), and that env's road network is the
source of the lane arrays. Keys that only one backend supports are errors on the other that name the backend:
:data:`HIGHWAY_ENV_ONLY_KEYS` here, :data:`~sb3_trustcomm.envs.config.BATCHED_ONLY_KEYS` in the gymnasium env.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_trustcomm.batched.dynamics import IDMParams
from sb3_trustcomm.batched.geometry import LaneArrays
from sb3_trustcomm.batched.highway import BatchedHighway
from sb3_trustcomm.batched.intersection import BatchedIntersection
from sb3_trustcomm.batched.merge import BatchedLaneMerge
from sb3_trustcomm.batched.scenario import BatchedScenario
from sb3_trustcomm.batched.vec_env import BatchedVecEnv
from sb3_trustcomm.envs.config import BATCHED_ONLY_KEYS, ConfigError, check_int, resolve_attackers

__all__ = ["BATCHED_ENV_IDS", "HIGHWAY_ENV_ONLY_KEYS", "make_batched_vec_env", "reference_env"]

BATCHED_ENV_IDS = (
    "TrustComm/Intersection-v0",
    "TrustComm/Intersection8-v0",
    "TrustComm/Intersection-v1",
    "TrustComm/Intersection8-v1",
    "TrustComm/Highway-v0",
    "TrustComm/Highway-v1",
    "TrustComm/Highway-v2",
    "TrustComm/LaneMerge-v0",
    "TrustComm/LaneMerge-v1",
    "TrustComm/LaneMerge-v2",
)
"""Ids the batched backend simulates (every TrustComm driving id). Intersection v1 differs from v0 only by config
values (occluders, no traffic, no challenger, ``remove_wrecks``, 8 m spawn jitter, 45 s); Highway-v1 is LaneMerge-v1
on another road with other values; LaneMerge-v2 and Highway-v2 are LaneMerge-v1 and Highway-v1 with twice the time
limit; all are read from the reference
env."""

_MERGE_IDS = (
    "TrustComm/Highway-v1",
    "TrustComm/Highway-v2",
    "TrustComm/LaneMerge-v0",
    "TrustComm/LaneMerge-v1",
    "TrustComm/LaneMerge-v2",
)

HIGHWAY_ENV_ONLY_KEYS: dict[str, str] = {
    "fast_sim": "selects highway-env's exact fast path; the batched backend has its own simulator",
    "other_vehicles_type": "the batched traffic is the scenario's IDM class only",
    "neighbour_vehicles_connected_lanes": "stock neighbour search option not modelled",
    "manual_control": "keyboard driving needs the highway-env window",
}
"""Scenario keys that only the highway-env backend supports, with the reason."""


def reference_env(env_id: str, config: dict[str, Any] | None = None, render_mode: str | None = None) -> Any:
    """The highway-env backend env for ``env_id`` and ``config`` (validates the config; raises :class:`ConfigError`)."""
    from sb3_trustcomm.envs import ENV_IDS
    from sb3_trustcomm.envs.centralised import CentralisedEnv

    if env_id not in ENV_IDS:
        raise ConfigError(f"env_id={env_id!r} is not a TrustComm driving id: valid ids are {sorted(ENV_IDS)}")
    kwargs = ENV_IDS[env_id]
    return CentralisedEnv(kwargs["scenario"], config=config, render_mode=render_mode, base_config=kwargs.get("base_config"))


def make_batched_vec_env(
    env_id: str, n_envs: int = 64, seed: int | None = 0, config: dict[str, Any] | None = None, render: bool = True
) -> BatchedVecEnv:
    """``n_envs`` worlds of ``env_id`` simulated as arrays, as one SB3 ``VecEnv``.

    :param env_id: one of :data:`BATCHED_ENV_IDS` (the intersection ids, v0 and v1, 4 and 8 agents; Highway and
        LaneMerge, v0 and v1)
    :param n_envs: number of worlds B
    :param seed: seed of the backend's random generator (None: fresh entropy)
    :param config: the gymnasium env's config keys (wrapper + scenario) plus ``traffic_slots`` (traffic capacity per
        world, default 24; the merge family has a fixed car count and ignores it)
    :param render: keep a highway-env env to draw worlds with (``render()`` / ``get_images()``)
    """
    if config is not None and not isinstance(config, dict):
        raise ConfigError(f"config must be a dict, got {type(config).__name__}: {config!r}")
    if not isinstance(n_envs, (int, np.integer)) or isinstance(n_envs, bool) or n_envs < 1:
        raise ConfigError(f"n_envs={n_envs!r} is invalid: must be an int >= 1")
    cfg = dict(config or {})
    for key, why in HIGHWAY_ENV_ONLY_KEYS.items():
        if key in cfg:
            raise ConfigError(
                f"config[{key!r}] = {cfg[key]!r} is only supported by the highway-env backend ({why}); "
                "drop it or use the highway-env backend (gym.make / backend: highway-env)"
            )
    batched = {k: cfg.pop(k) for k in list(cfg) if k in BATCHED_ONLY_KEYS}
    batched = {**{k: d for k, (d, _) in BATCHED_ONLY_KEYS.items()}, **batched}
    check_int(batched, "traffic_slots", 1, 256)
    ref = reference_env(env_id, cfg, render_mode="rgb_array" if render else None)  # validates like the gym env
    if env_id not in BATCHED_ENV_IDS:
        raise ConfigError(
            f"env_id={env_id!r} is not supported by the batched backend yet (it simulates {list(BATCHED_ENV_IDS)}); "
            "use the highway-env backend"
        )
    ref.reset(seed=0 if seed is None else int(seed))
    scenario = ref.scenario
    geo = LaneArrays.from_network(scenario.road.network)
    from highway_env import utils

    idm = IDMParams.from_class(utils.class_from_path(scenario.config["other_vehicles_type"]))
    rng = np.random.default_rng(seed)
    sim: BatchedScenario
    if env_id == "TrustComm/Highway-v0":
        sim = BatchedHighway(geo, dict(scenario.config), int(n_envs), rng, idm)
    elif env_id in _MERGE_IDS:
        objects = _road_objects(scenario.road)
        sim = BatchedLaneMerge(geo, dict(scenario.config), int(n_envs), rng, objects, scenario.n_ramp_agents, idm)
    else:
        sim = BatchedIntersection(geo, dict(scenario.config), int(n_envs), rng, batched["traffic_slots"], idm)
    centre, scale = scenario._pose_frame()
    sim.pose_centre, sim.pose_scale = np.asarray(centre, dtype=float), np.asarray(scale, dtype=float)
    attackers = resolve_attackers(ref.config["attackers"], sim.n_agents)
    renderer = _renderer(ref) if render else None
    return BatchedVecEnv(sim, ref.config, attackers, renderer=renderer, seed=seed, reference_env=ref if render else None)


def _road_objects(road: Any) -> tuple[np.ndarray, np.ndarray]:
    """The static solid objects of a reference road: centres ``(K, 2)`` and half sizes ``(K, 2)``."""
    objects = [o for o in road.objects if o.solid and o.collidable]
    for o in objects:
        if o.heading != 0 or o.speed != 0:
            raise NotImplementedError(f"road object {o!r}: the batched backend models objects at rest with heading 0")
    pos = np.array([o.position for o in objects], dtype=float).reshape(-1, 2)
    half = np.array([(o.LENGTH / 2, o.WIDTH / 2) for o in objects], dtype=float).reshape(-1, 2)
    return pos, half


def _renderer(ref: Any):
    from sb3_trustcomm.batched.convert import to_highway_env

    def draw(sim: BatchedScenario, world: int) -> np.ndarray:
        to_highway_env(sim, world, ref.scenario)
        return ref.scenario.render()

    return draw
