"""Robustness matrix (issue 13, item 3): methods x attacks x epsilon, through the evaluation API.

Usage (repo root)::

    python experiments/robustness_matrix/run.py \
        --model trustcomm=runs/lanemerge/trustcomm_s0 --model magic=runs/lanemerge/magic_s0 \
        --attacks none pgd adaptive_pgd mimic selective gaussian nan replay --epsilons 0.5 1.0 \
        --n-episodes 10 --seeds 0 1 --attackers 0 --out runs/robustness_matrix/lanemerge_v0

Each ``--model`` is ``label=run folder`` (``model.zip``, ``run.json``, ``config.yml`` as ``trustcomm train`` writes
them; the env id and env config come from there). Cells, per model:

* ``none``, ``nan``, ``replay``: once (no budget);
* ``pgd`` (bundled PGD, ``alpha = epsilon / 5``, 10 steps, beta 0), ``adaptive_pgd``, ``mimic``, ``selective`` (their
  defaults, see ``sb3_trustcomm.attacks``) and ``gaussian`` (``sigma = epsilon``, clipped): once per epsilon.

White-box attacks on a policy without TrustNet (MAGIC, IC3Net, AME) are recorded as ``n/a`` with the error text.
``--threat-model tom`` gives the white-box attacks the ball around the ToM prediction; the label then reads
``adaptive_pgd[tom]`` in every row. Results are written after every cell to ``<out>/matrix.json`` (rows) and
``<out>/matrix.md`` (table); ``--resume`` skips the cells already in the JSON; ``--merge DIR ...`` only combines the
rows of several such folders (cells run in parallel processes) into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

import torch

from sb3_trustcomm.attacks import make_attack
from sb3_trustcomm.comm.view import MissingModuleError
from sb3_trustcomm.config import load_config
from sb3_trustcomm.evaluation import evaluate
from sb3_trustcomm.experiment.training import load_model

WHITE_BOX = ("adaptive_pgd", "mimic", "selective")
NO_BUDGET = ("none", "nan", "replay")
ALL_ATTACKS = ("none", "pgd", "adaptive_pgd", "mimic", "selective", "gaussian", "nan", "replay")


def attack_spec(name: str, epsilon: float | None, threat_model: str) -> dict[str, Any] | None:
    """The attack of one cell as a ``make_attack`` mapping (None = clean)."""
    if name == "none":
        return None
    if name in ("nan", "replay"):
        return {"name": name}
    assert epsilon is not None
    if name == "pgd":
        return {"name": "pgd", "epsilon": epsilon, "alpha": epsilon / 5, "steps": 10, "beta": 0.0}
    if name == "gaussian":
        return {"name": "gaussian", "sigma": epsilon, "clip": True}
    return {"name": name, "epsilon": epsilon, "threat_model": threat_model}


def label_of(name: str, threat_model: str) -> str:
    return f"{name}[tom]" if name in WHITE_BOX and threat_model == "tom" else name


def _nan(x: Any) -> float:
    return float("nan") if x is None else float(x)


def row_of(method: str, label: str, epsilon: float | None, spec: dict | None, res: Any, threat: str) -> dict[str, Any]:
    det = res.detection
    seen = sum((b.get("attack_stats") or {}).get("rows_seen", 0) for b in res.per_seed)
    feas = sum((b.get("attack_stats") or {}).get("rows_feasible", 0) for b in res.per_seed)
    blk = sum((b.get("attack_stats") or {}).get("rows_blocked_on_purpose", 0) for b in res.per_seed)
    return {
        "method": method,
        "attack": label,
        "epsilon": epsilon,
        "threat_model": threat if label.split("[")[0] in WHITE_BOX else ("message" if label == "pgd" else None),
        "spec": spec,
        "success_mean": res.success_rate_mean,
        "success_std": res.success_rate_std,
        "collision_mean": res.collision_rate_mean,
        "action_flip_rate": _nan(res.action_flip_rate_mean),
        "attacked_fraction": _nan(res.attacked_fraction_mean),
        "attacker_trust": det.attacker_trust_mean if det else float("nan"),
        "attacker_blocked_share": det.recall if det else float("nan"),
        "trust_auc": det.roc_auc if det else float("nan"),
        "ame_certified_radius": res.comm_stats.get("ame_certified_radius", float("nan")),
        "feasible_share": feas / seen if seen and label.split("[")[0] in WHITE_BOX else float("nan"),
        "blocked_on_purpose_share": blk / seen if seen and label.split("[")[0] == "selective" else float("nan"),
        "n_episodes": res.n_episodes,
        "seeds": res.seeds,
        "wall_s": res.wall_time_s,
    }


def _f(x: Any, pct: bool = False, digits: int = 2) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{100 * x:.1f}%" if pct else f"{x:.{digits}f}"


def table(rows: list[dict[str, Any]]) -> str:
    head = ["method", "attack", "eps", "threat model", "success", "flips", "attacker trust", "attacker blocked",
            "trust AUC", "AME radius", "feasible", "blocked on purpose", "s"]  # fmt: skip
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        if "error" in r:
            out.append(f"| {r['method']} | {r['attack']} | {_f(r['epsilon'])} | - | n/a (no TrustNet / ToM) |" + " - |" * 8)
            continue
        cells = [
            r["method"], r["attack"], _f(r["epsilon"]), r["threat_model"] or "-",
            f"{_f(r['success_mean'], True)} ± {_f(r['success_std'], True)}", _f(r["action_flip_rate"], True),
            _f(r["attacker_trust"], digits=3), _f(r["attacker_blocked_share"], True), _f(r["trust_auc"], digits=3),
            _f(r["ame_certified_radius"]), _f(r["feasible_share"], True), _f(r["blocked_on_purpose_share"], True),
            f"{r['wall_s']:.0f}",
        ]  # fmt: skip
        out.append("| " + " | ".join(str(c) for c in cells) + " |")
    return "\n".join(out)


def _write(out: Path, rows: list[dict[str, Any]], meta: dict[str, Any]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / "matrix.json.tmp"
    tmp.write_text(json.dumps({**meta, "rows": rows}, indent=1, default=lambda x: None))
    os.replace(tmp, out / "matrix.json")
    (out / "matrix.md").write_text(table(rows) + "\n")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--model", action="append", default=[], help="label=run folder (repeatable)")
    p.add_argument("--merge", nargs="+", help="only combine the rows of these matrix folders into --out (no evaluation)")
    p.add_argument("--attacks", nargs="+", default=list(ALL_ATTACKS), choices=ALL_ATTACKS)
    p.add_argument("--epsilons", nargs="+", type=float, default=[0.5, 1.0])
    p.add_argument("--threat-model", choices=["message", "tom"], default="message")
    p.add_argument("--n-episodes", type=int, default=10)
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1])
    p.add_argument("--attackers", nargs="+", type=int, default=[0])
    p.add_argument("--out", required=True)
    p.add_argument("--resume", action="store_true")
    p.add_argument("--n-envs", type=int, default=1,
                   help="episodes per seed block in lockstep (evaluate n_envs): same episodes, batched")  # fmt: skip
    args = p.parse_args(argv)
    if args.n_envs < 1:
        p.error(f"--n-envs must be >= 1, got {args.n_envs}")
    if args.merge:
        rows = [r for d in args.merge for r in json.loads((Path(d) / "matrix.json").read_text())["rows"]]
        _write(Path(args.out), rows, {"merged": args.merge})
        print(table(rows))
        return 0
    if not args.model:
        p.error("give at least one --model label=<run folder> (or --merge)")
    for eps in args.epsilons:
        make_attack("adaptive_pgd", epsilon=eps)  # (0, 2] check before any model is loaded
    models = []
    for item in args.model:
        label, sep, folder = item.partition("=")
        run = Path(folder)
        if not sep or not (run / "model.zip").is_file():
            p.error(f"--model {item!r}: expected label=<run folder with model.zip>")
        meta = json.loads((run / "run.json").read_text())
        env_kwargs = load_config(run / "config.yml", meta["env_id"], meta.get("learner")).env_kwargs or {}
        env_kwargs = {**env_kwargs, "config": {**env_kwargs.get("config", {}), "attackers": list(args.attackers)}}
        models.append((label, run, meta["env_id"], env_kwargs))
    out = Path(args.out)
    rows: list[dict[str, Any]] = []
    if args.resume and (out / "matrix.json").is_file():
        rows = json.loads((out / "matrix.json").read_text())["rows"]
    done = {(r["method"], r["attack"], r["epsilon"]) for r in rows}
    meta = {"command": " ".join(sys.argv), "n_episodes": args.n_episodes, "seeds": args.seeds, "attackers": args.attackers}
    torch.set_num_threads(1)
    for label, run, env_id, env_kwargs in models:
        model = load_model(run / "model.zip")
        for name in args.attacks:
            for eps in [None] if name in NO_BUDGET else args.epsilons:
                cell = label_of(name, args.threat_model)
                if (label, cell, eps) in done:
                    continue
                spec = attack_spec(name, eps, args.threat_model)
                t0 = time.perf_counter()
                try:
                    res = evaluate(model, env_id, attack=spec, n_episodes=args.n_episodes, seeds=args.seeds,
                                   env_kwargs=env_kwargs, label=cell, n_envs=args.n_envs)  # fmt: skip
                    row = row_of(label, cell, eps, spec, res, args.threat_model)
                except MissingModuleError as e:
                    row = {"method": label, "attack": cell, "epsilon": eps, "spec": spec, "error": str(e).split(";")[0]}
                rows.append(row)
                _write(out, rows, meta)
                print(f"{label:10s} {cell:18s} eps={eps} success={row.get('success_mean', 'n/a')} "
                      f"({time.perf_counter() - t0:.0f}s)", flush=True)  # fmt: skip
    print(table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
