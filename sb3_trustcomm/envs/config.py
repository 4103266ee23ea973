"""Config validation helpers for the TrustComm driving environments.

Every check raises :class:`ConfigError` (a ``ValueError``) whose message names the offending key, the value that was
given and what would have been valid, e.g. ``ConfigError: config['n_agents'] = 0 is invalid: must be an int >= 1``.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

__all__ = [
    "BATCHED_ONLY_KEYS",
    "ConfigError",
    "check_choice",
    "check_float",
    "check_int",
    "check_keys",
    "check_polygons",
    "check_speed_grid",
    "draw_attackers",
    "resolve_attackers",
]


class ConfigError(ValueError):
    """A configuration key has an unknown name or an invalid value (env configs and YAML run configs alike).

    Two forms: ``ConfigError(message)`` (env configs: the message names the key, the value and what is valid), or
    ``ConfigError(source, key, value, reason)`` (config files), which also keeps the parts as attributes
    ``source`` (file), ``key`` (dotted key path), ``value`` and ``reason`` and formats
    ``"<source>: <key>=<value!r>: <reason>"``. In the first form they are None.
    """

    source: str | None
    key: str | None
    value: Any
    reason: str | None

    def __init__(self, *args: Any) -> None:
        if len(args) == 4:
            source, key, value, reason = args
            self.source = str(source) if source is not None else "<config>"
            self.key, self.value, self.reason = key, value, reason
            super().__init__(f"{self.source}: {key}={value!r}: {reason}")
        elif len(args) == 1:
            self.source = self.key = self.value = self.reason = None
            super().__init__(args[0])
        else:
            raise TypeError(f"ConfigError(message) or ConfigError(source, key, value, reason), got {len(args)} arguments")


BATCHED_ONLY_KEYS: dict[str, tuple[Any, str]] = {
    "traffic_slots": (24, "traffic capacity per world of the batched simulator"),
}
"""Config keys only the batched backend (:func:`sb3_trustcomm.make_batched_vec_env`) supports: default, meaning."""


def _fmt(key: str, value: Any) -> str:
    return f"config[{key!r}] = {value!r}"


def check_keys(config: Mapping[str, Any] | None, valid: Iterable[str], where: str) -> None:
    """Raise :class:`ConfigError` if ``config`` has a key that is not in ``valid``.

    :param config: user-supplied overrides (may be None)
    :param valid: every accepted key
    :param where: name of the component, used in the message (e.g. ``"IntersectionScenario"``)
    """
    if not config:
        return
    valid = sorted(valid)
    for key in config:
        if key not in valid and key in BATCHED_ONLY_KEYS:
            raise ConfigError(
                f"config[{key!r}] = {config[key]!r} is only supported by the batched backend "
                f"({BATCHED_ONLY_KEYS[key][1]}): use sb3_trustcomm.make_batched_vec_env or 'backend: batched'"
            )
        if key not in valid:
            close = difflib.get_close_matches(str(key), valid, n=3)
            hint = f" Did you mean {close}?" if close else ""
            raise ConfigError(f"Unknown config key {key!r} (value {config[key]!r}) for {where}.{hint} Valid keys: {valid}")


def check_int(config: Mapping[str, Any], key: str, minimum: int | None = None, maximum: int | None = None) -> int:
    """Return ``config[key]`` as an int, or raise :class:`ConfigError` if it is not an int in [minimum, maximum]."""
    value = config[key]
    ok = isinstance(value, (int, np.integer)) and not isinstance(value, bool)
    ok = ok and (minimum is None or value >= minimum) and (maximum is None or value <= maximum)
    if not ok:
        rng = f">= {minimum}" if maximum is None else f"in [{minimum}, {maximum}]"
        raise ConfigError(f"{_fmt(key, value)} is invalid: must be an int {rng}")
    return int(value)


def check_float(
    config: Mapping[str, Any], key: str, minimum: float | None = None, maximum: float | None = None, strict: bool = False
) -> float:
    """Return ``config[key]`` as a float, or raise :class:`ConfigError` if it is not a finite number in range.

    :param strict: if True the minimum is exclusive (``value > minimum``)
    """
    value = config[key]
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool) and np.isfinite(value)
    if ok and minimum is not None:
        ok = value > minimum if strict else value >= minimum
    if ok and maximum is not None:
        ok = value <= maximum
    if not ok:
        bound = []
        if minimum is not None:
            bound.append(f"{'>' if strict else '>='} {minimum}")
        if maximum is not None:
            bound.append(f"<= {maximum}")
        raise ConfigError(f"{_fmt(key, value)} is invalid: must be a finite number {' and '.join(bound)}".rstrip())
    return float(value)


def check_choice(config: Mapping[str, Any], key: str, choices: Sequence[Any]) -> Any:
    """Return ``config[key]`` if it is one of ``choices``, else raise :class:`ConfigError`."""
    value = config[key]
    if value not in choices:
        raise ConfigError(f"{_fmt(key, value)} is invalid: must be one of {list(choices)}")
    return value


def check_polygons(config: Mapping[str, Any], key: str) -> list[np.ndarray]:
    """Return ``config[key]`` as a list of ``(V, 2)`` float arrays if it is a list of polygons, each a list of at least
    3 finite ``(x, y)`` vertices [m] spanning a non-zero area; else raise :class:`ConfigError` naming the polygon."""
    value = config[key]
    if not isinstance(value, (list, tuple)):
        raise ConfigError(f"{_fmt(key, value)} is invalid: must be a list of polygons, each a list of (x, y) vertices")
    polygons = []
    for k, polygon in enumerate(value):
        try:
            vertices = np.asarray(polygon, dtype=float)
        except (TypeError, ValueError):
            vertices = np.zeros((0,))
        ok = vertices.ndim == 2 and vertices.shape[0] >= 3 and vertices.shape[1] == 2 and bool(np.isfinite(vertices).all())
        if ok:
            x, y = vertices[:, 0], vertices[:, 1]
            ok = abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))) > 1e-9  # shoelace: non-degenerate
        if not ok:
            raise ConfigError(
                f"{_fmt(key, value)} is invalid: polygon {k} ({polygon!r}) must be a list of >= 3 finite (x, y) "
                "vertices [m] enclosing a non-zero area"
            )
        polygons.append(vertices)
    return polygons


def check_speed_grid(config: Mapping[str, Any], key: str) -> np.ndarray:
    """Return ``config[key]`` as a float array if it is a strictly increasing *uniform* grid of >= 3 speeds.

    ``MDPVehicle.speed_to_index`` rounds a linear interpolation, so a non-uniform grid silently maps speeds to the wrong
    index; we refuse it.
    """
    value = config[key]
    try:
        grid = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        grid = np.zeros(0)
    ok = grid.ndim == 1 and grid.size >= 3 and np.all(np.isfinite(grid))
    if ok:
        steps = np.diff(grid)
        ok = bool(np.all(steps > 0) and np.allclose(steps, steps[0], rtol=1e-6, atol=1e-9))
    if not ok:
        raise ConfigError(f"{_fmt(key, value)} is invalid: must be a uniform, strictly increasing grid of >= 3 speeds [m/s]")
    return grid


def resolve_attackers(value: Any, n_agents: int, key: str = "attackers") -> list[int] | int | None:
    """Validate the ``attackers`` setting against ``n_agents``.

    :param value: None (no attacker), an int count ``k`` in [0, n_agents] (drawn per episode), or a list of distinct
        agent indices in [0, n_agents)
    :return: None, the int count, or the sorted list of indices
    """
    if value is None:
        return None
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        if not 0 <= value <= n_agents:
            raise ConfigError(f"{_fmt(key, value)} is invalid: an attacker count must be in [0, n_agents={n_agents}]")
        return int(value)
    if isinstance(value, (list, tuple, np.ndarray)):
        idx = list(value)
        bad = [
            i for i in idx if not (isinstance(i, (int, np.integer)) and not isinstance(i, bool)) or not 0 <= int(i) < n_agents
        ]
        if bad:
            raise ConfigError(
                f"{_fmt(key, value)} is invalid: attacker indices {bad} are out of range, must be ints in [0, {n_agents})"
            )
        if len(set(int(i) for i in idx)) != len(idx):
            raise ConfigError(f"{_fmt(key, value)} is invalid: attacker indices must be distinct")
        return sorted(int(i) for i in idx)
    raise ConfigError(
        f"{_fmt(key, value)} is invalid: must be None, an int count in [0, {n_agents}] or a list of agent indices"
    )


def draw_attackers(spec: list[int] | int | None, n_agents: int, rng: np.random.Generator) -> list[int]:
    """The attacker indices of one episode, sorted: the one routine every env and wrapper draws them with.

    :param spec: what :func:`resolve_attackers` returned: None (nobody), a list of indices (returned as is) or a count
        ``k`` drawn without replacement from ``rng`` (one ``rng.choice(n_agents, size=k, replace=False)`` call)
    :param rng: the caller's generator (an env's ``np_random``, so the draw is reproducible per episode seed)
    """
    if spec is None:
        return []
    if isinstance(spec, list):
        return list(spec)
    return sorted(int(i) for i in rng.choice(n_agents, size=spec, replace=False))
