"""Reference planners for ``TrustComm/LaneMerge-v1`` and ``TrustComm/Highway-v1`` (issue 9, item 5).

Every planner maps the env to a joint meta-action ``(N,)`` of ints in [0, 7) and acts only through the 7 meta-actions.
The *full-information* and *sensor-only* planners run the same logic on different knowledge:

* ``sensing="full"``: the exact state of every vehicle on the road (an upper bound of what perfect communication of the
  team's poses and sensing gives);
* ``sensing="sensor"``: the exact state of only the vehicles that the agent's own lidar returns now (a vehicle counts as
  seen when removing it changes the agent's scan, so occluders and nearer cars hide it), plus its own state. This is
  generous (perfect association of lidar returns, exact speeds) so the gap to ``full`` is what the occlusion costs.

Both know the static map (lanes, the merge-lane end, occluders).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from sb3_trustcomm.envs.actions import ACTION_INDEX
from sb3_trustcomm.envs.observations import lidar_scan, obstacle_arrays, occluder_segments
from sb3_trustcomm.planners.base import Planner, scenario_of

__all__ = ["Known", "LaneMergePlanner", "known_vehicles", "speed_action", "visible_mask"]

CAR_LENGTH = 5.0  # [m] highway-env Vehicle.LENGTH


@dataclass
class Known:
    """What one agent knows about the other road users: ``pos (M, 2)``, ``vel (M, 2)``, ``vehicles`` (list, M)."""

    pos: np.ndarray
    vel: np.ndarray
    vehicles: list


def visible_mask(scenario: Any, observers: list, obstacles: list) -> np.ndarray:
    """bool ``(len(observers), len(obstacles))``: True where removing the obstacle changes the observer's lidar scan."""
    n, m = len(observers), len(obstacles)
    if n == 0 or m == 0:
        return np.zeros((n, m), dtype=bool)
    c = scenario.config
    origins = np.array([v.position for v in observers], dtype=float).reshape(n, 2)
    headings = np.array([v.heading for v in observers], dtype=float)
    velocities = np.array([v.velocity for v in observers], dtype=float).reshape(n, 2)
    pos, head, vel, hl, hw = obstacle_arrays(obstacles)
    own = np.array([[o is v for o in obstacles] for v in observers], dtype=bool)
    edges = occluder_segments(c.get("occluders") or [])
    args = (origins, headings, velocities, pos, head, vel, hl, hw, int(c["lidar_cells"]), float(c["lidar_range"]))
    base, _ = lidar_scan(*args, own, edges)
    seen = np.zeros((n, m), dtype=bool)
    for j in range(m):
        ex = own.copy()
        ex[:, j] = True
        d, _ = lidar_scan(*args, ex, edges)
        seen[:, j] = np.any(d != base, axis=1)
    return seen & ~own


def known_vehicles(scenario: Any, sensing: str) -> list[Known]:
    """Per agent, the other vehicles it knows (``sensing`` "full" or "sensor"); dead agents get an empty set."""
    road = scenario.road
    others = [o for o in road.vehicles if o.solid]
    agents = scenario.controlled_vehicles
    if sensing == "full":
        mask = np.array([[o is not v for o in others] for v in agents], dtype=bool).reshape(len(agents), len(others))
    elif sensing == "sensor":
        mask = visible_mask(scenario, agents, others)
    else:
        raise ValueError(f"sensing={sensing!r} is invalid: must be 'full' or 'sensor'")
    out = []
    for i in range(len(agents)):
        sel = [o for o, keep in zip(others, mask[i], strict=True) if keep and scenario.agent_alive[i]]
        pos = np.array([o.position for o in sel], dtype=float).reshape(-1, 2)
        vel = np.array([o.velocity for o in sel], dtype=float).reshape(-1, 2)
        out.append(Known(pos, vel, sel))
    return out


def speed_action(vehicle: Any, desired: float) -> int:
    """The meta-action whose set-point lands closest to ``desired`` [m/s] (IDLE on ties)."""
    grid = vehicle.target_speeds
    cur = int(vehicle.speed_to_index(vehicle.speed))
    options = {ACTION_INDEX["IDLE"]: int(vehicle.speed_index)}
    for name, step in (("FASTER_MINOR", 1), ("FASTER_MAJOR", 2), ("SLOWER_MINOR", -1), ("SLOWER_MAJOR", -2)):
        options[ACTION_INDEX[name]] = int(np.clip(cur + step, 0, grid.size - 1))
    best = min(options, key=lambda a: (abs(grid[options[a]] - desired), a != ACTION_INDEX["IDLE"]))
    return int(best)


def _gap_margin(x: float, v: float, xs: np.ndarray, vs: np.ndarray, d0: float, headway: float) -> float:
    """Smallest spare distance [m] between a car at ``x`` (speed ``v``) and cars ``xs`` (speeds ``vs``) of one lane
    (negative: too close): each needs ``d0 + headway * speed of the follower`` bumper to bumper."""
    if xs.size == 0:
        return np.inf
    ahead = xs >= x
    gap = np.abs(xs - x) - CAR_LENGTH
    need = d0 + headway * np.where(ahead, v, vs) + np.where(ahead, np.maximum(v - vs, 0), np.maximum(vs - v, 0))
    return float(np.min(gap - need))


def _follow_speed(x: float, v: float, xs: np.ndarray, vs: np.ndarray, cruise: float, headway: float) -> float:
    """Car-following set-point: ``cruise`` unless the nearest car ahead in the lane is within a safe headway."""
    ahead = xs > x
    if not ahead.any():
        return cruise
    k = int(np.argmin(np.where(ahead, xs, np.inf)))
    gap = xs[k] - x - CAR_LENGTH
    return float(min(cruise, vs[k] + (gap - 4.0 - headway * v) / 1.5))


class LaneMergePlanner(Planner):
    """Rule-based team planner for ``TrustComm/LaneMerge-v1`` (and v0).

    * ramp agent on the ramp: picks the constant set-point (grid speed) whose arrival at the merge point puts it in the
      widest predicted gap of the known right-lane cars (constant-speed prediction); in the merge lane: ``LANE_LEFT``
      as soon as the right-lane gap is safe now and one second ahead, else speed towards the nearest safe gap;
    * main-road agent: car following; a right-lane agent that knows an unmerged ramp agent predicted to reach the merge
      zone within ``yield_window`` metres of it moves to the free left lane (the team makes room).

    Lanes are found by their lateral position (left lane y = 0, right lane y = 4 m, ramp / dropped lane y > 6 m), as on
    the LaneMerge-v1 and Highway-v1 roads; the merge lane is ``("b", "c", 2)``, closed at ``config["merge_end"]``.

    :param sensing: ``"full"`` or ``"sensor"`` (see the module docstring)
    :param cruise: main-road set-point [m/s] when the lane ahead is free
    :param ramp_cruise: preferred ramp set-point [m/s] (the right lane's speed)
    :param headway: time gap [s] a planned merge leaves to each neighbour (on top of 1 m and the closing speed)
    :param merge_headway: time gap [s] required to start the lane change
    """

    MERGE_X = 235.0  # [m] where a ramp agent aims to be beside its gap (just inside the merge lane, which starts at 230)

    def __init__(
        self,
        sensing: str = "full",
        cruise: float = 25.0,
        ramp_cruise: float = 20.0,
        headway: float = 0.35,
        merge_headway: float = 0.3,
        yield_window: float = 30.0,
    ) -> None:
        if sensing not in ("full", "sensor"):
            raise ValueError(f"sensing={sensing!r} is invalid: must be 'full' or 'sensor'")
        self.sensing = sensing
        self.name = f"{sensing}-information" if sensing == "full" else "sensor-only"
        self.cruise = float(cruise)
        self.ramp_cruise = float(ramp_cruise)
        self.headway = float(headway)
        self.merge_headway = float(merge_headway)
        self.yield_window = float(yield_window)
        self.enough = 1.0  # [m] a gap margin beyond this is not preferred over a speed closer to ramp_cruise
        self.speed_weight = 0.05  # [1/(m/s)] (margin metres per m/s of deviation from ramp_cruise)

    def act(self, env: Any) -> np.ndarray:
        """Joint meta-action ``(N,)`` int64 for the current state of ``env`` (a CentralisedEnv or a scenario)."""
        sc = scenario_of(env)
        known = known_vehicles(sc, self.sensing)
        actions = np.full(sc.n_agents, ACTION_INDEX["IDLE"], dtype=np.int64)
        for i, v in enumerate(sc.controlled_vehicles):
            if sc.agent_alive[i]:
                actions[i] = self._agent_action(sc, i, v, known[i])
        return actions

    # ------------------------------------------------------------------ per agent
    def _agent_action(self, sc: Any, i: int, v: Any, k: Known) -> int:
        x, y = float(v.position[0]), float(v.position[1])
        vx = k.vel[:, 0] if k.pos.size else np.zeros(0)
        right = np.abs(k.pos[:, 1] - 4.0) < 2.5 if k.pos.size else np.zeros(0, bool)
        if y > 6.0:  # ramp or merge lane
            ramp = k.pos[:, 1] > 6.0 if k.pos.size else np.zeros(0, bool)
            follow = _follow_speed(x, v.speed, k.pos[ramp, 0], vx[ramp], 30.0, self.headway)
            return self._ramp_action(sc, v, x, k.pos[right, 0], vx[right], follow)
        lane = 0 if y < 2.0 else 1
        in_lane = (np.abs(k.pos[:, 1] - 4.0 * lane) < 2.5) if k.pos.size else np.zeros(0, bool)
        if lane == 1 and x < self.MERGE_X + 10.0 and self._should_yield(sc, v, x, k):
            left = np.abs(k.pos[:, 1]) < 2.5 if k.pos.size else np.zeros(0, bool)
            if _gap_margin(x, v.speed, k.pos[left, 0], vx[left], 2.0, self.headway) > 0:
                return ACTION_INDEX["LANE_LEFT"]
        return speed_action(v, _follow_speed(x, v.speed, k.pos[in_lane, 0], vx[in_lane], self.cruise, self.headway))

    def _should_yield(self, sc: Any, v: Any, x: float, k: Known) -> bool:
        """Whether an unmerged ramp agent that this agent knows will reach the merge zone near it."""
        for o in k.vehicles:
            if o not in sc.controlled_vehicles or o.position[1] <= 6.0:
                continue
            t = max(self.MERGE_X - o.position[0], 0.0) / max(o.speed, 1.0)
            if abs(x + v.speed * t - self.MERGE_X) < self.yield_window:
                return True
        return False

    def _ramp_action(self, sc: Any, v: Any, x: float, xs: np.ndarray, vs: np.ndarray, follow: float) -> int:
        """Ramp agent: merge now if the gap beside it stays safe for the lane change (about 1 s), else pick the
        set-point that leads into the safest gap: at the merge point while on the ramp, one step ahead in the merge
        lane (where a set-point is only allowed if the lane change can still finish before the obstacle)."""
        grid = v.target_speeds
        merge_end = float(sc.config.get("merge_end", 310.0))  # v0: the stock obstacle at x = 310 m
        last_x = merge_end - 3.5 - 0.8 * v.speed  # a lane change begun beyond this point ends in the obstacle
        in_merge_lane = v.lane_index == ("b", "c", 2)
        if in_merge_lane:
            if self._window_margin(x, v.speed, xs, vs, (0.0, 1.0), self.merge_headway) > 0:
                return ACTION_INDEX["LANE_LEFT"]
            if x + 0.5 * (v.speed + grid[0]) > last_x and self._window_margin(x, v.speed, xs, vs, (0.0, 1.0), 0.0) > -1.0:
                return ACTION_INDEX["LANE_LEFT"]  # last chance: a tight gap beats the obstacle
        allowed = grid[grid <= follow + 1e-9]
        if allowed.size == 0:
            allowed = grid[:1]
        best, best_score = float(allowed[0]), -np.inf
        for u in allowed:
            x1 = x + 0.5 * (v.speed + u)  # one step ahead (the set-point is reached within about 1 s)
            if in_merge_lane or x1 >= self.MERGE_X:
                margin = self._window_margin(x1, u, xs + vs, vs, (0.0, 1.0), self.merge_headway)
                if x1 + 0.8 * u > merge_end - 3.5:
                    margin -= 100.0  # too late to merge at the next step
            else:
                t = 1.0 + (self.MERGE_X - x1) / u
                margin = self._window_margin(self.MERGE_X, u, xs + vs * t, vs, (0.0, 1.0, 2.0), self.headway)
            score = min(margin, self.enough) - self.speed_weight * abs(u - self.ramp_cruise)
            if score > best_score:
                best, best_score = float(u), score
        return speed_action(v, best)

    @staticmethod
    def _window_margin(x: float, u: float, xs: np.ndarray, vs: np.ndarray, dts: tuple, headway: float) -> float:
        """Smallest gap margin beside a car at ``x`` (speed ``u``) at the times ``dts`` [s], constant speeds."""
        return min(_gap_margin(x + u * dt, u, xs + vs * dt, vs, 1.0, headway) for dt in dts)
