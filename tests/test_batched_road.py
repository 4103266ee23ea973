"""The batched backend on the road scenarios (Highway-v1, LaneMerge-v1): geometry, one decision step, replay, closed
loop, reset distribution, VecEnv contract and config errors against the highway-env backend.

Default suite: small samples. ``-m slow``: 1000 one-step states per id and policy, 30 replays, 2000 closed-loop
episodes (RESULTS.md section 8.3).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from sb3_trustcomm.batched import make_batched_vec_env
from sb3_trustcomm.batched.equivalence import TOL, one_step_report, replay_report
from sb3_trustcomm.batched.factory import reference_env
from sb3_trustcomm.batched.geometry import LaneArrays
from sb3_trustcomm.envs import ConfigError

ROAD_IDS = ("TrustComm/Highway-v1", "TrustComm/LaneMerge-v1")
V0_ROAD_IDS = ("TrustComm/Highway-v0", "TrustComm/LaneMerge-v0")  # MOBIL traffic, no planner


def _check(rep, n, max_flagged=0.005):
    assert rep.n_states == n
    assert rep.flagged_fraction < max_flagged, f"{rep.n_flagged} near-ties flagged"
    assert not rep.mismatches and not rep.contact_mismatches, (rep.mismatches + rep.contact_mismatches)[:3]
    for key, err in rep.max_err.items():
        assert err <= TOL[key], key


@pytest.mark.parametrize("env_id", ROAD_IDS)
def test_lane_arrays_match_highway_env_lanes(env_id):
    """Straight lanes, the merge's sine on-ramp, side lanes (clipped) and forbidden flags, read from the network."""
    ref = reference_env(env_id)
    ref.reset(seed=0)
    net = ref.scenario.road.network
    geo = LaneArrays.from_network(net)
    rng = np.random.default_rng(0)
    pos = np.c_[rng.uniform(-20, 480, 400), rng.uniform(-4, 18, 400)]
    heading = rng.uniform(-0.6, 0.6, size=400)
    s_all, r_all = geo.local_all(pos)
    for k, index in enumerate(geo.index):
        lane = net.get_lane(index)
        assert geo.forbidden[k] == lane.forbidden
        f, t, i = index
        side = [(f, t, min(max(i + d, 0), len(net.graph[f][t]) - 1)) for d in (-1, 1)]
        assert [geo.index[j] for j in geo.side[k]] == side
        for p in range(0, 400, 9):
            s, r = lane.local_coordinates(pos[p])
            assert abs(s_all[p, k] - s) < 1e-9 and abs(r_all[p, k] - r) < 1e-9
            assert abs(geo.local(np.array(k), pos[p])[1] - r) < 1e-9
            assert np.allclose(geo.position(np.array(k), np.array(s), np.array(r)), lane.position(s, r), atol=1e-9)
            assert abs(geo.heading_at(np.array(k), np.array(s)) - lane.heading_at(s)) < 1e-12
    closest = geo.closest(pos, heading)
    assert [geo.index[c] for c in closest] == [net.get_closest_lane_index(p, h) for p, h in zip(pos, heading, strict=True)]
    if env_id.startswith("TrustComm/LaneMerge"):
        assert (geo.amplitude != 0).sum() == 1  # the on-ramp ("k", "b", 0)


@pytest.mark.parametrize("env_id", ROAD_IDS)
@pytest.mark.parametrize(("policy", "n"), [("random", 40), ("planner", 60)])
def test_one_decision_step_matches_highway_env(env_id, policy, n):
    rep = one_step_report(env_id, n_states=n, seed=11, policy=policy)
    _check(rep, n)
    if policy == "planner":
        assert rep.n_lane_changes >= 5  # merges and yielding lane changes were among the compared steps


@pytest.mark.parametrize("env_id", ROAD_IDS)
def test_crashes_continue_wrecks_leave_and_the_obstacle_stops_cars(env_id):
    """``terminate_on_any_crash=False``: episodes run on after crashes (cars hitting the merge-lane obstacle, pending
    impacts, wrecks leaving the road), and the merge bonus stops after the first crash.

    Random actions drive many cars into the obstacle; its impact pushes a car exactly against it and against the car
    beside it (edges at y = 5 and 7 m, headings exactly 0), a contact both backends compute bit for bit. A 2-D jitter
    flagged 11 of 1000 such Highway-v1 states; the flag criterion (``equivalence.twin_jitter``) leaves those exact
    lateral coordinates alone (RESULTS.md section 8.5). Here: every state agrees, and < 0.5 % are flagged."""
    rep = one_step_report(env_id, n_states=60, seed=8, config={"terminate_on_any_crash": False})
    _check(rep, 60)
    assert rep.n_flagged_agree == rep.n_flagged and not rep.locked_differs


@pytest.mark.parametrize("env_id", ROAD_IDS)
def test_replayed_episodes_stay_within_1e_3_m(env_id):
    for policy in ("random", "planner"):
        results = replay_report(env_id, n_episodes=3, seed=21, policy=policy)
        for steps, length, err in results:
            assert err < 1e-3 and 1 <= steps <= length
        if policy == "planner":
            assert all(steps == length for steps, length, _ in results) and sum(r[1] for r in results) >= 30


def _bench():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "benchmarks" / "batched_equivalence.py"
    spec = importlib.util.spec_from_file_location("batched_equivalence_bench", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    return bench


@pytest.mark.parametrize("env_id", ROAD_IDS)
def test_closed_loop_with_the_reference_planner_small(env_id):
    """The full-information planner merges every agent on highway-env (RESULTS.md section 7); driven through converted
    batched worlds it must do the same, with mean episode lengths within 2 steps."""
    bench = _bench()
    hw, bt = bench.run_highway_env(env_id, 12, "planner", 0), bench.run_batched(env_id, 12, "planner", 1, 12)
    assert hw["success"].mean() >= 0.9 and bt["success"].mean() >= 0.9, (hw["success"].mean(), bt["success"].mean())
    assert abs(hw["length"].mean() - bt["length"].mean()) < 2.0


@pytest.mark.parametrize("env_id", ROAD_IDS)
def test_reset_distribution_matches(env_id):
    """Right lane: front car at ``main_front``, U(main_gap_range) spacing; ramp agents ``ramp_start - k ramp_gap +-
    ramp_jitter``; agents' speeds; KS tests of batched vs highway-env; the car count is fixed."""
    bench = _bench()
    venv = make_batched_vec_env(env_id, n_envs=128, seed=3, render=False)
    venv.reset()
    sim = venv.sim
    st, n = sim.state, sim.n_agents
    ref = reference_env(env_id)
    c = ref.scenario.config
    hw_x, hw_v, hw_front = [], [], []
    for seed in range(60):
        ref.reset(seed=seed)
        sc = ref.scenario
        hw_x.append([v.position[0] for v in sc.controlled_vehicles])
        hw_v.append([v.speed for v in sc.controlled_vehicles])
        hw_front.append(max(v.position[0] for v in sc.road.vehicles if abs(v.position[1] - 4.0) < 0.1))
        assert len(sc.road.vehicles) - n == st.present[:, n:].sum(axis=1)[0]
    hw_x, hw_v = np.array(hw_x), np.array(hw_v)
    right = np.abs(st.pos[:, :, 1] - 4.0) < 0.1
    assert np.allclose(np.where(right, st.pos[..., 0], -np.inf).max(axis=1), c["main_front"])
    assert np.allclose(hw_front, c["main_front"])
    assert (st.present.sum(axis=1) == n + c["vehicles_count"] + c["left_vehicles_count"]).all()
    for k in range(n):
        assert bench.ks_2samp(st.pos[:, k, 0], hw_x[:, k])[1] > 0.01, k
        assert bench.ks_2samp(st.speed[:, k], hw_v[:, k])[1] > 0.01, k
    ramp = st.pos[:, sim.n_main : n, 0] - (c["ramp_start"] - c["ramp_gap"] * np.arange(sim.n_ramp))
    assert (np.abs(ramp) <= c["ramp_jitter"] + 1e-9).all()


@pytest.mark.parametrize("env_id", ROAD_IDS)
def test_vec_env_contract_and_merged_info(env_id):
    venv = make_batched_vec_env(env_id, n_envs=4, seed=0, render=False)
    ref = gym.make(env_id)
    assert venv.observation_space == ref.observation_space and venv.action_space == ref.action_space
    obs = venv.reset()
    for key, space in ref.observation_space.spaces.items():
        assert all(space.contains(obs[key][w]) for w in range(4)), key
    rng, ends = np.random.default_rng(0), []
    for _ in range(30):
        obs, _, dones, infos = venv.step(rng.integers(0, 7, size=(4, venv.n_agents)))
        assert all(i["merged"].shape == (venv.n_agents,) for i in infos)
        ends += [i for i, d in zip(infos, dones, strict=True) if d]
    assert ends and all({"is_success", "terminal_observation", "episode"} <= set(i) for i in ends)


@pytest.mark.parametrize("env_id", ROAD_IDS)
@pytest.mark.parametrize("config", [{"merge_end": 100.0}, {"main_gap_range": [30.0, 20.0]}, {"lanes_count": 3}])
def test_config_errors_are_the_gym_envs(env_id, config):
    with pytest.raises(ConfigError) as gym_exc:
        gym.make(env_id, config=config)
    with pytest.raises(ConfigError) as batched_exc:
        make_batched_vec_env(env_id, n_envs=2, config=config, render=False)
    assert str(batched_exc.value) == str(gym_exc.value)


@pytest.mark.parametrize("env_id", ROAD_IDS)
@pytest.mark.parametrize("policy", ["random", "planner"])
def test_traffic_mobil_lane_changes_match_highway_env(env_id, policy):
    """``traffic_lane_changes: True``: the traffic changes lanes with MOBIL (timer, politeness, safety, gain; the abort
    rule), the same decisions and trajectories as highway-env's ``IDMVehicle``."""
    config = {"traffic_lane_changes": True}
    rep = one_step_report(env_id, n_states=60, seed=12, policy=policy, config=config)
    _check(rep, 60, max_flagged=0.05 if policy == "random" else 0.005)  # random: crash-heavy, 60 states only
    assert rep.n_flagged_agree == rep.n_flagged and not rep.locked_differs
    venv = make_batched_vec_env(env_id, n_envs=2, seed=0, config=config, render=False)
    venv.reset()
    n = venv.n_agents
    assert venv.sim.state.mobil[:, n:][venv.sim.state.present[:, n:]].all()


def test_mobil_decisions_are_exercised_and_checked():
    """A MOBIL constant changed on the batched side only must show up as a mismatch (the check can fail)."""
    import dataclasses

    import sb3_trustcomm.batched.factory as factory

    orig = factory.IDMParams.from_class
    factory.IDMParams.from_class = classmethod(lambda cls, c: dataclasses.replace(orig(c), lane_change_min_acc_gain=-5.0))
    try:
        rep = one_step_report(ROAD_IDS[1], n_states=40, seed=12, config={"traffic_lane_changes": True})
    finally:
        factory.IDMParams.from_class = orig
    assert rep.mismatches


def test_render_draws_a_road_world():
    venv = make_batched_vec_env(ROAD_IDS[1], n_envs=2, seed=0)
    venv.reset()
    venv.step(np.full((2, 4), 4))
    frame = venv.render()
    assert frame.ndim == 3 and frame.dtype == np.uint8 and frame.std() > 0
    scenario = venv.reference_env.scenario
    assert np.array_equal(scenario.agent_positions(), venv.sim.state.pos[0, :4])
    assert len(scenario.road.objects) == 1  # the merge-lane obstacle is drawn from the reference road


@pytest.mark.parametrize("env_id", V0_ROAD_IDS)
def test_v0_one_decision_step_and_replay_match_highway_env(env_id):
    """Highway-v0 (3-lane straight road, cluster spawn, arrival past the own start, traffic-traffic collisions off) and
    LaneMerge-v0 (stock merge road, shuffled random-lane spawn): MOBIL traffic everywhere."""
    rep = one_step_report(env_id, n_states=60, seed=11)
    _check(rep, 60)
    assert rep.n_lane_changes >= 5
    rep = one_step_report(env_id, n_states=40, seed=8, config={"terminate_on_any_crash": False})
    _check(rep, 40, max_flagged=0.05)
    assert rep.n_flagged_agree == rep.n_flagged and not rep.locked_differs
    for steps, length, err in replay_report(env_id, n_episodes=3, seed=21, config={"terminate_on_any_crash": False}):
        assert err < 1e-3 and steps == length


@pytest.mark.parametrize("env_id", V0_ROAD_IDS)
def test_v0_spaces_infos_and_closed_loop_small(env_id):
    """Spaces as the gym env's; 40 episodes per backend under the scripted lidar rule: success and crash rates within
    3 standard errors of their difference (or 5 points)."""
    venv = make_batched_vec_env(env_id, n_envs=2, seed=0, render=False)
    ref = gym.make(env_id)
    assert venv.observation_space == ref.observation_space and venv.action_space == ref.action_space
    obs = venv.reset()
    assert all(ref.observation_space["obs"].contains(obs["obs"][w]) for w in range(2))
    bench = _bench()
    hw, bt = bench.run_highway_env(env_id, 40, "gap", 0), bench.run_batched(env_id, 40, "gap", 1, 16)
    for key in ("success", "crash"):
        p, q = hw[key].mean(), bt[key].mean()
        se = np.sqrt((p * (1 - p) + q * (1 - q)) / 40) + 1e-9
        assert abs(p - q) <= max(3 * se, 0.05), (key, p, q)


@pytest.mark.slow
@pytest.mark.parametrize("env_id", V0_ROAD_IDS)
def test_v0_one_decision_step_1000_states(env_id):
    rep = one_step_report(env_id, n_states=1000, seed=101)
    assert not rep.mismatches and rep.flagged_fraction < 0.005, (rep.n_flagged, rep.mismatches[:3])
    assert rep.n_flagged_agree == rep.n_flagged and len(rep.contact_mismatches) <= 3 and not rep.locked_differs


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ROAD_IDS)
@pytest.mark.parametrize("policy", ["random", "planner"])
@pytest.mark.parametrize("config", [None, {"terminate_on_any_crash": False}, {"traffic_lane_changes": True}])
def test_one_decision_step_1000_states(env_id, policy, config):
    """Measured (RESULTS.md section 8.5): no mismatch outside contact ties; 0 flagged near-ties (a 2-D jitter of every
    vehicle flagged 1.1-1.2 % on Highway-v1 with random actions: exact obstacle-impact contacts, see
    ``equivalence.twin_jitter``). Asserted: no mismatch outside contact ties, at most 0.3 % inside them (position
    only, below 1e-4 m), flagged < 0.5 % (the issue's bound) and all agreeing, axis-locked vehicles bit-identical."""
    rep = one_step_report(env_id, n_states=1000, seed=101, policy=policy, config=config)
    assert not rep.mismatches and rep.flagged_fraction < 0.005, (rep.n_flagged, rep.mismatches[:3])
    assert rep.n_flagged_agree == rep.n_flagged and not rep.locked_differs
    assert len(rep.contact_mismatches) <= 3 and all("discrete" not in m for _, m in rep.contact_mismatches)


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ROAD_IDS)
def test_replay_30_episodes(env_id):
    results = replay_report(env_id, n_episodes=30, seed=202, config={"terminate_on_any_crash": False}, policy="planner")
    assert all(err < 1e-3 for _, _, err in results), results
    assert sum(steps == length for steps, length, _ in results) >= 29, results


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ROAD_IDS)
@pytest.mark.parametrize("policy", ["planner"])
def test_closed_loop_rates_agree_2000_episodes(env_id, policy):
    """Measured (RESULTS.md section 8.3): within 0.2 points, KS p >= 0.93."""
    bench = _bench()
    hw, bt = bench.run_highway_env(env_id, 2000, policy, 7), bench.run_batched(env_id, 2000, policy, 8, 64)
    for key in ("success", "crash"):
        p, q = hw[key].mean(), bt[key].mean()
        se = np.sqrt((p * (1 - p) + q * (1 - q)) / 2000)
        assert abs(p - q) <= max(2.5 * se, 0.02), (key, p, q)
    assert bench.ks_2samp(hw["length"].astype(float), bt["length"].astype(float))[1] > 0.001
