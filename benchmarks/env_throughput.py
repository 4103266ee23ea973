"""Joint env steps per second: stock highway-env vs ours, side by side in one process.

Variants per scenario (same random joint actions, resets counted in the time):

* ``stock``        stock highway-env on the scenario's stock config, at its default frequencies (intersection 15 Hz);
* ``stock@ours``   the same stock env at our simulation / policy frequencies (what the frequency choice alone buys);
* ``stock+fast``   that env with its road rebuilt on the fast road classes (``fastsim.fast_road_from``; its vehicles
                   stay stock): *identical* trajectories to ``stock@ours`` (tested), so the ratio between the two is
                   the code speed-up alone;
* ``ours``         the project's ``TrustComm/...`` gym id (scenario + fast road + fast vehicle classes + vectorised ego
                   lidar + centralised wrapper), when :mod:`sb3_trustcomm.envs` imports; otherwise the row says why;
* ``ours-stock``   the same id with ``fast_sim=False`` (stock highway-env road and vehicle code): *bit-identical*
                   episodes to ``ours`` (tests/test_fast_vehicle.py), so ``ours / ours-stock`` is our code speed-up alone.
* ``batched@B``    the batched backend (:func:`sb3_trustcomm.make_batched_vec_env`, B worlds as numpy arrays, the
                   same model to 1e-6 m per decision step: tests/test_batched_equivalence.py), one row per B in
                   ``--batch-sizes``; a vec step counts B joint steps; ``x ours`` = its rate / the ``ours`` row.

Stock envs observe with ``MultiAgentObservation(LidarObservation(cells=16, maximum_range=80))`` (the research note's
benchmark, the stock sensor closest to ours) and act with ``MultiAgentAction(DiscreteMetaAction)``. Variants run in
interleaved rounds so that load from other processes hits them alike; on a shared machine compare the ratios, not the
absolute numbers.

Baselines: every ``stock`` row runs at highway-env's default simulation frequency (15 Hz; policy 1 Hz), every
``stock@ours`` row at our 5/1 Hz. For the highway that is ``highway-fast-v0`` (3 lanes, traffic collision checks off,
like ours) with our counts (4 agents, 10 traffic cars, 25 s) at 15 Hz; ``highway-fast-v0``'s own 5 Hz setting is the
``stock@ours`` row. Until 2026-12-15 the highway ``stock`` row ran at 5 Hz (so its ``x stock`` was what is now
``x stock@ours``, 3.7-4.0x), and before that with 20 traffic cars instead of our 10.

Usage::

    python benchmarks/env_throughput.py                     # all scenarios, ~4 s per variant (well under 2 min)
    python benchmarks/env_throughput.py --seconds 10 --scenarios intersection4 highway
    python benchmarks/env_throughput.py --profile ours --scenarios intersection4   # cProfile top entries of one variant
    python benchmarks/env_throughput.py --scenarios intersection4v1 --variants ours batched   # v1: fast path vs batched
    python benchmarks/env_throughput.py --scenarios highwayv1 mergev1 --variants ours batched

The v1 scenarios (``intersection4v1``, ``intersection8v1``: occluded corners, no traffic, 45 s; ``highwayv1``,
``mergev1``: the barrier roads of Highway-v1 / LaneMerge-v1) are not in the default list (it reproduces RESULTS.md
section 1); their ``stock`` rows are the closest stock envs, not like-for-like (intersection: without spawned traffic,
with its challenger car, no occluders; highway-fast-v0 / merge-v0 on their own roads), so compare ``ours`` and
``batched`` there. The table ends with the 1-minute load average at the start and the end of the run.
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import highway_env  # noqa: F401  (registers the stock ids)
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from sb3_trustcomm.envs.fastsim import fast_road_from

LIDAR = {"type": "MultiAgentObservation", "observation_config": {"type": "LidarObservation", "cells": 16, "maximum_range": 80}}


def _action(longitudinal_only: bool) -> dict:
    return {
        "type": "MultiAgentAction",
        "action_config": {"type": "DiscreteMetaAction", "lateral": not longitudinal_only, "longitudinal": True},
    }


@dataclass(frozen=True)
class Scenario:
    """A paper scenario: its closest stock env/config and the project's gym id."""

    name: str
    stock_id: str
    stock_config: dict
    ours_id: str
    notes: str


SCENARIOS: dict[str, Scenario] = {
    "intersection4": Scenario(
        "intersection4",
        "intersection-multi-agent-v1",
        {"controlled_vehicles": 4, "observation": LIDAR, "action": _action(True)},
        "TrustComm/Intersection-v0",
        "4 agents + IDM traffic",
    ),
    "intersection8": Scenario(
        "intersection8",
        "intersection-multi-agent-v1",
        {"controlled_vehicles": 8, "observation": LIDAR, "action": _action(True)},
        "TrustComm/Intersection8-v0",
        "8 agents (stock spawn overlaps: short episodes)",
    ),
    "highway": Scenario(
        "highway",
        "highway-fast-v0",
        # Like-for-like with TrustComm/Highway-v0: 4 agents, 10 traffic cars, 3 lanes, 25 s episodes, traffic collision
        # checks off (what highway-fast-v0 adds over highway-v0), 16-cell 80 m lidar, at highway-env's default 15 Hz
        # simulation frequency like the intersection rows (highway-fast-v0's own 5 Hz is the stock@ours row). Left
        # different: stock spawns (egos scattered between the traffic), stock termination (agent 0's crash ends the
        # episode) and the stock reward.
        {
            "controlled_vehicles": 4,
            "vehicles_count": 10,
            "duration": 25,
            "simulation_frequency": 15,
            "observation": LIDAR,
            "action": _action(False),
        },
        "TrustComm/Highway-v0",
        "stock = highway-fast-v0 with OUR counts (4 agents, 10 traffic cars, 3 lanes, 25 s) at highway-env's default "
        "15 Hz; stock@ours = the same at 5/1 Hz (= highway-fast-v0's own frequencies)",
    ),
    "merge": Scenario(
        "merge",
        "merge-v0",
        {"observation": {"type": "LidarObservation", "cells": 16, "maximum_range": 80}},
        "TrustComm/LaneMerge-v0",
        "stock merge-v0 has ONE ego (single-agent obs/action): x stock / x stock@ours compare different setups; "
        "x ours-stock (same multi-agent setup, bit-identical episodes) is the like-for-like code speed-up",
    ),
    **{
        f"intersection{n}v1": Scenario(
            f"intersection{n}v1",
            "intersection-multi-agent-v1",
            {
                "controlled_vehicles": n,
                "initial_vehicle_count": 0,
                "spawn_probability": 0.0,
                "duration": 45,
                "observation": LIDAR,
                "action": _action(True),
            },
            ours_id,
            f"{n} agents, no traffic, occluded corners (v1); stock = intersection-multi-agent-v1 without spawned traffic "
            "(plus its challenger car, no occluders): compare ours and batched",
        )
        for n, ours_id in ((4, "TrustComm/Intersection-v1"), (8, "TrustComm/Intersection8-v1"))
    },
    "highwayv1": Scenario(
        "highwayv1",
        "highway-fast-v0",
        {"controlled_vehicles": 4, "vehicles_count": 7, "duration": 17, "observation": LIDAR, "action": _action(False)},
        "TrustComm/Highway-v1",
        "v1: 4 agents, 7 IDM cars, barrier + dropped right lane, 17 s; stock = highway-fast-v0 with 4 agents and 7 cars "
        "(another road): compare ours and batched",
    ),
    "mergev1": Scenario(
        "mergev1",
        "merge-v0",
        {"observation": {"type": "LidarObservation", "cells": 16, "maximum_range": 80}},
        "TrustComm/LaneMerge-v1",
        "v1: 4 agents, 6 IDM cars, noise barrier, 60 m merge window, 20 s; stock merge-v0 has ONE ego: compare ours and "
        "batched",
    ),
}
DEFAULT_SCENARIOS = ("intersection4", "intersection8", "highway", "merge")

VARIANTS = ("stock", "stock@ours", "stock+fast", "ours-stock", "ours", "batched")
BATCH_SIZES = (1, 4, 16, 64, 256)


@dataclass
class BatchedRunner:
    """The batched backend with ``n_envs`` worlds, seeded random joint actions; one vec step = ``n_envs`` joint steps."""

    name: str
    env: Any
    rng: np.random.Generator
    steps: int = 0
    seconds: float = 0.0
    episodes: int = 0
    frequencies: str = ""
    cpu: float = 0.0

    def run(self, n_steps: int, max_seconds: float) -> None:
        env, start, done, cpu0 = self.env, time.perf_counter(), 0, time.process_time()
        shape = (env.num_envs, env.n_agents)
        while done < n_steps and time.perf_counter() - start < max_seconds:
            _, _, dones, _ = env.step(self.rng.integers(0, 7, size=shape))
            self.episodes += int(dones.sum())
            done += env.num_envs
        self.seconds += time.perf_counter() - start
        self.cpu += time.process_time() - cpu0
        self.steps += done

    @property
    def rate(self) -> float:
        return self.steps / self.seconds if self.seconds > 0 else float("nan")


@dataclass
class Runner:
    """One env variant, stepped with seeded random joint actions; accumulates steps and seconds over rounds."""

    name: str
    env: Any
    sample: Callable[[], Any]
    steps: int = 0
    seconds: float = 0.0
    episodes: int = 0
    frequencies: str = ""
    cpu: float = 0.0
    _needs_reset: bool = field(default=True, repr=False)

    def run(self, n_steps: int, max_seconds: float) -> None:
        start, cpu0 = time.perf_counter(), time.process_time()
        done = 0
        while done < n_steps and time.perf_counter() - start < max_seconds:
            if self._needs_reset:
                self.env.reset(seed=self.episodes)
                self.episodes += 1
                self._needs_reset = False
            _, _, terminated, truncated, _ = self.env.step(self.sample())
            if isinstance(terminated, tuple):  # stock -v1 MultiAgentWrapper semantics are bypassed (unwrapped)
                terminated = all(terminated)
            self._needs_reset = bool(terminated or truncated)
            done += 1
        self.seconds += time.perf_counter() - start
        self.cpu += time.process_time() - cpu0
        self.steps += done

    @property
    def rate(self) -> float:
        return self.steps / self.seconds if self.seconds > 0 else float("nan")


def _stock_env(scenario: Scenario, frequencies: tuple[int, int] | None, fast: bool) -> tuple[Any, str]:
    config = dict(scenario.stock_config)
    if frequencies is not None:
        config["simulation_frequency"], config["policy_frequency"] = frequencies
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gym.make(scenario.stock_id, config=config).unwrapped
    if fast:
        name = "_make_road" if hasattr(env, "_make_road") else "_create_road"
        build = getattr(env, name)

        def build_fast(*args: Any, **kwargs: Any) -> None:
            build(*args, **kwargs)
            env.road = fast_road_from(env.road)

        setattr(env, name, build_fast)  # this env instance only
    return env, f"{env.config['simulation_frequency']}/{env.config['policy_frequency']} Hz"


def _tuple_sampler(env: Any, rng: np.random.Generator) -> Callable[[], Any]:
    def sample() -> Any:
        space = env.action_space  # re-read: highway-env rebuilds the spaces on every reset
        if hasattr(space, "spaces"):
            return tuple(int(rng.integers(s.n)) for s in space.spaces)
        return int(rng.integers(space.n))

    return sample


def _ours_env(scenario: Scenario, fast_sim: bool = True) -> tuple[Any, tuple[int, int], str]:
    import sb3_trustcomm.envs  # noqa: F401  (registers the TrustComm ids)

    env = gym.make(scenario.ours_id, config={"fast_sim": fast_sim})
    base = env.unwrapped
    cfg = base.scenario.config if hasattr(base, "scenario") else base.config
    freqs = (int(cfg["simulation_frequency"]), int(cfg["policy_frequency"]))
    return env, freqs, f"{freqs[0]}/{freqs[1]} Hz"


def build_runners(
    scenario: Scenario, variants: list[str], seed: int = 0, batch_sizes: tuple[int, ...] = BATCH_SIZES
) -> tuple[dict[str, Any], dict[str, str]]:
    """Create the requested variants; a variant that cannot be built is reported in the second dict."""
    runners: dict[str, Any] = {}
    missing: dict[str, str] = {}
    if "batched" in variants:
        from sb3_trustcomm.batched import make_batched_vec_env

        for b in batch_sizes:
            try:
                venv = make_batched_vec_env(scenario.ours_id, n_envs=b, seed=seed, render=False)
                venv.reset()
                c = venv.sim.config
                label = f"{c['simulation_frequency']}/{c['policy_frequency']} Hz"
                runners[f"batched@{b}"] = BatchedRunner(f"batched@{b}", venv, np.random.default_rng(seed), frequencies=label)
            except Exception as exc:
                missing["batched"] = f"{type(exc).__name__}: {exc}"
                break
    our_freqs = (5, 1)  # the project's defaults, used when the TrustComm envs are not importable
    for variant, fast_sim in (("ours", True), ("ours-stock", False)):
        if variant not in variants:
            continue
        try:
            env, our_freqs, label = _ours_env(scenario, fast_sim)
            env.action_space.seed(seed)
            runners[variant] = Runner(variant, env, env.action_space.sample, frequencies=label)
        except Exception as exc:  # report, keep benchmarking the stock variants
            missing[variant] = f"{type(exc).__name__}: {exc}"
    for variant, freqs, fast in (("stock", None, False), ("stock@ours", our_freqs, False), ("stock+fast", our_freqs, True)):
        if variant in variants:
            env, label = _stock_env(scenario, freqs, fast)
            runners[variant] = Runner(variant, env, _tuple_sampler(env, np.random.default_rng(seed)), frequencies=label)
    return runners, missing


def benchmark(
    scenario: Scenario,
    variants: list[str],
    seconds: float,
    rounds: int,
    chunk: int,
    batch_sizes: tuple[int, ...] = BATCH_SIZES,
) -> tuple[dict, dict]:
    runners, missing = build_runners(scenario, variants, batch_sizes=batch_sizes)
    for runner in runners.values():  # warm-up: first reset, lane-grid cells, imports
        runner.run(3, seconds)
        runner.steps, runner.seconds, runner.cpu = 0, 0.0, 0.0
    for _ in range(rounds):
        for runner in runners.values():
            runner.run(chunk, seconds / rounds)
    return runners, missing


def _fmt(x: float) -> str:
    return f"{x:8.1f}" if np.isfinite(x) else "       -"


def print_table(results: list[tuple[Scenario, dict[str, Runner], dict[str, str]]]) -> None:
    header = (
        f"{'scenario':<14} {'variant':<11} {'sim/pol':>9} {'steps':>6} {'eps':>4} {'steps/s':>8} "
        f"{'x stock':>8} {'x stock@ours':>12} {'x ours-stock':>12} {'x ours':>8} {'cpu st/s':>9}"
    )
    print(header)
    print("-" * len(header))
    for scenario, runners, missing in results:
        base = runners["stock"].rate if "stock" in runners else float("nan")
        same = runners["stock@ours"].rate if "stock@ours" in runners else float("nan")
        ours_stock = runners["ours-stock"].rate if "ours-stock" in runners else float("nan")
        ours = runners["ours"].rate if "ours" in runners else float("nan")
        names = [v for v in VARIANTS if v != "batched"] + [k for k in runners if k.startswith("batched@")]
        for variant in [*names, "batched"]:
            if variant in runners:
                r = runners[variant]
                print(
                    f"{scenario.name:<14} {variant:<11} {r.frequencies:>9} {r.steps:>6} {r.episodes:>4} {_fmt(r.rate)} "
                    f"{_fmt(r.rate / base)} {_fmt(r.rate / same):>12} {_fmt(r.rate / ours_stock):>12} {_fmt(r.rate / ours)} "
                    f"{_fmt(r.steps / r.cpu if r.cpu > 0 else float('nan')):>9}"
                )
            elif variant in missing:
                print(f"{scenario.name:<14} {variant:<11} unavailable ({missing[variant][:80]})")
        print(f"{'':<14} note: {scenario.notes}")
        print()
    print("x stock = steps/s / stock highway-env at its default frequencies; x stock@ours = same env at our frequencies.")
    print("stock+fast has trajectories identical to stock@ours (tests/test_fast_road.py), ours identical to ours-stock")
    print("(fast_sim=False; tests/test_fast_vehicle.py); resets are included in the time. cpu st/s = steps per second")
    print("of this process's CPU time (time.process_time): less sensitive than wall time to other jobs on the machine.")


def profile_variant(scenario: Scenario, variant: str, seconds: float, top: int) -> None:
    runners, missing = build_runners(scenario, [variant], batch_sizes=(64,))
    key = next((k for k in runners if k.split("@")[0] == variant), variant)
    if key not in runners:
        raise SystemExit(f"{variant} unavailable: {missing.get(variant)}")
    runner = runners[key]
    runner.run(3, seconds)
    profiler = cProfile.Profile()
    profiler.enable()
    runner.run(10**9, seconds)
    profiler.disable()
    print(f"{scenario.name} / {variant}: {runner.rate:.1f} steps/s under cProfile ({runner.steps} steps)")
    pstats.Stats(profiler).sort_stats("tottime").print_stats(top)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenarios", nargs="+", choices=list(SCENARIOS), default=list(DEFAULT_SCENARIOS))
    parser.add_argument("--variants", nargs="+", choices=VARIANTS, default=list(VARIANTS))
    parser.add_argument("--seconds", type=float, default=4.0, help="time budget per variant and scenario [s]")
    parser.add_argument("--rounds", type=int, default=4, help="interleaved rounds per variant")
    parser.add_argument("--chunk", type=int, default=10**6, help="max steps per variant per round")
    parser.add_argument("--batch-sizes", nargs="+", type=int, default=list(BATCH_SIZES), help="worlds B of the batched rows")
    parser.add_argument("--profile", choices=VARIANTS, help="cProfile one variant instead of the table")
    parser.add_argument("--top", type=int, default=25, help="profile entries to print")
    args = parser.parse_args(argv)
    warnings.filterwarnings("ignore", category=DeprecationWarning)
    if args.profile:
        for name in args.scenarios:
            profile_variant(SCENARIOS[name], args.profile, args.seconds, args.top)
        return
    load_start = os.getloadavg()[0]
    results = []
    for name in args.scenarios:
        scenario = SCENARIOS[name]
        runners, missing = benchmark(scenario, args.variants, args.seconds, args.rounds, args.chunk, tuple(args.batch_sizes))
        results.append((scenario, runners, missing))
    print_table(results)
    print(f"load average (1 min, {os.cpu_count()} cores): {load_start:.2f} at the start, {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
