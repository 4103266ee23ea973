"""An attack as configured (registry name + parameters) and its parser/validator :func:`parse_attack_spec`.

One text syntax, two spellings, both read by :func:`split_attack_text`:

* the command line's ``name:key=value,key=value`` (what :meth:`AttackSpec.cli` prints, and what reports print);
* the label of result files and tables, ``name(key=value,key=value)`` (:meth:`AttackSpec.label`, kept as the key
  of stored results), so a command copied from a table runs as written.

Values are YAML scalars or flow lists (``0.5``, ``true``, ``null``, ``[1, 2]``).
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import yaml

from sb3_trustcomm.attacks import make_attack
from sb3_trustcomm.config.checks import ATTACK_CHECKS, _check, _is_number
from sb3_trustcomm.config.errors import ConfigError
from sb3_trustcomm.config.registry import _attack_registry

__all__ = ["AttackSpec", "attack_cli_form", "parse_attack_spec", "split_attack_text"]

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*$")


@dataclass
class AttackSpec:
    """An attack by registry name plus its parameters (``make_attack(name, **params)``)."""

    name: str
    params: dict[str, Any] = field(default_factory=dict)

    def build(self) -> Any:
        """Instantiate via :func:`sb3_trustcomm.attacks.make_attack` (None for ``none``/``clean``)."""
        if self.name in ("none", "clean"):
            return None
        from sb3_trustcomm.attacks import make_attack

        return make_attack(self.name, **self.params)

    def label(self) -> str:
        """Short human label and the key of stored results, e.g. ``pgd(epsilon=0.5,beta=0.3)`` (parsed back by
        :func:`parse_attack_spec`)."""
        inner = ",".join(f"{k}={v}" for k, v in self.params.items())
        return f"{self.name}({inner})" if inner else self.name

    def cli(self) -> str:
        """The ``--attack`` form, e.g. ``pgd:epsilon=0.5,beta=0.3`` (values written so that YAML reads them back)."""
        inner = ",".join(f"{k}={_render_value(v)}" for k, v in self.params.items())
        return f"{self.name}:{inner}" if inner else self.name

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, **self.params}


def parse_attack_spec(spec: Any, source: str = "<attack>", key: str = "attack", per_step: bool = False) -> AttackSpec:
    """Validate an attack given as ``"pgd"``, ``{name: pgd, epsilon: 0.5}``, ``"pgd:epsilon=0.5,steps=10"`` or
    ``"pgd(epsilon=0.5,steps=10)"``.

    :param per_step: the attack will be attached to a policy (training, rendering, tuning): an ensemble scored per
        episode (``worst_case``) is refused, naming the key.
    """
    if isinstance(spec, AttackSpec):
        return spec
    if isinstance(spec, str):
        try:
            name, params = split_attack_text(spec)
        except ValueError as exc:
            raise ConfigError(source, key, spec, str(exc)) from None
        spec = {"name": name, **params}
    if not isinstance(spec, Mapping) or "name" not in spec:
        raise ConfigError(source, key, spec, "expected an attack name or a mapping with 'name'")
    name = spec["name"]
    params = {k: v for k, v in spec.items() if k != "name"}
    registry = _attack_registry()
    if name not in registry:
        close = difflib.get_close_matches(str(name), list(registry), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ConfigError(source, f"{key}.name", name, f"unknown attack; known: {sorted(registry)}{hint}")
    accepted = registry[name]
    for k, v in params.items():
        if accepted is not None and k not in accepted:
            raise ConfigError(source, f"{key}.{k}", v, f"unknown parameter for attack {name!r}; known: {sorted(accepted)}")
        _check(ATTACK_CHECKS, source, f"{key}.", k, v)
    if _is_number(params.get("alpha")) and _is_number(params.get("epsilon")) and params["alpha"] > 2 * params["epsilon"] > 0:
        raise ConfigError(source, f"{key}.alpha", params["alpha"], "step size alpha larger than the ball diameter 2*epsilon")
    out = AttackSpec(str(name), dict(params))
    _try_build(out, source, key)
    if per_step and getattr(out.build(), "per_episode_ensemble", False):
        raise ConfigError(
            source, f"{key}.name", name, "an ensemble scored per episode: only `evaluate` takes it; pick one of its members"
        )
    return out


def split_attack_text(text: str) -> tuple[str, dict[str, Any]]:
    """``"pgd:epsilon=0.5,steps=10"`` or ``"pgd(epsilon=0.5,steps=10)"`` -> ``("pgd", {"epsilon": 0.5, "steps": 10})``.

    Syntax only (names and values are checked by :func:`parse_attack_spec`).

    :raises ValueError: naming the part that cannot be read (an item without ``=``, a repeated key, an unclosed
        parenthesis, text after it, a value YAML cannot read).
    """
    text = text.strip()
    head, colon, rest = text.partition(":")
    paren = head.find("(")
    if paren >= 0:  # the label form name(k=v,...); a ':' inside the parentheses belongs to a value
        head, rest, colon = text[:paren], text[paren + 1 :].rstrip(), ""
        if not rest.endswith(")"):
            where = "text after ')'" if ")" in rest else "unclosed '('"
            raise ValueError(f"{where} in {text!r}; write name(key=value,...) or name:key=value,...")
        rest = rest[:-1]
    name = head.strip()
    if not _NAME.match(name):
        raise ValueError(f"bad attack name {name!r} in {text!r}; write name:key=value,key=value")
    params: dict[str, Any] = {}
    for item in filter(None, (s.strip() for s in _split_top_level(rest))):
        k, sep, v = item.partition("=")
        k = k.strip()
        if not sep or not k:
            raise ValueError(f"cannot parse {item!r}; write name:key=value,key=value")
        if k in params:
            raise ValueError(f"parameter {k!r} given twice in {text!r}")
        try:
            params[k] = yaml.safe_load(v) if v.strip() else None
        except yaml.YAMLError as exc:
            raise ValueError(f"cannot read the value of {k!r} ({v.strip()!r}): {type(exc).__name__}") from None
    if colon and not params and rest.strip():
        raise ValueError(f"cannot parse {rest!r}; write name:key=value,key=value")
    return name, params


def attack_cli_form(label: str) -> str:
    """A result label (``pgd(epsilon=0.5)``, ``pgd:epsilon=0.5`` or ``clean``) in the ``--attack`` form
    (``pgd:epsilon=0.5``); a label that is not an attack spec (a custom row name) comes back unchanged."""
    try:
        name, params = split_attack_text(str(label))
    except ValueError:
        return str(label)
    return AttackSpec(name, params).cli()


def _render_value(value: Any) -> str:
    """``value`` as YAML reads it back inside ``k=v`` (``true``, ``null``, ``1.0``, ``[1, 2]``)."""
    if isinstance(value, bool) or value is None or isinstance(value, list | tuple | Mapping):
        return yaml.safe_dump(value, default_flow_style=True, width=10**6).strip().removesuffix("...").strip()
    if isinstance(value, str):
        loaded = yaml.safe_load(value) if value else None
        return value if loaded == value and "," not in value and "=" not in value else repr(value)
    return str(value)


def _split_top_level(text: str) -> list[str]:
    """Split ``k=v,k=[1,2]`` on the commas outside brackets, so a list value reaches the value check whole."""
    parts, depth, start = [], 0, 0
    for i, ch in enumerate(text):
        if ch in "[{(":
            depth += 1
        elif ch in "]})":
            depth = max(0, depth - 1)
        elif ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    return parts


def _try_build(spec: AttackSpec, source: str, key: str) -> None:
    """Build the attack once, so every constructor check (of any registered attack, including ones added later)
    reports as a :class:`ConfigError` naming the parameter, before any env or model is built."""
    if spec.name in ("none", "clean"):
        return
    try:
        make_attack(spec.name, **spec.params)
    except (ValueError, TypeError) as exc:
        message = str(exc)
        bad = next((k for k in spec.params if re.search(rf"\b{re.escape(str(k))}\b", message)), None)
        where = f"{key}.{bad}" if bad else key
        value = spec.params[bad] if bad else spec.to_dict()
        raise ConfigError(source, where, value, f"rejected by attack {spec.name!r}: {message}") from None
