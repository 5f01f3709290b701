"""A run's output folder as a transaction: a lock, a manifest of the files the run wrote,
and atomic writes.

* :func:`begin` locks the folder for one run (``.octarm_run.lock``, created exclusively;
  a second run into it is refused while the first one's process lives), removes exactly
  the files the folder's earlier run wrote (its manifest ``.octarm_outputs.json``, or,
  for a run that was killed, the files that changed since it began) and notes what the
  folder holds now. No other file is touched: a user's own files, and files of a run
  whose outputs were never listed, stay as they are.
* :func:`finish` lists the files this run wrote (new or changed since :func:`begin`) in
  the manifest and releases the lock.
* :func:`atomic_path` writes a file under a temporary name and moves it into place, so a
  reader sees the old file or the whole new one, never a part.
"""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Iterator
from typing import Any

__all__ = ["LOCK", "MANIFEST", "atomic_path", "begin", "finish", "holds", "write_json"]

LOCK = ".octarm_run.lock"
MANIFEST = ".octarm_outputs.json"
_OWN = (LOCK, MANIFEST)


@contextlib.contextmanager
def atomic_path(path: str) -> Iterator[str]:
    """A temporary path beside ``path`` to write to; moved onto ``path`` when the block
    ends without an exception, removed otherwise."""
    tmp = f"{path}.tmp-{os.getpid()}"
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def write_json(path: str, obj: Any, *, indent: int = 2) -> None:
    """``obj`` as JSON at ``path``, atomically (non-finite floats as ``NaN``)."""
    with atomic_path(path) as tmp, open(tmp, "w") as f:
        json.dump(obj, f, indent=indent, default=float)


def _snapshot(out: str) -> dict[str, list[int]]:
    """The regular files directly in ``out`` (but this module's own): name -> [size,
    mtime in ns]."""
    snap: dict[str, list[int]] = {}
    with os.scandir(out) as it:
        for e in it:
            if e.name not in _OWN and e.is_file(follow_symlinks=False):
                st = e.stat(follow_symlinks=False)
                snap[e.name] = [st.st_size, st.st_mtime_ns]
    return snap


def _read(path: str) -> dict[str, Any] | None:
    try:
        with open(path) as f:
            d = json.load(f)
        return d if isinstance(d, dict) else None
    except (OSError, ValueError):
        return None


def _alive(pid: Any) -> bool:
    if not isinstance(pid, int) or pid <= 0:
        return False
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _changed(before: dict[str, Any], now: dict[str, list[int]]) -> list[str]:
    return sorted(n for n, v in now.items() if before.get(n) != v)


def _safe_name(name: Any) -> bool:
    return isinstance(name, str) and name not in ("", ".", "..") and os.path.basename(name) == name


def begin(out: str) -> list[str]:
    """Lock ``out`` (created if missing) for a run and remove the files its earlier run
    wrote; returns their paths. Raises ValueError (one line) where another live run
    holds the folder."""
    os.makedirs(out, exist_ok=True)
    lock = os.path.join(out, LOCK)
    stale = _read(lock) if os.path.exists(lock) else None
    if stale is not None and _alive(stale.get("pid")) and stale.get("pid") != os.getpid():
        pid = stale["pid"]
        raise ValueError(
            f"another run (process {pid}) is writing into {out!r}; wait for it or choose another --out"
        )
    old: list[str] = []
    if stale is not None:  # a run that ended without finishing (killed): what it changed
        old += _changed(stale.get("before") or {}, _snapshot(out))
    manifest = _read(os.path.join(out, MANIFEST))
    if manifest is not None:
        old += [n for n in manifest.get("files", []) if _safe_name(n)]
    if os.path.exists(lock):
        os.remove(lock)
    try:
        fd = os.open(lock, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    except FileExistsError:
        raise ValueError(f"another run is starting in {out!r}; wait for it or choose another --out") from None
    removed = []
    for name in dict.fromkeys(old):
        path = os.path.join(out, name)
        if os.path.isfile(path) and not os.path.islink(path):
            os.remove(path)
            removed.append(path)
    if os.path.exists(os.path.join(out, MANIFEST)):
        os.remove(os.path.join(out, MANIFEST))
    with os.fdopen(fd, "w") as f:
        json.dump({"pid": os.getpid(), "before": _snapshot(out)}, f)
    return removed


def holds(out: str) -> bool:
    """Whether this process holds ``out``'s lock."""
    lock = _read(os.path.join(out, LOCK))
    return lock is not None and lock.get("pid") == os.getpid()


def finish(out: str) -> list[str]:
    """List the files this run wrote into ``out`` (new or changed since :func:`begin`)
    in its manifest and release the lock; returns their names. Does nothing where this
    process does not hold the lock."""
    lock = os.path.join(out, LOCK)
    held = _read(lock)
    if held is None or held.get("pid") != os.getpid():
        return []
    files = _changed(held.get("before") or {}, _snapshot(out))
    write_json(os.path.join(out, MANIFEST), {"files": files})
    os.remove(lock)
    return files
