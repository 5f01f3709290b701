"""Where numba caches the compiled kernels, chosen before numba is first imported.

Numba caches a kernel beside its module (``__pycache__``) or, where that folder cannot
be written (a read-only install), under the user's cache folder (``~/.cache/numba``). A
kernel with ``cache=True`` for which neither can be written makes numba fail when the
module is imported. Where neither can be, and ``NUMBA_CACHE_DIR`` is not set, it is set
here to a fresh temporary folder (:data:`FALLBACK_CACHE_DIR`): the kernels then compile
once per process instead of failing. The package imports this module first.

Numba checks a cached kernel against its own module's file only, yet a kernel that
calls another module's kernel carries a copy of it: after an edit of the callee the
caller's cache is stale and reads arrays by the old layout (memory corruption, not an
error). So where the package's sources differ from those the caches beside them were
built from (:func:`purge_stale_kernels`: the paths, sizes and modification times of the
modules that define kernels), every
cached kernel of the package is deleted first and compiles again.

That check alone cannot see a process that was started before an edit and compiles a
kernel after it (a sweep's worker, say, on its first call): numba stamps what it saves with
the module file as it is then, so the old code would be read as the new. Where the package's
``__pycache__`` can be written and ``NUMBA_CACHE_DIR`` is not the user's own, numba's cache
folder is therefore one per signature of the sources (:func:`choose_cache_dir`,
``__pycache__/numba/<signature>``), set before numba is imported and handed on to child
processes as the one this module chose (:data:`AUTO_ENV`), which choose again: a process
only ever reads and writes the kernels of the sources it imported.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile

__all__ = [
    "AUTO_ENV", "FALLBACK_CACHE_DIR", "KEEP_SIGNATURES", "STAMP", "cache_dir_needed", "choose_cache_dir",
    "purge_stale_kernels",
]  # fmt: skip

STAMP = "octarm_mj_sources.stamp"  # in the package's __pycache__: the sources' signature
AUTO_ENV = "OCTARM_MJ_NUMBA_CACHE_DIR"  # the NUMBA_CACHE_DIR this module chose (not the user's)
KEEP_SIGNATURES = 8  # per-signature cache folders kept (the most recently used)


def _writable(path: str) -> bool:
    """Whether a folder could be created or written at ``path``."""
    while path and not os.path.exists(path):
        parent = os.path.dirname(path)
        if parent == path:
            return False
        path = parent
    return os.path.isdir(path) and os.access(path, os.W_OK | os.X_OK)


def cache_dir_needed(package_dir: str, environ: os._Environ | dict = os.environ) -> bool:
    """Whether numba would find no writable cache location for the package in
    ``package_dir`` (neither its ``__pycache__`` nor the user's cache folder) and none is
    given (``NUMBA_CACHE_DIR``)."""
    if environ.get("NUMBA_CACHE_DIR"):
        return False
    if _writable(os.path.join(package_dir, "__pycache__")):
        return False
    home = environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return not _writable(os.path.join(home, "numba"))


FALLBACK_CACHE_DIR: str | None = None
if cache_dir_needed(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))):
    FALLBACK_CACHE_DIR = tempfile.mkdtemp(prefix="octarm_mj-numba-")
    os.environ["NUMBA_CACHE_DIR"] = FALLBACK_CACHE_DIR


def _signature(package_dir: str) -> str:
    """A digest of the relative path, size and modification time of every ``.py`` file
    that defines compiled kernels (names ``njit``); the others cannot make a cache stale."""
    h = hashlib.sha256()
    for root, dirs, files in os.walk(package_dir):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for name in sorted(files):
            if name.endswith(".py"):
                path = os.path.join(root, name)
                with open(path, "rb") as f:
                    if b"njit" not in f.read():
                        continue
                st = os.stat(path)
                h.update(f"{os.path.relpath(path, package_dir)}:{st.st_size}:{st.st_mtime_ns}\n".encode())
    return h.hexdigest()


def purge_stale_kernels(package_dir: str, sig: str | None = None) -> int:
    """Delete the package's cached kernels (``*.nbi``, ``*.nbc`` in its ``__pycache__``
    folders) where its sources changed since they were stamped; returns how many files
    were deleted. Does nothing where the package's ``__pycache__`` cannot be written.
    ``sig``: the sources' signature, if already computed."""
    cache = os.path.join(package_dir, "__pycache__")
    if not _writable(cache):
        return 0
    stamp = os.path.join(cache, STAMP)
    sig = _signature(package_dir) if sig is None else sig
    try:
        with open(stamp) as f:
            if f.read() == sig:
                return 0
    except OSError:
        pass
    n = 0
    for root, _dirs, files in os.walk(package_dir):
        if os.path.basename(root) != "__pycache__":
            continue
        for name in files:
            if name.endswith((".nbi", ".nbc")):
                try:
                    os.remove(os.path.join(root, name))
                    n += 1
                except OSError:
                    pass  # (another process removed it first)
    os.makedirs(cache, exist_ok=True)
    tmp = f"{stamp}.{os.getpid()}"
    with open(tmp, "w") as f:
        f.write(sig)
    os.replace(tmp, stamp)
    return n


def _cache_dir_is_ours(environ: os._Environ | dict) -> bool:
    """Whether ``NUMBA_CACHE_DIR`` is unset or the one this module chose (:data:`AUTO_ENV`)."""
    given = environ.get("NUMBA_CACHE_DIR")
    return not given or environ.get(AUTO_ENV) == given


def choose_cache_dir(
    package_dir: str, environ: os._Environ | dict = os.environ, sig: str | None = None
) -> str | None:
    """Set ``NUMBA_CACHE_DIR`` (and :data:`AUTO_ENV`) in ``environ`` to the package's
    folder for the present sources' signature, ``__pycache__/numba/<signature>``, and
    return it; None (``environ`` unchanged) where ``NUMBA_CACHE_DIR`` is the user's own or
    the package's ``__pycache__`` cannot be written. Of the other signatures' folders the
    :data:`KEEP_SIGNATURES` - 1 most recently modified are kept, the rest deleted.
    ``sig``: the sources' signature, if already computed."""
    if not _cache_dir_is_ours(environ):
        return None
    cache = os.path.join(package_dir, "__pycache__")
    if not _writable(cache):
        return None
    root = os.path.join(cache, "numba")
    path = os.path.join(root, (_signature(package_dir) if sig is None else sig)[:16])
    os.makedirs(path, exist_ok=True)
    os.utime(path)
    others = sorted(
        (e for e in os.scandir(root) if e.is_dir() and e.path != path),
        key=lambda e: e.stat().st_mtime,
        reverse=True,
    )
    for e in others[KEEP_SIGNATURES - 1 :]:
        shutil.rmtree(e.path, ignore_errors=True)
    environ["NUMBA_CACHE_DIR"] = environ[AUTO_ENV] = path
    return path


_PACKAGE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if _cache_dir_is_ours(os.environ) and _writable(os.path.join(_PACKAGE, "__pycache__")):
    _SIG = _signature(_PACKAGE)  # (read once: every kernel module's path, size and time)
    purge_stale_kernels(_PACKAGE, _SIG)  # (kernels numba cached beside their modules)
    choose_cache_dir(_PACKAGE, os.environ, _SIG)
