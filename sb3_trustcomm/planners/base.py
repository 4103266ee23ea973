"""Planner interface, registry, the scenario-independent planners (random, all-IDLE) and speed helpers.

A *planner* is a scripted team policy for a TrustComm env: every step it returns one meta-action per agent
(``(N,)`` ints in [0, 7), :data:`sb3_trustcomm.envs.ACTIONS`), exactly what a learner sends to ``env.step``. It may
read the simulator (the scenario's ``road``, ``controlled_vehicles``, per-agent flags) but never writes it.
Information classes (``Planner.information``):

* ``"full"``: what perfect communication gives: the state and plan (route) of every agent;
* ``"sensor"``: only the agent's own state and what its own lidar shows (:func:`visible_agents`);
* ``"none"``: no observation at all (random, all-IDLE).

Adding a planner: subclass :class:`Planner`, set ``information``, implement :meth:`Planner.act` (and
:meth:`Planner.reset` if it keeps state), and decorate it with ``@register_planner("name", scenarios=(...))`` where
``scenarios`` lists the ``SCENARIO_NAME`` values it serves (``("*",)``: every scenario). ``make_planner(name, env)``
resolves the class for the env's scenario (an exact name wins over ``"*"``).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np

from sb3_trustcomm.envs.actions import ACTION_INDEX, N_ACTIONS
from sb3_trustcomm.envs.config import ConfigError

__all__ = [
    "PLANNERS",
    "IdlePlanner",
    "Planner",
    "RandomPlanner",
    "make_planner",
    "planner_names",
    "register_planner",
    "scenario_of",
    "speed_action",
    "speed_outcomes",
    "stop_distance",
    "visible_agents",
]

SPEED_ACTIONS = ("SLOWER_MAJOR", "SLOWER_MINOR", "IDLE", "FASTER_MINOR", "FASTER_MAJOR")
_STEPS = {"SLOWER_MAJOR": -2, "SLOWER_MINOR": -1, "FASTER_MINOR": 1, "FASTER_MAJOR": 2}

PLANNERS: dict[str, dict[str, type[Planner]]] = {}
"""Planner name -> {scenario name or ``"*"`` -> class}."""


def scenario_of(env: Any) -> Any:
    """The :class:`MultiAgentScenarioMixin` behind a gym env, a ``CentralisedEnv`` or the scenario itself."""
    base = getattr(env, "unwrapped", env)
    return getattr(base, "scenario", base)


def register_planner(name: str, scenarios: tuple[str, ...] = ("*",)) -> Callable[[type[Planner]], type[Planner]]:
    """Class decorator: register a planner class under ``name`` for the given scenario names."""

    def wrap(cls: type[Planner]) -> type[Planner]:
        cls.name = name
        for scenario in scenarios:
            PLANNERS.setdefault(name, {})[scenario] = cls
        return cls

    return wrap


def planner_names(env: Any | None = None) -> list[str]:
    """Registered planner names (those serving ``env``'s scenario when given)."""
    if env is None:
        return sorted(PLANNERS)
    scenario = scenario_of(env).SCENARIO_NAME
    return sorted(n for n, by in PLANNERS.items() if scenario in by or "*" in by)


def make_planner(name: str, env: Any, seed: int | None = None) -> Planner:
    """Instantiate planner ``name`` for ``env``; :class:`ConfigError` naming the valid names otherwise."""
    scenario = scenario_of(env).SCENARIO_NAME
    by = PLANNERS.get(name, {})
    cls = by.get(scenario) or by.get("*")
    if cls is None:
        raise ConfigError(f"Unknown planner {name!r} for scenario {scenario!r}: valid planners are {planner_names(env)}")
    return cls(env, seed=seed)


class Planner:
    """Scripted team policy (see the module doc). Call :meth:`reset` after every ``env.reset``, then :meth:`act`.

    :param env: a gym env over a TrustComm scenario, a ``CentralisedEnv`` or the scenario
    :param seed: seed of the planner's own random generator
    """

    name: ClassVar[str] = "base"
    information: ClassVar[str] = "none"

    def __init__(self, env: Any, seed: int | None = None) -> None:
        self.env = env
        self.scenario = scenario_of(env)
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        """Start of an episode (``env.reset`` has run); reseed the generator when ``seed`` is given."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def act(self, obs: Any = None) -> np.ndarray:
        """Joint meta-action ``(N,)`` int64 for the current state."""
        raise NotImplementedError

    @property
    def n_agents(self) -> int:
        return len(self.scenario.controlled_vehicles)


@register_planner("random")
class RandomPlanner(Planner):
    """Uniform random meta-actions."""

    def act(self, obs: Any = None) -> np.ndarray:
        return self.rng.integers(0, N_ACTIONS, size=self.n_agents).astype(np.int64)


@register_planner("idle")
class IdlePlanner(Planner):
    """Every agent IDLE every step (keeps its initial cruise set-point)."""

    def act(self, obs: Any = None) -> np.ndarray:
        return np.full(self.n_agents, ACTION_INDEX["IDLE"], dtype=np.int64)


# ---------------------------------------------------------------------------------------------------- helpers
def speed_outcomes(vehicle: Any, frames: int, dt: float) -> list[tuple[str, float, float, float]]:
    """What each longitudinal meta-action does over one policy step, simulated with the vehicle's own speed loop.

    Replays ``MDPVehicle7.act`` (set-point = grid index of the current speed + step, IDLE keeps the set-point) and the
    stock controller ``acceleration = KP_A (set_point - speed)`` with highway-env's explicit Euler update (position with
    the speed before the update), ``frames`` frames of ``dt`` seconds; exact on straight lanes.

    :return: ``(label, set_point, distance travelled [m], speed at the end [m/s])`` for each of :data:`SPEED_ACTIONS`
    """
    grid = np.asarray(vehicle.target_speeds, dtype=float)
    index = int(vehicle.speed_to_index(vehicle.speed))
    out = []
    for label in SPEED_ACTIONS:
        if label == "IDLE":
            target = float(vehicle.target_speed)
        else:
            target = float(grid[int(np.clip(index + _STEPS[label], 0, grid.size - 1))])
        dist, speed = rollout_speed(float(vehicle.speed), target, frames, dt, float(vehicle.KP_A))
        out.append((label, target, dist, speed))
    return out


def rollout_speed(speed: float, target: float, frames: int, dt: float, kp: float) -> tuple[float, float]:
    """Distance and final speed after ``frames`` Euler frames of the speed loop towards ``target``."""
    dist = 0.0
    for _ in range(frames):
        dist += speed * dt
        speed += kp * (target - speed) * dt
    return dist, speed


def stop_distance(speed: float, grid: np.ndarray, frames: int, dt: float, kp: float) -> float:
    """Distance to standstill (< 0.1 m/s) when every policy step lowers the set-point by two grid steps.

    Memoised on the speed rounded to 1 mm/s (planner arithmetic, not simulation: the rounding is far below the
    planners' margins)."""
    return _stop_distance(round(float(speed), 3), tuple(float(g) for g in grid), frames, dt, kp)


@functools.lru_cache(maxsize=65536)
def _stop_distance(speed: float, grid_t: tuple[float, ...], frames: int, dt: float, kp: float) -> float:
    grid = np.asarray(grid_t)
    total = 0.0
    for _ in range(20):
        if speed < 0.1:
            break
        x = (speed - grid[0]) / (grid[-1] - grid[0])
        index = int(np.clip(np.round(x * (grid.size - 1)), 0, grid.size - 1))
        dist, speed = rollout_speed(speed, float(grid[max(index - 2, 0)]), frames, dt, kp)
        total += dist
    return total


def speed_action(vehicle: Any, desired: float, frames: int, dt: float) -> int:
    """The meta-action whose set-point after this step is closest to ``desired`` [m/s] (ties: the slower one)."""
    outcomes = speed_outcomes(vehicle, frames, dt)
    best = min(outcomes, key=lambda o: (abs(o[1] - desired), o[1]))
    return ACTION_INDEX[best[0]]


def visible_agents(scenario: Any, index: int) -> list[int]:
    """Indices of the other alive agents that agent ``index``'s own lidar shows now (nearest obstacle on >= 1 ray).

    Uses the scenario's observation type (same rays, range and occluders as the observation)."""
    vehicles = scenario.controlled_vehicles
    shown = scenario.observation_type.visible([vehicles[index]])[0]
    ids = {id(v) for v in shown}
    return [j for j, v in enumerate(vehicles) if j != index and scenario.agent_alive[j] and id(v) in ids]
