"""``make demo`` / ``trustcomm demo``: the paper's claim on the shipped checkpoints, without training.

1. verify ``checkpoints/manifest.json`` (every sha256; a corrupt or missing file is refused by name) and pick the
   TrustComm and MAGIC models of ``DEMO_ENV`` (the lowest shipped training seed of each);
2. evaluate both on the same fixed episodes, greedily: clean, under the paper's PGD (``DEMO_PGD``) and, for TrustComm,
   under the adaptive PGD that knows TrustNet (``DEMO_ADAPTIVE``; MAGIC has no TrustNet, so it has no such row);
3. print the table (success, action flips, the attacker's trust and the detection AUC), write ``eval.json``, the
   shipped learning curves, one attacked TrustComm episode as a GIF with the communication links and trust scores,
   and a markdown report;
4. print where everything is and how long each stage took.

The evaluation uses ``DEMO_EPISODES`` episodes per condition, far fewer than the campaign's 102, so the numbers
scatter around the shipped eval JSONs (binomial standard error about 15 points at 10 episodes); the shipped figures
and their commands are in RESULTS.md. ``trustcomm demo --train`` (``make demo-train``) runs the older from-scratch
miniature instead (:mod:`sb3_trustcomm.experiment.demo_train`).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from sb3_trustcomm.config import ConfigError
from sb3_trustcomm.config.registry import METHOD_LABELS, base_method

__all__ = [
    "DEMO_ADAPTIVE",
    "DEMO_ENV",
    "DEMO_EPISODES",
    "DEMO_METHODS",
    "DEMO_PGD",
    "checkpoint_root",
    "pick_checkpoints",
    "run_demo",
]

DEMO_ENV = "TrustComm/Intersection-v1"
DEMO_METHODS = ("trustcomm", "magic")
DEMO_EPISODES = 10
#: beta = 0: every step of the attacker is attacked (the campaign also reports the paper's beta = 0.3)
DEMO_PGD: dict[str, Any] = {"name": "pgd", "epsilon": 0.5, "alpha": 0.1, "steps": 10, "beta": 0.0}
DEMO_ADAPTIVE: dict[str, Any] = {"name": "adaptive_pgd", "epsilon": 0.5}


def checkpoint_root(checkpoints: str | Path | None = None) -> Path:
    """The checkpoint folder the demo reads: ``checkpoints`` as given; by default ``./checkpoints`` where it has a
    manifest (a source checkout), else the copy of the demo's two checkpoints installed with the package
    (``sb3_trustcomm/data/demo_checkpoints``, its manifest the two entries of ``checkpoints/manifest.json``)."""
    if checkpoints is not None:
        return Path(checkpoints)
    local = Path("checkpoints")
    if (local / "manifest.json").is_file():
        return local
    from sb3_trustcomm.config.loading import shipped_path

    return shipped_path("demo_checkpoints")


def pick_checkpoints(
    root: str | Path, env_id: str, methods: tuple[str, ...] = DEMO_METHODS
) -> list[tuple[dict[str, Any], Path]]:
    """``(manifest entry, model path)`` of the lowest shipped seed per method for ``env_id``, every sha256 verified: the
    method itself where it is shipped, else its complete-graph variant (``trustcomm_complete``).

    :raises ConfigError: no manifest, or a method without a shipped checkpoint for ``env_id`` (names what is shipped)
    :raises ManifestError: a listed file is missing or fails its sha256 (names the file)
    """
    from sb3_trustcomm.experiment.campaign.manifest import load_manifest

    root = Path(root)
    if not (root / "manifest.json").is_file():
        raise ConfigError(
            f"{root / 'manifest.json'}: no shipped checkpoints here; run `trustcomm demo` from the repository root, "
            "pass --checkpoints DIR, or train instead with `trustcomm demo --train`"
        )
    entries = load_manifest(root, verify=True)
    picked = []
    for method in methods:
        # the method itself where it is shipped, else its complete-graph variant (the shipped Table I cells)
        mine = sorted(
            (e for e in entries if e["env"] == env_id and base_method(e["method"]) == method),
            key=lambda e: (e["method"] != method, int(e["seed"])),
        )
        if not mine:
            shipped = sorted({f"{e['env']} {e['method']}" for e in entries})
            raise ConfigError(f"{root / 'manifest.json'}: no {method!r} checkpoint for {env_id!r}; shipped: {shipped}")
        picked.append((mine[0], root / mine[0]["path"]))
    return picked


def stage_done(name: str, timings: dict[str, float], t0: float) -> None:
    """Record and print how long a demo stage took."""
    timings[name] = time.perf_counter() - t0
    print(f"[demo] {name}: {timings[name]:.1f}s", flush=True)


def run_demo(
    out_dir: str | Path = "demo_output",
    checkpoints: str | Path | None = None,
    env_id: str | None = None,
    n_episodes: int | None = None,
    seed: int = 0,
) -> dict[str, Any]:
    """Run the demo (see the module docstring); returns a summary dict (also written to ``<out>/summary.json``).

    ``checkpoints`` None: see :func:`checkpoint_root`."""
    from sb3_trustcomm.comm.view import MissingModuleError
    from sb3_trustcomm.config.attack_spec import parse_attack_spec
    from sb3_trustcomm.evaluation import evaluate, format_table
    from sb3_trustcomm.experiment.campaign.manifest import entry_env_kwargs
    from sb3_trustcomm.experiment.figures import plot_learning_curves
    from sb3_trustcomm.experiment.render import render_episode
    from sb3_trustcomm.experiment.report import write_report
    from sb3_trustcomm.experiment.training import load_model
    from sb3_trustcomm.io import atomic_write_json

    env_id = env_id or DEMO_ENV
    episodes = int(n_episodes or DEMO_EPISODES)
    out = Path(out_dir)
    timings: dict[str, float] = {}
    t_all = t0 = time.perf_counter()
    checkpoints = checkpoint_root(checkpoints)
    picked = pick_checkpoints(checkpoints, env_id)
    for entry, path in picked:
        print(f"[demo] {entry['method']}: {path} ({entry['timesteps']} steps, seed {entry['seed']}, sha256 ok)")
    stage_done("verify checkpoints", timings, t0)

    t0 = time.perf_counter()
    results, models, payloads, env_kwargs_of = [], {}, [], {}
    for entry, path in picked:
        method = entry["method"]
        env_kwargs = env_kwargs_of[method] = entry_env_kwargs(checkpoints, entry)
        model = models[method] = load_model(path)
        rows = []
        for name, attack in (("clean", None), ("PGD", DEMO_PGD), ("adaptive PGD", DEMO_ADAPTIVE)):
            label = f"{METHOD_LABELS.get(method, method)} {name}"
            try:
                result = evaluate(model, env_id, attack=attack, n_episodes=episodes, seeds=[seed],
                                  env_kwargs=env_kwargs, label=label)  # fmt: skip
            except MissingModuleError:  # adaptive PGD needs TrustNet: no such row for MAGIC
                continue
            results.append(result)
            rows.append({**result.to_dict(), "attack_label": parse_attack_spec(attack).cli() if attack else "clean"})
        payloads.append({"model": str(path), "env_id": env_id, "method": method, "seed": entry["seed"],
                         "n_episodes": episodes, "seeds": [seed], "env_kwargs": env_kwargs, "results": rows})  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
    for payload in payloads:
        atomic_write_json(out / f"eval_{payload['method']}.json", payload)
    print(format_table(results))
    print(f"[demo] {episodes} episodes per condition (seed {seed}); the shipped figures (102 episodes, several "
          "training seeds) and their commands are in RESULTS.md")  # fmt: skip
    stage_done("evaluate", timings, t0)

    t0 = time.perf_counter()
    folders = {METHOD_LABELS.get(e["method"], e["method"]): p.parent for e, p in picked}
    curve = plot_learning_curves(folders, out / "learning_curve.png", "success", title=f"Shipped pretraining: {env_id}")
    tc_entry = picked[0][0]
    gif = render_episode(models[tc_entry["method"]], env_id, out / "render", attack=DEMO_PGD, seed=seed + 2000,
                         env_config=(env_kwargs_of[tc_entry["method"]] or {}).get("config"), max_steps=80)  # fmt: skip
    report = write_report([out / f"eval_{p['method']}.json" for p in payloads], out / "report")
    stage_done("plots + gif", timings, t0)
    timings["total"] = time.perf_counter() - t_all

    success = {r.label: r.success_rate_mean for r in results}
    summary = {
        "env_id": env_id,
        "checkpoints": {e["method"]: str(p) for e, p in picked},
        "n_episodes": episodes,
        "success": success,
        "timings_s": timings,
        "outputs": {
            **{f"eval_{p['method']}": str(out / f"eval_{p['method']}.json") for p in payloads},
            "learning_curve": str(curve),
            "gif": str(gif),
            "trust_heatmap": str(out / "render" / "trust_heatmap.png"),
            "report": str(report),
        },
    }
    return finish(out, summary)


def finish(out: Path, summary: dict[str, Any], extra: str | None = None) -> dict[str, Any]:
    """Write ``<out>/summary.json`` atomically and print where every output is and the stage timings."""
    from sb3_trustcomm.io import atomic_write_json

    atomic_write_json(out / "summary.json", summary)
    print(f"[demo] done in {summary['timings_s']['total']:.0f}s. Outputs:")
    for k, v in summary["outputs"].items():
        print(f"  {k:15s} {v}")
    if extra:
        print(extra)
    print(json.dumps({k: round(v, 1) for k, v in summary["timings_s"].items()}))
    return summary
