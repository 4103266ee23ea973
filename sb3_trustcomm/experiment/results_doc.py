"""The result tables of RESULTS.md and README.md, written from the shipped checkpoints' JSON, never copied by hand.

A document marks each generated table with a pair of HTML comments::

    <!-- generated: table_i lanemerge_v2 -->
    ...the table, rewritten by this module...
    <!-- end generated -->

The first word names the table, the second the campaign spec under ``experiments/paper/`` whose cells it reads:

- ``table_i SPEC``: Table I, every method's zero-shot success clean and under each attack of the spec, with the paper's
  zero-shot figure under its PGD beside ours;
- ``table_ii SPEC``: Table II, success by number of attackers under the paper's PGD, the paper's figure beside each;
- ``table_ii_diff SPEC``: TrustComm minus each baseline by number of attackers, under every attack of the spec;
- ``fig5 SPEC``: before / after re-training under attack (the Fig. 5 protocol), paired by seed;
- ``fig5_disruption SPEC``: the paper's "disruption" of re-training as numbers, from each re-trained cell's curve;
- ``operating_point``: the operating-point cells of ``experiments/operating_point/eval/`` (``evaluate_cells.sh``):
  where each stopped, its success on the stopping episodes, and on 500 fresh ones clean and under the paper's PGD,
  with Wilson intervals and the issue's target;
- ``headline``: clean and paper's-PGD success of the three Table I scenarios and Table II at one attacker;
- ``worst_case``: per Table I scenario and method, the attack that costs most and what it costs.

Every figure is read from ``checkpoints/`` alone (the eval JSONs the manifest lists, sha256-checked by
:func:`~sb3_trustcomm.experiment.campaign.report.shipped_records`); no episode is played. ::

    python -m sb3_trustcomm.experiment.results_doc            # rewrite the marked blocks of RESULTS.md and README.md
    python -m sb3_trustcomm.experiment.results_doc --check    # exit 1, naming each block that differs

``tests/test_results_doc.py`` runs the check, so a figure in the documents cannot drift from the files behind it.
"""

from __future__ import annotations

import argparse
import difflib
import json
import re
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import yaml

from sb3_trustcomm.config.registry import METHOD_LABELS, base_method
from sb3_trustcomm.experiment.campaign import load_spec
from sb3_trustcomm.experiment.campaign.report import disruption_table, shipped_records
from sb3_trustcomm.experiment.campaign.stats import bootstrap_difference, format_pct

__all__ = [
    "METHOD_ORDER", "PAPER_ATTACK", "PAPER_TABLE_I", "PAPER_TABLE_II", "main", "reference_method", "render_block",
    "update_document",
]  # fmt: skip

#: the paper's Table I (zero-shot success %, mean ± std over 5 seeds, after pretraining to > 99 %)
PAPER_TABLE_I: dict[str, dict[str, tuple[float, float]]] = {
    "Highway": {"ic3net": (75.5, 8.5), "magic": (90.83, 6.4), "trustcomm": (99.3, 1.2)},
    "Intersection": {"ic3net": (34.0, 12.45), "magic": (52.04, 25.3), "trustcomm": (99.0, 1.3)},
    "LaneMerge": {"ic3net": (32.5, 9.5), "magic": (84.0, 12.8), "trustcomm": (97.6, 2.1)},
}
#: the paper's Table II (zero-shot success %, mean ± std, 8-agent intersection), by number of attackers
PAPER_TABLE_II: dict[int, dict[str, tuple[float, float]]] = {
    1: {"magic": (41.3, 6.6), "ic3net": (25.6, 12.45), "trustcomm": (99.2, 1.4)},
    2: {"magic": (44.5, 24.7), "ic3net": (26.0, 6.7), "trustcomm": (99.0, 1.3)},
    3: {"magic": (41.7, 20.9), "ic3net": (19.6, 5.5), "trustcomm": (99.0, 1.3)},
    4: {"magic": (44.1, 26.7), "ic3net": (16.2, 4.2), "trustcomm": (98.8, 1.3)},
    5: {"magic": (45.1, 28.29), "ic3net": (3.8, 3.3), "trustcomm": (99.3, 1.2)},
}
#: the condition label of the paper's attack in the eval JSONs (PGD, epsilon 0.5, alpha 0.1, 10 steps, beta 0.3)
PAPER_ATTACK = "pgd(epsilon=0.5,alpha=0.1,steps=10,beta=0.3)"
#: the Table I specs of the headline table, in the paper's column order (highway, intersection, lane merge)
HEADLINE_SPECS = ("highway_v2", "intersection_v1", "lanemerge_v2")
HEADLINE_TABLE_II = "table2_intersection8_v1"

METHOD_ORDER = (
    "trustcomm", "trustcomm_complete", "magic", "magic_complete", "ic3net", "nocomm", "ame", "trustcomm_robust",
)  # fmt: skip
METHOD_NAMES = METHOD_LABELS
SPEC_DIR = Path("experiments/paper")
#: a marker stands alone on its line (so a document can quote one inline)
_BLOCK = re.compile(r"^<!-- generated: (?P<name>[^>]*?) -->\n(?P<body>.*?)^<!-- end generated -->$", re.S | re.M)
_START = re.compile(r"^<!-- generated: (?P<name>[^>]*?) -->$", re.M)


class ResultsDocError(Exception):
    """A document or block this module cannot render: the message names the file and the block."""


def _name(method: str) -> str:
    return METHOD_NAMES.get(method, method)


def _order(methods: Sequence[str]) -> list[str]:
    return sorted(set(methods), key=lambda m: METHOD_ORDER.index(m) if m in METHOD_ORDER else len(METHOD_ORDER))


def reference_method(methods: Sequence[str]) -> str:
    """The TrustComm row the differences are taken against: the paper's architecture (``trustcomm``, the learned
    scheduler) where the table has it, else its complete-graph variant."""
    return "trustcomm" if "trustcomm" in methods or "trustcomm_complete" not in methods else "trustcomm_complete"


def _short(label: str) -> str:
    """A column title for an attack label: ``pgd(epsilon=1.0,alpha=0.2,steps=10,beta=0.0)`` -> ``PGD ε 1.0 β 0``."""
    name, _, inner = label.partition("(")
    params = dict(p.split("=", 1) for p in inner.rstrip(")").split(",") if "=" in p)
    eps = f" ε {params['epsilon']}" if "epsilon" in params else ""
    if name == "pgd":
        beta = float(params.get("beta", 0.0))
        text = f"PGD{eps} β {beta:g}"
        return text + " (paper)" if label == PAPER_ATTACK else text
    if name == "adaptive_pgd":
        return f"adaptive{eps}"
    return {"nan": "NaN"}.get(name, name) + eps


#: ``(spec name, root) -> (spec, records)`` of one rendering pass (:func:`update_document` / :func:`main` clear it), so
#: each spec's files are read and sha256-checked once per pass, not once per block
_CACHE: dict[tuple[str, str], tuple[Any, list[dict[str, Any]]]] = {}


def _records(spec_name: str, root: str | Path) -> tuple[Any, list[dict[str, Any]]]:
    key = (spec_name, str(root))
    if key not in _CACHE:
        _CACHE[key] = _read_records(spec_name, root)
    return _CACHE[key]


def _read_records(spec_name: str, root: str | Path) -> tuple[Any, list[dict[str, Any]]]:
    path = SPEC_DIR / f"{spec_name}.yml"
    if not path.is_file():
        raise ResultsDocError(f"no campaign spec {path} (the block's second word names a spec under {SPEC_DIR}/)")
    spec = load_spec(path)
    records = shipped_records(spec, root)
    if not records:
        raise ResultsDocError(f"no shipped cell of {path} under {root}/")
    return spec, records


def _success(records: Sequence[dict[str, Any]], stage: str) -> dict[tuple[str, str, int], dict[int, float]]:
    """``(method, condition label, attackers) -> {seed: success}`` of one stage's records."""
    out: dict[tuple[str, str, int], dict[int, float]] = {}
    for rec in records:
        if rec["stage"] != stage:
            continue
        for row in rec["results"]:
            if row.get("not_applicable") or row.get("success_rate_mean") is None:
                continue
            k = int(row.get("n_attackers_requested") or row.get("n_attackers") or 1)
            out.setdefault((rec["method"], row["attack_label"], k), {})[rec["seed"]] = row["success_rate_mean"]
    return out


def _paper_i(env_id: str, method: str) -> str:
    family = next((k for k in PAPER_TABLE_I if k in env_id), "")
    paper = PAPER_TABLE_I.get(family, {}).get(base_method(method))
    return f"{paper[0]:.1f} ± {paper[1]:.1f}" if paper else "-"


def _diff(a: Sequence[float], b: Sequence[float]) -> str:
    if len(a) < 2 or len(b) < 2:
        return "-"
    d = bootstrap_difference(list(a), list(b))
    return f"{100 * d.diff:+.1f} [{100 * d.low:+.1f}, {100 * d.high:+.1f}]" + (" *" if d.called else "")


def table_i(spec_name: str, root: str | Path = "checkpoints") -> str:
    """Table I of one scenario: success % (mean ± std over training seeds) clean and under every attack of the spec."""
    spec, records = _records(spec_name, root)
    values = _success(records, "zero_shot")
    labels = ["clean"] + [a.label() for a in spec.attacks]
    methods = _order([m for m, _, _ in values])
    env_id = spec.scenarios[0].env_id
    head = ["method", "seeds", *(_short(lb) for lb in labels), "paper, zero-shot under its PGD"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for m in methods:
        seeds = values.get((m, "clean", 1), {})
        cells = [format_pct(list(values.get((m, lb, 1), {}).values()), "n/a") for lb in labels]
        lines.append(f"| {_name(m)} | {len(seeds)} | " + " | ".join(cells) + f" | {_paper_i(env_id, m)} |")
    return "\n".join(lines)


def table_ii(spec_name: str, root: str | Path = "checkpoints") -> str:
    """Table II: success % by number of attackers under the paper's PGD, the paper's figure beside each of ours."""
    _, records = _records(spec_name, root)
    values = _success(records, "zero_shot")
    methods = _order([m for m, _, _ in values])
    counts = sorted({k for _, lb, k in values if lb == PAPER_ATTACK})
    head = ["attackers"] + [f"{_name(m)} ({who})" for m in methods for who in ("ours", "paper")]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    in_paper = {m for m in methods if any(base_method(m) in row for row in PAPER_TABLE_II.values())}
    clean = [format_pct(list(values.get((m, "clean", 1), {}).values())) for m in methods]
    lines.append(
        "| 0 (clean) | "
        + " | ".join(f"{c} | {'> 99' if m in in_paper else '-'}" for m, c in zip(methods, clean, strict=True))
        + " |"
    )
    for k in counts:
        cells = []
        for m in methods:
            paper = PAPER_TABLE_II.get(k, {}).get(base_method(m))
            cells += [
                format_pct(list(values.get((m, PAPER_ATTACK, k), {}).values())),
                f"{paper[0]:.1f} ± {paper[1]:.1f}" if paper else "-",
            ]
        lines.append(f"| {k} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def table_ii_diff(spec_name: str, root: str | Path = "checkpoints") -> str:
    """TrustComm minus each baseline by number of attackers, under every attack of the spec (95 % bootstrap, ``*``)."""
    spec, records = _records(spec_name, root)
    values = _success(records, "zero_shot")
    ref = reference_method([m for m, _, _ in values])
    methods = [m for m in _order([m for m, _, _ in values]) if m != ref]
    counts = sorted({k for _, lb, k in values if lb != "clean"})
    white_box = {r["attack_label"] for rec in records for r in rec["results"] if r.get("not_applicable")}
    head, cols = ["attackers"], []
    for a in spec.attacks:
        lb = a.label()
        if lb in white_box:  # n/a for the methods without TrustNet: TrustComm's own success, then the differences
            cols.append((lb, ref, "level"))
            head.append(f"{_name(ref)}, {_short(lb)}")
        for m in methods:
            if any(values.get((m, lb, k)) for k in counts):
                cols.append((lb, m, "diff"))
                head.append(f"- {_name(m)}, {_short(lb)}")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for k in counts:
        cells = []
        for lb, m, kind in cols:
            tc = list(values.get((ref, lb, k), {}).values())
            cells.append(format_pct(tc) if kind == "level" else _diff(tc, list(values.get((m, lb, k), {}).values())))
        lines.append(f"| {k} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def fig5(spec_name: str, root: str | Path = "checkpoints") -> str:
    """Before / after re-training under the paper's attack, paired by seed, and each method against TrustComm after.

    *Before* is each shipped cell's zero-shot evaluation (``<cell>/pretrain/eval.json``), *after* its evaluation
    after re-training (``<cell>/retrain/eval.json``), on the same test episodes."""
    spec, records = _records(spec_name, root)
    before, after = _success(records, "zero_shot"), _success(records, "retrain_eval")
    labels = ["clean"] + [a.label() for a in spec.attacks]
    ref = reference_method([m for m, _, _ in after])
    head = ["method", "condition", "before (zero-shot)", "after re-training", "after - before", f"after: - {_name(ref)}"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for m in _order([m for m, _, _ in after]):
        for lb in labels:
            b, a = before.get((m, lb, 1), {}), after.get((m, lb, 1), {})
            seeds = sorted(set(b) & set(a))
            if not seeds:
                lines.append(f"| {_name(m)} | {_short(lb)} | n/a | n/a | | |")
                continue
            d = bootstrap_difference([a[s] - b[s] for s in seeds], [0.0, 0.0])
            paired = f"{100 * d.diff:+.1f} [{100 * d.low:+.1f}, {100 * d.high:+.1f}]" + (" *" if d.called else "")
            versus = "" if m == ref else _diff([a[s] for s in seeds], list(after.get((ref, lb, 1), {}).values()))
            row = [_name(m), _short(lb), format_pct([b[s] for s in seeds]), format_pct([a[s] for s in seeds]), paired, versus]
            lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def fig5_disruption(spec_name: str, root: str | Path = "checkpoints") -> str:
    """Per method, :func:`~sb3_trustcomm.experiment.campaign.report.disruption_table` of the spec's re-trained cells,
    reading only the curves (``<cell>/retrain/progress.csv``) the manifest lists."""
    from sb3_trustcomm.experiment.campaign.manifest import load_manifest

    root = Path(root)
    _, records = _records(spec_name, root)
    listed = {Path(f["path"]).as_posix() for e in load_manifest(root) for f in [e, *e.get("files", [])]}
    table = disruption_table(records, include=lambda p: Path(p).relative_to(root).as_posix() in listed)
    if not table:
        raise ResultsDocError(f"no shipped re-training curve of {SPEC_DIR}/{spec_name}.yml under {root}/")
    return table


OPERATING_POINT_DIR = Path("experiments/operating_point/eval")
#: greedy clean success on fresh episodes a cell must reach (the paper's "> 99 %"; 97 % on the 8-agent intersection)
OPERATING_POINT_TARGET = {"Intersection8-v1": 0.97}
#: the methods the operating-point target is set for (issue 24); NoComm and AME are trained alike and reported at
#: whatever they reach
TARGET_METHODS = ("trustcomm", "trustcomm_complete", "magic", "magic_complete", "ic3net")


def _op_setting(tag: Path) -> tuple[str, float | None]:
    """What a cell trained with, from the files ``evaluate_cells.sh`` copies beside its eval JSON: the recipe (a
    warm-started stage as ``first -> second``, the first stage read from ``run.json``'s ``init_from``) and the graph,
    plus the steps of the first stage's kept model (None without one)."""

    def config(path: Path) -> dict[str, Any]:
        if not path.is_file():
            return {}
        data = yaml.safe_load(path.read_text()) or {}
        return next(iter(data.values()), {}) if isinstance(data, dict) and len(data) == 1 else {}

    def recipe_of(cfg: dict[str, Any]) -> str:
        """The entry's ``recipe``, or the recipe whose keys it sets by hand (``<name> (keys)``), else ``-``."""
        from sb3_trustcomm.config.recipes import RECIPES

        if cfg.get("recipe"):
            return str(cfg["recipe"])
        for name, r in RECIPES.items():
            want = r.entry()
            kwargs = want.pop("policy_kwargs")
            if (
                cfg
                and all(cfg.get(k) == v for k, v in want.items())
                and all((cfg.get("policy_kwargs") or {}).get(k, 64) == v for k, v in kwargs.items())
            ):
                return f"{name} (keys)"
        return "-"

    cfg = config(tag.with_name(tag.name + ".config.yml"))
    recipe = recipe_of(cfg)
    kwargs = cfg.get("policy_kwargs") or {}
    own = {"IC3NetPolicy": "gate", "NoCommPolicy": "no messages"}
    graph = str(kwargs.get("graph") or own.get(str(cfg.get("policy")), "-"))
    first_steps = None
    run = tag.with_name(tag.name + ".run.json")
    init = json.loads(run.read_text()).get("init_from") if run.is_file() else None
    if init:
        first = Path(str(init).removesuffix(".model.zip"))
        recipe = f"{recipe_of(config(first.with_name(first.name + '.config.yml')))} -> {recipe}"
        ceiling = first.with_name(first.name + ".ceiling.json")
        best = (json.loads(ceiling.read_text()).get("best") or {}) if ceiling.is_file() else {}
        first_steps = best.get("timesteps")
    return f"{recipe}, {graph}", first_steps


def operating_point(root: str | Path = OPERATING_POINT_DIR) -> str:
    """One row per ``<scenario>.<method>.s<seed>[.<variant>].fresh500.json`` under ``root`` with its
    ``ceiling.json``: the recipe and graph it trained with (a second, warm-started stage as ``first -> second``), steps
    at the stop and what stopped it (a second stage's as ``first + second``), the kept model's success on the stopping
    episodes, its fresh clean and paper's-PGD success with the Wilson 95 % interval (episode counts from the
    per-episode records), the adjacency density on the clean episodes (scheduled pairs / in-range pairs) and the share
    of attacked decision steps on which the attacker was scheduled to anyone. A cell whose pretraining has not stopped
    (still running, or stopped by hand) reads "unfinished" at its last evaluation."""
    from sb3_trustcomm.evaluation.metrics import wilson_interval
    from sb3_trustcomm.evaluation.results import episode_successes

    root = Path(root)
    files = sorted(root.glob("*.fresh500.json"))
    if not files:
        raise ResultsDocError(f"no *.fresh500.json under {root}/ (experiments/operating_point/evaluate_cells.sh writes them)")

    def cell(result: dict[str, Any] | None) -> tuple[str, str]:
        wins = episode_successes(result) if result else []
        if not wins:
            return "-", "-"
        low, high = wilson_interval(sum(wins), len(wins))
        return f"{100 * sum(wins) / len(wins):.1f} % ({sum(wins)}/{len(wins)})", f"{100 * low:.1f}-{100 * high:.1f}"

    def comm(result: dict[str, Any] | None, key: str) -> str:
        value = ((result or {}).get("comm_stats") or {}).get(key)
        return "-" if value is None else f"{value:.2f}"

    head = ["scenario", "method", "seed", "recipe, graph", "steps (stopped by)", "stopping episodes (best)",
            "fresh, clean", "Wilson 95 %", "fresh, paper's PGD", "Wilson 95 %", "density", "attacker scheduled",
            "target"]  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    rows = []
    for path in files:
        scenario, method, seed, *variant = path.name.removesuffix(".fresh500.json").split(".")
        payload = json.loads(path.read_text())
        by_label = {r["label"]: r for r in payload["results"]}
        tag = path.with_name(path.name.removesuffix(".fresh500.json"))
        setting, first_steps = _op_setting(tag)
        ceiling_path = tag.with_name(tag.name + ".ceiling.json")
        ceiling = json.loads(ceiling_path.read_text()) if ceiling_path.is_file() else {}
        evals = ceiling.get("evals") or []
        last = max((e["timesteps"] for e in evals), default=None)
        stopped = ceiling.get("stopped_at") or last
        why = ceiling.get("stopped_by") or "unfinished"
        if not stopped:
            steps = "-"
        elif first_steps is not None:
            steps = f"{first_steps / 1e6:.2f}e6 + {stopped / 1e6:.2f}e6 ({why})"
        else:
            steps = f"{stopped / 1e6:.2f}e6 ({why})"
        best = ceiling.get("best") or {}
        best_txt = f"{100 * best['success']:.1f} % at {best['timesteps'] / 1e6:.2f}e6" if best else "-"
        clean, clean_ci = cell(by_label.get("clean"))
        pgd, pgd_ci = cell(by_label.get(PAPER_ATTACK))
        target = OPERATING_POINT_TARGET.get(scenario, 0.99)
        wins = episode_successes(by_label.get("clean") or {})
        reached = "-" if not wins else ("reached" if sum(wins) / len(wins) >= target else "not reached")
        goal = f"{100 * target:.0f} %: {reached}" if method in TARGET_METHODS else "none (trained alike)"
        density = comm(by_label.get("clean"), "adjacency_density")
        scheduled = comm(by_label.get(PAPER_ATTACK), "attacker_scheduled_share")
        order = METHOD_ORDER.index(method) if method in METHOD_ORDER else 99
        rows.append((scenario, order, seed, variant, [
            scenario, _name(method), seed.lstrip("s"), setting, steps, best_txt, clean, clean_ci, pgd, pgd_ci,
            density, scheduled, goal]))  # fmt: skip
    for *_, row in sorted(rows, key=lambda r: r[:4]):
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def headline(root: str | Path = "checkpoints") -> str:
    """Clean and paper's-PGD success of TrustComm, MAGIC and IC3Net on each scenario, the paper's figure beside."""
    head = ["scenario", "method", "seeds", "clean", "PGD (paper)", "paper, zero-shot under its PGD"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name in (*HEADLINE_SPECS, HEADLINE_TABLE_II):
        spec, records = _records(name, root)
        values = _success(records, "zero_shot")
        env_id = spec.scenarios[0].env_id
        for m in ("trustcomm", "trustcomm_complete", "magic", "magic_complete", "ic3net", "nocomm"):
            clean = list(values.get((m, "clean", 1), {}).values())
            if not clean:
                continue
            attacked = format_pct(list(values.get((m, PAPER_ATTACK, 1), {}).values()))
            paper = PAPER_TABLE_II[1].get(base_method(m)) if name == HEADLINE_TABLE_II else None
            paper_txt = (
                (f"{paper[0]:.1f} ± {paper[1]:.1f}" if paper else "-") if name == HEADLINE_TABLE_II else _paper_i(env_id, m)
            )
            scenario = env_id.split("/")[-1] + (" (1 of 8 attacking)" if name == HEADLINE_TABLE_II else "")
            lines.append(f"| {scenario} | {_name(m)} | {len(clean)} | {format_pct(clean)} | {attacked} | {paper_txt} |")
    return "\n".join(lines)


def worst_case(root: str | Path = "checkpoints") -> str:
    """Per scenario and method: the attack of the Table I grid that costs most (lowest mean success over seeds)."""
    head = ["scenario", "method", "clean", "worst attack", "success under it", "cost (points)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name in HEADLINE_SPECS:
        spec, records = _records(name, root)
        values = _success(records, "zero_shot")
        for m in _order([m for m, _, _ in values if m != "nocomm"]):  # NoComm sends nothing an attacker could change
            clean = list(values.get((m, "clean", 1), {}).values())
            attacked = {lb: list(v.values()) for (mm, lb, k), v in values.items() if mm == m and lb != "clean" and k == 1}
            if not clean or not attacked:
                continue
            label = min(attacked, key=lambda lb: sum(attacked[lb]) / len(attacked[lb]))
            cost = 100 * (sum(clean) / len(clean) - sum(attacked[label]) / len(attacked[label]))
            row = [spec.scenarios[0].env_id.split("/")[-1], _name(m), format_pct(clean), _short(label),
                   format_pct(attacked[label]), f"{cost:+.1f}"]  # fmt: skip
            lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


_RENDERERS: dict[str, Callable[..., str]] = {
    "table_i": table_i,
    "table_ii": table_ii,
    "table_ii_diff": table_ii_diff,
    "fig5": fig5,
    "fig5_disruption": fig5_disruption,
}


def render_block(name: str, root: str | Path = "checkpoints") -> str:
    """The body of the block ``<!-- generated: NAME -->`` (ends with a newline)."""
    words = name.split()
    if words == ["headline"]:
        return headline(root) + "\n"
    if words == ["worst_case"]:
        return worst_case(root) + "\n"
    if words == ["operating_point"]:  # its own folder, not the checkpoints
        return operating_point() + "\n"
    if len(words) != 2 or words[0] not in _RENDERERS:
        known = ", ".join([*(f"{k} SPEC" for k in _RENDERERS), "headline", "worst_case", "operating_point"])
        raise ResultsDocError(f"unknown generated block {name!r} (known: {known})")
    kind, spec_name = words
    return _RENDERERS[kind](spec_name, root) + "\n"


def update_document(text: str, source: str = "<doc>", root: str | Path = "checkpoints") -> tuple[str, list[str]]:
    """``(text with every generated block rewritten, names of the blocks that changed)``.

    Raises :class:`ResultsDocError` naming ``source`` for a start marker without its end, or an unknown block."""
    _CACHE.clear()
    starts = [m.group("name") for m in _START.finditer(text)]
    blocks = list(_BLOCK.finditer(text))
    if len(starts) != len(blocks) or any(_START.search(m.group("body")) for m in blocks):
        raise ResultsDocError(f"{source}: a '<!-- generated: ... -->' marker has no '<!-- end generated -->' after it")
    changed: list[str] = []
    pieces, pos = [], 0
    for m in blocks:
        try:
            body = render_block(m.group("name"), root)
        except ResultsDocError as exc:
            raise ResultsDocError(f"{source}: {exc}") from exc
        if body != m.group("body"):
            changed.append(m.group("name"))
        pieces += [text[pos : m.start("body")], body]
        pos = m.end("body")
    pieces.append(text[pos:])
    return "".join(pieces), changed


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m sb3_trustcomm.experiment.results_doc``."""
    p = argparse.ArgumentParser(prog="python -m sb3_trustcomm.experiment.results_doc", description=__doc__.splitlines()[0])
    p.add_argument("docs", nargs="*", default=["RESULTS.md", "README.md"], help="documents (default RESULTS.md README.md)")
    p.add_argument("--root", default="checkpoints", help="shipped checkpoint folder (with manifest.json)")
    p.add_argument("--check", action="store_true", help="write nothing; exit 1 naming each block that differs")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Rewrite (or with ``--check`` compare) the generated blocks of the given documents; 1 if any differs."""
    from sb3_trustcomm.io import atomic_write_text

    p = build_parser()
    args = p.parse_args(argv)
    missing = [d for d in args.docs if not Path(d).is_file()]
    if missing:
        p.error(f"no such document: {', '.join(missing)}")
    updates: list[tuple[Path, str, list[str]]] = []
    _CACHE.clear()
    try:  # render everything before writing anything, so a bad block leaves every file as it was
        for doc in map(Path, args.docs):
            text = doc.read_text(encoding="utf-8")
            new, changed = update_document(text, str(doc), args.root)
            updates.append((doc, new, changed))
            if args.check:
                for name in changed:
                    old = _BLOCK.search(text[text.index(f"<!-- generated: {name} -->") :]).group("body")  # type: ignore[union-attr]
                    diff = difflib.unified_diff(old.splitlines(), render_block(name, args.root).splitlines(), lineterm="")
                    print(f"{doc}: block '{name}' differs from the shipped files:\n" + "\n".join(diff), file=sys.stderr)
    except ResultsDocError as exc:
        p.error(str(exc))
    if args.check:
        return 1 if any(changed for _, _, changed in updates) else 0
    for doc, new, changed in updates:
        if changed:
            atomic_write_text(doc, new)
            print(f"{doc}: rewrote {', '.join(changed)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
