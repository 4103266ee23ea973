"""``fast_sim=True`` (fast road + fast vehicle classes) must simulate exactly what ``fast_sim=False`` (stock code) does.

Whole episodes of every TrustComm id, fixed seeds, random joint actions, resets and crashes included: every vehicle's
state, the observation dict, the reward, the flags and the info must be *bit*-identical step by step.
"""

from __future__ import annotations

import math
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from highway_env import utils
from highway_env.road.regulation import RegulatedRoad
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.controller import ControlledVehicle

import sb3_trustcomm.envs  # noqa: F401  (registers the ids)
from sb3_trustcomm.envs.actions import MDPVehicle7
from sb3_trustcomm.envs.fastsim import FastRegulatedRoad, FastRoad, FastRoadNetwork, is_accelerated
from sb3_trustcomm.envs.fastsim.vehicle import (
    FastIDMVehicle,
    FastIDMVehicleMixin,
    FastMDPVehicle7,
    clip_scalar,
    fast_variant,
    is_fast_vehicle,
)

ENV_IDS = ["TrustComm/Intersection-v0", "TrustComm/Intersection8-v0", "TrustComm/Highway-v0", "TrustComm/LaneMerge-v0"]
ENV_IDS += ["TrustComm/Intersection-v1", "TrustComm/Intersection8-v1", "TrustComm/LaneMerge-v1", "TrustComm/Highway-v1"]


def _bits(x):
    """A comparable, bit-exact view of a (nested) value: floats by ``float.hex`` (sign of zero, NaN payload class)."""
    if isinstance(x, (float, np.floating)):
        return ("f", type(x).__name__, float(x).hex())
    if isinstance(x, np.ndarray):
        return ("a", x.dtype.str, x.shape, x.tobytes())
    if isinstance(x, (list, tuple)):
        return tuple(_bits(v) for v in x)
    if isinstance(x, dict):
        return tuple(sorted((k, _bits(v)) for k, v in x.items()))
    if isinstance(x, (np.integer, np.bool_)):
        return ("i", type(x).__name__, int(x))
    return x


_VEHICLE_ATTRS = (
    "position",
    "heading",
    "speed",
    "lane_index",
    "target_lane_index",
    "target_speed",
    "speed_index",
    "crashed",
    "impact",
    "action",
    "timer",
    "route",
    "is_yielding",
    "yield_timer",
    "DELTA",
)


def _vehicle_state(v) -> tuple:
    return tuple(_bits(getattr(v, a, "<absent>")) for a in _VEHICLE_ATTRS)


def _env_state(env) -> tuple:
    sc = env.unwrapped.scenario
    return (
        tuple(_vehicle_state(v) for v in sc.road.vehicles),
        tuple(_vehicle_state(v) for v in sc.controlled_vehicles),
        len(sc.road.objects),
        _bits(sc.time),
    )


def _rollout(env_id: str, fast: bool, steps: int, seed: int):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gym.make(env_id, config={"fast_sim": fast})
    rng = np.random.default_rng(seed)
    trace, crashes, resets = [], 0, 0
    obs, info = env.reset(seed=seed)
    trace.append((_bits(obs), _bits(info), _env_state(env)))
    n = env.unwrapped.n_agents
    sc = env.unwrapped.scenario
    checked, seen = 0, False
    for _ in range(steps):
        action = rng.integers(7, size=n)
        seen = seen or any(isinstance(v, IDMVehicle) for v in sc.road.vehicles)
        obs, reward, terminated, truncated, info = env.step(action)
        trace.append((_bits(obs), _bits(reward), terminated, truncated, _bits(info), _env_state(env)))
        assert is_accelerated(sc.road) == fast
        assert all(is_fast_vehicle(v) == fast for v in sc.controlled_vehicles)
        # every traffic vehicle, spawned ones included, is built as the fast class from the start (no class swap)
        traffic = [v for v in sc.road.vehicles if isinstance(v, IDMVehicle)]
        assert all(is_fast_vehicle(v) == fast for v in traffic), [type(v).__name__ for v in traffic]
        checked += len(traffic)
        crashes += int(np.sum(info["crashed"]))
        if terminated or truncated:
            resets += 1
            obs, info = env.reset(seed=seed + 1000 * resets)
            trace.append((_bits(obs), _bits(info), _env_state(env)))
    env.close()
    # not vacuous wherever the scenario has traffic (Intersection-v1 has none by design)
    assert checked > 0 or not seen, f"{env_id}: no traffic vehicle was checked"
    return trace, crashes, resets


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_fast_sim_episodes_are_bit_identical(env_id: str) -> None:
    steps = 60
    stock, crashes, resets = _rollout(env_id, fast=False, steps=steps, seed=7)
    fast, _, _ = _rollout(env_id, fast=True, steps=steps, seed=7)
    assert len(fast) == len(stock)
    for k, (a, b) in enumerate(zip(stock, fast, strict=True)):
        assert a == b, f"first difference at trace entry {k}"
    assert resets >= 2  # several episodes, resets included
    assert crashes > 0  # the crash paths were exercised


_EDGE = [0.0, -0.0, 1.0, -1.0, 0.5, -0.5, math.pi / 4, -math.pi / 4, math.pi / 3, 6.0, -6.0, 10.0, 1e-300, -1e-300]
_EDGE += [math.nextafter(b, s) for b in (1.0, -1.0, math.pi / 3, 6.0) for s in (math.inf, -math.inf)]
_EDGE += [math.inf, -math.inf, math.nan]
_BOUNDS = [(-1, 1), (-1.0, 1.0), (0, 10), (0, 10.0), (-0.0, 1.0), (0.0, 1.0), (-1.0, -0.0), (-1.0, 0.0)]
_BOUNDS += [(-math.pi / 4, math.pi / 4), (-math.pi / 3, math.pi / 3), (-6.0, 6.0), (np.float64(0.0), np.float64(3.0))]


def test_clip_scalar_matches_np_clip() -> None:
    rng = np.random.default_rng(0)
    values = (
        _EDGE + list(rng.normal(0, 3, 500)) + [np.float64(v) for v in _EDGE] + [np.float64(v) for v in rng.normal(0, 3, 200)]
    )
    values += [0, 3, -2, 12, np.int64(4)]  # non-float operands: np.clip fallback, same type
    for x in values:
        for lo, hi in _BOUNDS:
            with np.errstate(invalid="ignore"):
                expected = np.clip(x, lo, hi)
            got = clip_scalar(x, lo, hi)
            assert type(got) is type(expected), (x, lo, hi)
            assert _bits(got) == _bits(expected), (x, lo, hi, got, expected)


def test_fast_classes_refuse_an_overridden_stock_method_and_stock_classes_stay_stock() -> None:
    """A fast class over a class that overrides a copied method cannot be defined (the copy would drop the override);
    a class without a fast class runs the stock code; the stock classes themselves are untouched."""

    class CustomIDM(IDMVehicle):
        def steering_control(self, target_lane_index):  # a user override the fast copy would drop
            return 0.123

    class CustomStep(IDMVehicle):
        def step(self, dt):
            super().step(dt)

    for custom, method in ((CustomIDM, "steering_control"), (CustomStep, "step")):
        with pytest.raises(TypeError, match=rf"{custom.__name__}\.{method} is not the stock"):

            class FastCustom(FastIDMVehicleMixin, custom):
                pass

        assert fast_variant(custom) is custom  # no fast class: stock code, exact
    assert fast_variant(IDMVehicle) is FastIDMVehicle and fast_variant(FastIDMVehicle) is FastIDMVehicle
    assert fast_variant(MDPVehicle7) is FastMDPVehicle7
    road = Road(network=RoadNetwork.straight_road_network(2))
    assert type(IDMVehicle(road, [0.0, 0.0])) is IDMVehicle
    assert IDMVehicle.act.__module__ == "highway_env.vehicle.behavior"
    assert ControlledVehicle.steering_control.__module__ == "highway_env.vehicle.controller"


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_scenarios_build_the_fast_classes_only_with_fast_sim(env_id: str) -> None:
    """``fast_sim=True``: the road, its network, every agent and every traffic car (spawned ones included) are instances
    of the static fast classes; ``fast_sim=False``: of the stock classes exactly. Every object points at its road."""
    for fast in (False, True):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            env = gym.make(env_id, config={"fast_sim": fast})
        env.reset(seed=1)
        sc = env.unwrapped.scenario
        rng = np.random.default_rng(1)
        configured = utils.class_from_path(sc.config["other_vehicles_type"])
        for _ in range(6):
            road = sc.road
            regulated = isinstance(road, RegulatedRoad)
            traffic = [v for v in road.vehicles if v not in sc.controlled_vehicles]
            if fast:
                assert type(road) is (FastRegulatedRoad if regulated else FastRoad)
                assert type(road.network) is FastRoadNetwork
                assert all(type(v) is FastMDPVehicle7 for v in sc.controlled_vehicles)
                assert sc.traffic_class()._tc_stock is configured
                assert all(type(v) is sc.traffic_class() for v in traffic), [type(v).__name__ for v in traffic]
            else:
                assert type(road) is (RegulatedRoad if regulated else Road)
                assert type(road.network) is RoadNetwork
                assert all(type(v) is MDPVehicle7 for v in sc.controlled_vehicles)
                assert all(type(v) is configured for v in traffic)
            assert regulated == env_id.startswith("TrustComm/Intersection")
            assert all(obj.road is road for obj in (*road.vehicles, *road.objects))
            _, _, terminated, truncated, _ = env.step(rng.integers(7, size=sc.n_agents))
            if terminated or truncated:
                env.reset(seed=2)
        clone = pickle.loads(pickle.dumps(sc.road))  # static classes pickle by name (the old run-time classes did not)
        assert type(clone) is type(sc.road) and type(clone.network) is type(sc.road.network)
        assert [type(v) for v in clone.vehicles] == [type(v) for v in sc.road.vehicles]
        env.close()


def _dense_highway_rollout(fast: bool, steps: int, seed: int):
    """Dense 4-lane highway, random (lane-changing) joint actions: many neighbour queries and MOBIL lane changes."""
    config = {"fast_sim": fast, "lanes_count": 4, "vehicles_count": 30, "vehicles_density": 2.0, "duration": 200.0}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gym.make("TrustComm/Highway-v0", config=config)
    rng = np.random.default_rng(seed)
    sc = env.unwrapped.scenario
    obs, info = env.reset(seed=seed)
    trace, lane_changes = [(_bits(obs), _env_state(env))], 0
    lanes = {id(v): v.lane_index for v in sc.road.vehicles}
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(rng.integers(7, size=env.unwrapped.n_agents))
        trace.append((_bits(obs), _bits(reward), terminated, truncated, _bits(info), _env_state(env)))
        for v in sc.road.vehicles:
            lane_changes += int(id(v) in lanes and lanes[id(v)][2] != v.lane_index[2])
        lanes = {id(v): v.lane_index for v in sc.road.vehicles}
        if terminated or truncated:
            obs, info = env.reset(seed=seed + 1)
            trace.append((_bits(obs), _env_state(env)))
            lanes = {id(v): v.lane_index for v in sc.road.vehicles}
    env.close()
    return trace, lane_changes


def test_dense_highway_with_lane_changes_is_bit_identical() -> None:
    stock, lane_changes = _dense_highway_rollout(fast=False, steps=80, seed=3)
    fast, _ = _dense_highway_rollout(fast=True, steps=80, seed=3)
    assert len(fast) == len(stock)
    for k, (a, b) in enumerate(zip(stock, fast, strict=True)):
        assert a == b, f"first difference at trace entry {k}"
    assert lane_changes >= 20, lane_changes  # the MOBIL / target-lane neighbour paths were exercised


def test_kinematic_step_is_bit_identical_to_stock() -> None:
    """The fast ``Vehicle.step`` (of MDPVehicle7) / ``IDMVehicle.step`` vs stock on random states: extreme steering and
    speeds, crashed vehicles, impacts, signed zeros, float32 / int positions (stock array path)."""
    road = Road(network=RoadNetwork.straight_road_network(3))
    rng = np.random.default_rng(11)
    for n in range(3000):
        cls = (IDMVehicle, MDPVehicle7)[n % 2]
        position = rng.uniform(-1e3, 1e3, 2)
        if n % 50 == 0:
            position = position.astype(np.float32)
        elif n % 50 == 1:
            position = np.array([0.0, -0.0])
        speed = float(rng.choice([0.0, -0.0, rng.uniform(-50, 50)]))
        heading = float(rng.uniform(-10, 10))
        v = cls(road, position.copy(), heading=heading, speed=speed)
        fast = fast_variant(cls)(road, position.copy(), heading=heading, speed=speed)
        assert is_fast_vehicle(fast) and type(fast).step is not cls.step
        steering = float(rng.choice([0.0, -0.0, rng.uniform(-1.6, 1.6), np.pi / 2]))
        v.action = {"steering": steering, "acceleration": float(rng.uniform(-10, 10))}
        v.crashed = bool(rng.random() < 0.1)
        if rng.random() < 0.1:
            v.impact = rng.uniform(-1, 1, 2)
        fast.action, fast.crashed, fast.impact = dict(v.action), v.crashed, None if v.impact is None else v.impact.copy()
        assert _vehicle_state(fast) == _vehicle_state(v), n
        dt = float(rng.choice([0.2, 1 / 15, 0.05]))
        v.step(dt)
        fast.step(dt)
        assert type(fast.position) is type(v.position) and fast.position.dtype == v.position.dtype
        assert _vehicle_state(fast) == _vehicle_state(v), n


def test_trusted_act_tables_only_for_state_preserving_acts(monkeypatch) -> None:
    from sb3_trustcomm.envs.fastsim.state import road_state
    from sb3_trustcomm.envs.fastsim.vehicle import act_keeps_road_state

    network = RoadNetwork.straight_road_network(3, speed_limit=30, net=FastRoadNetwork())
    road = FastRoad(network=network, np_random=np.random.default_rng(0))
    lane = road.network.get_lane(("0", "1", 1))
    for k in range(4):
        road.vehicles.append(FastIDMVehicle(road, lane.position(20.0 * k, 0.0), lane.heading_at(0.0), 25.0))
    road.act()
    assert act_keeps_road_state(road.vehicles) and road_state(road).trusted is None  # cleared after the loop
    assert not act_keeps_road_state([*road.vehicles, IDMVehicle(road, lane.position(90.0, 0.0))])  # stock: no trust

    class Moving(FastIDMVehicle):  # an act that moves a vehicle: the tables must be re-validated inside the loop
        def act(self, action=None):
            road.vehicles[-1].position[0] += 1.0
            super().act(action)

    mover = Moving(road, lane.position(100.0, 0.0), lane.heading_at(0.0), 25.0)
    road.vehicles.append(mover)
    assert not act_keeps_road_state([*road.vehicles[:-1], mover])
    seen = []
    original = FastIDMVehicle.act

    def spy(self, action=None):
        seen.append(road_state(road).trusted)
        original(self, action)

    # the per-class decision was taken when FastIDMVehicle was defined: the spy does not change it
    monkeypatch.setattr(FastIDMVehicle, "act", spy)
    road.act()
    assert seen and all(s is None for s in seen)
    road.vehicles.remove(mover)
    seen.clear()
    road.act()
    assert len(seen) == 4 and all(s is not None for s in seen)


def test_a_changed_upstream_method_is_refused_with_the_version(monkeypatch) -> None:
    """The fast paths copy highway-env 1.12 bodies: a highway-env whose copied methods changed is refused, loudly."""
    import highway_env

    from sb3_trustcomm.envs.fastsim import UpstreamChangedError, check_upstream, upstream

    check_upstream.cache_clear()
    check_upstream()  # the installed highway-env has the recorded bodies
    assert all(upstream.fingerprint(name) != "missing" for name in upstream.STOCK_FINGERPRINTS)
    changed = "highway_env.vehicle.behavior.IDMVehicle.act"
    monkeypatch.setitem(upstream.STOCK_FINGERPRINTS, changed, "0" * 16)
    check_upstream.cache_clear()
    try:
        with pytest.raises(UpstreamChangedError, match=rf"highway-env {highway_env.__version__}: 1 stock .*{changed}"):
            gym.make("TrustComm/Intersection-v0")
        env = gym.make("TrustComm/Intersection-v0", config={"fast_sim": False})  # the stock code still runs
        env.reset(seed=0)
        env.close()
    finally:
        monkeypatch.undo()
        check_upstream.cache_clear()


@pytest.mark.parametrize("env_id", ["TrustComm/Intersection-v0", "TrustComm/Highway-v0"])
def test_one_state_slot_per_highway_env_object(env_id: str) -> None:
    """The fast paths keep their state in one ``_fastsim`` slot per road / network / lane, nothing else."""
    from sb3_trustcomm.envs.fastsim.state import SLOT, NetworkState, RoadState

    env = gym.make(env_id)
    env.reset(seed=0)
    env.action_space.seed(0)  # a fixed action sequence: unseeded samples could end the episode (ResetNeeded)
    for _ in range(5):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            break
    road = env.unwrapped.scenario.road
    lanes = [lane for to in road.network.graph.values() for ls in to.values() for lane in ls]
    for obj in [road, road.network, *lanes, *road.vehicles]:
        ours = [k for k in vars(obj) if k.startswith(("_tc", "tc_", SLOT))]
        assert ours in ([], [SLOT]), (type(obj).__name__, ours)
    assert isinstance(vars(road)[SLOT], RoadState) and isinstance(vars(road.network)[SLOT], NetworkState)
    env.close()
