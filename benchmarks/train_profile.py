"""Where one large-batch ``train()`` call of ``TrustCommPPO`` spends its time, and what more torch threads do to it.

Setup (RESULTS.md section 8.2, issue 12 item 5): the large-batch learner settings of
``benchmarks/policy_throughput.py`` (``LARGE``: 64 envs x 64 steps = 4096 samples, minibatch 2048, 4 epochs, PGD
messages reused from the rollout) with the zoo configs' auxiliary coefficients, on the CommRelay toy env by default
(the learner's cost alone). Per policy, ``learn()`` collects one rollout and runs one (warm-up) ``train()``; then, on
that same rollout:

1. **profile**: one ``train()`` under ``torch.profiler`` (CPU, 1 thread). Op groups by self CPU time: the ToM LSTM
   (every op with ``rnn`` / ``lstm`` in its name: ``mkldnn_rnn_layer`` forward and backward), matrix products
   (``mm``, ``bmm``, ``addmm``, ``baddbmm``), elementwise ``mul`` and the rest; the top ops; and the forward time of
   each sub-module of the communication network, inclusive (``record_function`` labels set by forward hooks; the
   backward is not attributed to modules, it shows in the op groups).
2. **threads**: ``train()`` with ``torch.set_num_threads(t)`` for each ``t`` of ``--threads``, alternated
   ``--repeats`` times: wall and CPU seconds per call (CPU = this process's ``time.process_time``).

Usage::

    python benchmarks/train_profile.py                        # TrustComm and MAGIC, threads 1 vs 2, 3 repeats
    python benchmarks/train_profile.py --policies TrustCommPolicy --threads 1 2 4 --repeats 2 --top 15

On a shared machine the thread timings depend on the load: compare the settings within one run, and say the load
(printed at the start and the end).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import torch as th
from torch import nn
from torch.profiler import ProfilerActivity, profile, record_function

sys.path.insert(0, str(Path(__file__).resolve().parent))
import policy_throughput as pt

LSTM_GROUP = "ToM LSTM (rnn/lstm ops)"
OP_GROUPS: dict[str, tuple[str, ...]] = {
    "matrix products (mm, bmm, addmm, baddbmm)": ("aten::mm", "aten::bmm", "aten::addmm", "aten::baddbmm"),
    "elementwise mul": ("aten::mul",),
}


def _group(name: str) -> str:
    """The op group of a profiler event name: the LSTM (``rnn`` / ``lstm`` in the name), :data:`OP_GROUPS`, ``other``."""
    if "rnn" in name.lower() or "lstm" in name.lower():
        return LSTM_GROUP
    return next((label for label, ops in OP_GROUPS.items() if name in ops), "other")


def build_model(policy: str, env_id: str, seed: int) -> Any:
    """A ``TrustCommPPO`` with the large-batch settings after ``learn`` of one rollout (and its first ``train()``)."""
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_trustcomm.ppo_trustcomm import TrustCommPPO

    pt.make_env(env_id)  # registers the id
    settings = pt.LARGE
    env = make_vec_env(
        env_id, n_envs=settings["n_envs"], seed=seed, env_kwargs={"config": {"attackers": [0]}, "render_mode": None}
    )
    tom, trust, recon = pt.ZOO_COEFS[policy]
    algo = {k: v for k, v in settings.items() if k != "n_envs"}
    model = TrustCommPPO(policy, env, tom_coef=tom, trust_coef=trust, recon_coef=recon, seed=seed, device="cpu", **algo)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model.learn(settings["n_envs"] * settings["n_steps"])
    return model


def _label_modules(modules: dict[str, nn.Module]) -> list[Any]:
    """Forward hooks that wrap each module's forward in ``record_function("module::<name>")``."""
    handles = []
    for name, module in modules.items():
        stack: list[Any] = []  # open contexts (a module may run again inside itself)

        def pre(mod: nn.Module, args: Any, _label: str = f"module::{name}", _stack: list[Any] = stack) -> None:
            _stack.append(record_function(_label))
            _stack[-1].__enter__()

        def post(mod: nn.Module, args: Any, out: Any, _stack: list[Any] = stack) -> None:
            _stack.pop().__exit__(None, None, None)

        handles += [module.register_forward_pre_hook(pre), module.register_forward_hook(post)]
    return handles


def profile_train(model: Any, top: int) -> dict[str, Any]:
    """One ``train()`` under ``torch.profiler`` (1 thread): op-group and sub-module shares of its CPU time."""
    th.set_num_threads(1)
    policy = model.policy
    modules = dict(policy.mlp_extractor.named_children())  # the communication network's parts
    modules.update(action_net=policy.action_net, value_net=policy.value_net)
    handles = _label_modules(modules)
    try:
        with profile(activities=[ProfilerActivity.CPU]) as prof, record_function("train()"):
            model.train()
    finally:
        for h in handles:
            h.remove()
    events = prof.key_averages()
    total = next(e.cpu_time_total for e in events if e.key == "train()")
    ops = [e for e in events if e.key != "train()" and not e.key.startswith("module::")]
    groups: dict[str, float] = {}
    for e in ops:
        groups[_group(e.key)] = groups.get(_group(e.key), 0.0) + e.self_cpu_time_total
    modules = {e.key.removeprefix("module::"): e.cpu_time_total for e in events if e.key.startswith("module::")}
    top_ops = sorted(ops, key=lambda e: -e.self_cpu_time_total)[:top]
    return {
        "total_s": total / 1e6,
        "groups": {k: v / total for k, v in sorted(groups.items(), key=lambda kv: -kv[1])},
        "modules": {k: v / total for k, v in sorted(modules.items(), key=lambda kv: -kv[1])},
        "top": [(e.key, e.self_cpu_time_total / total, e.count) for e in top_ops],
    }


def time_threads(model: Any, threads: list[int], repeats: int) -> dict[int, list[tuple[float, float]]]:
    """Wall and CPU seconds of ``train()`` per thread count, the settings alternated ``repeats`` times."""
    out: dict[int, list[tuple[float, float]]] = {t: [] for t in threads}
    for _ in range(repeats):
        for t in threads:
            th.set_num_threads(t)
            w0, c0 = time.perf_counter(), time.process_time()
            model.train()
            out[t].append((time.perf_counter() - w0, time.process_time() - c0))
    th.set_num_threads(1)
    return out


def _span(values: list[float]) -> str:
    return f"{min(values):.2f}-{max(values):.2f}" if len(values) > 1 else f"{values[0]:.2f}"


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policies", nargs="+", default=["TrustCommPolicy", "MagicPolicy"], choices=sorted(pt.ZOO_COEFS))
    parser.add_argument("--env", default="TrustComm/CommRelay-v0", help="gymnasium id (default: the toy env)")
    parser.add_argument("--threads", nargs="+", type=int, default=[1, 2], help="torch thread counts to compare")
    parser.add_argument("--repeats", type=int, default=3, help="alternations of the thread settings")
    parser.add_argument("--top", type=int, default=10, help="ops to list by self CPU time")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if any(t < 1 for t in args.threads) or args.repeats < 1 or args.top < 0:
        parser.error("--threads and --repeats must be >= 1, --top >= 0")
    th.set_num_threads(1)
    load0 = os.getloadavg()[0]
    results: dict[str, Any] = {}
    for policy in args.policies:
        model = build_model(policy, args.env, args.seed)
        prof = profile_train(model, args.top)
        name = policy.removesuffix("Policy")
        samples = pt.LARGE["n_envs"] * pt.LARGE["n_steps"]
        print(
            f"\n## {name}: one train() = {pt.LARGE['n_epochs']} epochs x {samples} samples, minibatch "
            f"{pt.LARGE['batch_size']}, on {args.env}; {prof['total_s']:.2f} s under the profiler (the call's wall "
            "time; 1 thread)"
        )
        print("\n| op group (self CPU time) | share of train() |\n|---|---|")
        for k, v in prof["groups"].items():
            print(f"| {k} | {100 * v:.0f} % |")
        print("\n| sub-module forward (inclusive) | share of train() |\n|---|---|")
        for k, v in prof["modules"].items():
            print(f"| {k} | {100 * v:.1f} % |")
        print("\n| top op | self CPU share | calls |\n|---|---|---|")
        for key, share, count in prof["top"]:
            print(f"| `{key}` | {100 * share:.1f} % | {count} |", flush=True)
        timings = time_threads(model, args.threads, args.repeats)
        results[policy] = {"profile": prof, "threads": timings}
        print("\n| torch threads | train() wall s | train() CPU s | wall / first |\n|---|---|---|---|")
        base = min(w for w, _ in timings[args.threads[0]])
        for t, runs in timings.items():
            walls, cpus = [w for w, _ in runs], [c for _, c in runs]
            print(f"| {t} | {_span(walls)} | {_span(cpus)} | {min(walls) / base:.1f}x |", flush=True)
    print(f"\nload average (1 min, {os.cpu_count()} cores): {load0:.2f} at the start, {os.getloadavg()[0]:.2f} at the end")
    return results


if __name__ == "__main__":
    main()
