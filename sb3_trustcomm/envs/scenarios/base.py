"""Common multi-agent logic for the TrustComm driving scenarios (subclasses of highway-env environments).

:class:`MultiAgentScenarioMixin` goes first in the bases of a scenario, e.g.
``class IntersectionScenario(MultiAgentScenarioMixin, IntersectionEnv)``, and provides:

* the 7-action joint action and the ego-frame lidar observation (``define_spaces`` override);
* per-agent ``agent_crashed`` / ``agent_arrived`` / ``agent_alive`` flags; an arrived car is removed from
  ``road.vehicles`` (so it is no obstacle any more) but kept in ``controlled_vehicles`` (fixed agent order);
* one cooperative team reward built for learnability (the stock intersection reward never led to a success in a
  probe training run; README, design decisions): per agent ``+arrival_reward`` once on
  arrival, ``collision_reward`` once on crash, ``time_penalty`` per alive agent per step, ``speed_reward`` x speed in
  ``reward_speed_range`` mapped to [0, 1] per alive agent, plus scenario terms (merge bonus); team = sum (or mean);
* ``remove_wrecks``: crashed vehicles (agents included) leave ``road.vehicles`` at the end of the step they crash in;
* success = every agent arrived and none crashed; termination when every agent arrived or crashed, or at the first
  crash if ``terminate_on_any_crash``; truncation at ``duration`` seconds;
* a lean ``step`` (no pandas, no per-component info dicts of stock highway-env) and key/value config validation.

Subclasses implement ``_make_road`` / ``_make_vehicles`` (through ``_reset``), ``_agent_has_arrived`` and
``_scenario_features``.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from highway_env import utils
from highway_env.road.regulation import RegulatedRoad
from highway_env.road.road import Road, RoadNetwork

from sb3_trustcomm.envs.actions import MDPVehicle7, MultiAgentAction7
from sb3_trustcomm.envs.config import (
    ConfigError,
    check_choice,
    check_float,
    check_int,
    check_keys,
    check_polygons,
    check_speed_grid,
)
from sb3_trustcomm.envs.fastsim import (
    FastMDPVehicle7,
    FastRegulatedRoad,
    FastRoad,
    FastRoadNetwork,
    fast_road_from,
    fast_variant,
)
from sb3_trustcomm.envs.observations import MultiAgentLidarObservation

__all__ = ["MultiAgentScenarioMixin"]


# Stock keys that our define_spaces replaces: setting them would silently do nothing, so we refuse them.
_REPLACED_KEYS = {
    "observation": "use 'lidar_cells', 'lidar_range' and 'closing_speed_scale'",
    "action": "use 'target_speeds' (the 7 meta-actions are fixed)",
    "controlled_vehicles": "use 'n_agents'",
}


class MultiAgentScenarioMixin:
    """Multi-agent scenario logic shared by the intersection, highway and lane-merge scenarios."""

    SCENARIO_NAME: ClassVar[str] = "base"
    MAX_AGENTS: ClassVar[int] = 16
    N_SCENARIO_FEATURES: ClassVar[int] = 0

    # populated by the highway-env base classes
    config: dict
    road: Any
    controlled_vehicles: list
    time: float

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()  # type: ignore[misc]
        config.update(
            {
                "observation": {"type": "TrustCommLidar"},  # informational: define_spaces builds the types
                "action": {"type": "TrustCommMetaAction7"},
                "n_agents": 4,
                "controlled_vehicles": 4,
                "simulation_frequency": 5,  # [Hz] minimum the regulated road allows; measured 1.3-1.7x faster than 15
                "policy_frequency": 1,  # [Hz]
                "duration": 25.0,  # [s]
                "fast_sim": True,  # exact fast road + vehicle code (False: pure stock highway-env, bit-identical episodes)
                "lidar_cells": 16,
                "lidar_range": 80.0,  # [m] paper section V.A
                "closing_speed_scale": 20.0,  # [m/s] closing speeds are divided by this and clipped to [-1, 1]
                "occluders": [],  # static polygons [[(x, y), ...], ...] [m, world frame] that block the lidar (v1)
                "target_speeds": [0.0, 1.5, 3.0, 4.5, 6.0, 7.5, 9.0],
                "initial_speed_range": [4.5, 9.0],
                "arrival_reward": 1.0,
                "collision_reward": -1.0,
                "time_penalty": -0.02,
                "speed_reward": 0.01,
                "reward_speed_range": [4.5, 9.0],
                "reward_aggregation": "sum",
                "terminate_on_any_crash": True,
                "remove_wrecks": False,  # True (v1): crashed vehicles, agents included, leave the road at the end of the step
            }
        )
        return config

    # ------------------------------------------------------------------ config
    def configure(self, config: dict | None) -> None:
        """Validate then apply ``config`` (unknown key / bad value -> :class:`ConfigError` naming key and value)."""
        if config:
            for key, hint in _REPLACED_KEYS.items():
                if key in config:
                    raise ConfigError(f"config[{key!r}] = {config[key]!r} is not supported by {type(self).__name__}: {hint}")
            check_keys(config, self.default_config().keys(), type(self).__name__)
        super().configure(config)  # type: ignore[misc]
        self.config["controlled_vehicles"] = self.config["n_agents"]
        self._validate_config()

    def _validate_config(self) -> None:
        c = self.config
        check_int(c, "n_agents", 1, self.MAX_AGENTS)
        check_int(c, "simulation_frequency", 2)
        check_int(c, "policy_frequency", 1, c["simulation_frequency"])
        if c["simulation_frequency"] % c["policy_frequency"]:
            sim, pol = c["simulation_frequency"], c["policy_frequency"]
            raise ConfigError(
                f"config['policy_frequency'] = {pol!r} does not divide config['simulation_frequency'] = {sim!r}: each "
                f"step would simulate {sim // pol} frames = {(sim // pol) / sim:g} s instead of {1 / pol:g} s; choose a "
                "simulation_frequency that is a multiple of policy_frequency"
            )
        check_float(c, "duration", 0.0, strict=True)
        check_int(c, "lidar_cells", 1)
        check_float(c, "lidar_range", 0.0, strict=True)
        check_float(c, "closing_speed_scale", 0.0, strict=True)
        check_polygons(c, "occluders")
        check_speed_grid(c, "target_speeds")
        for key in ("initial_speed_range", "reward_speed_range"):
            value = c[key]
            ok = isinstance(value, (list, tuple, np.ndarray)) and len(value) == 2 and float(value[0]) < float(value[1])
            if not ok:
                raise ConfigError(f"config[{key!r}] = {value!r} is invalid: must be [low, high] with low < high [m/s]")
        for key in ("arrival_reward", "collision_reward", "time_penalty", "speed_reward"):
            check_float(c, key)
        check_choice(c, "reward_aggregation", ["sum", "mean"])
        check_choice(c, "terminate_on_any_crash", [True, False])
        check_choice(c, "fast_sim", [True, False])
        check_choice(c, "remove_wrecks", [True, False])

    # ------------------------------------------------------------------ spaces
    def define_spaces(self) -> None:
        """Install the 7-action joint action type and the multi-agent ego-frame lidar (highway-env factories are closed)."""
        self.observation_type = MultiAgentLidarObservation(
            self,
            cells=self.config["lidar_cells"],
            maximum_range=self.config["lidar_range"],
            closing_speed_scale=self.config["closing_speed_scale"],
            occluders=self.config["occluders"],
        )
        self.action_type = MultiAgentAction7(
            self,
            target_speeds=self.config["target_speeds"],
            vehicle_type=FastMDPVehicle7 if self.config["fast_sim"] else MDPVehicle7,
        )
        self.observation_space = self.observation_type.space()
        self.action_space = self.action_type.space()

    @property
    def n_agents(self) -> int:
        return int(self.config["n_agents"])

    @property
    def n_ego_features(self) -> int:
        """Ego features appended to the lidar: speed, target speed, cos/sin heading + scenario features."""
        return 4 + self.N_SCENARIO_FEATURES

    @property
    def obs_dim(self) -> int:
        return 2 * int(self.config["lidar_cells"]) + self.n_ego_features

    @property
    def speed_scale(self) -> float:
        return float(max(abs(self.config["target_speeds"][-1]), 1.0))

    def ego_features(self, index: int, vehicle: Any) -> np.ndarray:
        """Ego features of agent ``index``, shape ``(n_ego_features,)``, roughly in [-1, 1]."""
        base = [
            vehicle.speed / self.speed_scale,
            getattr(vehicle, "target_speed", vehicle.speed) / self.speed_scale,
            np.cos(vehicle.heading),
            np.sin(vehicle.heading),
        ]
        if self.N_SCENARIO_FEATURES:
            return np.concatenate([base, self._scenario_features(index, vehicle)])
        return np.asarray(base)

    def _scenario_features(self, index: int, vehicle: Any) -> np.ndarray:
        return np.zeros(0)

    # ------------------------------------------------------------------ poses
    def _pose_frame(self) -> tuple[np.ndarray, np.ndarray]:
        """Centre ``(2,)`` and half-extent ``(2,)`` [m] used to normalise positions to about [-1, 1]."""
        return np.zeros(2), np.full(2, 100.0)

    def agent_positions(self) -> np.ndarray:
        """World positions of all agents ``(N, 2)`` [m] (arrived agents keep their last position)."""
        return np.array([v.position for v in self.controlled_vehicles], dtype=float).reshape(-1, 2)

    def agent_poses(self) -> np.ndarray:
        """``(N, 4)`` float32 ``[x, y, heading / pi, speed / speed_scale]``, positions scaled by ``_pose_frame``."""
        vs = self.controlled_vehicles
        raw = np.array([(v.position[0], v.position[1], v.heading, v.speed) for v in vs], dtype=float).reshape(-1, 4)
        centre, scale = self._pose_frame()
        pose = np.empty_like(raw, dtype=np.float32)
        pose[:, :2] = (raw[:, :2] - centre) / scale
        pose[:, 2] = utils.wrap_to_pi(raw[:, 2]) / np.pi
        pose[:, 3] = raw[:, 3] / self.speed_scale
        return np.clip(pose, -2.0, 2.0)

    # ------------------------------------------------------------------ scene helpers
    # ------------------------------------------------------------------ simulation classes (fast_sim)
    # ``fast_sim=True`` builds the road, its network and every vehicle from the exact fast subclasses of
    # :mod:`sb3_trustcomm.envs.fastsim`; ``fast_sim=False`` from the stock highway-env classes (the reference that
    # ``tests/test_fast_vehicle.py`` compares whole episodes against). Agents: ``action_type.vehicle_class``.
    def _network_class(self) -> type[RoadNetwork]:
        """The class of a road network this scenario builds itself."""
        return FastRoadNetwork if self.config["fast_sim"] else RoadNetwork

    def _road_class(self, regulated: bool = False) -> type[Road]:
        """The class of a road this scenario builds itself (``regulated``: with intersection priorities)."""
        if self.config["fast_sim"]:
            return FastRegulatedRoad if regulated else FastRoad
        return RegulatedRoad if regulated else Road

    def _fast_stock_road(self) -> None:
        """After a stock ``_make_road`` (which hard-codes the stock classes): with ``fast_sim``, ``self.road`` becomes
        the same road on the fast classes (:func:`~sb3_trustcomm.envs.fastsim.roads.fast_road_from`)."""
        if self.config["fast_sim"]:
            self.road = fast_road_from(self.road)

    def traffic_class(self) -> type:
        """The class of the traffic vehicles: ``config["other_vehicles_type"]``, with ``fast_sim`` its fast class
        (:func:`~sb3_trustcomm.envs.fastsim.vehicle.fast_variant`; a class without one runs the stock code)."""
        cls = utils.class_from_path(self.config["other_vehicles_type"])
        return fast_variant(cls) if self.config["fast_sim"] else cls

    def _initial_speed(self) -> float:
        low, high = self.config["initial_speed_range"]
        return float(self.np_random.uniform(low, high))

    def _set_target_speed(self, vehicle: Any, speed: float) -> None:
        """Snap the set-point of an MDP vehicle to the grid speed closest to ``speed``."""
        vehicle.speed_index = vehicle.speed_to_index(speed)
        vehicle.target_speed = vehicle.index_to_speed(vehicle.speed_index)

    def _init_agent_status(self) -> None:
        n = len(self.controlled_vehicles)
        self.agent_crashed = np.zeros(n, dtype=bool)
        self.agent_arrived = np.zeros(n, dtype=bool)
        self.agent_alive = np.ones(n, dtype=bool)
        self._agent_rewards = np.zeros(n)
        self._reward_components: dict[str, float] = {}
        self._team_reward = 0.0
        self._any_crash_ever = False
        self._terminated = False

    # ------------------------------------------------------------------ arrival / events
    def _agent_has_arrived(self, index: int, vehicle: Any) -> bool:
        raise NotImplementedError

    def _update_agent_status(self) -> tuple[np.ndarray, np.ndarray]:
        """Flag new crashes and arrivals, despawn arrived cars. :return: ``(newly_arrived, newly_crashed)`` bool (N,)"""
        n = len(self.controlled_vehicles)
        new_arr = np.zeros(n, dtype=bool)
        new_crash = np.zeros(n, dtype=bool)
        for i, v in enumerate(self.controlled_vehicles):
            if not self.agent_alive[i]:
                continue
            if v.crashed:
                new_crash[i] = True
            elif self._agent_has_arrived(i, v):
                new_arr[i] = True
                if v in self.road.vehicles:
                    self.road.vehicles.remove(v)
        self.agent_crashed |= new_crash
        self.agent_arrived |= new_arr
        self.agent_alive = ~(self.agent_crashed | self.agent_arrived)
        self._any_crash_ever = self._any_crash_ever or bool(new_crash.any())
        return new_arr, new_crash

    def _extra_rewards(self, alive_before: np.ndarray, new_arr: np.ndarray, new_crash: np.ndarray) -> dict[str, np.ndarray]:
        """Scenario-specific per-agent reward terms (e.g. the merge bonus), each ``(N,)``."""
        return {}

    def _compute_rewards(self, alive_before: np.ndarray, new_arr: np.ndarray, new_crash: np.ndarray) -> float:
        c = self.config
        still = alive_before & ~new_crash
        speeds = np.array([v.speed for v in self.controlled_vehicles])
        lo, hi = c["reward_speed_range"]
        speed_term = np.clip((speeds - lo) / (hi - lo), 0.0, 1.0)
        comps = {
            "arrival": c["arrival_reward"] * new_arr,
            "collision": c["collision_reward"] * new_crash,
            "time": c["time_penalty"] * alive_before,
            "speed": c["speed_reward"] * speed_term * still,
        }
        comps.update(self._extra_rewards(alive_before, new_arr, new_crash))
        agent_rewards = np.zeros(len(speeds))
        for v in comps.values():
            agent_rewards += v
        self._agent_rewards = agent_rewards
        agg = np.sum if c["reward_aggregation"] == "sum" else np.mean
        self._reward_components = {k: float(agg(v)) for k, v in comps.items()}
        self._team_reward = float(agg(agent_rewards))
        return self._team_reward

    # ------------------------------------------------------------------ gym API
    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        """One policy step: act, simulate ``simulation_frequency // policy_frequency`` frames, update flags and reward."""
        if self.road is None or not self.controlled_vehicles:
            raise RuntimeError(f"{type(self).__name__}.step() called before reset()")
        alive_before = self.agent_alive.copy()
        self.time += 1 / self.config["policy_frequency"]
        self._simulate(action)
        new_arr, new_crash = self._update_agent_status()
        obs = self.observation_type.observe()
        reward = self._compute_rewards(alive_before, new_arr, new_crash)
        terminated = self._is_terminated()
        truncated = (not terminated) and self._is_truncated()
        self._terminated = terminated
        info = self._info(obs, action)
        if terminated or truncated:
            info["is_success"] = self.is_success()
        if self.config["remove_wrecks"]:
            self._remove_wrecks()
        self._post_step()
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, truncated, info

    def _remove_wrecks(self) -> None:
        """Take every crashed vehicle off the road (``remove_wrecks``); agents keep their slot and ``agent_crashed`` flag."""
        if any(v.crashed for v in self.road.vehicles):
            self.road.vehicles = [v for v in self.road.vehicles if not v.crashed]

    def _post_step(self) -> None:
        """Hook after the step's observation and reward (traffic clean-up / spawning)."""

    def _reward(self, action: Any) -> float:
        return self._team_reward

    def _rewards(self, action: Any) -> dict[str, float]:
        return dict(self._reward_components)

    def is_success(self) -> bool:
        """Every agent arrived and none crashed."""
        return bool(self.agent_arrived.all() and not self.agent_crashed.any())

    def _is_terminated(self) -> bool:
        done = self.agent_arrived | self.agent_crashed
        return bool(done.all() or (self.config["terminate_on_any_crash"] and self.agent_crashed.any()))

    def _is_truncated(self) -> bool:
        return bool(self.time >= self.config["duration"])

    def _info(self, obs: Any, action: Any = None) -> dict:
        return {
            "agents_rewards": self._agent_rewards.copy(),
            "arrived": self.agent_arrived.copy(),
            "crashed": self.agent_crashed.copy(),
            "reward_components": dict(self._reward_components),
        }

    def render(self) -> np.ndarray | None:
        """Stock rendering; an ``rgb_array`` frame is drawn even under ``SDL_VIDEODRIVER=dummy`` (stock: black)."""
        if self.render_mode == "rgb_array" and self.viewer is None:
            from highway_env.envs.common.graphics import EnvViewer

            self.viewer = EnvViewer(self)
            self.viewer.enabled = True  # offscreen surfaces need no display; stock disables them under 'dummy'
        return super().render()  # type: ignore[misc]
