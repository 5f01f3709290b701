"""The package is lint-clean (ruff), formatted (ruff format) and type-checks (mypy)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(*cmd: str) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)


def test_ruff_check_and_format():
    pytest.importorskip("ruff")
    r = _run(sys.executable, "-m", "ruff", "check", "octarm_mj", "tests")
    assert r.returncode == 0, r.stdout + r.stderr
    r = _run(sys.executable, "-m", "ruff", "format", "--check", "octarm_mj", "tests")
    assert r.returncode == 0, r.stdout + r.stderr


def test_mypy():
    pytest.importorskip("mypy")
    r = _run(sys.executable, "-m", "mypy")
    assert r.returncode == 0, r.stdout + r.stderr


PKG = ROOT / "octarm_mj"
MAX_MODULE_LINES = 400  # one concept per module: past this a module holds several


def _modules() -> dict[str, Path]:
    out = {}
    for path in PKG.rglob("*.py"):
        rel = path.relative_to(ROOT).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    """Package modules that ``name`` imports anywhere in its source (module level or in a
    function; dynamic importlib loads excepted)."""
    import ast

    tree = ast.parse(path.read_text())
    is_pkg = path.name == "__init__.py"
    base = name.split(".") if is_pkg else name.split(".")[:-1]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                root = ".".join(base[: len(base) - node.level + 1])
                mod = f"{root}.{node.module}" if node.module else root
            else:
                mod = node.module or ""
            found.add(mod)
            found.update(f"{mod}.{a.name}" for a in node.names)
    return {m for m in found if m in known and m != name}


def test_no_import_cycles_in_the_package():
    mods = _modules()
    graph = {n: _imports(n, p, set(mods)) for n, p in mods.items()}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> None:
        state[n] = 1
        stack.append(n)
        for m in sorted(graph[n]):
            if state.get(m) == 1:
                cycle = stack[stack.index(m) :] + [m]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if m not in state:
                visit(m)
        stack.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n)


def test_the_cycle_check_sees_a_cycle(tmp_path):
    # The checker itself: two modules importing each other (one lazily) form a cycle.
    (tmp_path / "a.py").write_text("from .b import x\n")
    (tmp_path / "b.py").write_text("def f():\n    from .a import y\n")
    known = {"p.a", "p.b"}
    assert _imports("p.a", tmp_path / "a.py", known) == {"p.b"}
    assert _imports("p.b", tmp_path / "b.py", known) == {"p.a"}


def test_no_module_is_over_400_lines():
    long = {n: len(p.read_text().splitlines()) for n, p in _modules().items()}
    assert {n: k for n, k in long.items() if k > MAX_MODULE_LINES} == {}


def test_no_references_to_the_tracker_or_to_who_did_what():
    import re

    pat = re.compile(r"session|issue [0-9]", re.IGNORECASE)
    hits = []
    files = [
        *PKG.rglob("*.py"),
        *(ROOT / "tests").rglob("*.py"),
        ROOT / "README.md",
        *(ROOT / "docs").rglob("*.md"),
    ]
    for f in files:
        if f.resolve() == Path(__file__).resolve():
            continue
        for i, line in enumerate(f.read_text().splitlines(), 1):
            if pat.search(line):
                hits.append(f"{f.relative_to(ROOT)}:{i}: {line.strip()}")
    assert hits == []


def _readme_commands() -> list[str]:
    """The ``python -m octarm_mj...`` commands of the README's code blocks and backticks."""
    import re

    text = (ROOT / "README.md").read_text()
    return sorted(set(re.findall(r"python -m (octarm_mj(?:\.\w+)*)", text)))


def test_the_readme_has_its_two_quick_start_commands():
    text = (ROOT / "README.md").read_text()
    assert "pip install -e . && python -m octarm_mj.run --scenario grasp" in text
    assert "pip install -e '.[test]' && python -m pytest -q" in text
    assert len(text.splitlines()) <= 260


@pytest.mark.parametrize("target", _readme_commands())
def test_every_readme_command_answers_help(target):
    r = _run(sys.executable, "-m", target, "--help")
    assert r.returncode == 0 and "usage" in r.stdout.lower(), r.stdout + r.stderr
    assert "Traceback" not in r.stderr
