"""Saving results as strict JSON (atomically) and reading them back."""

from __future__ import annotations

from sb3_trustcomm.evaluation.results import EvaluationResult, Results, _as_list
from sb3_trustcomm.io import atomic_write_json, to_jsonable

__all__ = ["load_results", "save_results"]


def save_results(path: str, results: Results) -> str:
    """Write results atomically as strict JSON: ``{"results": [EvaluationResult.to_dict(), ...]}``."""
    payload = {"results": [r.to_dict() for r in _as_list(results)]}
    atomic_write_json(path, to_jsonable(payload))
    return str(path)


def load_results(path: str) -> list[EvaluationResult]:
    """Read a file written by :func:`save_results`."""
    import json

    with open(path, encoding="utf-8") as f:
        data = json.load(f)
    return [EvaluationResult.from_dict(d) for d in data["results"]]
