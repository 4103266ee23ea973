"""The Markdown results table (:func:`format_table`)."""

from __future__ import annotations

import math
from dataclasses import replace

from sb3_trustcomm.evaluation.results import EvaluationResult, Results, _as_list

__all__ = ["format_table"]


def _fmt(mean: float | None, std: float | None = None, pct: bool = False, digits: int = 2) -> str:
    if mean is None or (isinstance(mean, float) and math.isnan(mean)):
        return "-"
    scale = 100.0 if pct else 1.0
    text = f"{mean * scale:.{1 if pct else digits}f}"
    if std is not None and not (isinstance(std, float) and math.isnan(std)):
        text += f" ± {std * scale:.{1 if pct else digits}f}"
    return text + ("%" if pct else "")


def _rows(results: Results) -> list[EvaluationResult]:
    """Each result, an ensemble's members first (labelled ``<ensemble> / <member>``) and then its worst case."""
    out = []
    for r in _as_list(results):
        out.extend(replace(m, label=f"{r.label} / {m.label}") for m in r.members)
        out.append(replace(r, label=f"{r.label} (worst of {len(r.members)})") if r.members else r)
    return out


def format_table(results: Results) -> str:
    """Markdown table of results: one row per :class:`EvaluationResult` (an ensemble: one per member, then its
    per-episode worst case, and a line naming the members it skipped). ``attacker scheduled`` is the share of the
    attacker's attacked steps on which the communication graph delivered its message to at least one receiver
    (``comm_stats["attacker_scheduled_share"]``: a robust success with a low share means few listened), ``recall`` the
    attacker's blocked share (``eta < eta_trust``), ``attacker trust`` its mean ``eta``, ``AME radius`` the mean
    certified radius of an AME policy's vote (number of attackers it provably withstands)."""
    header = [
        "run", "env", "success", "attacker scheduled", "return", "collisions", "ep. length", "steps attacked",
        "action flips", "trust AUC", "precision", "recall", "attacker trust", "AME radius",
    ]  # fmt: skip
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for r in _rows(results):
        det = r.detection
        row = [
            r.label,
            r.env_id,
            _fmt(r.success_rate_mean, r.success_rate_std, pct=True),
            _fmt(r.comm_stats.get("attacker_scheduled_share"), pct=True),
            _fmt(r.return_mean, r.return_std),
            _fmt(r.collision_rate_mean, r.collision_rate_std, pct=True),
            _fmt(r.episode_length_mean, r.episode_length_std, digits=1),
            _fmt(r.attacked_fraction_mean, pct=True),
            _fmt(r.action_flip_rate_mean, pct=True),
            _fmt(det.roc_auc, digits=3) if det else "-",
            _fmt(det.precision, digits=3) if det else "-",
            _fmt(det.recall, digits=3) if det else "-",
            _fmt(getattr(det, "attacker_trust_mean", None), digits=3) if det else "-",
            _fmt(r.comm_stats.get("ame_certified_radius"), digits=2),
        ]
        lines.append("| " + " | ".join(row) + " |")
    seeds = sorted({len(r.seeds) for r in _as_list(results)})
    lines.append("")
    for r in _as_list(results):
        for member, reason in r.skipped_members.items():
            lines.append(f"{r.label}: skipped member {member}: {reason}")
    lines.append(f"mean ± std over seed blocks ({', '.join(map(str, seeds))} seeds); episodes per seed: "
                 f"{', '.join(sorted({str(r.n_episodes) for r in _as_list(results)}))}")  # fmt: skip
    return "\n".join(lines)
