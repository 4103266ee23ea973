"""Seven discrete meta-actions per agent (paper section V.A) on top of highway-env's MDPVehicle.

Indices (docs/ARCHITECTURE.md): ``0 FASTER_MINOR, 1 FASTER_MAJOR, 2 SLOWER_MINOR, 3 SLOWER_MAJOR, 4 IDLE,
5 LANE_LEFT, 6 LANE_RIGHT``.

*Minor* / *major* move the cruise-control set-point by 1 / 2 steps of a uniform target-speed grid (``target_speeds``),
counted from the grid index closest to the current speed, like stock ``FASTER``/``SLOWER``. ``IDLE`` keeps the current
set-point and lane. Lane changes are stock highway-env: they only happen when the neighbouring lane exists and is
reachable, otherwise they are no-ops (e.g. everywhere in the one-lane intersection).

highway-env's ``action_factory`` is a closed if/elif chain, so these types are not reachable through the ``"type"``
string; scenarios install them with :class:`CustomSpacesMixin.define_spaces` (research note section 1.3).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from gymnasium import spaces
from highway_env.envs.common.action import ActionType
from highway_env.vehicle.controller import ControlledVehicle, MDPVehicle

if TYPE_CHECKING:
    from highway_env.envs.common.abstract import AbstractEnv

__all__ = ["ACTIONS", "ACTION_INDEX", "N_ACTIONS", "DiscreteMetaAction7", "MDPVehicle7", "MultiAgentAction7"]

ACTIONS: dict[int, str] = {
    0: "FASTER_MINOR",
    1: "FASTER_MAJOR",
    2: "SLOWER_MINOR",
    3: "SLOWER_MAJOR",
    4: "IDLE",
    5: "LANE_LEFT",
    6: "LANE_RIGHT",
}
"""Meta-action index -> label (the contract of docs/ARCHITECTURE.md)."""

ACTION_INDEX: dict[str, int] = {v: k for k, v in ACTIONS.items()}
N_ACTIONS = len(ACTIONS)

_SPEED_STEPS: dict[str, int] = {"FASTER_MINOR": 1, "FASTER_MAJOR": 2, "SLOWER_MINOR": -1, "SLOWER_MAJOR": -2}


class MDPVehicle7(MDPVehicle):
    """An :class:`MDPVehicle` that understands the minor/major speed meta-actions.

    ``FASTER``/``SLOWER`` (stock labels) stay valid and mean one grid step, so stock code that drives the vehicle
    (e.g. ``predict_trajectory`` in the regulated road) behaves as before.
    """

    def act(self, action: dict | str | None = None) -> None:
        """Apply a high-level action (label string), then run the low-level speed and steering controllers."""
        step = _SPEED_STEPS.get(action) if isinstance(action, str) else None
        if step is None:
            super().act(action)
            return
        self.speed_index = int(np.clip(self.speed_to_index(self.speed) + step, 0, self.target_speeds.size - 1))
        self.target_speed = self.index_to_speed(self.speed_index)
        ControlledVehicle.act(self)


class DiscreteMetaAction7(ActionType):
    """``Discrete(7)`` meta-actions for one controlled vehicle.

    :param env: the highway-env environment
    :param target_speeds: uniform grid of cruise-control set-points [m/s], shape ``(S,)``
    """

    ACTIONS = ACTIONS

    def __init__(self, env: AbstractEnv, target_speeds: np.ndarray | list[float], **kwargs: Any) -> None:
        super().__init__(env)
        self.target_speeds = np.asarray(target_speeds, dtype=float)

    def space(self) -> spaces.Discrete:
        return spaces.Discrete(N_ACTIONS)

    @property
    def vehicle_class(self) -> Callable[..., MDPVehicle7]:
        return functools.partial(MDPVehicle7, target_speeds=self.target_speeds)

    def act(self, action: int | np.integer | np.ndarray) -> None:
        self.controlled_vehicle.act(ACTIONS[int(action)])

    def get_available_actions(self) -> list[int]:
        """Indices that change something now (IDLE always; speed changes off the grid ends; reachable lane changes)."""
        vehicle = self.controlled_vehicle
        available = [ACTION_INDEX["IDLE"]]
        index = vehicle.speed_to_index(vehicle.speed)
        if index < self.target_speeds.size - 1:
            available += [ACTION_INDEX["FASTER_MINOR"], ACTION_INDEX["FASTER_MAJOR"]]
        if index > 0:
            available += [ACTION_INDEX["SLOWER_MINOR"], ACTION_INDEX["SLOWER_MAJOR"]]
        network = vehicle.road.network
        for lane_index in network.side_lanes(vehicle.lane_index):
            if network.get_lane(lane_index).is_reachable_from(vehicle.position):
                label = "LANE_LEFT" if lane_index[2] < vehicle.lane_index[2] else "LANE_RIGHT"
                available.append(ACTION_INDEX[label])
        return sorted(set(available))


class MultiAgentAction7(ActionType):
    """Joint action ``MultiDiscrete([7] * N)`` over ``env.controlled_vehicles`` (agent-major).

    Accepts any integer sequence or numpy array of length N (the stock ``MultiAgentAction`` asserts a tuple and
    silently ignores a short action). Agents flagged dead in ``env.agent_alive`` (arrived or crashed) are not actuated.

    :param env: the environment; ``env.controlled_vehicles`` fixes the agent order
    :param target_speeds: uniform set-point grid shared by all agents, shape ``(S,)``
    """

    def __init__(self, env: AbstractEnv, target_speeds: np.ndarray | list[float], **kwargs: Any) -> None:
        super().__init__(env)
        self.target_speeds = np.asarray(target_speeds, dtype=float)
        self.agents_action_types: list[DiscreteMetaAction7] = []
        for vehicle in self.env.controlled_vehicles:
            action_type = DiscreteMetaAction7(env, self.target_speeds)
            action_type.controlled_vehicle = vehicle
            self.agents_action_types.append(action_type)

    def space(self) -> spaces.MultiDiscrete:
        return spaces.MultiDiscrete([N_ACTIONS] * max(len(self.agents_action_types), 1))

    @property
    def vehicle_class(self) -> Callable[..., MDPVehicle7]:
        return functools.partial(MDPVehicle7, target_speeds=self.target_speeds)

    def act(self, action: Any) -> None:
        """Apply joint action ``action`` of shape ``(N,)`` (ints in [0, 7))."""
        joint = np.asarray(action).reshape(-1)
        n = len(self.agents_action_types)
        if joint.shape[0] != n:
            raise ValueError(f"joint action has {joint.shape[0]} entries, expected one per agent ({n}): {action!r}")
        alive = getattr(self.env, "agent_alive", None)
        for i, action_type in enumerate(self.agents_action_types):
            if alive is not None and not alive[i]:
                continue
            a = int(joint[i])
            if not 0 <= a < N_ACTIONS:
                raise ValueError(f"action {a} of agent {i} is out of range, valid meta-actions are {ACTIONS}")
            action_type.act(a)

    def get_available_actions(self) -> list[list[int]]:
        """Per-agent lists of available meta-action indices."""
        return [t.get_available_actions() for t in self.agents_action_types]
