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
