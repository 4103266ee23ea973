"""The package's layering, checked on the source: library below, application (``experiment/``) above, no import cycle."""

from __future__ import annotations

import ast
import configparser
import importlib
import subprocess
import sys
from pathlib import Path

import sb3_trustcomm

PACKAGE = Path(sb3_trustcomm.__file__).parent


def _module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def _imports() -> dict[str, set[str]]:
    """module -> sb3_trustcomm modules it imports anywhere (top level or inside a function), as written."""
    modules = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        targets: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                candidates = [node.module, *(f"{node.module}.{a.name}" for a in node.names)]
            elif isinstance(node, ast.Import):
                candidates = [a.name for a in node.names]
            else:
                continue
            targets.update(c for c in candidates if c in modules and c != name)
        graph[name] = targets
    return graph


def test_the_library_never_imports_the_application() -> None:
    graph = _imports()
    app = "sb3_trustcomm.experiment"
    offenders = {
        m: sorted(t for t in targets if t == app or t.startswith(app + "."))
        for m, targets in graph.items()
        if not (m == app or m.startswith(app + ".")) and m not in ("sb3_trustcomm.__main__", "sb3_trustcomm.cli")
    }
    assert not {m: t for m, t in offenders.items() if t}, offenders


def test_no_import_cycle_between_modules() -> None:
    """Tarjan over every module -> module edge (package ``__init__`` modules included), lazy imports too."""
    graph = _imports()
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    assert not cycles, cycles


def test_console_script_and_module_entry_point() -> None:
    cfg = configparser.ConfigParser()
    cfg.read(PACKAGE.parent / "setup.cfg")
    lines = cfg["options.entry_points"]["console_scripts"].strip().splitlines()
    scripts = {k.strip(): v.strip() for k, _, v in (line.partition("=") for line in lines)}
    module, _, attr = scripts["trustcomm"].partition(":")
    assert callable(getattr(importlib.import_module(module), attr))
    out = subprocess.run([sys.executable, "-m", "sb3_trustcomm", "--help"], capture_output=True, text=True, check=True)
    assert "train" in out.stdout and "evaluate" in out.stdout


def test_no_class_is_built_or_swapped_at_run_time() -> None:
    """Ordinary classes only: no ``type(name, bases, namespace)`` and no ``obj.__class__ = ...`` anywhere in the package
    (the fast simulation paths are static subclasses that the scenarios build, ``sb3_trustcomm.envs.fastsim``)."""
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            where = f"{path.relative_to(PACKAGE)}:{getattr(node, 'lineno', 0)}"
            call = node.func.id if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) else None
            if call == "type" and len(node.args) == 3:
                found.append(f"{where} type(...) with 3 arguments")
            if call == "setattr" and len(node.args) >= 2 and getattr(node.args[1], "value", None) == "__class__":
                found.append(f"{where} setattr(..., '__class__', ...)")
            targets = node.targets if isinstance(node, ast.Assign) else [getattr(node, "target", None)]
            if any(isinstance(t, ast.Attribute) and t.attr == "__class__" for t in targets):
                found.append(f"{where} assignment to __class__")
    assert not found, found
