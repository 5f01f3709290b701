"""Where numba caches the compiled kernels, chosen before numba is first imported.

Numba caches a kernel beside its module (``__pycache__``) or, where that folder cannot
be written (a read-only install), under the user's cache folder (``~/.cache/numba``). A
kernel with ``cache=True`` for which neither can be written makes numba fail when the
module is imported. Where neither can be, and ``NUMBA_CACHE_DIR`` is not set, it is set
here to a fresh temporary folder (:data:`FALLBACK_CACHE_DIR`): the kernels then compile
once per process instead of failing. The package imports this module first.
"""

from __future__ import annotations

import os
import tempfile

__all__ = ["FALLBACK_CACHE_DIR", "cache_dir_needed"]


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
