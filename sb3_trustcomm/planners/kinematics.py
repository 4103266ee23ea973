"""Exact one-step speed model of the meta-actions, used by planners to choose speeds that keep a car able to stop.

``MDPVehicle7.act`` sets the cruise set-point to the grid index of the current speed + the action's step (IDLE keeps
it); the stock controller then applies ``acceleration = KP_A (set_point - speed)`` every frame, and highway-env's
explicit Euler update moves the car with the speed *before* the update. Replaying that is exact on straight lanes
(``tests/test_planners.py`` checks it to 1e-9 against the simulator); on curves the arc travelled is the same.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

__all__ = ["SPEED_ACTIONS", "rollout_speed", "speed_outcomes", "stop_distance"]

SPEED_ACTIONS = ("SLOWER_MAJOR", "SLOWER_MINOR", "IDLE", "FASTER_MINOR", "FASTER_MAJOR")
_STEPS = {"SLOWER_MAJOR": -2, "SLOWER_MINOR": -1, "FASTER_MINOR": 1, "FASTER_MAJOR": 2}


def rollout_speed(speed: float, target: float, frames: int, dt: float, kp: float) -> tuple[float, float]:
    """Distance [m] and final speed [m/s] after ``frames`` Euler frames of ``dt`` s of the speed loop to ``target``."""
    dist = 0.0
    for _ in range(frames):
        dist += speed * dt
        speed += kp * (target - speed) * dt
    return dist, speed


def speed_outcomes(vehicle: Any, frames: int, dt: float) -> list[tuple[str, float, float, float]]:
    """What each longitudinal meta-action does to ``vehicle`` over one policy step of ``frames`` frames.

    :return: ``(label, set_point, distance [m], end speed [m/s])`` for each of :data:`SPEED_ACTIONS`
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


def stop_distance(speed: float, grid: np.ndarray, frames: int, dt: float, kp: float) -> float:
    """Distance [m] to standstill (< 0.1 m/s) when every policy step lowers the set-point by two grid steps.

    Memoised on the speed rounded to 1 mm/s (planner arithmetic, not simulation: far below the planners' margins)."""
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
