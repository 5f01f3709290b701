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


@pytest.mark.tooling
def test_mypy():
    pytest.importorskip("mypy")
    r = _run(sys.executable, "-m", "mypy")
    assert r.returncode == 0, r.stdout + r.stderr


PKG = ROOT / "octarm_mj"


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


@pytest.mark.tooling
@pytest.mark.parametrize("target", _readme_commands())
def test_every_readme_command_answers_help(target):
    r = _run(sys.executable, "-m", target, "--help")
    assert r.returncode == 0 and "usage" in r.stdout.lower(), r.stdout + r.stderr
    assert "Traceback" not in r.stderr
