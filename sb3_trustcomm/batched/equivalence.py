"""Equivalence checks between the batched backend and the highway-env backend (issue 12 item 3).

Stated equivalence (bit-identity is impossible: the array code sums in another order):

1. **One decision step** (:func:`one_step_report`): states sampled from highway-env episodes (random joint actions) are
   copied into a batched world; both backends then take the same joint action for one policy step (all frames, rules,
   collisions, arrival, despawn; the spawn try is switched off on both sides for that step). Every vehicle must agree
   within 1e-6 m (position), 1e-8 rad (heading), 1e-6 m/s (speed), the observation within 1e-6, the reward within
   1e-9, and every discrete outcome (lane, target lane, yielding, crashed, present, arrived) must be identical, except
   in states *flagged as near-ties*: states where the batched backend's own discrete outcome changes when the
   positions are jittered by ``jitter`` metres, except coordinates that both backends compute bit for bit (see
   :func:`twin_jitter`). Flagged states must stay under 0.5 %. States with a contact tie (see :class:`StepReport`)
   are counted, and their mismatches kept apart.
2. **Replay** (:func:`replay_report`): a recorded highway-env episode (actions + the vehicles it spawned) is replayed
   in a batched world from the same start; trajectories must stay within 1e-3 m until the first flagged near-tie.
3. **Closed loop**: success / crash rates of both backends under the same policy (benchmarks/batched_equivalence.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

import sb3_trustcomm.batched.dynamics as dynamics
from sb3_trustcomm.batched.convert import from_highway_env
from sb3_trustcomm.batched.factory import make_batched_vec_env, reference_env

__all__ = ["StepReport", "TwinStep", "one_step_report", "replay_report", "step_twins", "twin_jitter"]

TOL = {"pos": 1e-6, "heading": 1e-8, "speed": 1e-6, "obs": 1e-6, "reward": 1e-9}


@dataclass
class StepReport:
    """Outcome of :func:`one_step_report`. ``mismatches``: (state, message) of unflagged states that disagree, except
    those with a *contact tie* (``contact_mismatches``: a collision test of the batched world came within
    :data:`~sb3_trustcomm.batched.rules.TIE` of the other answer, typically two cars left exactly touching by an
    impact, where the backends' last-bit rounding picks which impact wins; a jitter does not survive the impact, so
    these are not flagged); ``n_flagged_agree``: flagged states that still agree with highway-env in every check;
    ``n_flagged_2d``: states a full 2-D jitter of every vehicle would flag (the criterion before :func:`twin_jitter`
    kept the lateral coordinate of axis-locked vehicles fixed; same jitter draws); ``locked_differs``: states where an
    axis-locked vehicle's ``y`` or heading after the step is not bit-identical to highway-env's (the premise of the
    exemption; must stay empty)."""

    n_states: int = 0
    n_flagged: int = 0
    n_flagged_agree: int = 0
    n_flagged_2d: int = 0
    locked_differs: list[int] = field(default_factory=list)
    n_lane_changes: int = 0  # compared states in which some vehicle moved to another lane of its road
    n_contact_ties: int = 0  # states with a collision test within rules.TIE of the other answer
    contact_mismatches: list[tuple[int, str]] = field(default_factory=list)  # unflagged mismatches in those states
    max_err: dict[str, float] = field(default_factory=lambda: {k: 0.0 for k in TOL})
    mismatches: list[tuple[int, str]] = field(default_factory=list)

    @property
    def flagged_fraction(self) -> float:
        return self.n_flagged / max(self.n_states, 1)


def _discrete(sim: Any, w: int) -> tuple:
    st, ag = sim.state, sim.agents
    p = st.present[w]
    return (
        tuple(p),
        tuple(np.where(p, st.lane[w], -1)),
        tuple(np.where(p, st.target_lane[w], -1)),
        tuple(st.yielding[w] & p),
        tuple(st.crashed[w] & p),
        tuple(ag.arrived[w]),
        tuple(ag.crashed[w]),
        tuple(sim.info(w).get("merged", ())),
    )


def _hw_discrete(scenario: Any, slots: list[Any], geo: Any) -> tuple:
    on_road = {id(v) for v in scenario.road.vehicles}
    p = [v is not None and id(v) in on_road for v in slots]
    lane = [geo.lane_id(v.lane_index) if q else -1 for v, q in zip(slots, p, strict=True)]
    tl = [geo.lane_id(v.target_lane_index) if q else -1 for v, q in zip(slots, p, strict=True)]
    yl = [q and bool(getattr(v, "is_yielding", False)) for v, q in zip(slots, p, strict=True)]
    cr = [q and bool(v.crashed) for v, q in zip(slots, p, strict=True)]
    return (
        tuple(p),
        tuple(lane),
        tuple(tl),
        tuple(yl),
        tuple(cr),
        tuple(scenario.agent_arrived),
        tuple(scenario.agent_crashed),
        tuple(getattr(scenario, "agent_merged", ())),
    )


def one_step_report(
    env_id: str = "TrustComm/Intersection-v0",
    n_states: int = 200,
    seed: int = 0,
    config: dict[str, Any] | None = None,
    jitter: float = 1e-6,
    n_jitter: int = 4,
    policy: str = "random",
) -> StepReport:
    """Check ``n_states`` one-step transitions (see the module docstring), seeded. ``policy``: ``"random"`` joint
    actions, or ``"planner"``: the id's full-information reference planner with each agent's action replaced by a
    random one with probability 0.2 (longer episodes: merges, lane changes, arrivals)."""
    ref = reference_env(env_id, config)
    venv = make_batched_vec_env(env_id, n_envs=1 + 2 * n_jitter, seed=seed, config=config, render=False)
    sim, geo, scen = venv.sim, venv.sim.geo, ref.scenario
    rng = np.random.default_rng(seed)
    rep = StepReport()
    spawn_p = scen.config.get("spawn_probability")  # the intersection's spawn try (the merge family spawns nothing)
    sim.config = {**sim.config, "spawn_probability": 0.0}
    _obs, _ = ref.reset(seed=seed)
    actor = _actor(env_id, ref, policy, rng)
    episode_seed = seed
    while rep.n_states < n_states:
        action = actor()
        compare = bool(rng.uniform() < 0.5)
        if not compare:
            if spawn_p is not None:
                scen.config["spawn_probability"] = spawn_p
            _, _, term, trunc, _ = ref.step(action)
        else:
            if spawn_p is not None:
                scen.config["spawn_probability"] = 0.0
            tw = step_twins(sim, scen, action, rng, jitter)
            hw_obs, hw_rew, term, trunc, _ = ref.step(action)
            slots, out, flagged = tw.slots, tw.out, tw.flagged
            rep.n_states += 1
            rep.n_flagged_2d += tw.flagged_2d
            rep.n_flagged += flagged
            rep.n_contact_ties += tw.contact
            if _locked_differs(sim, scen, slots, tw.locked):
                rep.locked_differs.append(rep.n_states - 1)
            if not flagged:
                msg = _compare(sim, scen, slots, geo, out, hw_obs, hw_rew, term, trunc, rep)
                if msg:
                    (rep.contact_mismatches if tw.contact else rep.mismatches).append((rep.n_states - 1, msg))
                lane, lane_before = sim.state.lane[0], tw.lane_before
                same_road = (geo.from_node[lane] == geo.from_node[lane_before]) & (
                    geo.to_node[lane] == geo.to_node[lane_before]
                )
                rep.n_lane_changes += bool((sim.state.present[0] & same_road & (lane != lane_before)).any())
            else:
                rep.n_flagged_agree += not _compare(sim, scen, slots, geo, out, hw_obs, hw_rew, term, trunc, StepReport())
        if term or trunc:
            episode_seed += 1
            ref.reset(seed=episode_seed)
            actor = _actor(env_id, ref, policy, rng)
    ref.close()
    return rep


@dataclass
class TwinStep:
    """One decision step of :func:`step_twins`: ``slots`` (the highway-env vehicle of every slot), ``out`` (the sim's
    step output), ``locked (n_slots,)`` (the axis-locked vehicles of :func:`twin_jitter`), ``flagged`` (a twin of the
    flagging set changed a discrete outcome), ``flagged_2d`` (a twin with the full 2-D jitter did), ``contact`` (a
    collision test of world 0 within :data:`~sb3_trustcomm.batched.rules.TIE` of the other answer), ``lane_before``."""

    slots: list[Any]
    out: dict[str, Any]
    locked: np.ndarray
    flagged: bool
    flagged_2d: bool
    contact: bool
    lane_before: np.ndarray


def step_twins(sim: Any, scen: Any, action: np.ndarray, rng: np.random.Generator, jitter: float = 1e-6) -> TwinStep:
    """Copy the highway-env scenario ``scen`` into every world of ``sim`` (``1 + 2 n`` worlds), jitter the twins
    (:func:`twin_jitter`, ``n`` draws of ``U(-jitter, jitter)`` from ``rng``) and take the joint ``action (N,)`` in
    all of them. World 0 is the unjittered copy to compare with highway-env's own step (not taken here)."""
    n = (sim.n_worlds - 1) // 2
    if sim.n_worlds != 1 + 2 * n or n < 1:
        raise ValueError(f"step_twins needs 1 + 2 n worlds (n >= 1), got {sim.n_worlds}")
    joint = np.tile(action, (sim.n_worlds, 1))
    slots = _load(scen, sim)
    present = sim.state.present[0].copy()
    draws = [rng.uniform(-jitter, jitter, size=(int(present.sum()), 2)) for _ in range(n)]
    locked = present & (sim.state.heading[0] == 0.0)
    if locked.any():  # pass 1: which of them stay axis-locked through every frame of world 0
        locked = _axis_locked(sim, joint, locked)
        _load(scen, sim)
    twin_jitter(sim, present, draws, locked)
    lane_before = sim.state.lane[0].copy()
    ties_before = int(sim.state.ties[0])
    out = sim.step(joint)
    base = _discrete(sim, 0)
    return TwinStep(
        slots=slots,
        out=out,
        locked=locked,
        flagged=any(_discrete(sim, w) != base for w in range(1 + n, sim.n_worlds)),
        flagged_2d=any(_discrete(sim, w) != base for w in range(1, 1 + n)),
        contact=int(sim.state.ties[0]) > ties_before,
        lane_before=lane_before,
    )


def _load(scen: Any, sim: Any) -> list[Any]:
    """Copy the reference scenario into every world of ``sim``. :return: the highway-env vehicle of every slot"""
    slots: list[Any] = []
    for w in range(sim.n_worlds):
        slots = from_highway_env(scen, sim, w)
    return slots


def twin_jitter(sim: Any, present: np.ndarray, draws: list[np.ndarray], locked: np.ndarray) -> None:
    """Jitter the twin worlds of ``sim`` (``1 + 2 n`` worlds, all copies of world 0) for the near-tie flag, in place.

    Worlds ``1..n`` get the draws ``(n_present, 2)`` on the positions of the ``present (n_slots,)`` vehicles: the
    full 2-D jitter (reported as ``StepReport.n_flagged_2d``). Worlds ``n+1..2n`` get the same draws except on the
    ``y`` of the *axis-locked* vehicles ``locked (n_slots,)``: those whose heading is exactly 0.0 before the step and
    after every frame of the unjittered world 0, and that receive no impact while a vehicle that is not axis-locked
    is within collision reach. Only worlds ``n+1..2n`` flag a state.

    Why the lateral coordinate of an axis-locked vehicle is not jittered: the jitter stands for the slack within which
    the two backends are only required to agree (positions within 1e-6 m, since they round differently), so a state is
    a near-tie when an outcome changes inside that slack. A coordinate that both compute bit for bit has no slack. With
    heading exactly 0, both evaluate ``cos = 1`` and ``sin = 0`` exactly, so ``y`` advances by exactly 0 each frame
    (bit-identical inputs, bit-identical ``y``), the rectangle's ``y`` extents are the same single roundings of
    ``y -+ WIDTH / 2``, the edge normals are exactly ``(0, +-1)`` and ``(+-1, 0)``, and against another axis-locked
    vehicle or a road obstacle (at rest, heading 0, the same geometry in both backends) the separating distance along
    ``(0, +-1)`` and an impact translation along it are the same operations on the same bits. A lateral jitter there
    models a disagreement neither backend can produce. Highway-v1's case: an agent driving into the obstacle of the
    dropped lane (``y = 8``) is pushed out sideways by exactly its 2 m ``y`` overlap (less than its swept ``x``
    overlap), to ``y = 6`` exactly, where it exactly touches a car on the lane beside it (``y = 4``): static
    distance ``5.0 - 5.0 = 0``, a crash in both backends, undone by any lateral jitter. The ``x`` of axis-locked
    vehicles (advanced by ``v dt``, speeds summed in another order) keeps the jitter; so does every vehicle that is not
    axis-locked, and through it every interaction with one (a tilted partner's corner). An impact from such a partner
    unlocks the vehicle it hits: its translation is computed from the partner's rounded corners (without that rule, a
    wreck's ``y`` differed from highway-env's by one ulp in 1-16 of 1000 states of the v0 road ids). The premise is
    checked on every compared state: ``StepReport.locked_differs`` lists the states where an axis-locked
    vehicle's ``y`` or heading after the step is not bit-identical to highway-env's (tests/test_batched_near_ties.py
    has constructed ties on both sides of the line).
    """
    n = len(draws)
    for t, d in enumerate(draws):
        sim.state.pos[1 + t, present] += d
        narrowed = d.copy()
        narrowed[locked[present], 1] = 0.0
        sim.state.pos[1 + n + t, present] += narrowed
    sim.state.refresh(sim.geo)


def _axis_locked(sim: Any, joint: np.ndarray, candidates: np.ndarray) -> np.ndarray:
    """Step ``sim`` once; :return: the ``candidates (n_slots,)`` (heading 0 before the step) that stay axis-locked in
    world 0: heading exactly 0.0 after every frame, and no impact received while a vehicle that is not axis-locked is
    within collision reach (such an impact's translation carries that vehicle's rounding)."""
    st, locked = sim.state, candidates.copy()
    reach0 = float(np.hypot(dynamics.LENGTH, dynamics.WIDTH))
    substep = sim.substep

    def recorded(*args: Any) -> None:
        substep(*args)
        locked[:] &= st.heading[0] == 0.0
        hit, other = locked & st.has_impact[0], st.present[0] & ~locked
        if hit.any() and other.any():
            d = np.linalg.norm(st.pos[0, hit][:, None] - st.pos[0, other][None], axis=-1)
            reach = reach0 + np.maximum(st.speed[0, hit][:, None], st.speed[0, other][None]) * sim.dt
            locked[np.nonzero(hit)[0][(d <= reach).any(axis=1)]] = False

    sim.substep = recorded
    try:
        sim.step(joint)
    finally:
        del sim.substep
    return locked


def _locked_differs(sim: Any, scen: Any, slots: list[Any], locked: np.ndarray) -> bool:
    """Whether an axis-locked vehicle still on both roads ends the step with another ``y`` or heading than highway-env."""
    on_road = {id(v) for v in scen.road.vehicles}
    st = sim.state
    for k in np.nonzero(locked)[0]:
        v = slots[k]
        if st.present[0, k] and id(v) in on_road and (st.pos[0, k, 1] != v.position[1] or st.heading[0, k] != v.heading):
            return True
    return False


def _actor(env_id: str, ref: Any, policy: str, rng: np.random.Generator):
    """Joint actions for the reference env ``ref`` after its reset (see :func:`one_step_report`)."""
    if policy == "random":
        return lambda: rng.integers(0, 7, size=ref.n_agents)
    if policy != "planner":
        raise ValueError(f"policy={policy!r} is invalid: must be 'random' or 'planner'")
    from sb3_trustcomm.planners import PLANNERS

    planner = PLANNERS[env_id]["full"]()
    planner.reset(ref)

    def act() -> np.ndarray:
        explore = rng.uniform(size=ref.n_agents) < 0.2
        return np.where(explore, rng.integers(0, 7, size=ref.n_agents), planner.act(ref))

    return act


def _compare(sim, scen, slots, geo, out, hw_obs, hw_rew, term, trunc, rep: StepReport) -> str:
    st = sim.state
    if _discrete(sim, 0) != _hw_discrete(scen, slots, geo):
        return f"discrete outcome differs: batched {_discrete(sim, 0)} vs highway-env {_hw_discrete(scen, slots, geo)}"
    errs = {"pos": 0.0, "heading": 0.0, "speed": 0.0}
    for k, v in enumerate(slots):
        if v is None or not (st.present[0, k] or k < sim.n_agents):
            continue
        errs["pos"] = max(errs["pos"], float(np.abs(st.pos[0, k] - v.position).max()))
        errs["heading"] = max(errs["heading"], abs(float(st.heading[0, k] - v.heading)))
        errs["speed"] = max(errs["speed"], abs(float(st.speed[0, k] - v.speed)))
    errs["obs"] = float(np.abs(out["obs"][0] - hw_obs["obs"]).max())
    errs["reward"] = abs(float(out["reward"][0]) - float(hw_rew))
    for k, e in errs.items():
        rep.max_err[k] = max(rep.max_err[k], e)
    bad = [f"{k} error {e:.3g} > {TOL[k]:g}" for k, e in errs.items() if e > TOL[k]]
    if bool(out["terminated"][0]) != bool(term) or bool(out["truncated"][0]) != bool(trunc):
        bad.append("termination differs")
    return "; ".join(bad)


def replay_report(
    env_id: str = "TrustComm/Intersection-v0",
    n_episodes: int = 5,
    seed: int = 0,
    config: dict[str, Any] | None = None,
    policy: str = "random",
) -> list[tuple[int, int, float]]:
    """Replay ``n_episodes`` highway-env episodes (``policy`` as in :func:`one_step_report`) in a batched world,
    injecting the vehicles
    highway-env spawned. :return: per episode ``(steps compared, episode length, max position error [m])``; the
    comparison stops at the first step whose discrete outcome (lanes, yielding, crashes, presence) differs from
    highway-env's (then ``steps < length``).

    No jittered twin flags near-ties here: with random actions agents often crawl below ~0.5 m/s, where the steering
    law (gains divided by the speed) amplifies any perturbation a millionfold within a step or two: a twin started 1e-6 m
    away changes a discrete outcome in 9-14 of 30 episodes, one started 1e-10 m away drifts beyond 1e-4 m in 19-28 of
    30, while the backends mostly agree to the last bit. Such a crawl is also where the two can drift apart without a
    discrete difference (RESULTS.md section 8.1)."""
    ref = reference_env(env_id, config)
    venv = make_batched_vec_env(env_id, n_envs=1, seed=seed, config=config, render=False)
    sim, scen = venv.sim, ref.scenario
    sim.config = {**sim.config, "spawn_probability": 0.0}
    rng = np.random.default_rng(seed)
    results = []
    for ep in range(n_episodes):
        ref.reset(seed=seed + ep)
        actor = _actor(env_id, ref, policy, rng)
        slots = from_highway_env(scen, sim, 0)
        known = {id(v) for v in slots if v is not None}
        steps, err, length, done = 0, 0.0, 0, False
        diverged = False
        while not done:
            action = actor()
            sim.step(action[None])
            _, _, term, trunc, _ = ref.step(action)
            length += 1
            done = term or trunc
            if diverged:
                continue
            if _discrete(sim, 0)[:5] != _hw_discrete(scen, slots, sim.geo)[:5]:
                diverged = True
                continue
            for k, v in enumerate(slots):
                if v is not None and sim.state.present[0, k]:
                    err = max(err, float(np.abs(sim.state.pos[0, k] - v.position).max()))
            steps += 1
            for v in scen.road.vehicles:  # inject highway-env's spawns into free slots
                if id(v) not in known:
                    free = [k for k in range(sim.n_agents, sim.n_slots) if not sim.state.present[0, k]]
                    k = free[0]
                    _load_vehicle(sim, k, v)
                    slots[k] = v
                    known.add(id(v))
            # despawned slots keep their object; a removed vehicle is simply not present any more
        results.append((steps, length, err))
    ref.close()
    return results


def _load_vehicle(sim: Any, k: int, v: Any) -> None:
    st, geo = sim.state, sim.geo
    st.pos[0, k], st.heading[0, k], st.speed[0, k] = v.position, v.heading, v.speed
    st.lane[0, k], st.target_lane[0, k] = geo.lane_id(v.lane_index), geo.lane_id(v.target_lane_index)
    route = [geo.lane_id(r) for r in (v.route or [])]
    st.route[0, k, : len(route)] = route
    st.route_head[0, k], st.route_len[0, k] = 0, len(route)
    st.target_speed[0, k], st.delta[0, k], st.timer[0, k] = v.target_speed, getattr(v, "DELTA", 4.0), v.timer
    st.mobil[0, k], st.check[0, k] = bool(getattr(v, "enable_lane_change", False)), bool(v.check_collisions)
    st.present[0, k], st.yielding[0, k], st.crashed[0, k], st.has_impact[0, k] = True, False, False, False
    st.order[0, k] = st.next_order[0]
    st.next_order[0] += 1
    st.s_all[0, k], st.r_all[0, k] = geo.local_all(st.pos[0, k])
