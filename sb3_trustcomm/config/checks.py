"""Value checks: type predicates and the per-key range checks of algorithm, policy and attack parameters."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

from sb3_trustcomm.config.errors import ConfigError

__all__ = ["ALGO_CHECKS", "ATTACK_CHECKS", "POLICY_KWARG_CHECKS", "SCHEDULE_PREFIXES", "schedule_initial"]


def _is_number(v: Any) -> bool:
    """A finite int or float (bools, NaN and infinities are not numbers here)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


SCHEDULE_PREFIXES = ("lin_",)
"""Schedule strings understood by rl-zoo (and :class:`~sb3_trustcomm.config.LinearDecay`): ``lin_<initial>``."""


def schedule_initial(v: Any) -> float | None:
    """The value a schedule starts at (progress 1): the float itself, or ``x`` of ``lin_<x>``; None if unreadable."""
    if _is_number(v):
        return float(v)
    if isinstance(v, str):
        for prefix in SCHEDULE_PREFIXES:
            if v.startswith(prefix):
                try:
                    x = float(v[len(prefix) :])
                except ValueError:
                    return None
                return x if math.isfinite(x) else None
    return None


def _positive_schedule(v: Any) -> bool:
    """A float > 0 or ``lin_<x>`` with a finite ``x > 0`` (``lin_0`` would train at rate 0 throughout)."""
    initial = schedule_initial(v)
    return initial is not None and initial > 0


_Check = tuple[Callable[[Any], bool], str]

ALGO_CHECKS: dict[str, _Check] = {
    "learning_rate": (_positive_schedule, "a finite float > 0 or 'lin_<x>' with a finite x > 0"),
    "n_steps": (lambda v: _is_int(v) and v >= 1, "an integer >= 1"),
    "batch_size": (lambda v: _is_int(v) and v >= 1, "an integer >= 1"),
    "n_epochs": (lambda v: _is_int(v) and v >= 1, "an integer >= 1"),
    "gamma": (lambda v: _is_number(v) and 0.0 <= v <= 1.0, "a float in [0, 1]"),
    "gae_lambda": (lambda v: _is_number(v) and 0.0 <= v <= 1.0, "a float in [0, 1]"),
    "clip_range": (_positive_schedule, "a finite float > 0 or 'lin_<x>' with a finite x > 0"),
    "clip_range_vf": (lambda v: v is None or _positive_schedule(v), "null, a finite float > 0 or 'lin_<x>' with x > 0"),
    "normalize_advantage": (lambda v: isinstance(v, bool), "a bool"),
    "ent_coef": (lambda v: _is_number(v) and v >= 0, "a float >= 0"),
    "vf_coef": (lambda v: _is_number(v) and v >= 0, "a float >= 0"),
    "max_grad_norm": (lambda v: _is_number(v) and v > 0, "a float > 0"),
    "target_kl": (lambda v: v is None or (_is_number(v) and v > 0), "null or a float > 0"),
    "use_sde": (lambda v: v is False, "false (discrete actions)"),
    "stats_window_size": (lambda v: _is_int(v) and v >= 1, "an integer >= 1"),
    "rms_prop_eps": (lambda v: _is_number(v) and v > 0, "a float > 0"),
    "use_rms_prop": (lambda v: isinstance(v, bool), "a bool"),
    "tom_coef": (lambda v: _is_number(v) and v >= 0, "a float >= 0"),
    "trust_coef": (lambda v: _is_number(v) and v >= 0, "a float >= 0"),
    "recon_coef": (lambda v: _is_number(v) and v >= 0, "a float >= 0"),
}

POLICY_KWARG_CHECKS: dict[str, _Check] = {
    # the networks' hyper-parameters are checked by their config dataclasses (sb3_trustcomm.policies.configs)
    "ortho_init": (lambda v: isinstance(v, bool), "a bool"),
}

ATTACK_CHECKS: dict[str, _Check] = {
    "epsilon": (lambda v: _is_number(v) and v >= 0, "a float >= 0 (l_inf budget in message units)"),
    "alpha": (lambda v: _is_number(v) and v >= 0, "a float >= 0"),
    "steps": (lambda v: _is_int(v) and v >= 1, "an integer >= 1 (PGD iterations)"),
    "beta": (lambda v: _is_number(v) and 0.0 <= v <= 1.0, "a float in [0, 1] (c = max pi - min pi lies in [0, 1])"),
    "sigma": (lambda v: _is_number(v) and v >= 0, "a float >= 0"),
    "std": (lambda v: _is_number(v) and v >= 0, "a float >= 0"),
    "random_start": (lambda v: isinstance(v, bool), "a bool"),
    "delay": (lambda v: _is_int(v) and v >= 1, "an integer >= 1"),
    "lag": (lambda v: _is_int(v) and v >= 1, "an integer >= 1"),
}


def _check(checks: Mapping[str, _Check], source: str, prefix: str, key: str, value: Any) -> None:
    if key in checks:
        ok, expected = checks[key]
        if not ok(value):
            raise ConfigError(source, f"{prefix}{key}", value, f"expected {expected}")
