"""Seven discrete meta-actions per agent (paper section V.A) on top of highway-env's MDPVehicle.

Indices (docs/ARCHITECTURE.md): ``0 FASTER_MINOR, 1 FASTER_MAJOR, 2 SLOWER_MINOR, 3 SLOWER_MAJOR, 4 IDLE,
5 LANE_LEFT, 6 LANE_RIGHT``.

*Minor* / *major* move the cruise-control set-point by 1 / 2 steps of a uniform target-speed grid (``target_speeds``),
counted from the grid index closest to the current speed, like stock ``FASTER``/``SLOWER``. ``IDLE`` keeps the current
set-point and lane. Lane changes are stock highway-env: they only happen when the neighbouring lane exists and is
reachable, otherwise they are no-ops (e.g. everywhere in the one-lane intersection).

highway-env's ``action_factory`` is a closed if/elif chain, so these types are not reachable through the ``"type"``
string; scenarios install them with :class:`CustomSpacesMixin.define_spaces`.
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

__all__ = [
    "ACTIONS",
    "ACTION_INDEX",
    "N_ACTIONS",
    "DiscreteMetaAction7",
    "MDPVehicle7",
    "MultiAgentAction7",
    "check_agent_action",
    "check_joint_action",
]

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


def _agent_name(i: int, names: Any) -> str:
    return f"agent {i}" if names is None else repr(names[i])


def check_agent_action(value: Any, agent: str = "agent") -> int:
    """One agent's meta-action as an ``int`` in ``[0, 7)``.

    Accepts Python / numpy integers and integral floats (``2.0``); anything else (``1.7``, NaN, inf, a bool, a string,
    an array of more than one value, out of range) raises ``ValueError`` naming ``agent``: a silent ``int(1.7) == 1``
    would train on actions the policy never chose.
    """
    a = np.asarray(value)
    if a.size != 1:
        raise ValueError(f"action of {agent} must be one integer in [0, {N_ACTIONS}), got {value!r}")
    a = a.reshape(())
    if a.dtype.kind in "iu":
        v = int(a)
    elif a.dtype.kind == "f" and np.isfinite(a) and float(a).is_integer():
        v = int(a)
    else:
        raise ValueError(f"action of {agent} must be an integer in [0, {N_ACTIONS}), got {value!r}")
    if not 0 <= v < N_ACTIONS:
        raise ValueError(f"action {v} of {agent} is out of range, valid meta-actions are 0..{N_ACTIONS - 1}: {ACTIONS}")
    return v


def check_joint_action(action: Any, n_agents: int, names: Any = None) -> np.ndarray:
    """A joint action ``(N,)`` as int64 in ``[0, 7)``; raises ``ValueError`` naming the first bad agent.

    Same rules as :func:`check_agent_action` (integers or integral floats only), vectorised: a few microseconds per step.
    ``names``: agent names for the message (default ``agent <i>``).
    """
    joint = np.asarray(action)
    if joint.shape != (n_agents,):
        raise ValueError(f"action must have shape ({n_agents},) (one meta-action per agent), got shape {joint.shape}")
    if joint.dtype.kind in "iu":
        ints = joint.astype(np.int64, copy=False)
    elif joint.dtype.kind == "f":
        bad = ~np.isfinite(joint)
        bad[~bad] = joint[~bad] != np.round(joint[~bad])
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(
                f"action of {_agent_name(i, names)} must be an integer in [0, {N_ACTIONS}), got {joint[i]!r} "
                f"(non-integer / NaN actions are not truncated)"
            )
        ints = joint.astype(np.int64)
    else:
        raise ValueError(f"action must be integers in [0, {N_ACTIONS}), got dtype {joint.dtype}: {action!r}")
    out = (ints < 0) | (ints >= N_ACTIONS)
    if out.any():
        i = int(np.flatnonzero(out)[0])
        raise ValueError(
            f"action {int(ints[i])} of {_agent_name(i, names)} is out of range, valid meta-actions are "
            f"0..{N_ACTIONS - 1}: {ACTIONS}"
        )
    return ints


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
    :param vehicle_type: the class of the controlled vehicle, :class:`MDPVehicle7` or a subclass (the scenarios pass
        the fast ``FastMDPVehicle7`` when ``fast_sim`` is on)
    """

    ACTIONS = ACTIONS

    def __init__(
        self,
        env: AbstractEnv,
        target_speeds: np.ndarray | list[float],
        vehicle_type: type[MDPVehicle7] = MDPVehicle7,
        **kwargs: Any,
    ) -> None:
        super().__init__(env)
        self.target_speeds = np.asarray(target_speeds, dtype=float)
        self.vehicle_type = vehicle_type

    def space(self) -> spaces.Discrete:
        return spaces.Discrete(N_ACTIONS)

    @property
    def vehicle_class(self) -> Callable[..., MDPVehicle7]:
        return functools.partial(self.vehicle_type, target_speeds=self.target_speeds)

    def act(self, action: int | np.integer | np.ndarray) -> None:
        self.controlled_vehicle.act(ACTIONS[check_agent_action(action)])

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
    :param vehicle_type: the class of the agents' vehicles, :class:`MDPVehicle7` or a subclass
    """

    def __init__(
        self,
        env: AbstractEnv,
        target_speeds: np.ndarray | list[float],
        vehicle_type: type[MDPVehicle7] = MDPVehicle7,
        **kwargs: Any,
    ) -> None:
        super().__init__(env)
        self.target_speeds = np.asarray(target_speeds, dtype=float)
        self.vehicle_type = vehicle_type
        self.agents_action_types: list[DiscreteMetaAction7] = []
        for vehicle in self.env.controlled_vehicles:
            action_type = DiscreteMetaAction7(env, self.target_speeds, vehicle_type)
            action_type.controlled_vehicle = vehicle
            self.agents_action_types.append(action_type)

    def space(self) -> spaces.MultiDiscrete:
        return spaces.MultiDiscrete([N_ACTIONS] * max(len(self.agents_action_types), 1))

    @property
    def vehicle_class(self) -> Callable[..., MDPVehicle7]:
        return functools.partial(self.vehicle_type, target_speeds=self.target_speeds)

    def act(self, action: Any) -> None:
        """Apply joint action ``action`` of shape ``(N,)`` (ints in [0, 7))."""
        joint = np.asarray(action).reshape(-1)
        n = len(self.agents_action_types)
        if joint.shape[0] != n:
            raise ValueError(f"joint action has {joint.shape[0]} entries, expected one per agent ({n}): {action!r}")
        joint = check_joint_action(joint, n)
        alive = getattr(self.env, "agent_alive", None)
        for i, action_type in enumerate(self.agents_action_types):
            if alive is not None and not alive[i]:
                continue
            action_type.act(int(joint[i]))

    def get_available_actions(self) -> list[list[int]]:
        """Per-agent lists of available meta-action indices."""
        return [t.get_available_actions() for t in self.agents_action_types]
