"""Every command written in README.md, RESULTS.md and docs/ runs as written, and no document dates itself.

What counts as a command: each line of a fenced code block (bash, sh, console or no language; ``\\`` continuations
joined, ``#`` comments dropped) and each inline code span, whose first word (after ``VAR=value`` prefixes, ``nice
-n N`` and ``/usr/bin/time -v``) is ``trustcomm``, ``python`` / ``python3`` / ``.venv/bin/python`` or ``bash``.

- ``trustcomm ARGS`` and ``python -m sb3_trustcomm ARGS`` are parsed by the CLI's own parser
  (:func:`sb3_trustcomm.experiment.cli.build_parser`), so an unknown flag, a bad value, an unregistered env id or an
  attack spec that :func:`~sb3_trustcomm.config.attack_spec.parse_attack_spec` refuses fails here. Write attack specs
  in the CLI form ``name:key=value,...``.
- ``python -m sb3_trustcomm.experiment.results_doc ARGS`` is parsed by that module's parser; any other
  ``python -m MODULE`` must be importable.
- ``python SCRIPT`` and ``bash SCRIPT``: the script must exist in the repository.
- Every repository path a command names (``experiments/...``, ``checkpoints/...``, ``benchmarks/...``, ...) must exist,
  except the value of ``--out`` / ``--json`` (what the command writes).

**Placeholders** are written in one form, ``<name>`` with a name from :data:`PLACEHOLDERS`: ``<run>`` (a run folder or
model zip), ``<out>`` (an output folder or file), ``<spec>`` (a campaign spec), ``<id>`` (an env id). Any other
``<...>`` in a command fails the test.
"""

from __future__ import annotations

import contextlib
import glob
import importlib.util
import io
import re
import shlex
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: the placeholders a documented command may use, and what each stands for when the command is parsed
PLACEHOLDERS = {
    "<run>": "runs/a_run",
    "<out>": "an_output",
    "<spec>": "experiments/paper/intersection_v1.yml",
    "<id>": "TrustComm/Intersection-v1",
}
SHELL_LANGS = {"", "bash", "sh", "shell", "console"}
REPO_PREFIXES = ("experiments/", "checkpoints/", "benchmarks/", "zoo_configs/", "tuning/", "examples/", "docs/", "tests/")
OUTPUT_FLAGS = {"--out", "--json"}
_FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)
_INLINE = re.compile(r"`([^`]+)`")
_PLACEHOLDER = re.compile(r"<[A-Za-z_][\w-]*>")


def documents() -> list[Path]:
    """README.md, RESULTS.md and every page under docs/."""
    return [ROOT / "README.md", ROOT / "RESULTS.md", *sorted((ROOT / "docs").rglob("*.md"))]


def snippets(text: str) -> Iterator[tuple[int, str]]:
    """``(line number, text)`` of every code line and inline code span that may be a command."""
    for m in _FENCE.finditer(text):
        if m.group(1) not in SHELL_LANGS:
            continue
        first = text.count("\n", 0, m.start(2)) + 1
        joined, start = "", None
        for i, line in enumerate(m.group(2).splitlines()):
            start = first + i if start is None else start
            if line.rstrip().endswith("\\"):
                joined += line.rstrip()[:-1] + " "
                continue
            yield start, joined + line
            joined, start = "", None
    prose = _FENCE.sub(lambda m: "\n" * m.group(0).count("\n"), text)
    for m in _INLINE.finditer(prose):
        yield prose.count("\n", 0, m.start()) + 1, m.group(1).replace("\n", " ")


def _tokens(command: str) -> list[str]:
    for name, value in PLACEHOLDERS.items():
        command = command.replace(name, value)
    tokens = shlex.split(command, comments=True)
    while tokens and re.fullmatch(r"[A-Z_][A-Z0-9_]*=\S*", tokens[0]):
        tokens.pop(0)
    if tokens[:1] == ["nice"]:
        tokens = tokens[3:] if tokens[1:2] == ["-n"] else tokens[2:]
    if tokens[:1] == ["/usr/bin/time"]:
        tokens = tokens[2:] if tokens[1:2] == ["-v"] else tokens[1:]
    return tokens


def _is_python(word: str) -> bool:
    return word in ("python", "python3") or word.endswith("/python")


def is_command(text: str) -> bool:
    """Whether a snippet is a command this test checks (see the module docstring)."""
    try:
        tokens = _tokens(text)
    except ValueError:
        return text.lstrip().startswith(("trustcomm", "python"))  # unbalanced quotes: still a command, and broken
    if tokens in (["trustcomm"], ["python", "-m", "sb3_trustcomm"]):
        return False  # the program's name in prose, not a command
    return bool(tokens) and (tokens[0] in ("trustcomm", "bash") or _is_python(tokens[0]))


def _argparse_error(parser, argv: list[str]) -> str | None:
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            parser.parse_args(argv)
    except SystemExit as exc:
        if exc.code:
            return err.getvalue().strip().splitlines()[-1] if err.getvalue().strip() else f"exit {exc.code}"
    return None


def _path_errors(tokens: list[str]) -> list[str]:
    errors = []
    for prev, tok in zip(["", *tokens], tokens, strict=False):
        if prev in OUTPUT_FLAGS:
            continue
        for value in (tok, tok.split("=", 1)[-1]):
            if value.startswith(REPO_PREFIXES) and not (
                glob.glob(str(ROOT / value)) if "*" in value else (ROOT / value).exists()
            ):
                errors.append(f"no such path in the repository: {value}")
                break
    return errors


def check_command(text: str) -> list[str]:
    """What is wrong with one documented command (empty when it runs as written)."""
    from sb3_trustcomm.experiment import results_doc
    from sb3_trustcomm.experiment.cli import build_parser

    unknown = sorted(set(_PLACEHOLDER.findall(text)) - set(PLACEHOLDERS))
    if unknown:
        return [f"unknown placeholder {', '.join(unknown)} (write one of {', '.join(PLACEHOLDERS)})"]
    try:
        tokens = _tokens(text)
    except ValueError as exc:
        return [f"cannot split it like a shell: {exc}"]
    errors = _path_errors(tokens)
    for tok in tokens[1:]:
        value = tok.split("=", 1)[-1]
        if re.fullmatch(r"[A-Z][A-Z0-9_]*", value) or "..." in value or "|" in value or tok.startswith("["):
            return [*errors, f"{tok!r} looks like a placeholder or an alternative; write {', '.join(PLACEHOLDERS)}"]
    if tokens[0] == "trustcomm":
        error = _argparse_error(build_parser(), tokens[1:])
    elif _is_python(tokens[0]) and tokens[1:3] == ["-m", "sb3_trustcomm"]:
        error = _argparse_error(build_parser(), tokens[3:])
    elif _is_python(tokens[0]) and tokens[1:3] == ["-m", "sb3_trustcomm.experiment.results_doc"]:
        error = _argparse_error(results_doc.build_parser(), tokens[3:])
    elif _is_python(tokens[0]) and tokens[1:2] == ["-m"]:
        try:
            found = importlib.util.find_spec(tokens[2]) is not None
        except ModuleNotFoundError:
            found = False
        error = None if found else f"no module {tokens[2]}"
    elif len(tokens) < 2:
        error = "names no script"
    else:
        error = None if (ROOT / tokens[1]).is_file() else f"no such script in the repository: {tokens[1]}"
    return errors + ([error] if error else [])


def test_every_command_in_the_documents_runs_as_written(monkeypatch):
    monkeypatch.chdir(ROOT)
    failures, checked = [], 0
    for doc in documents():
        for line, text in snippets(doc.read_text(encoding="utf-8")):
            if not is_command(text):
                continue
            checked += 1
            failures += [f"{doc.relative_to(ROOT)}:{line}: {text.strip()}\n    -> {e}" for e in check_command(text)]
    assert checked > 50, checked  # the extraction found the documents' commands
    assert not failures, "documented commands that do not run as written:\n" + "\n".join(failures)


@pytest.mark.parametrize(
    "command, problem",
    [
        ("trustcomm evaluate <run> --attack pgd:epsilon=-1", "epsilon"),
        ("trustcomm evaluate <run> --attack pgd:epsilon=0.5,stepz=3", "stepz"),
        ("trustcomm evaluate <run> --n-episodez 3", "unrecognized arguments"),
        ("trustcomm train --env TrustComm/Intersection-v9", "unknown env id"),
        ("python -m sb3_trustcomm campaign report --spec experiments/paper/no_such.yml", "no such path"),
        ("python benchmarks/no_such_benchmark.py --seconds 4", "no such script"),
        ("python -m sb3_trustcomm.experiment.no_such_module", "no module"),
        ("trustcomm evaluate <model> --attack pgd", "unknown placeholder <model>"),
        ("trustcomm render <run> --attack 'pgd", "cannot split"),
        ("trustcomm evaluate RUN --attack pgd", "looks like a placeholder"),
        ("trustcomm train --env TrustComm/Intersection-v1 --seed S", "looks like a placeholder"),
        ("trustcomm evaluate <run> --backend highway-env|batched", "looks like a placeholder"),
        ("trustcomm evaluate <run> --seeds 0 1 ...", "looks like a placeholder"),
    ],
)
def test_a_broken_command_is_caught(command, problem, monkeypatch):
    monkeypatch.chdir(ROOT)
    assert is_command(command)
    errors = check_command(command)
    assert errors and any(problem in e for e in errors), errors


def test_a_correct_command_passes_and_prose_is_not_a_command(monkeypatch):
    monkeypatch.chdir(ROOT)
    good = (
        "PYTHONPATH=. nice -n 10 python -m sb3_trustcomm evaluate <run> --attack adaptive_pgd:epsilon=1.0 "
        "--attackers 0 --n-episodes 34 --seeds 0 1 2 --out <out>"
    )
    assert check_command(good) == []
    text = "Run `trustcomm checkpoints verify` (`trustcomm`), see `sb3_trustcomm/batched/` and\n```python\nimport x\n```\n"
    assert [s for _, s in snippets(text) if is_command(s)] == ["trustcomm checkpoints verify"]
    block = "```bash\ntrustcomm campaign run \\\n  --spec experiments/paper/intersection_v1.yml  # a comment\n```\n"
    [(line, cmd)] = [(n, s) for n, s in snippets(block) if is_command(s)]
    assert line == 2 and check_command(cmd) == []


#: how a text dates its content by the period of work that produced it, rather than speaking of the project
WORK_PERIOD = re.compile(
    r"\bsessions?[ -]\d+|\b(?:this|that|the|a|one|previous|last|next|same|earlier|later) (?:work )?session\b|"
    r"\bchapter \d+ of the work\b|\bwork period\b|\b(?:today|yesterday|tonight)\b",
    re.I,
)


def dated_files() -> list[Path]:
    """Every document (*.md) of the repository and every spec / config YAML (experiments/, zoo_configs/, tuning/)."""
    skip = {".git", ".venv", "node_modules", "checkpoints", ".pytest_cache"}
    docs = [p for p in ROOT.rglob("*.md") if not skip & set(p.relative_to(ROOT).parts)]
    specs = [p for d in ("experiments", "zoo_configs", "tuning", "sb3_trustcomm/data") for p in (ROOT / d).rglob("*.yml")]
    return sorted(docs + specs)


def test_no_document_or_spec_dates_its_content_by_work_period():
    files = dated_files()
    assert ROOT / "RESULTS.md" in files and ROOT / "experiments" / "paper" / "lanemerge_v2.yml" in files
    hits = [
        f"{p.relative_to(ROOT)}:{n}: {line.strip()}"
        for p in files
        for n, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
        if WORK_PERIOD.search(line)
    ]
    assert not hits, "texts dated by work period (say what the project is or measured instead):\n" + "\n".join(hits)


@pytest.mark.parametrize(
    "line, dated",
    [
        ("## 16. Session 10: LaneMerge-v2 over 5 seeds", True),
        ("seeds: [0, 1, 2]   # seeds 0-2 session 6; 3-4 session 9", True),
        ("Tooling found wanting this session", True),
        ("measured before the session-6 speed-ups", True),
        ("the LaneMerge-v1 runs are those of the previous session", True),
        ("it is chapter 16 of the work", True),
        ("today's settings against the large batch", True),
        ("an Optuna study shared by every worker; measured 2026-12-17 at load 3", False),
        ("the sessional loads of the run", False),
    ],
)
def test_the_work_period_pattern(line, dated):
    assert bool(WORK_PERIOD.search(line)) is dated


_LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


def test_every_relative_link_in_the_documents_resolves_and_every_docs_page_is_reachable_from_readme():
    reachable, todo = set(), [ROOT / "README.md"]
    broken = []
    while todo:
        doc = todo.pop()
        if doc in reachable:
            continue
        reachable.add(doc)
        for target in _LINK.findall(doc.read_text(encoding="utf-8")):
            if re.match(r"[a-z]+://", target):
                continue
            path = (doc.parent / target).resolve()
            if not path.exists():
                broken.append(f"{doc.relative_to(ROOT)}: {target}")
            elif path.suffix == ".md":
                todo.append(path)
    assert not broken, "links to nothing:\n" + "\n".join(broken)
    unreachable = [p.relative_to(ROOT) for p in (ROOT / "docs").rglob("*.md") if p.resolve() not in reachable]
    assert not unreachable, f"docs pages no link from README.md leads to: {unreachable}"
