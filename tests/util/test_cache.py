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


def test_cached_kernels_are_purged_when_the_sources_change(tmp_path):
    # numba checks a cached kernel against its own file only; a caller's cache that holds
    # a copy of an edited callee would read arrays by the old layout. The package's
    # caches are deleted whenever any of its sources differs from the stamped ones.
    import os

    from octarm_mj.util.cache import STAMP, purge_stale_kernels

    pkg = tmp_path / "pkg"
    (pkg / "sub" / "__pycache__").mkdir(parents=True)
    (pkg / "__pycache__").mkdir()
    (pkg / "a.py").write_text("from numba import njit\n")
    (pkg / "sub" / "b.py").write_text("from numba import njit\n")
    (pkg / "c.py").write_text("z = 3\n")  # no kernels: its edits cannot make a cache stale
    kept = pkg / "__pycache__" / "a.cpython-311.pyc"  # not numba's: never touched
    kept.write_bytes(b"pyc")
    for name in ("b.k-1.py311.nbi", "b.k-1.py311.1.nbc"):
        (pkg / "sub" / "__pycache__" / name).write_bytes(b"cached")
    assert purge_stale_kernels(str(pkg)) == 2  # no stamp yet: the caches are of unknown sources
    assert (pkg / "__pycache__" / STAMP).exists() and kept.exists()
    (pkg / "sub" / "__pycache__" / "b.k-1.py311.nbi").write_bytes(b"cached")
    assert purge_stale_kernels(str(pkg)) == 0  # the same sources: kept
    (pkg / "c.py").write_text("z = 4\n")
    assert purge_stale_kernels(str(pkg)) == 0
    st = os.stat(pkg / "a.py")
    os.utime(pkg / "a.py", ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))  # an edit elsewhere
    assert purge_stale_kernels(str(pkg)) == 1
    assert not (pkg / "sub" / "__pycache__" / "b.k-1.py311.nbi").exists() and kept.exists()


def test_the_cache_folder_is_one_per_signature_of_the_sources(tmp_path):
    """A process started before an edit that compiles after it writes into its own
    sources' folder, never into the edited sources' one; a user's NUMBA_CACHE_DIR is
    left alone, one inherited from this module is chosen again; old folders beyond
    KEEP_SIGNATURES are deleted, the newest first kept."""
    from octarm_mj.util.cache import AUTO_ENV, KEEP_SIGNATURES, choose_cache_dir

    pkg = tmp_path / "pkg"
    (pkg / "__pycache__").mkdir(parents=True)
    (pkg / "a.py").write_text("from numba import njit\n")
    env: dict = {}
    first = choose_cache_dir(str(pkg), env)
    assert first is not None and env["NUMBA_CACHE_DIR"] == env[AUTO_ENV] == first
    assert os.path.isdir(first) and first.startswith(str(pkg / "__pycache__" / "numba"))
    assert choose_cache_dir(str(pkg), env) == first  # the same sources, inherited: the same folder
    st = os.stat(pkg / "a.py")
    os.utime(pkg / "a.py", ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))  # an edit
    second = choose_cache_dir(str(pkg), env)
    assert second is not None and second != first and os.path.isdir(first)  # the old one kept
    user = {"NUMBA_CACHE_DIR": str(tmp_path / "mine")}
    assert choose_cache_dir(str(pkg), user) is None and user == {"NUMBA_CACHE_DIR": str(tmp_path / "mine")}
    for k in range(KEEP_SIGNATURES + 2):  # more edits
        os.utime(pkg / "a.py", ns=(st.st_atime_ns, st.st_mtime_ns + (k + 2) * 1_000_000))
        last = choose_cache_dir(str(pkg), env)
    folders = list((pkg / "__pycache__" / "numba").iterdir())
    assert len(folders) == KEEP_SIGNATURES and last is not None and os.path.isdir(last)
    assert not os.path.isdir(first)


def test_the_package_chooses_its_cache_folder_at_import(tmp_path):
    """Imported without NUMBA_CACHE_DIR, the package points numba at its per-signature
    folder before numba is imported, and its kernels are cached there."""
    code = (
        "import os, octarm_mj, numba; import numpy as np; from octarm_mj.model.linalg3 import pairwise_sum; "
        "pairwise_sum(np.ones(3), np.arange(3)); "
        "from octarm_mj.util.cache import AUTO_ENV; "
        "print(os.environ['NUMBA_CACHE_DIR'] == os.environ[AUTO_ENV] == numba.config.CACHE_DIR)"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "OCTARM_MJ_NUMBA_CACHE_DIR")}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0 and r.stdout.strip() == "True", r.stderr
