"""The fast road classes must not change the simulation: same lanes, same rules, same trajectories as stock highway-env.

Road networks come from stock env ids (``intersection-v0``, ``highway-fast-v0``, ``merge-v0``) so that these tests do not
depend on the project's scenario classes.
"""

from __future__ import annotations

import copy
import warnings

import gymnasium as gym
import highway_env  # noqa: F401  (registers the stock ids)
import numpy as np
import pytest
from highway_env.road.lane import StraightLane
from highway_env.road.regulation import RegulatedRoad
from highway_env.road.road import Road, RoadNetwork

from sb3_trustcomm.envs.fastsim import FastRegulatedRoad, FastRoad, FastRoadNetwork, fast_road_from, is_accelerated
from sb3_trustcomm.envs.fastsim.state import network_state

STOCK_IDS = ["intersection-v0", "highway-fast-v0", "merge-v0"]

MULTI_AGENT_CONFIG = {
    "controlled_vehicles": 4,
    "observation": {"type": "MultiAgentObservation", "observation_config": {"type": "Kinematics"}},
    "action": {
        "type": "MultiAgentAction",
        "action_config": {"type": "DiscreteMetaAction", "lateral": False, "longitudinal": True},
    },
}


def _stock_env(env_id: str, config: dict | None = None, fast: bool = False):
    """An unwrapped stock env; with ``fast`` its road is rebuilt on the fast classes right after creation, every reset."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gym.make(env_id, config=config or {}).unwrapped
    if fast:
        name = "_make_road" if hasattr(env, "_make_road") else "_create_road"
        build = getattr(env, name)

        def build_fast(*args, **kwargs):
            build(*args, **kwargs)
            env.road = fast_road_from(env.road)

        setattr(env, name, build_fast)  # instance attribute: this env only
    return env


def _queries(network: RoadNetwork, rng: np.random.Generator, n: int) -> list[tuple[np.ndarray, float | None]]:
    """Random positions near lanes, uniform over the map, and exactly on lane ends (ties), with random headings."""
    lanes = network.lanes_list()
    ends = np.array([p for lane in lanes for p in (lane.position(0, 0), lane.position(lane.length, 0))])
    lo, hi = ends.min(0) - 20, ends.max(0) + 20
    hi[0] = min(hi[0], lo[0] + 800)  # highway lanes are 10 km long; vehicles stay near the start
    queries: list[tuple[np.ndarray, float | None]] = []
    for k in range(n):
        lane = lanes[rng.integers(len(lanes))]
        heading = float(rng.uniform(-7, 7)) if k % 4 else lane.heading_at(0.0) + float(rng.normal(0, 0.3))
        if k % 3 == 0:
            position = rng.uniform(lo, hi)
        else:
            s = float(rng.uniform(-10, min(lane.length, 800) + 10))
            position = lane.position(s, float(rng.normal(0, 3)))
        queries.append((np.asarray(position, dtype=float), None if k % 17 == 0 else heading))
    for lane in lanes:  # lane junctions: several lanes at (nearly) equal distance
        for s in (0.0, min(lane.length, 800)):
            queries.append((lane.position(s, 0.0), lane.heading_at(s)))
            queries.append((lane.position(s, 0.0), None))
    return queries


@pytest.mark.parametrize("env_id", STOCK_IDS)
def test_lane_lookup_matches_stock(env_id: str) -> None:
    env = _stock_env(env_id)
    env.reset(seed=0)
    network = env.road.network
    queries = _queries(network, np.random.default_rng(1), 6000)
    expected = [RoadNetwork.get_closest_lane_index(network, p, h) for p, h in queries]
    network = fast_road_from(env.road).network
    assert type(network) is FastRoadNetwork
    got = [network.get_closest_lane_index(p, h) for p, h in queries]
    mismatches = [(q, e, g) for q, e, g in zip(queries, expected, got, strict=True) if e != g]
    assert not mismatches, mismatches[:5]
    # a second pass hits the cached grid cells and must give the same answers
    assert [network.get_closest_lane_index(p, h) for p, h in queries[:500]] == expected[:500]


def test_lane_lookup_non_finite_follows_stock() -> None:
    env = _stock_env("intersection-v0")
    env.reset(seed=0)
    network = fast_road_from(env.road).network
    for position, heading in [(np.array([np.nan, 0.0]), 0.0), (np.array([1.0, np.inf]), 0.0), (np.array([1.0, 2.0]), np.nan)]:
        with np.errstate(invalid="ignore"):
            expected = RoadNetwork.get_closest_lane_index(network, position, heading)
            assert network.get_closest_lane_index(position, heading) == expected


def test_add_lane_keeps_lookup_exact() -> None:
    env = _stock_env("highway-fast-v0")
    env.reset(seed=0)
    network = fast_road_from(env.road).network
    network.add_lane("x", "y", StraightLane([0.0, 50.0], [100.0, 50.0]))
    for position in ([50.0, 49.0], [50.0, 8.0], [-30.0, 30.0]):
        p = np.array(position)
        assert network.get_closest_lane_index(p, 0.0) == RoadNetwork.get_closest_lane_index(network, p, 0.0)
    assert network.get_closest_lane_index(np.array([50.0, 49.0]), 0.0) == ("x", "y", 0)


def _vehicle_states(env) -> list[tuple]:
    return [
        (tuple(v.position), v.heading, v.speed, v.lane_index, v.crashed, getattr(v, "target_speed", None))
        for v in env.road.vehicles
    ]


def _rollout(env_id: str, config: dict | None, fast: bool, steps: int, seed: int = 0) -> tuple[list, int]:
    env = _stock_env(env_id, config, fast=fast)
    env.reset(seed=seed)
    assert is_accelerated(env.road) == fast
    rng = np.random.default_rng(seed)
    states, crashes = [], 0
    for k in range(steps):
        space = env.action_space
        if hasattr(space, "spaces"):
            action = tuple(int(rng.integers(s.n)) for s in space.spaces)
        else:
            action = int(rng.integers(space.n))
        _, reward, terminated, truncated, _ = env.step(action)
        states.append((_vehicle_states(env), float(reward)))
        crashes += sum(v.crashed for v in env.road.vehicles)
        if terminated or truncated:
            env.reset(seed=seed + k + 1)
    return states, crashes


@pytest.mark.parametrize(
    ("env_id", "config", "steps"),
    [
        ("intersection-multi-agent-v0", MULTI_AGENT_CONFIG, 30),
        ("intersection-v0", {}, 20),
        ("highway-fast-v0", {}, 20),
        ("merge-v0", {}, 20),
    ],
)
def test_same_trajectories_as_stock(env_id: str, config: dict, steps: int) -> None:
    """Whole episodes (fixed seed, random actions, resets included): identical vehicle states and rewards each step."""
    stock, stock_crashes = _rollout(env_id, config, fast=False, steps=steps)
    fast, _ = _rollout(env_id, config, fast=True, steps=steps)
    assert fast == stock
    if env_id.startswith("intersection-multi"):
        assert stock_crashes > 0  # the collision path was exercised


def test_enforce_road_rules_identical() -> None:
    """Stock and fast ``enforce_road_rules`` on deep copies of many intersection states give the same yielding."""
    env = _stock_env("intersection-multi-agent-v0", MULTI_AGENT_CONFIG)
    rng = np.random.default_rng(3)
    yields = 0
    for seed in range(6):
        env.reset(seed=seed)
        for _ in range(6):
            stock_road = copy.deepcopy(env.road)
            fast_road = fast_road_from(copy.deepcopy(env.road))
            assert type(fast_road) is FastRegulatedRoad
            RegulatedRoad.enforce_road_rules(stock_road)
            fast_road.enforce_road_rules()
            keys = ("target_speed", "is_yielding", "yield_timer", "color")
            stock_state = [tuple(getattr(v, k, None) for k in keys) for v in stock_road.vehicles]
            fast_state = [tuple(getattr(v, k, None) for k in keys) for v in fast_road.vehicles]
            assert fast_state == stock_state
            yields += sum(bool(getattr(v, "is_yielding", False)) for v in stock_road.vehicles)
            _, _, terminated, truncated, _ = env.step(tuple(int(a) for a in rng.integers(3, size=4)))
            if terminated or truncated:
                break
    assert yields > 0  # conflicts were actually found and resolved


def test_stock_envs_stay_stock() -> None:
    """Fast classes per road only: a stock env built afterwards in the same process is untouched."""
    fast_env = _stock_env("intersection-v0", fast=True)
    fast_env.reset(seed=0)
    assert is_accelerated(fast_env.road)
    stock_env = _stock_env("intersection-v0")
    stock_env.reset(seed=0)
    assert type(stock_env.road) is RegulatedRoad
    assert type(stock_env.road.network) is RoadNetwork
    assert not is_accelerated(stock_env.road)
    assert RoadNetwork.get_closest_lane_index.__module__ == "highway_env.road.road"
    assert RegulatedRoad.enforce_road_rules.__module__ == "highway_env.road.regulation"
    assert Road.step.__module__ == "highway_env.road.road"


def test_fast_road_from_rebuilds_stock_roads_only() -> None:
    """``fast_road_from`` builds the fast classes with their constructors (same lanes, vehicles, objects, generator),
    re-points every vehicle and object, is idempotent, and refuses a subclass it could not reproduce."""
    from highway_env.vehicle.behavior import IDMVehicle
    from highway_env.vehicle.objects import Obstacle

    road = Road(network=RoadNetwork.straight_road_network(2), np_random=np.random.RandomState(0), record_history=True)
    vehicle = IDMVehicle(road, [10.0, 0.0], speed=20.0)
    obstacle = Obstacle(road, [50.0, 4.0])
    road.vehicles.append(vehicle)
    road.objects.append(obstacle)
    fast = fast_road_from(road)
    assert type(fast) is FastRoad and type(fast.network) is FastRoadNetwork
    assert fast.vehicles is road.vehicles and fast.objects is road.objects and fast.np_random is road.np_random
    assert fast.record_history and vehicle.road is fast and obstacle.road is fast
    assert fast.network.graph == road.network.graph and fast.network.graph is not road.network.graph
    assert fast_road_from(fast) is fast
    assert fast.network.get_closest_lane_index(np.array([10.0, 4.1]), 0.0) == ("0", "1", 1)

    class CustomRoad(Road):
        def neighbour_vehicles(self, vehicle, lane_index=None):  # an override the fast road would drop
            return "custom", None

    with pytest.raises(TypeError, match="CustomRoad over RoadNetwork"):
        fast_road_from(CustomRoad(network=RoadNetwork.straight_road_network(2)))
    direct = FastRoad(network=RoadNetwork.straight_road_network(2, net=FastRoadNetwork()))  # built directly
    assert direct.network.get_closest_lane_index(np.array([10.0, 4.1]), 0.0) == ("0", "1", 1)


def test_batched_prediction_is_bit_identical() -> None:
    """The once-per-call trajectory prediction equals ``predict_trajectory_constant_speed`` float for float."""
    from sb3_trustcomm.envs.fastsim.rules import _predict_constant_speed

    env = _stock_env("intersection-multi-agent-v0", MULTI_AGENT_CONFIG)
    times = np.arange(0.25, 3, 0.25)
    rng = np.random.default_rng(5)
    checked = 0
    for seed in range(4):
        env.reset(seed=seed)
        for _ in range(8):
            for v in env.road.vehicles:
                positions, headings = v.predict_trajectory_constant_speed(times)
                got_positions, got_headings, array = _predict_constant_speed(v, times)
                assert all(a.tobytes() == b.tobytes() for a, b in zip(positions, got_positions, strict=True))
                assert np.array(positions, dtype=float).tobytes() == array.tobytes()  # bits: signed zeros too
                assert [float(h).hex() for h in headings] == [float(h).hex() for h in got_headings]
                assert all(type(a) is type(b) for a, b in zip(positions, got_positions, strict=True))
                checked += 1
            _, _, terminated, truncated, _ = env.step(tuple(int(a) for a in rng.integers(3, size=4)))
            if terminated or truncated:
                break
    assert checked > 50


def test_motion_bound_contains_stock_predictions_and_prunes() -> None:
    """Every stock predicted point lies in the pruning disc; far pairs are pruned, conflicts are kept (stock test)."""
    from sb3_trustcomm.envs.fastsim.rules import _motion_bound, _prune_far_pairs, _yieldable_pairs

    env = _stock_env("intersection-multi-agent-v0", MULTI_AGENT_CONFIG)
    times = np.arange(0.25, 3, 0.25)
    rng = np.random.default_rng(11)
    checked, pruned, kept = 0, 0, 0
    for seed in range(5):
        env.reset(seed=seed)
        for _ in range(8):
            vehicles = env.road.vehicles
            for v in vehicles:
                x, y, radius = _motion_bound(v, float(times[-1]))
                positions, _ = v.predict_trajectory_constant_speed(times)
                assert all(np.hypot(p[0] - x, p[1] - y) <= radius for p in positions)
                checked += 1
            pairs = _yieldable_pairs(vehicles)
            survivors = _prune_far_pairs(vehicles, pairs, float(times[-1]))
            for i, j, _ in pairs:
                if RegulatedRoad.is_conflict_possible(vehicles[i], vehicles[j]):
                    assert any(p[0] == i and p[1] == j for p in survivors)
            pruned += len(pairs) - len(survivors)
            kept += len(survivors)
            _, _, terminated, truncated, _ = env.step(tuple(int(a) for a in rng.integers(3, size=4)))
            if terminated or truncated:
                break
    assert checked > 50 and pruned > 0 and kept > 0


def test_coords_memo_is_keyed_by_exact_bits() -> None:
    from highway_env.road.lane import CircularLane, SineLane

    from sb3_trustcomm.envs.fastsim.coords import local_coordinates

    lanes = [
        StraightLane([0.0, 0.0], [100.0, 0.0]),
        StraightLane([-5.0, 2.0], [95.0, 30.0]),
        SineLane([0.0, 0.0], [100.0, 0.0], amplitude=2.0, pulsation=0.3, phase=0.1),
        CircularLane([0.0, 0.0], 20.0, 0.0, np.pi / 2),
    ]
    memo: dict = {}
    rng = np.random.default_rng(0)
    points = [np.array(p) for p in ([0.0, 0.0], [-0.0, 0.0], [0.0, -0.0], [-0.0, -0.0], [np.nan, 1.0])]
    points += [rng.normal(0, 30, 2) for _ in range(200)]
    for _ in range(2):  # second pass: memo hits
        for lane in lanes:
            for p in points:
                position = p.copy()  # a new array with the same bits: hits by value
                expected = lane.local_coordinates(p)
                got = local_coordinates(memo, lane, position)
                assert [float(x).hex() for x in got] == [float(x).hex() for x in expected]
                assert [type(x) for x in got] == [type(x) for x in expected]
    position = np.array([3.0, 4.0])
    first = local_coordinates(memo, lanes[1], position)
    position += 1.0  # in-place update (as Vehicle.step does): a different key
    assert local_coordinates(memo, lanes[1], position) == lanes[1].local_coordinates(position) != first
    ints = np.array([3, 4])  # other dtypes are never memoised
    assert local_coordinates(memo, lanes[1], ints) == lanes[1].local_coordinates(ints)


def test_axis_aligned_lane_coordinates_are_bit_identical() -> None:
    from highway_env.road.lane import SineLane

    from sb3_trustcomm.envs.fastsim.coords import axis_frame, local_coordinates

    axis = [
        StraightLane([0.0, 4.0], [10000.0, 4.0]),  # the highway lanes
        StraightLane([0.0, -0.0], [300.0, -0.0]),
        StraightLane([50.0, 2.0], [-50.0, 2.0]),  # direction (-1, 0)
        StraightLane([2.0, -100.0], [2.0, -5.0]),  # (0, 1): the intersection approaches
        StraightLane([-2.0, 100.0], [-2.0, 5.0]),  # (0, -1)
        StraightLane(np.array([1e-300, 7.5]), np.array([1e-300 + 20.0, 7.5])),
    ]
    other = [
        StraightLane([0.0, 0.0], [100.0, 1e-13]),  # almost axis-aligned: never on the fast path
        StraightLane([0, 0], [100, 0]),  # integer start: a float64 array anyway
        SineLane([0.0, 0.0], [100.0, 0.0], amplitude=2.0, pulsation=0.3, phase=0.1),
    ]
    assert all(axis_frame(lane) for lane in axis) and not axis_frame(other[0]) and not axis_frame(other[2])
    rng = np.random.default_rng(1)
    special = [0.0, -0.0, 4.0, -4.0, 2.0, -2.0, 5e-324, -5e-324, 1e-300, 1e300, -1e308, np.inf, -np.inf, np.nan, 7.5]
    points = [np.array([a, b]) for a in special for b in special]
    points += [rng.normal(0, 50, 2) for _ in range(3000)]
    points += [np.array([rng.normal(0, 200), 4.0 + rng.choice([0.0, 1e-15, -1e-15])]) for _ in range(1000)]
    points += [np.round(rng.normal(0, 20, 2), int(rng.integers(0, 3))) for _ in range(1000)]  # exact lane values
    memo: dict = {}
    fast = 0
    for lane in axis + other:
        for p in points:
            expected = lane.local_coordinates(p)
            got = local_coordinates(memo, lane, p.copy())
            assert [float(x).hex() for x in got] == [float(x).hex() for x in expected], (lane.start, p)
            assert [type(x) for x in got] == [type(x) for x in expected]
            fast += lane in axis
    assert fast > 10000 and len(memo) < len(points) * (len(axis) + len(other)) / 2  # axis lanes bypass the memo


def test_neighbour_tables_match_stock_with_ties_and_moves() -> None:
    from highway_env.vehicle.objects import Landmark, Obstacle

    env = _stock_env("highway-fast-v0", {"vehicles_count": 25})
    env.reset(seed=0)
    road = env.road = fast_road_from(env.road)
    rng = np.random.default_rng(0)
    vehicles = road.vehicles
    vehicles[3].position = vehicles[4].position.copy()  # exact ties: same s on the same lane
    vehicles[5].position = vehicles[4].position.copy()
    road.objects.append(Obstacle(road, vehicles[6].position + np.array([8.0, 0.0])))
    road.objects.append(Landmark(road, vehicles[7].position + np.array([5.0, 0.0])))
    for step in range(60):
        for v in vehicles:
            for lane_index in (None, v.lane_index, road.network.get_closest_lane_index(v.position + np.array([0.0, 4.0]))):
                expected = Road.neighbour_vehicles(road, v, lane_index)
                got = road.neighbour_vehicles(v, lane_index)
                assert got[0] is expected[0] and got[1] is expected[1], (step, lane_index)
        if step % 3 == 0:  # move vehicles in place (as Vehicle.step does): the tables must follow
            for v in vehicles[::2]:
                v.position += rng.normal(0, 4, 2)
        if step == 30:
            road.vehicles.pop(2)  # membership changes
        if step == 40:
            vehicles[1].position = vehicles[0].position.copy()  # new array object, tie


def _rectangle_cases(rng: np.random.Generator, n_random: int) -> list[tuple]:
    """Random close rectangle pairs plus adversarial ones: touching corners / edges / midpoints, axis-aligned and
    multiple-of-pi/2 headings (where sin / cos round to ~1e-16), nudged by a few ulps and by ~1e-12 .. 1e-6 m."""
    cases = []
    for _ in range(n_random):
        c1 = rng.uniform(-300, 300, 2)
        c2 = c1 + rng.uniform(-9, 9, 2)
        big = rng.random() < 0.1
        h1, h2 = (rng.uniform(-1e3, 1e3, 2) if big else rng.uniform(-4, 4, 2)).tolist()
        cases.append(((c1, 7.5, 1.8, h1), (c2, 7.5, 1.8, h2)))
    half_pis = [k * np.pi / 2 for k in range(-4, 5)]
    for _ in range(n_random):
        c1 = np.round(rng.uniform(-200, 200, 2), int(rng.integers(0, 3)))
        h1 = float(rng.choice(half_pis)) if rng.random() < 0.7 else float(rng.uniform(-4, 4))
        h2 = h1 + float(rng.choice(half_pis)) if rng.random() < 0.8 else float(rng.uniform(-4, 4))
        l1, w1, l2, w2 = (float(x) for x in rng.choice([7.5, 1.8, 3.0, 6.75], 4))
        # put one of rect1's stock points on one of rect2's boundary lines (in rect2's stock frame)
        a, b = ((-1, -1), (-1, 1), (1, 1), (1, -1), (0, 0), (-1, 0), (1, 0), (0, -1), (0, 1))[int(rng.integers(9))]
        p = c1 + np.array([[np.cos(h1), -np.sin(h1)], [np.sin(h1), np.cos(h1)]]) @ np.array([a * l1 / 2, b * w1 / 2])
        u = float(rng.choice([-1, 1])) * l2 / 2 if rng.random() < 0.5 else float(rng.uniform(-l2 / 2, l2 / 2))
        v = float(rng.choice([-1, 1])) * w2 / 2 if rng.random() < 0.5 else float(rng.uniform(-w2 / 2, w2 / 2))
        rot = np.array([[np.cos(h2), -np.sin(h2)], [np.sin(h2), np.cos(h2)]])
        c2 = p - np.linalg.solve(rot, np.array([u, v]))  # stock: ru = rot @ (p - c2)
        kind = int(rng.integers(4))
        if kind == 1:
            c2 = c2 + rng.choice([-1.0, 1.0], 2) * float(rng.choice([1e-12, 1e-10, 1e-8, 1e-6]))
        elif kind == 2:
            steps = rng.integers(-3, 4, 2)
            c2 = np.array(
                [x if k == 0 else np.nextafter(x, np.inf * k) for x, k in zip(c2.tolist(), steps.tolist(), strict=True)]
            )
        elif kind == 3:
            c2 = np.round(c2, int(rng.integers(6, 12)))
        cases.append(((c1, l1, w1, h1), (c2, l2, w2, h2)))
    return cases


def test_rectangles_intersect_matches_stock_on_random_and_boundary_cases(monkeypatch) -> None:
    from highway_env import utils

    from sb3_trustcomm.envs.fastsim import rules as fast_rules

    stock = utils.rotated_rectangles_intersect
    fallbacks = []

    def counting(r1, r2):
        fallbacks.append(1)
        return stock(r1, r2)

    monkeypatch.setattr(fast_rules.utils, "rotated_rectangles_intersect", counting)
    rng = np.random.default_rng(7)
    cases = _rectangle_cases(rng, 4000)
    n_true = 0
    for rect1, rect2 in cases:
        expected = bool(stock(rect1, rect2))
        assert fast_rules.rectangles_intersect(rect1, rect2) is expected, (rect1, rect2)
        n_true += expected
    assert 0.1 * len(cases) < n_true < 0.9 * len(cases)
    assert 0 < len(fallbacks) < 0.5 * len(cases)  # boundary cases are referred to stock, the rest is not
    # non-finite inputs go to the stock function
    for bad in (np.nan, np.inf):
        r1, r2 = (np.array([0.0, 0.0]), 7.5, 1.8, bad), (np.array([1.0, 0.0]), 7.5, 1.8, 0.0)
        assert fast_rules.rectangles_intersect(r1, r2) is bool(stock(r1, r2))


def test_surely_apart_only_skips_stock_no_ops() -> None:
    """``surely_apart`` may only say True where stock ``_is_colliding`` finds neither an intersection nor a future one;
    random pairs plus touching / nearly touching boxes (aligned and at multiples of pi/2, nudged by ulps to 1e-6 m)."""
    from highway_env.vehicle.kinematics import Vehicle
    from highway_env.vehicle.objects import Obstacle

    from sb3_trustcomm.envs.fastsim.collisions import surely_apart

    road = Road(network=RoadNetwork.straight_road_network(2), np_random=np.random.RandomState(0))
    rng = np.random.default_rng(3)
    decided = undecided = 0
    half_pis = [k * np.pi / 2 for k in range(-4, 5)]
    for n in range(6000):
        pa = rng.uniform(-500, 500, 2)
        if n % 2 == 0:  # random neighbours
            pb = pa + rng.uniform(-8, 8, 2)
            ha, hb = rng.uniform(-4, 4, 2).tolist()
        else:  # aligned boxes, touching along x or y, nudged
            ha = float(rng.choice(half_pis))
            hb = ha + float(rng.choice(half_pis)) if rng.random() < 0.8 else ha + float(rng.uniform(-1e-6, 1e-6))
            along = rng.random() < 0.5
            a_ext = 2.5 if along else 1.0  # half length / half width of a along the touching direction
            b_ext = (2.5 if along else 1.0) if abs(np.cos(hb - ha)) > 0.5 else (1.0 if along else 2.5)
            d = np.array([np.cos(ha), np.sin(ha)]) if along else np.array([-np.sin(ha), np.cos(ha)])
            pb = pa + d * (a_ext + b_ext) * float(rng.choice([1, -1]))
            kind = int(rng.integers(3))
            if kind == 1:
                pb = pb + rng.choice([-1.0, 1.0], 2) * float(rng.choice([1e-12, 1e-9, 1e-6]))
            elif kind == 2:
                pb = np.array(
                    [
                        np.nextafter(x, np.inf * k) if k else x
                        for x, k in zip(pb.tolist(), rng.integers(-2, 3, 2).tolist(), strict=True)
                    ]
                )
        a = Vehicle(road, pa, heading=ha, speed=float(rng.choice([0.0, rng.uniform(-5, 20)])))
        b = (
            Obstacle(road, pb, heading=hb)
            if rng.random() < 0.2
            else Vehicle(road, pb, heading=hb, speed=float(rng.uniform(-5, 20)))
        )
        dt = float(rng.choice([0.2, 1 / 15, 0.0]))
        intersecting, will_intersect, _ = a._is_colliding(b, dt)
        if surely_apart(a, b, dt):
            assert not intersecting and not will_intersect, (pa, pb, ha, hb, dt)
            decided += 1
        else:
            undecided += 1
    assert decided > 1000 and undecided > 1000
    # NaN positions and non-stock classes are never decided here
    a = Vehicle(road, np.array([np.nan, 0.0]))
    assert not surely_apart(a, Vehicle(road, np.array([50.0, 0.0])), 0.1)

    class Custom(Vehicle):
        def polygon(self):
            return super().polygon()

    assert not surely_apart(Custom(road, np.array([0.0, 0.0])), Vehicle(road, np.array([50.0, 0.0])), 0.1)


def test_yieldable_pairs_match_stock_respect_priorities() -> None:
    """``_yieldable_pairs`` = stock ``respect_priorities`` on every pair (with the stock yield filter), including exact
    front-distance ties (vehicles moved onto each other) and equal lane priorities."""
    from highway_env.vehicle.controller import ControlledVehicle, MDPVehicle

    from sb3_trustcomm.envs.fastsim.rules import _yieldable_pairs

    def reference(vehicles):
        out = []
        for i in range(len(vehicles) - 1):
            for j in range(i + 1, len(vehicles)):
                y = RegulatedRoad.respect_priorities(vehicles[i], vehicles[j])
                if isinstance(y, ControlledVehicle) and not isinstance(y, MDPVehicle):
                    out.append((i, j, y))
        return out

    env = _stock_env("intersection-multi-agent-v0", MULTI_AGENT_CONFIG)
    rng = np.random.default_rng(9)
    checked = ties = 0
    for seed in range(8):
        env.reset(seed=seed)
        for _ in range(10):
            vehicles = env.road.vehicles
            if len(vehicles) > 2:  # exact tie: two vehicles at the same position
                a, b = rng.choice(len(vehicles), 2, replace=False)
                saved = vehicles[b].position.copy()
                vehicles[b].position[:] = vehicles[a].position
                ties += 1
                assert _yieldable_pairs(vehicles) == reference(vehicles)
                vehicles[b].position[:] = saved
            got = _yieldable_pairs(vehicles)
            assert [(i, j) for i, j, _ in got] == [(i, j) for i, j, _ in reference(vehicles)]
            assert all(y is r for (_, _, y), (_, _, r) in zip(got, reference(vehicles), strict=True))
            checked += len(got)
            _, _, terminated, truncated, _ = env.step(tuple(int(a) for a in rng.integers(3, size=4)))
            if terminated or truncated:
                break
    assert checked > 50 and ties > 5


def test_direct_neighbour_scan_matches_stock_on_intersection() -> None:
    """Intersection (more lanes than objects: the direct single-lane scan), with exact ties, obstacles and landmarks
    on and next to lanes, random moves, and queries on the current, a neighbouring and a far lane."""
    from highway_env.vehicle.objects import Landmark, Obstacle

    env = _stock_env("intersection-multi-agent-v0", MULTI_AGENT_CONFIG)
    rng = np.random.default_rng(4)
    checked = 0
    for seed in range(3):
        env.reset(seed=seed)
        road = env.road = fast_road_from(env.road)
        vehicles = road.vehicles
        vehicles[1].position = vehicles[0].position.copy()  # exact ties
        for k in range(2):  # two obstacles on the same spot ahead of a vehicle, a landmark behind it
            v = vehicles[k]
            ahead = v.position + 8.0 * v.direction
            road.objects += [Obstacle(road, ahead.copy()), Obstacle(road, ahead.copy())]
            road.objects.append(Landmark(road, v.position - 8.0 * v.direction))
        road.objects.append(Landmark(road, vehicles[2].position + rng.normal(0, 3, 2)))
        road.objects.append(Obstacle(road, vehicles[2].position + rng.normal(0, 3, 2)))
        lane_indexes = list(network_state(road.network).indexes)
        assert len(lane_indexes) > len(vehicles) + len(road.objects)  # the direct scan, not the lane tables
        for step in range(25):
            for v in vehicles:
                for lane_index in (None, v.lane_index, lane_indexes[int(rng.integers(len(lane_indexes)))]):
                    expected = Road.neighbour_vehicles(road, v, lane_index)
                    got = road.neighbour_vehicles(v, lane_index)
                    assert got[0] is expected[0] and got[1] is expected[1], (seed, step, lane_index)
                    checked += 1
            for v in vehicles[::2]:
                v.position += rng.normal(0, 3, 2)
    assert checked > 500
