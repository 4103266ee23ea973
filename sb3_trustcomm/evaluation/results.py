"""Result records of an evaluation (:class:`EvaluationResult`, :class:`DetectionResult`) and their JSON-able dicts."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

__all__ = [
    "SUCCESS_KEYS",
    "SUCCESS_STD_KEYS",
    "DetectionResult",
    "EvaluationResult",
    "Results",
    "episode_successes",
    "metric",
]


@dataclass
class DetectionResult:
    """Detection quality of trust scores against the true attacker labels (see :mod:`sb3_trustcomm.evaluation`)."""

    roc_auc: float
    precision: float
    recall: float
    eta_trust: float | None
    n_samples: int
    n_attacker_samples: int
    unit: str = "sender-step"
    #: mean trust eta of the attackers' (resp. benign senders') received messages; NaN when there were none
    attacker_trust_mean: float = float("nan")
    benign_trust_mean: float = float("nan")


@dataclass
class EvaluationResult:
    """One ``evaluate`` call: metrics as mean ± std over the seed blocks. JSON-able via :meth:`to_dict`."""

    label: str
    env_id: str
    attack: dict[str, Any] | None
    n_episodes: int
    seeds: list[int]
    deterministic: bool
    n_attackers: int
    success_rate_mean: float
    success_rate_std: float
    return_mean: float
    return_std: float
    collision_rate_mean: float
    collision_rate_std: float
    episode_length_mean: float
    episode_length_std: float
    attacked_fraction_mean: float | None = None
    attacked_fraction_std: float | None = None
    action_flip_rate_mean: float | None = None
    action_flip_rate_std: float | None = None
    detection: DetectionResult | None = None
    comm_stats: dict[str, float] = field(default_factory=dict)
    per_seed: list[dict[str, Any]] = field(default_factory=list)
    wall_time_s: float = field(default=0.0, compare=False)
    #: an ensemble's per-episode worst case (``worst_case``): each member's own result, on the same episodes
    members: list[EvaluationResult] = field(default_factory=list)
    #: ensemble members the policy could not take, with the reason (checked before any episode was played)
    skipped_members: dict[str, str] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (non-finite floats become None in JSON)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> EvaluationResult:
        """Inverse of :meth:`to_dict` (JSON ``null`` metrics come back as NaN).

        Also reads the rows of ``trustcomm evaluate`` files, which repeat :attr:`label` as ``attack_label``.
        """
        d = dict(data)
        d.pop("attack_label", None)
        det = d.get("detection")
        if det is not None:
            d["detection"] = DetectionResult(
                **{k: (math.nan if v is None and k != "eta_trust" else v) for k, v in det.items()}
            )
        d["members"] = [m if isinstance(m, EvaluationResult) else cls.from_dict(m) for m in d.get("members") or []]
        d["skipped_members"] = dict(d.get("skipped_members") or {})
        for key in ("success_rate_mean", "success_rate_std", "return_mean", "return_std", "collision_rate_mean",
                    "collision_rate_std", "episode_length_mean", "episode_length_std"):  # fmt: skip
            if d.get(key) is None:
                d[key] = math.nan
        return cls(**d)


Results = EvaluationResult | Sequence[EvaluationResult] | Mapping[str, EvaluationResult]


def _as_list(results: Results) -> list[EvaluationResult]:
    if isinstance(results, EvaluationResult):
        return [results]
    if isinstance(results, Mapping):
        return list(results.values())
    return list(results)


# --------------------------------------------------------------------------------------- reading result dicts by name
SUCCESS_KEYS = ("success_rate_mean", "success_mean", "success_rate", "success")
"""Names under which a result dict (ours, a JSON of an earlier version, a campaign cell) holds the success rate."""
SUCCESS_STD_KEYS = ("success_rate_std", "success_std")


def metric(d: Mapping[str, Any], names: Sequence[str], default: float = math.nan) -> float:
    """First of ``names`` present in the result dict ``d`` (also under ``d['metrics']`` / ``d['detection']``, and a
    ``{"mean": ...}`` value) as a float; ``default`` if none is."""
    nested = [d.get(k) for k in ("metrics", "detection") if isinstance(d.get(k), Mapping)]
    for src in (d, *nested):
        for n in names:
            v = src.get(n)
            if isinstance(v, Mapping) and "mean" in v:
                v = v["mean"]
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                return float(v)
    return default


def episode_successes(result: Mapping[str, Any]) -> list[bool]:
    """The per-episode success record of one result dict (one condition of an eval JSON), seed block by seed block in
    play order: two results on the same seeds line up episode by episode (paired comparisons)."""
    return [bool(x) for block in result.get("per_seed") or [] for x in (block.get("episodes") or {}).get("success", [])]
