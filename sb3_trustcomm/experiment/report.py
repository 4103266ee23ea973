"""The ``trustcomm report`` command: ``report.md`` with learning curves and a table of the run folders, a
markdown table per evaluation JSON (:func:`results_markdown_table`), success vs number of attackers, and Optuna plots."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_trustcomm.config.attack_spec import attack_cli_form
from sb3_trustcomm.evaluation.results import SUCCESS_KEYS, SUCCESS_STD_KEYS, metric
from sb3_trustcomm.experiment.figures import plot_learning_curves, plot_optuna, plot_success_vs_attackers
from sb3_trustcomm.experiment.logs import learning_curve, read_run_meta

__all__ = ["check_eval_json", "results_markdown_table", "write_report"]


def _fmt(v: float, pct: bool = False) -> str:
    if not np.isfinite(v):
        return "-"
    return f"{100 * v:.1f}" if pct else f"{v:.3g}"


def _label(r: Mapping[str, Any]) -> str:
    """A row's attack in the ``--attack`` form the CLI takes (``pgd:epsilon=0.5``), whatever spelling it was stored in."""
    attack = r.get("attack")
    if not r.get("attack_label") and isinstance(attack, Mapping) and attack.get("name"):  # an attack dict, flat or
        params = attack["params"] if isinstance(attack.get("params"), Mapping) else attack  # {"name", "params": {...}}
        inner = ",".join(f"{k}={v}" for k, v in params.items() if k not in ("name", "params"))
        return attack_cli_form(f"{attack['name']}({inner})" if inner else str(attack["name"]))
    label = r.get("attack_label") or r.get("label") or attack or "clean"
    return attack_cli_form(label) if isinstance(label, str) else str(label)


def _expanded(results: Sequence[Mapping[str, Any]]) -> tuple[list[tuple[str, Mapping[str, Any]]], list[str]]:
    """``(label, row)`` per table row, an ensemble's members (``<ensemble> / <member>``) before its per-episode worst
    case; and one note per member an ensemble skipped."""
    rows: list[tuple[str, Mapping[str, Any]]] = []
    notes: list[str] = []
    for r in results:
        label, members = _label(r), r.get("members") or []
        rows += [(f"{label} / {_label(m)}", m) for m in members]
        rows.append((f"{label} (worst of {len(members)} per episode)" if members else label, r))
        notes += [f"{label}: skipped {k}: {v}" for k, v in (r.get("skipped_members") or {}).items()]
    return rows, notes


def results_markdown_table(payload: Mapping[str, Any]) -> str:
    """Markdown table of an ``evaluate`` JSON payload (``{"results": [...]}``) or a list of result dicts. Attacks are
    written in the ``--attack`` form; an ensemble (``worst_case``) shows each member, then its worst case."""
    results = payload.get("results", []) if isinstance(payload, Mapping) else list(payload)
    head = "| attack | success % | +- | team return | collision % | steps attacked % | trust ROC AUC | precision | recall |"
    lines = [head, "|" + "---|" * 9]
    rows, notes = _expanded(results)
    for label, r in rows:
        lines.append(
            "| "
            + " | ".join(
                [
                    label,
                    _fmt(metric(r, SUCCESS_KEYS), True),
                    _fmt(metric(r, SUCCESS_STD_KEYS), True),
                    _fmt(metric(r, ("team_return_mean", "return_mean", "team_return", "mean_return"))),
                    _fmt(metric(r, ("collision_rate_mean", "collision_rate", "collisions")), True),
                    _fmt(metric(r, ("attacked_fraction_mean", "steps_attacked", "attack_rate", "fraction_attacked")), True),
                    _fmt(metric(r, ("roc_auc", "trust_auc"))),
                    _fmt(metric(r, ("trust_precision", "precision"))),
                    _fmt(metric(r, ("trust_recall", "recall"))),
                ]
            )
            + " |"
        )
    return "\n".join(lines + (["", *notes] if notes else []))


def _attack_count(payload: Mapping[str, Any]) -> int | None:
    cfg = ((payload.get("env_kwargs") or {}).get("config") or {}) if isinstance(payload.get("env_kwargs"), Mapping) else {}
    attackers = cfg.get("attackers", payload.get("n_attackers"))
    if isinstance(attackers, int):
        return attackers
    if isinstance(attackers, (list, tuple)):
        return len(attackers)
    return None


def _report_runs(run_dirs: list[Path], out_dir: Path) -> list[str]:
    labels: dict[str, list[Path]] = {}
    for d in run_dirs:
        meta = read_run_meta(d)
        labels.setdefault(f"{meta.get('method', d.name)} ({meta.get('env_id', '?')})", []).append(d)
    md: list[str] = []
    for metric_name in ("success", "return"):
        fig = plot_learning_curves(labels, out_dir / f"learning_curves_{metric_name}.png", metric_name)
        md += [f"![learning curves ({metric_name})]({fig.name})", ""]
    md += ["## Runs", "", "Training success: SB3's rollout success rate over the last training episodes (exploring, "
           "attacked where the run's attack was on), not an evaluation.", "",
           "| run | method | env | timesteps | training success % (last logged) |", "|---|---|---|---|---|"]  # fmt: skip
    for d in run_dirs:
        meta = read_run_meta(d)
        x, y = learning_curve(d, "success")
        steps = int(x[-1]) if len(x) else "-"
        final = _fmt(float(y[-1]) if len(y) else math.nan, True)
        md.append(f"| {d} | {meta.get('method', '-')} | {meta.get('env_id', '-')} | {steps} | {final} |")
    return [*md, ""]


def _report_evals(evals: list[Path], out_dir: Path) -> list[str]:
    md: list[str] = []
    by_attackers: dict[str, list[tuple[int, float, float]]] = {}
    for e in evals:
        payload = json.loads(Path(e).read_text())
        title = f"{payload.get('method') or ''} {payload.get('env_id') or ''}".strip() or str(e)
        episodes = f"{payload.get('n_episodes', '?')} episodes x seeds {payload.get('seeds', '?')}"
        md += [f"## Evaluation: {title}", "", f"`{e}`, {episodes}; success %: evaluation episodes (greedy actions)", "",
               results_markdown_table(payload), ""]  # fmt: skip
        n_att = _attack_count(payload)
        if n_att is None:
            continue
        for r in payload.get("results", []):
            label = _label(r)
            if label == "clean" and n_att > 0:
                continue
            by_attackers.setdefault(f"{payload.get('method') or 'model'} / {label}", []).append(
                (n_att, metric(r, SUCCESS_KEYS), float(np.nan_to_num(metric(r, SUCCESS_STD_KEYS))))
            )
    if any(len({p[0] for p in pts}) > 1 for pts in by_attackers.values()):
        fig = plot_success_vs_attackers(by_attackers, out_dir / "success_vs_attackers.png")
        md += ["## Success vs number of attackers", "", f"![success vs attackers]({fig.name})", ""]
    return md


def _report_study(storage: str, study_name: str | None, out_dir: Path) -> list[str]:
    import optuna

    from sb3_trustcomm.experiment.storage import open_storage_read_only

    st = open_storage_read_only(storage)  # a report reads: it creates no storage file, schema or study
    if st is None:
        raise FileNotFoundError(f"--storage {storage!r}: no Optuna storage there (nothing to report)")
    names = [study_name] if study_name else [s.study_name for s in optuna.get_all_study_summaries(st)]
    md: list[str] = []
    for name in names:
        study = optuna.load_study(study_name=name, storage=st)
        md += [f"## Optuna study `{name}`", ""]
        try:
            best = study.best_trial
            md += [f"best value {best.value:.4g} (trial {best.number}): `{best.params}`", ""]
        except ValueError:
            md += ["no completed trial yet", ""]
        for fig in plot_optuna(study, out_dir, prefix=f"optuna_{name}"):
            md += [f"![{fig.stem}]({fig.name})", ""]
    return md


def check_eval_json(path: str | os.PathLike) -> None:
    """Raise ``ValueError`` naming ``path`` unless it is a complete evaluation JSON (``{"results": [{...}, ...]}``)."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"evaluation JSON {str(path)!r} is unreadable, corrupt or truncated: {exc}") from None
    results = data.get("results") if isinstance(data, dict) else None
    if not isinstance(results, list) or not all(isinstance(r, dict) for r in results):
        raise ValueError(f"evaluation JSON {str(path)!r} has no 'results' list (not written by trustcomm evaluate?)")
    for i, r in enumerate(results):
        missing = [k for k in ("label", "success_rate_mean") if k not in r]
        if missing:
            raise ValueError(f"evaluation JSON {str(path)!r}: results[{i}] lacks {missing}")


def write_report(
    inputs: Sequence[str | os.PathLike],
    out_dir: str | os.PathLike,
    storage: str | None = None,
    study_name: str | None = None,
) -> Path:
    """``trustcomm report``: ``report.md`` with learning curves and a table of the run folders, a table per evaluation
    JSON, success vs number of attackers when the JSONs differ in attacker count, and Optuna plots for a storage."""
    from sb3_trustcomm.io import atomic_write_text

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    md = ["# sb3-trustcomm report", ""]
    run_dirs = [p for p in map(Path, inputs) if p.is_dir()]
    evals = [p for p in map(Path, inputs) if p.suffix == ".json" and p.is_file()]
    evals += [d / "eval.json" for d in run_dirs if (d / "eval.json").is_file()]
    evals = list({p.resolve(): p for p in evals}.values())  # `report run run/eval.json` lists the evaluation once
    for path in evals:
        check_eval_json(path)
    if run_dirs:
        md += _report_runs(run_dirs, out_dir)
    md += _report_evals(evals, out_dir)
    if storage:
        md += _report_study(storage, study_name, out_dir)
    report = out_dir / "report.md"
    atomic_write_text(report, "\n".join(md))
    return report
