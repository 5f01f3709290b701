"""The numba cache's fallback (octarm_mj.util.cache)."""

from __future__ import annotations

import os
import subprocess
import sys

from octarm_mj.util.cache import cache_dir_needed


def test_a_fallback_only_where_nothing_can_be_written(tmp_path, monkeypatch):
    pkg, home = tmp_path / "pkg", tmp_path / "home"
    pkg.mkdir()
    home.mkdir()
    env = {"XDG_CACHE_HOME": str(home)}
    assert not cache_dir_needed(str(pkg), env)  # both writable
    writable = {str(pkg): False, str(home): False}
    real = os.access
    monkeypatch.setattr(os, "access", lambda p, mode: writable.get(str(p), real(p, mode)))
    assert cache_dir_needed(str(pkg), env)  # a read-only install and a read-only home
    assert not cache_dir_needed(str(pkg), {**env, "NUMBA_CACHE_DIR": "/somewhere"})
    writable[str(home)] = True
    assert not cache_dir_needed(str(pkg), env)  # numba's user-wide cache


def test_the_package_imports_and_compiles_with_the_fallback(tmp_path):
    """With NUMBA_CACHE_DIR pointing at the fallback a read-only machine would get, a
    kernel compiles and runs (the fallback is an ordinary cache folder)."""
    code = (
        "import octarm_mj; import numpy as np; from octarm_mj.model.linalg3 import pairwise_sum; "
        "print(pairwise_sum(np.ones(3), np.arange(3)))"
    )
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0 and r.stdout.strip() == "3.0", r.stderr
    assert any(p.suffix == ".nbi" for p in (tmp_path / "cache").rglob("*"))
