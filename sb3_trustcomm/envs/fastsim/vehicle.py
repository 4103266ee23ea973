"""Fast, exact replacements for highway-env's hot *vehicle* code paths (the per-vehicle, per-frame controllers).

A profile of a fast road (:mod:`sb3_trustcomm.envs.fastsim.roads`) is dominated by the vehicle controllers, and in
them by ``np.clip`` on Python / numpy *scalars*: ~4.5 us per call through numpy's Python-level dispatch
(``fromnumeric.clip -> _wrapfunc -> _wrapit -> _methods._clip``), 7-8 calls per IDM vehicle per frame.

The fast vehicle classes are ordinary subclasses, ``class FastX(FastXMixin, X)``, that the scenarios build instead of
``X`` when ``fast_sim`` is on: :class:`FastMDPVehicle7` (agents), :class:`FastIDMVehicle` here, one per private traffic
class next to it in its scenario module (``FastHighwayIDMVehicle``, ...); :func:`fast_variant` maps ``X`` to its fast
class. The mixins' methods are line-by-line copies of the stock methods with only one change: scalar
``np.clip(x, lo, hi)`` becomes :func:`clip_scalar`, which returns the same ``np.float64`` value (same NaN / tie /
signed-zero semantics, checked against ``np.clip`` in ``tests/test_fast_vehicle.py``) without the dispatch. Every other
operation, including every transcendental ufunc (``np.arcsin``, ``np.arctan``, ``np.tan``, ``np.power``), is the stock
call on the stock operand types, so the floats are bit-identical by construction, not by luck of the libm
(``math.sin`` vs ``np.sin`` may differ by an ulp, e.g. with numpy's SIMD/SVML loops, so they are never swapped).

One more exact saving: ``follow_road`` and ``steering_control`` both compute ``local_coordinates(position)`` on the
target lane; when the target lane is unchanged in between, the second call reuses the first result (a pure function of
the same lane and the same position array, so the same floats).

``Vehicle.step`` (and ``IDMVehicle.step``) keeps every stock numpy call on scalars (``np.tan``, ``np.arctan``,
``np.cos``, ``np.sin``) and performs the 2-vector update ``position += speed * [cos, sin] * dt`` on the two coordinates
with the same IEEE operations in the same order, in place (:func:`_kinematic_step`).

A fast class can only be defined over a class that still uses the stock implementations its mixin copies
(:class:`FastVehicleMixin` checks it at class definition); a class without a fast class runs the stock code. Nothing in
highway-env is patched globally and no object changes class.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from highway_env import utils
from highway_env.road.lane import AbstractLane
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.controller import ControlledVehicle, MDPVehicle
from highway_env.vehicle.kinematics import Vehicle
from highway_env.vehicle.objects import RoadObject

from sb3_trustcomm.envs.actions import _SPEED_STEPS, MDPVehicle7
from sb3_trustcomm.envs.fastsim.coords import coords_memo, local_coordinates
from sb3_trustcomm.envs.fastsim.upstream import check_upstream

__all__ = [
    "FastIDMVehicle",
    "FastIDMVehicleMixin",
    "FastMDPVehicle7",
    "FastMDPVehicle7Mixin",
    "FastVehicleMixin",
    "act_keeps_road_state",
    "clip_scalar",
    "fast_variant",
    "is_fast_vehicle",
]

_F64 = np.float64
_FLOATS = (float, np.float64)
_BOUNDS = (int, float, np.float64)


def clip_scalar(x: Any, lo: Any, hi: Any) -> Any:
    """``np.clip(x, lo, hi)`` for a scalar, without numpy's dispatch overhead; same value and type.

    Fast path for a Python / numpy float ``x`` with int / float bounds (``np.clip`` then returns ``np.float64``):
    NaN propagates; a tie with a bound returns ``x`` itself (numpy keeps ``x`` on equality, which matters for signed
    zeros); otherwise the violated bound, lower first (``min(max(x, lo), hi)``). Any other operand type goes to
    ``np.clip`` itself.
    """
    if type(x) in _FLOATS and type(lo) in _BOUNDS and type(hi) in _BOUNDS:
        if x != x:  # NaN
            return _F64(x)
        if x < lo:
            x = lo
        if x > hi:
            x = hi
        return _F64(x)
    return np.clip(x, lo, hi)


# --------------------------------------------------------------------------------------------------------------------
# Stock copies (highway-env 1.x), with np.clip on scalars -> clip_scalar
# --------------------------------------------------------------------------------------------------------------------


def _steering_control(self: Any, target_lane_index: Any) -> float:
    """``ControlledVehicle.steering_control`` (stock operations, scalar clips through :func:`clip_scalar`)."""
    network = self.road.network
    target_lane = network.get_lane(target_lane_index)
    return _steer(self, target_lane, local_coordinates(coords_memo(network), target_lane, self.position))


def _steer(self: Any, target_lane: Any, lane_coords: tuple[float, float]) -> float:
    """The body of ``steering_control`` after ``lane_coords = target_lane.local_coordinates(self.position)``."""
    lane_next_coords = lane_coords[0] + self.speed * self.TAU_PURSUIT
    lane_future_heading = target_lane.heading_at(lane_next_coords)

    # Lateral position control
    lateral_speed_command = -self.KP_LATERAL * lane_coords[1]
    # Lateral speed to heading
    heading_command = np.arcsin(clip_scalar(lateral_speed_command / utils.not_zero(self.speed), -1, 1))
    heading_ref = lane_future_heading + clip_scalar(heading_command, -np.pi / 4, np.pi / 4)
    # Heading control
    heading_rate_command = self.KP_HEADING * utils.wrap_to_pi(heading_ref - self.heading)
    # Heading rate to steering angle
    slip_angle = np.arcsin(clip_scalar(self.LENGTH / 2 / utils.not_zero(self.speed) * heading_rate_command, -1, 1))
    steering_angle = np.arctan(2 * np.tan(slip_angle))
    steering_angle = clip_scalar(steering_angle, -self.MAX_STEERING_ANGLE, self.MAX_STEERING_ANGLE)
    return float(steering_angle)


def _follow_road(self: Any) -> tuple[Any, Any]:
    """``ControlledVehicle.follow_road``; also returns ``(lane, lane.local_coordinates(self.position))`` of the target
    lane when they were computed and the target lane did not change (else ``(None, None)``), for :func:`_steering`."""
    network = self.road.network
    lane = network.get_lane(self.target_lane_index)
    if type(lane).after_end is not AbstractLane.after_end:
        if lane.after_end(self.position):
            self.target_lane_index = network.next_lane(
                self.target_lane_index, route=self.route, position=self.position, np_random=self.road.np_random
            )
        return None, None
    # stock after_end(position): longitudinal is None -> computed (memoised, same floats)
    coords = local_coordinates(coords_memo(network), lane, self.position)
    if coords[0] > lane.length - lane.VEHICLE_LENGTH / 2:
        self.target_lane_index = network.next_lane(
            self.target_lane_index, route=self.route, position=self.position, np_random=self.road.np_random
        )
        return None, None
    return lane, coords


def _steering(self: Any, lane: Any, coords: Any) -> float:
    """``self.steering_control(self.target_lane_index)``, reusing ``coords`` when ``lane`` is still the target lane
    (``local_coordinates`` is a pure function of the lane and the unchanged position: same floats)."""
    if lane is not None and type(self).steering_control is _steering_control:
        target_lane = self.road.network.get_lane(self.target_lane_index)
        if target_lane is lane:
            return _steer(self, target_lane, coords)
    return self.steering_control(self.target_lane_index)


def _controlled_act(self: Any, action: Any = None) -> None:
    """``ControlledVehicle.act`` followed by its ``super().act`` = ``Vehicle.act`` (valid for the MDPVehicle chain)."""
    if type(self).follow_road is ControlledVehicle.follow_road:
        lane, coords = _follow_road(self)
    else:
        self.follow_road()
        lane, coords = None, None
    if action == "FASTER":
        self.target_speed += self.DELTA_SPEED
    elif action == "SLOWER":
        self.target_speed -= self.DELTA_SPEED
    elif action == "LANE_RIGHT":
        _from, _to, _id = self.target_lane_index
        target_lane_index = (_from, _to, np.clip(_id + 1, 0, len(self.road.network.graph[_from][_to]) - 1))
        if self.road.network.get_lane(target_lane_index).is_reachable_from(self.position):
            self.target_lane_index = target_lane_index
    elif action == "LANE_LEFT":
        _from, _to, _id = self.target_lane_index
        target_lane_index = (_from, _to, np.clip(_id - 1, 0, len(self.road.network.graph[_from][_to]) - 1))
        if self.road.network.get_lane(target_lane_index).is_reachable_from(self.position):
            self.target_lane_index = target_lane_index

    action = {
        "steering": _steering(self, lane, coords),
        "acceleration": self.speed_control(self.target_speed),
    }
    action["steering"] = clip_scalar(action["steering"], -self.MAX_STEERING_ANGLE, self.MAX_STEERING_ANGLE)
    Vehicle.act(self, action)


def _mdp7_act(self: Any, action: Any = None) -> None:
    """``MDPVehicle7.act`` -> ``MDPVehicle.act`` -> ``ControlledVehicle.act``, flattened (stock operations)."""
    step = _SPEED_STEPS.get(action) if isinstance(action, str) else None
    if step is None:  # MDPVehicle.act
        if action == "FASTER":
            self.speed_index = self.speed_to_index(self.speed) + 1
        elif action == "SLOWER":
            self.speed_index = self.speed_to_index(self.speed) - 1
        else:
            _controlled_act(self, action)
            return
        self.speed_index = int(np.clip(self.speed_index, 0, self.target_speeds.size - 1))
        self.target_speed = self.index_to_speed(self.speed_index)
        _controlled_act(self, None)
        return
    self.speed_index = int(np.clip(self.speed_to_index(self.speed) + step, 0, self.target_speeds.size - 1))
    self.target_speed = self.index_to_speed(self.speed_index)
    _controlled_act(self, None)


def _idm_act(self: Any, action: Any = None) -> None:
    """``IDMVehicle.act`` (stock operations, scalar clips through :func:`clip_scalar`)."""
    if self.crashed:
        return
    action = {}
    # Lateral: MOBIL
    if type(self).follow_road is ControlledVehicle.follow_road:
        lane, coords = _follow_road(self)
    else:
        self.follow_road()
        lane, coords = None, None
    if self.enable_lane_change:
        self.change_lane_policy()
    action["steering"] = _steering(self, lane, coords)
    action["steering"] = clip_scalar(action["steering"], -self.MAX_STEERING_ANGLE, self.MAX_STEERING_ANGLE)

    # Longitudinal: IDM
    front_vehicle, rear_vehicle = self.road.neighbour_vehicles(self, self.lane_index)
    action["acceleration"] = self.acceleration(ego_vehicle=self, front_vehicle=front_vehicle, rear_vehicle=rear_vehicle)
    # When changing lane, check both current and target lanes
    if self.lane_index != self.target_lane_index:
        front_vehicle, rear_vehicle = self.road.neighbour_vehicles(self, self.target_lane_index)
        target_idm_acceleration = self.acceleration(ego_vehicle=self, front_vehicle=front_vehicle, rear_vehicle=rear_vehicle)
        action["acceleration"] = min(action["acceleration"], target_idm_acceleration)
    action["acceleration"] = clip_scalar(action["acceleration"], -self.ACC_MAX, self.ACC_MAX)
    # Skip ControlledVehicle.act(), or the command will be overridden.
    Vehicle.act(self, action)


def _idm_acceleration(self: Any, ego_vehicle: Any, front_vehicle: Any = None, rear_vehicle: Any = None) -> Any:
    """``IDMVehicle.acceleration`` (stock operations, the target-speed clip through :func:`clip_scalar`)."""
    if not ego_vehicle or not isinstance(ego_vehicle, Vehicle):
        return 0
    ego_target_speed = getattr(ego_vehicle, "target_speed", 0)
    if ego_vehicle.lane and ego_vehicle.lane.speed_limit is not None:
        ego_target_speed = clip_scalar(ego_target_speed, 0, ego_vehicle.lane.speed_limit)
    acceleration = self.COMFORT_ACC_MAX * (
        1 - np.power(max(ego_vehicle.speed, 0) / abs(utils.not_zero(ego_target_speed)), self.DELTA)
    )

    if front_vehicle:
        d = _lane_distance_to(ego_vehicle, front_vehicle)
        acceleration -= self.COMFORT_ACC_MAX * np.power(self.desired_gap(ego_vehicle, front_vehicle) / utils.not_zero(d), 2)
    return acceleration


def _lane_distance_to(ego: Any, other: Any) -> Any:
    """``ego.lane_distance_to(other)`` (stock ``RoadObject.lane_distance_to`` with the memoised, same-float
    ``local_coordinates`` of :mod:`sb3_trustcomm.envs.fastsim.coords`; an overriding class keeps its own method)."""
    road = ego.road
    if type(ego).lane_distance_to is not RoadObject.lane_distance_to or road is None:
        return ego.lane_distance_to(other)
    if not other:
        return np.nan
    lane = ego.lane
    memo = coords_memo(road.network)
    return local_coordinates(memo, lane, other.position)[0] - local_coordinates(memo, lane, ego.position)[0]


_F64_DTYPE = np.dtype(np.float64)
_SHAPE2 = (2,)


def _kinematic_step(self: Any, dt: float) -> None:
    """``Vehicle.step`` (stock operations), with the 2-vector arithmetic done on the two scalars.

    Stock: ``v = speed * np.array([cos(heading + beta), sin(heading + beta)])`` then ``position += v * dt``: element-wise
    IEEE double products and sums, i.e. ``position[i] + (speed * trig_i) * dt`` per coordinate, which is what we
    compute (the trigonometric functions are the stock numpy calls on the same scalars) and write back into the same
    array object (in place, like ``+=``). Positions that are not float64 2-vectors take the stock array code.
    """
    self.clip_actions()
    delta_f = self.action["steering"]
    beta = np.arctan(1 / 2 * np.tan(delta_f))
    position = self.position
    speed = self.speed
    if type(position) is np.ndarray and position.dtype is _F64_DTYPE and position.shape == _SHAPE2:
        angle = self.heading + beta
        x, y = position.tolist()
        position[0] = x + (speed * np.cos(angle)) * dt
        position[1] = y + (speed * np.sin(angle)) * dt
    else:
        v = speed * np.array([np.cos(self.heading + beta), np.sin(self.heading + beta)])
        self.position += v * dt
    if self.impact is not None:
        self.position += self.impact
        self.crashed = True
        self.impact = None
    self.heading += self.speed * np.sin(beta) / (self.LENGTH / 2) * dt
    self.speed += self.action["acceleration"] * dt
    self.on_state_update()


def _idm_step(self: Any, dt: float) -> None:
    """``IDMVehicle.step``: timer, then ``Vehicle.step`` (:func:`_kinematic_step`)."""
    self.timer += dt
    _kinematic_step(self, dt)


# --------------------------------------------------------------------------------------------------------------------
# The fast vehicle classes
# --------------------------------------------------------------------------------------------------------------------


def _defining(cls: type, name: str) -> tuple[type, ...]:
    """The classes of ``cls.__mro__`` that define ``name`` themselves, in MRO (= ``super()``) order."""
    return tuple(c for c in cls.__mro__ if name in c.__dict__)


def _stock_helpers(cls: type) -> bool:
    """Whether every method (and property) our fast ``act`` copies call on ``cls`` is the stock / fast one we read."""
    checks = [
        cls.follow_road is ControlledVehicle.follow_road,
        cls.steering_control is _steering_control,
        cls.speed_control is ControlledVehicle.speed_control,
        cls.lane_distance_to is RoadObject.lane_distance_to,
        cls.direction is RoadObject.direction,
        cls.velocity in (Vehicle.velocity, RoadObject.velocity),
    ]
    if issubclass(cls, IDMVehicle):
        checks += [
            cls.change_lane_policy is IDMVehicle.change_lane_policy,
            cls.mobil is IDMVehicle.mobil,
            cls.acceleration is _idm_acceleration,
            cls.desired_gap is IDMVehicle.desired_gap,
        ]
    if issubclass(cls, MDPVehicle):
        checks += [cls.speed_to_index is MDPVehicle.speed_to_index, cls.index_to_speed is MDPVehicle.index_to_speed]
    return all(checks)


class FastVehicleMixin:
    """Base of the fast vehicle mixins; a fast class is an ordinary subclass ``class FastX(FastXMixin, X)``.

    Each mixin lists what it replaces in ``_tc_replaces``: method name -> the classes that must define that name first
    in the MRO of the stock class ``X`` (e.g. ``"step": (IDMVehicle, Vehicle)``: ``IDMVehicle.step``, whose
    ``super().step`` is ``Vehicle.step``), i.e. the stock code its copy reproduces. When a fast class is *defined*,
    :meth:`__init_subclass__` checks that and raises ``TypeError`` naming the method otherwise (a copy would silently
    drop an override of ``X``); it also records, for every (sub)class, whether its ``act`` keeps the road state
    (:func:`act_keeps_road_state`). Constructing a fast vehicle first runs the upstream guard
    (:func:`~sb3_trustcomm.envs.fastsim.upstream.check_upstream`, cached).
    """

    _tc_replaces: ClassVar[dict[str, tuple[type, ...]]] = {}
    _tc_stock: ClassVar[type | None] = None  # the stock class X of ``class FastX(FastXMixin, X)``
    _tc_keeps_road_state: ClassVar[bool] = False

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        stock = [base for base in cls.__bases__ if not issubclass(base, FastVehicleMixin)]
        if stock and issubclass(stock[0], Vehicle):
            replaces: dict[str, tuple[type, ...]] = {}
            for mixin in reversed(cls.__mro__):
                replaces.update(mixin.__dict__.get("_tc_replaces", {}))
            for name, chain in replaces.items():
                if _defining(stock[0], name)[: len(chain)] != chain:
                    raise TypeError(
                        f"{cls.__name__}: {stock[0].__qualname__}.{name} is not the stock "
                        f"{'.'.join(c.__name__ for c in chain[:1])}.{name} that the fast copy reproduces; "
                        f"use {stock[0].__name__} itself (stock code) or a fast mixin without {name!r}"
                    )
            cls._tc_stock = stock[0]
        cls._tc_keeps_road_state = (
            issubclass(cls, ControlledVehicle) and cls.act in (_idm_act, _controlled_act, _mdp7_act) and _stock_helpers(cls)
        )

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        check_upstream()
        super().__init__(*args, **kwargs)


class FastIDMVehicleMixin(FastVehicleMixin):
    """IDM traffic: fast ``act`` (MOBIL + IDM), ``acceleration``, ``steering_control`` and ``step``."""

    _tc_replaces: ClassVar[dict[str, tuple[type, ...]]] = {
        "steering_control": (ControlledVehicle,),
        "act": (IDMVehicle,),
        "acceleration": (IDMVehicle,),
        "step": (IDMVehicle, Vehicle),
    }
    steering_control = _steering_control
    act = _idm_act
    acceleration = _idm_acceleration
    step = _idm_step


class FastMDPVehicle7Mixin(FastVehicleMixin):
    """The agents' :class:`MDPVehicle7`: fast ``act`` (the whole meta-action chain), ``steering_control`` and ``step``."""

    _tc_replaces: ClassVar[dict[str, tuple[type, ...]]] = {
        "steering_control": (ControlledVehicle,),
        "act": (MDPVehicle7, MDPVehicle, ControlledVehicle, Vehicle),
        "step": (Vehicle,),
    }
    steering_control = _steering_control
    act = _mdp7_act
    step = _kinematic_step


class FastIDMVehicle(FastIDMVehicleMixin, IDMVehicle):
    """Stock :class:`IDMVehicle` on the fast controllers."""


class FastMDPVehicle7(FastMDPVehicle7Mixin, MDPVehicle7):
    """The agents' :class:`MDPVehicle7` on the fast controllers (``fast_sim=True``)."""


def fast_variant(cls: type) -> type:
    """The fast class to build instead of vehicle class ``cls``: ``cls`` itself when it is a fast class, else the
    ``class FastX(Fast...Mixin, X)`` defined for ``cls = X`` (one of ``cls.__subclasses__()``), else ``cls`` (no fast
    class defined: the stock code runs, exact but not accelerated)."""
    if issubclass(cls, FastVehicleMixin):
        return cls
    for sub in cls.__subclasses__():
        if sub.__dict__.get("_tc_stock") is cls:
            return sub
    return cls


def act_keeps_road_state(vehicles: list[Any]) -> bool:
    """True when every vehicle's ``act`` is one of our fast copies (:func:`_idm_act`, :func:`_controlled_act`,
    :func:`_mdp7_act`) over stock helpers: those only read positions, the road's vehicle / object lists and classes, and
    write actions, target lanes / speeds and timers, so the road's neighbour tables stay valid through a whole
    ``Road.act`` loop (:meth:`sb3_trustcomm.envs.fastsim.roads.FastRoad.act`). Decided per class when it is defined."""
    for vehicle in vehicles:
        if not getattr(vehicle.__class__, "_tc_keeps_road_state", False):
            return False
    return True


def is_fast_vehicle(vehicle: Any) -> bool:
    """Whether ``vehicle`` is an instance of a fast vehicle class."""
    return isinstance(vehicle, FastVehicleMixin)
