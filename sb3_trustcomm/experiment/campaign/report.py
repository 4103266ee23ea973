"""Campaign tables and figures: pretraining, Table I (zero-shot and after re-training), the method-vs-method
differences with their bootstrap intervals, Table II (success by number of attackers) and Fig. 5.

Input is a list of *records*, one per evaluated model: ``{"env", "method", "seed", "stage", "results": [rows],
"run_dir": retrain run folder or None, "pretrain": pretraining summary or None}``. :func:`collect_cells` builds them
from a campaign's cell folders; :mod:`~sb3_trustcomm.experiment.campaign.reproduce` from re-evaluated shipped
checkpoints, so both paths print the same tables.
"""

from __future__ import annotations

import itertools
import json
import math
import re
from collections import defaultdict
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from sb3_trustcomm.config import METHODS
from sb3_trustcomm.experiment.campaign.spec import CampaignSpec
from sb3_trustcomm.experiment.campaign.stats import bootstrap_difference, format_pct, mean_std, success_trend
from sb3_trustcomm.io import atomic_write_json, atomic_write_text

__all__ = [
    "ROBUSTNESS_METRICS",
    "collect_cells",
    "disruption_table",
    "markdown_report",
    "pretrain_summary",
    "pretrain_summary_table",
    "robustness_table",
    "shipped_records",
    "success_table",
    "write_report",
]

STAGE_TITLES = {"zero_shot": "zero-shot (pretrained model)", "retrain_eval": "after adversarial re-training"}


def pretrain_summary(done: Path, history: Path | None) -> dict[str, Any]:
    """A pretraining's ``done.json``, with its evaluation history (``ceiling.json``'s ``evals``) where there is one."""
    summary = json.loads(done.read_text())
    if history is not None and history.is_file():
        summary["evals"] = json.loads(history.read_text()).get("evals", [])
    return summary


def collect_cells(spec: CampaignSpec) -> list[dict[str, Any]]:
    """Records of every evaluated stage in the campaign's cell folders (unfinished stages are left out)."""
    records = []
    for cell in spec.cells():
        cell_dir = spec.cell_dir(cell)
        done = cell_dir / "pretrain" / "done.json"
        pretrain = pretrain_summary(done, cell_dir / "pretrain" / "ceiling.json") if done.is_file() else None
        for stage in ("zero_shot", "retrain_eval"):
            path = cell_dir / f"{stage}.json"
            if path.is_file():
                payload = json.loads(path.read_text())
                run_dir = cell_dir / "retrain" if (cell_dir / "retrain" / "done.json").is_file() else None
                records.append({"env": cell.env_id, "method": cell.method, "seed": cell.seed, "stage": stage,
                                "results": payload["results"], "run_dir": run_dir, "pretrain": pretrain})  # fmt: skip
        if pretrain is not None and not any(r["env"] == cell.env_id and r["method"] == cell.method
                                            and r["seed"] == cell.seed for r in records):  # fmt: skip
            records.append({"env": cell.env_id, "method": cell.method, "seed": cell.seed, "stage": None,
                            "results": [], "run_dir": None, "pretrain": pretrain})  # fmt: skip
    return records


def shipped_records(spec: CampaignSpec, root: str | Path = "checkpoints") -> list[dict[str, Any]]:
    """The records of :func:`collect_cells`, read from the shipped checkpoints instead of the campaign's folders.

    For every cell of ``spec``: ``<root>/<cell slug>/pretrain/eval.json`` is its zero-shot evaluation and
    ``<root>/<cell slug>/retrain/eval.json`` its evaluation after re-training (``trustcomm checkpoints add`` ships a
    campaign stage's eval JSON there). Only files the manifest lists are read, and every sha256 is checked first
    (:func:`~sb3_trustcomm.experiment.campaign.manifest.load_manifest`: a corrupt file is refused by name). Cells
    that were not shipped are left out; the caller says how many were found.
    """
    from sb3_trustcomm.experiment.campaign.manifest import load_manifest

    root = Path(root)
    listed = {Path(f["path"]).as_posix() for e in load_manifest(root, verify=True) for f in [e, *e.get("files", [])]}
    records = []
    for cell in spec.cells():
        done, history = root / cell.slug / "pretrain" / "done.json", root / cell.slug / "pretrain" / "ceiling.json"
        history = history if history.relative_to(root).as_posix() in listed else None  # only what the manifest lists
        pretrain = pretrain_summary(done, history) if done.relative_to(root).as_posix() in listed else None
        for folder, stage in (("pretrain", "zero_shot"), ("retrain", "retrain_eval")):
            path = root / cell.slug / folder / "eval.json"
            if path.relative_to(root).as_posix() not in listed:
                continue
            payload = json.loads(path.read_text())
            run_dir = path.parent if stage == "retrain_eval" else None
            records.append({"env": cell.env_id, "method": cell.method, "seed": cell.seed, "stage": stage,
                            "results": payload["results"], "run_dir": run_dir, "pretrain": pretrain})  # fmt: skip
    return records


def _method_order(methods: Sequence[str]) -> list[str]:
    known = list(METHODS)
    return sorted(set(methods), key=lambda m: known.index(m) if m in known else len(known))


def _success(row: Mapping[str, Any]) -> float | None:
    return row.get("success_rate_mean")


def _values(records: Sequence[Mapping[str, Any]], metric: Any = _success) -> dict[tuple, list[float]]:
    """``(env, stage, method, condition label, n_attackers) -> [metric per seed]`` (success by default)."""
    out: dict[tuple, list[float]] = defaultdict(list)
    for r in records:
        for row in r["results"]:
            if row.get("not_applicable"):  # a white-box attack the method has no modules for: no value, "-" in tables
                continue
            k = int(row.get("n_attackers_requested") or row.get("n_attackers") or 1)
            v = metric(row)
            out[(r["env"], r["stage"], r["method"], row.get("attack_label") or row.get("label"), k)].append(
                math.nan if v is None else float(v)
            )
    return out


#: robustness columns (issue 13): what the attack did to the victims and what TrustNet saw, per evaluated row
ROBUSTNESS_METRICS: dict[str, Any] = {
    "success %": _success,
    "action flips %": lambda row: row.get("action_flip_rate_mean"),
    "attacker trust": lambda row: (row.get("detection") or {}).get("attacker_trust_mean"),
    "attacker blocked %": lambda row: (row.get("detection") or {}).get("recall"),
    "trust AUC": lambda row: (row.get("detection") or {}).get("roc_auc"),
    # AME (issue 13): share of the agent-steps whose vote provably no single attacker could have changed
    "AME certified %": lambda row: (row.get("comm_stats") or {}).get("ame_certified_frac"),
}
_PERCENT = {"success %", "action flips %", "attacker blocked %", "AME certified %"}


def _cell(values: Sequence[float]) -> str:
    return format_pct(values, n=True)


def success_table(records: Sequence[Mapping[str, Any]], stage: str, n_attackers: int = 1) -> str:
    """Table I: rows scenario x method, columns clean + each attack; success % as mean ± std over training seeds."""
    vals = _values(records)
    keys = [k for k in vals if k[1] == stage and (k[3] == "clean" or k[4] == n_attackers)]
    if not keys:
        return ""
    conditions = ["clean", *sorted({k[3] for k in keys if k[3] != "clean"})]
    lines = ["| scenario | method | " + " | ".join(conditions) + " |", "|" + "---|" * (2 + len(conditions))]
    for env in sorted({k[0] for k in keys}):
        for method in _method_order([k[2] for k in keys if k[0] == env]):
            cells = []
            for c in conditions:
                kk = next((k for k in keys if k[0] == env and k[2] == method and k[3] == c), None)
                cells.append(_cell(vals[kk]) if kk else "-")
            lines.append(f"| {env} | {method} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def difference_table(records: Sequence[Mapping[str, Any]], stage: str, level: float = 0.95) -> str:
    """Every method pair, per scenario and condition: difference of mean success, its bootstrap interval, the call."""
    vals = _values(records)
    keys = [k for k in vals if k[1] == stage]
    if not keys:
        return ""
    lines = [
        f"| scenario | condition | attackers | A | B | A - B (points) | {int(level * 100)} % interval | called |",
        "|" + "---|" * 8,
    ]
    groups = sorted({(k[0], k[3], k[4]) for k in keys}, key=lambda g: (g[0], g[1] != "clean", g[1], g[2]))
    for env, cond, n in groups:
        methods = _method_order([k[2] for k in keys if (k[0], k[3], k[4]) == (env, cond, n)])
        for a, b in itertools.combinations(methods, 2):
            d = bootstrap_difference(vals[(env, stage, a, cond, n)], vals[(env, stage, b, cond, n)], level=level)
            called = {"a>b": f"{a} > {b}", "b>a": f"{b} > {a}", None: "no difference called"}[d.called]
            if min(d.n_a, d.n_b) < 2:
                called = "n < 2 seeds: not called"
            lines.append(f"| {env} | {cond} | {n} | {a} | {b} | {100 * d.diff:+.1f} | "
                         f"[{100 * d.low:+.1f}, {100 * d.high:+.1f}] | {called} |")  # fmt: skip
    return "\n".join(lines)


def robustness_table(records: Sequence[Mapping[str, Any]], stage: str, n_attackers: int = 1) -> str:
    """Per scenario, method and attacked condition: success, victims' action flips, the attacker's mean trust, the share
    of the attacker's messages blocked (trust below eta_trust), the trust ROC AUC and AME's certified share (radius
    >= 1); mean ± std over training seeds, ``-`` where a method has no such quantity (no TrustNet, not AME)."""
    tables = {name: _values(records, fn) for name, fn in ROBUSTNESS_METRICS.items()}
    keys = sorted(k for k in tables["success %"] if k[1] == stage and k[3] != "clean" and k[4] == n_attackers)
    if not keys:
        return ""

    def fmt(name: str, values: Sequence[float]) -> str:
        values = [v for v in values if math.isfinite(v)]
        if not values:
            return "-"
        m, sd = mean_std(values)
        scale, digits = (100.0, 1) if name in _PERCENT else (1.0, 3)
        return f"{scale * m:.{digits}f} ± {scale * sd:.{digits}f}"

    lines = ["| scenario | method | attack | " + " | ".join(ROBUSTNESS_METRICS) + " | seeds |",
             "|" + "---|" * (4 + len(ROBUSTNESS_METRICS))]  # fmt: skip
    order = {m: i for i, m in enumerate(_method_order([k[2] for k in keys]))}
    for k in sorted(keys, key=lambda k: (k[0], order[k[2]], k[3])):
        cells = [fmt(name, tables[name].get(k, [])) for name in ROBUSTNESS_METRICS]
        lines.append(f"| {k[0]} | {k[2]} | {k[3]} | " + " | ".join(cells) + f" | {len(tables['success %'][k])} |")
    return "\n".join(lines)


def attackers_table(records: Sequence[Mapping[str, Any]], stage: str) -> str:
    """Table II: success % by number of attackers (scenarios evaluated with more than one count only)."""
    vals = _values(records)
    keys = [k for k in vals if k[1] == stage and k[3] != "clean"]
    lines: list[str] = []
    for env in sorted({k[0] for k in keys}):
        counts = sorted({k[4] for k in keys if k[0] == env})
        if len(counts) < 2:
            continue
        lines += [f"**{env}**", "", "| method | attack | " + " | ".join(f"{n} attackers" for n in counts) + " |",
                  "|" + "---|" * (2 + len(counts))]  # fmt: skip
        for method in _method_order([k[2] for k in keys if k[0] == env]):
            for cond in sorted({k[3] for k in keys if k[0] == env and k[2] == method}):
                row = [_cell(vals.get((env, stage, method, cond, n), [])) for n in counts]
                lines.append(f"| {method} | {cond} | " + " | ".join(row) + " |")
        lines.append("")
    return "\n".join(lines)


def _kept_success(p: Mapping[str, Any]) -> float | None:
    """Test success of the model a pretraining kept: the best evaluated one (``keep: best``) or the last."""
    return p.get("best_test_success") if p.get("kept") == "best" else p.get("last_test_success")


def pretrain_table(records: Sequence[Mapping[str, Any]]) -> str:
    """Per cell: pretraining steps, what ended it (ceiling or budget), the test success of the kept model, the
    target, and which model was kept (the last one, or with ``pretrain.keep: best`` the best evaluated one; its
    "last evaluation" is the pretraining's last evaluation, which may be an update or more before the final model).
    "trend" is :func:`~sb3_trustcomm.experiment.campaign.stats.success_trend`: the slope of test success over the later
    half of the pretraining's evaluations, in points per 1e5 steps (was a budget-stopped cell still climbing?)."""
    seen, lines = set(), ["| scenario | method | seed | steps | ended by | test success % | target % | trend (pts / 1e5 "
                          "steps) | wall (s) | kept |", "|" + "---|" * 10]  # fmt: skip
    for r in sorted(records, key=lambda r: (r["env"], str(r["method"]), r["seed"])):
        p, key = r.get("pretrain"), (r["env"], r["method"], r["seed"])
        if not p or key in seen:
            continue
        seen.add(key)
        pct = lambda v: "-" if v is None else f"{100 * v:.1f}"  # noqa: E731
        best = p.get("kept") == "best"
        success = _kept_success(p)
        kept = f"best, at {p.get('best_timesteps')} (last evaluation: {pct(p.get('last_test_success'))})" if best else "last"
        slope = success_trend(p.get("evals") or [])
        trend = "-" if slope is None else f"{slope:+.1f}"
        lines.append(f"| {r['env']} | {r['method']} | {r['seed']} | {p.get('num_timesteps', '-')} | "
                     f"{p.get('stopped_by', '-')} | {pct(success)} | {pct(p.get('target'))} | {trend} | "
                     f"{float(p.get('wall_s') or 0):.0f} | {kept} |")  # fmt: skip
    return "\n".join(lines) if seen else ""


def pretrain_summary_table(records: Sequence[Mapping[str, Any]]) -> str:
    """Per scenario and method, over training seeds (mean ± std): the kept model's test success and the
    :func:`pretrain_table` trend, with how many cells the budget (not the ceiling) stopped."""
    cells: dict[tuple[str, str], dict[int, Mapping[str, Any]]] = defaultdict(dict)
    for r in records:
        if r.get("pretrain"):
            cells[(r["env"], r["method"])][r["seed"]] = r["pretrain"]
    if not cells:
        return ""
    lines = ["| scenario | method | seeds | stopped by the budget | test success % | trend (pts / 1e5 steps) |",
             "|" + "---|" * 6]  # fmt: skip
    for env in sorted({e for e, _ in cells}):
        for method in _method_order([m for e, m in cells if e == env]):
            runs = list(cells[(env, method)].values())
            success = [_kept_success(p) for p in runs]
            slopes = [t for p in runs if (t := success_trend(p.get("evals") or [])) is not None]
            m, sd = mean_std(slopes)
            trend = "-" if not slopes else f"{m:+.1f} ± {sd:.1f}" if len(slopes) > 1 else f"{m:+.1f}"
            budget = sum(p.get("stopped_by") == "budget" for p in runs)
            lines.append(f"| {env} | {method} | {len(runs)} | {budget} / {len(runs)} | {format_pct(success)} | {trend} |")
    return "\n".join(lines)


def disruption_table(records: Sequence[Mapping[str, Any]], include: Any = None) -> str:
    """Fig. 5 as numbers: per scenario and method, mean ± std over seeds of each re-trained cell's
    :func:`~sb3_trustcomm.experiment.logs.run_disruption` (pre-attack level, area below it over the attacked steps,
    signed mean change, lowest rollout; points). ``include(progress_csv_path) -> bool`` filters the curves read (the
    shipped tables read only files their manifest lists); "" when no re-trained cell has a curve."""
    from sb3_trustcomm.experiment.logs import run_disruption

    cells: dict[tuple[str, str], list[Any]] = defaultdict(list)
    for r in records:
        run_dir = r.get("run_dir")
        if r["stage"] != "retrain_eval" or run_dir is None or not (Path(run_dir) / "progress.csv").is_file():
            continue
        if include is not None and not include(Path(run_dir) / "progress.csv"):
            continue
        cells[(r["env"], r["method"])].append(run_disruption(run_dir))
    if not cells:
        return ""

    def points(values: Sequence[float], signed: bool = False) -> str:
        m, sd = mean_std([100 * v for v in values])
        return (f"{m:+.1f}" if signed else f"{m:.1f}") + (f" ± {sd:.1f}" if len(values) > 1 else "")

    head = ["scenario", "method", "seeds", "pre-attack level", "area below it (points)", "mean change (points)",
            "lowest rollout"]  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for env in sorted({e for e, _ in cells}):
        for method in _method_order([m for e, m in cells if e == env]):
            ds = cells[(env, method)]
            row = [env, method, str(len(ds)), format_pct([d.pre_level for d in ds]), points([d.area for d in ds]),
                   points([d.mean_change for d in ds], signed=True), format_pct([d.lowest for d in ds])]  # fmt: skip
            lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def markdown_report(records: Sequence[Mapping[str, Any]], note: str = "") -> str:
    """All tables as one markdown document."""
    parts = ["# Campaign report", ""] + ([note, ""] if note else [])
    if table := pretrain_table(records):
        parts += ["## Pretraining", "", pretrain_summary_table(records), "", "Per cell:", "", table, ""]
    for stage, title in STAGE_TITLES.items():
        if table := success_table(records, stage):
            parts += [f"## Table I, {title}: success % (mean ± std over training seeds)", "", table, ""]
            parts += [f"### Differences, {title} (95 % bootstrap over seeds; called only if the interval excludes 0)",
                      "", difference_table(records, stage), ""]  # fmt: skip
        if table := robustness_table(records, stage):
            parts += [f"### Robustness, {title}: what each attack did (mean ± std over training seeds)", "", table, ""]
        if table := attackers_table(records, stage):
            parts += [f"## Table II, {title}: success % by number of attackers", "", table]
    if table := disruption_table(records):
        parts += ["", "## Fig. 5: disruption of re-training under attack (the success curve below its pre-attack level)",
                  "", table]  # fmt: skip
    return "\n".join(parts) + "\n"


def write_report(records: Sequence[Mapping[str, Any]], out_dir: str | Path, note: str = "") -> Path:
    """``report.md``, ``summary.json`` and the figures (Fig. 5 per scenario, success vs attackers) into ``out_dir``."""
    from sb3_trustcomm.experiment.figures import plot_learning_curves, plot_success_vs_attackers

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = atomic_write_text(out / "report.md", markdown_report(records, note))
    summary = {"/".join(map(str, k)): v for k, v in _values(records).items()}
    atomic_write_json(out / "summary.json", {"success_per_seed": summary, "note": note})
    for env in sorted({r["env"] for r in records}):
        runs: dict[str, list[str]] = defaultdict(list)
        for r in records:
            if r["env"] == env and r["stage"] == "retrain_eval" and r.get("run_dir"):
                runs[r["method"]].append(str(r["run_dir"]))
        if runs:
            plot_learning_curves(
                dict(runs), out / f"fig5_{env.replace('/', '-')}.png", title=f"Re-training under attack: {env}"
            )
        vals = _values([r for r in records if r["env"] == env])
        counts = sorted({k[4] for k in vals if k[1] == "zero_shot" and k[3] != "clean"})
        if len(counts) > 1:  # Table II / Fig. 7: one figure per attack (file name: the attack label, slugged)
            for cond in sorted({k[3] for k in vals if k[1] == "zero_shot" and k[3] != "clean"}):
                data = {}
                for m in _method_order([k[2] for k in vals]):
                    pts = [(n, *mean_std(vals[(env, "zero_shot", m, cond, n)])) for n in counts
                           if (env, "zero_shot", m, cond, n) in vals]  # fmt: skip
                    if pts:
                        data[m] = pts
                slug = re.sub(r"[^A-Za-z0-9.]+", "_", cond).strip("_")
                name = f"attackers_{env.replace('/', '-')}_{slug}.png"
                plot_success_vs_attackers(data, out / name, title=f"{env}: {cond}")
    return path
