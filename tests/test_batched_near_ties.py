"""The near-tie flag of the one-step equivalence check (``equivalence.step_twins`` / ``twin_jitter``) on constructed
Highway-v1 states: genuine ties must be flagged, exact contacts that both backends compute bit for bit must not.

Each state parks every vehicle on the left lane 30 m apart, then sets up one decision: (a) a car passing a wreck that
exactly touches it (both heading 0: ``y`` edges 5.0 and 5.0), a crash in both backends that only a lateral jitter of
exact coordinates can undo; (b) the same wreck tilted by 1e-3 rad with its lowest corner 1e-8 m above the car, a tie at
the scale of the 1e-6 m position tolerance; (c) an agent driving into the obstacle of the dropped lane whose impact is
decided by a 1e-8 m longitudinal margin. A criterion that flags (a) is too loose; one that misses (b) (no lateral jitter,
or a jitter far below 1e-6 m) or (c) (no longitudinal jitter) is too tight.
"""

from __future__ import annotations

import numpy as np

from sb3_trustcomm.batched import make_batched_vec_env
from sb3_trustcomm.batched.convert import traffic_order
from sb3_trustcomm.batched.equivalence import _discrete, _hw_discrete, one_step_report, step_twins
from sb3_trustcomm.batched.factory import reference_env

ENV_ID = "TrustComm/Highway-v1"
IDLE = 4
GAP = 1e-8  # [m] margin of the constructed genuine ties, below the 1e-6 m jitter and far above rounding (1e-13 m)


def _place(v, net, x: float, y: float, speed: float, heading: float = 0.0, crashed: bool = False) -> None:
    """Put a highway-env vehicle at ``(x, y)`` cruising at ``speed`` (its set-point)."""
    v.position = np.array([x, y], dtype=float)
    v.heading, v.speed, v.crashed, v.impact = float(heading), float(speed), crashed, None
    v.lane_index = v.target_lane_index = net.get_closest_lane_index(v.position, v.heading)
    v.lane = net.get_lane(v.lane_index)
    v.route = [v.lane_index]
    v.target_speed = float(speed)
    if hasattr(v, "speed_index"):
        v.speed_index = v.speed_to_index(speed)


def _decide(arrange, seed: int = 0, n_jitter: int = 8):
    """Reset the reference env, park everyone, ``arrange(agents, traffic, net, sim)``, then one IDLE step on both
    backends. :return: ``(TwinStep, batched == highway-env discrete outcome, the vehicles arrange returned)``"""
    ref = reference_env(ENV_ID)
    ref.reset(seed=0)
    scen = ref.scenario
    net = scen.road.network
    agents, traffic = list(scen.controlled_vehicles), traffic_order(scen)
    for k, v in enumerate(agents + traffic):
        _place(v, net, 20.0 + 30.0 * k, 0.0, 25.0)
    sim = make_batched_vec_env(ENV_ID, n_envs=1 + 2 * n_jitter, seed=0, render=False).sim
    picked = arrange(agents, traffic, net, sim)
    action = np.full(len(agents), IDLE)
    tw = step_twins(sim, scen, action, np.random.default_rng(seed))
    ref.step(action)
    return tw, _discrete(sim, 0) == _hw_discrete(scen, tw.slots, sim.geo), picked


def _wreck_beside_car(heading: float, gap: float):
    """Car C (traffic, lane y = 4, heading 0, 25 m/s) passes under a wreck W whose lowest corner is ``gap`` above C's
    top edge (y = 5) when C is alongside after the first frame."""

    def arrange(agents, traffic, net, sim):
        c, w = traffic[0], traffic[1]
        x_c = 270.0 - 25.0 * sim.dt  # alongside the wreck's lowest corner (x ~ 269.5) after one frame
        _place(c, net, x_c, 4.0, 25.0)
        y_w = 5.0 + gap + 2.5 * np.sin(heading) + np.cos(heading)  # lowest corner (-L/2, -W/2) at y = 5 + gap
        _place(w, net, 272.0, y_w, 0.0, heading=heading, crashed=True)
        return c, w

    return arrange


def test_exact_contact_of_axis_locked_vehicles_is_not_a_near_tie():
    tw, agree, (car, wreck) = _decide(_wreck_beside_car(0.0, 0.0))
    assert agree and car.crashed  # both backends: static distance exactly 0, a crash
    assert tw.locked[tw.slots.index(car)] and tw.locked[tw.slots.index(wreck)]
    assert tw.flagged_2d  # a lateral jitter of the exact y coordinates undoes the crash in some twin
    assert not tw.flagged


def test_tilted_wreck_within_the_position_tolerance_is_flagged():
    tw, agree, (car, wreck) = _decide(_wreck_beside_car(1e-3, GAP))
    assert agree and not car.crashed
    assert tw.locked[tw.slots.index(car)] and not tw.locked[tw.slots.index(wreck)]
    assert tw.flagged and tw.flagged_2d


def test_obstacle_impact_decided_by_a_longitudinal_margin_is_flagged():
    """An agent on the dropped lane (y = 8, heading 0, 25 m/s constant) whose swept front reaches the obstacle's rear
    (x = 299) ``GAP`` short of it at the second-to-last frame: no impact this step; a jitter of +GAP in x crashes it."""

    def arrange(agents, traffic, net, sim):
        frames, dt = sim.frames, sim.dt
        _place(agents[2], net, 299.0 - 2.5 - frames * 25.0 * dt - GAP, 8.0, 25.0)
        return agents[2]

    tw, agree, agent = _decide(arrange)
    assert agree and not agent.crashed and agent.impact is not None  # impact pending for the next step
    assert tw.locked[2]
    assert tw.flagged and tw.flagged_2d


def test_axis_locked_vehicles_are_bit_identical_in_sampled_states():
    """The premise of the exemption, on sampled states (random actions, crashes continue: obstacle impacts, wrecks):
    every axis-locked vehicle ends the step with highway-env's ``y`` and heading, bit for bit; the 2-D jitter flags at
    least as much as the narrowed one."""
    rep = one_step_report(ENV_ID, n_states=40, seed=8, config={"terminate_on_any_crash": False})
    assert not rep.locked_differs and not rep.mismatches
    assert rep.n_flagged <= rep.n_flagged_2d
