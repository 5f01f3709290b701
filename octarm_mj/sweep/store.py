"""A sweep's folder: an exclusive lock, the design's manifest, rows written atomically.

Nothing a finished sweep wrote is lost or mixed: a fresh sweep refuses a folder that
holds results (unless asked to ``overwrite``), ``resume`` refuses a different design
(naming the field), a second sweep into the same folder refuses while the first runs
(naming its process), each row reaches the disk in one write (flushed and fsynced), and
a torn last row (a write cut short) is dropped on resume, so its episode runs again.
"""

from __future__ import annotations

import csv
import io
import json
import os
from typing import Any

from octarm_mj.util.outputs import write_json

__all__ = ["ResultsStore", "SweepError", "check_results", "count_rows"]


class SweepError(ValueError):
    """A sweep that must not start; the message is one line for the user."""


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("octarm_mj")
    except Exception:  # noqa: BLE001 - an uninstalled checkout
        return "unknown"


class ResultsStore:
    """``out/results.csv`` and its companions for one sweep.

    Args:
        out: the folder (created if missing).
        design: what defines the sweep's episodes (scenario, samples, seed, knob ranges,
            duration, segments, ...); written to ``manifest.json`` with the package
            version, compared on ``resume``.
        fields: the CSV columns.
        resume: continue the sweep the folder holds. overwrite: replace its results.
    """

    def __init__(
        self,
        out: str,
        design: dict[str, Any],
        fields: list[str],
        *,
        resume: bool = False,
        overwrite: bool = False,
    ) -> None:
        if not out:
            raise SweepError("--out must name a folder, got ''")
        if resume and count_rows(os.path.join(out, "results.csv")) == 0:  # (before creating anything)
            raise SweepError(f"--resume: {out} holds no sweep to continue (no rows in its results.csv)")
        try:
            os.makedirs(out, exist_ok=True)
            self._lock_fd = os.open(os.path.join(out, ".lock"), os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise SweepError(f"cannot write the sweep folder {out!r}: {exc.strerror}") from None
        self._lock(out)
        self.out, self.fields = out, fields
        self.path = os.path.join(out, "results.csv")
        manifest_path = os.path.join(out, "manifest.json")
        design = json.loads(json.dumps({**design, "fields": fields}))  # as it reads back
        exists = os.path.exists(self.path) and self._has_rows()
        if exists and resume:
            try:
                check_results(self.path, fields)
            except SweepError:
                self.close()
                raise
        if exists and not (resume or overwrite):
            self.close()
            raise SweepError(
                f"{self.path} holds a sweep's results; --resume continues it, --overwrite replaces it"
            )
        if exists and resume:
            try:
                with open(manifest_path) as f:
                    old = json.load(f)
            except (OSError, ValueError):
                self.close()
                raise SweepError(f"--resume: {manifest_path} is missing or unreadable") from None
            for key in sorted(set(old) | set(design)):
                if key != "version" and old.get(key) != design.get(key):
                    self.close()
                    raise SweepError(
                        f"--resume: the design's {key} differs "
                        f"({old.get(key)!r} in {out}, {design.get(key)!r} now)"
                    )
        if os.path.exists(self.path) and not exists:
            os.remove(self.path)  # a header and no rows: a sweep that never ran an episode
        if exists and overwrite and not resume:
            os.remove(self.path)
        self._repair_tail()
        write_json(manifest_path, {**design, "version": _version()}, indent=1)
        new = not os.path.exists(self.path)
        self._created = new
        self._appended = 0
        self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        if new:
            self._write_line(self.fields)

    def _has_rows(self) -> bool:
        return count_rows(self.path) > 0

    def discard_if_empty(self, *companions: str) -> None:
        """Remove what this store created (results.csv, manifest.json and ``companions``,
        file names in the folder) if no row was written: a sweep that failed to start
        leaves nothing behind."""
        if not (self._created and self._appended == 0):
            return
        self.close()
        for name in ("results.csv", "manifest.json", *companions):
            try:
                os.remove(os.path.join(self.out, name))
            except FileNotFoundError:
                pass

    def _lock(self, out: str) -> None:
        import fcntl

        try:
            fcntl.flock(self._lock_fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(self._lock_fd, 64, 0).decode(errors="replace").strip() or "unknown"
            os.close(self._lock_fd)
            raise SweepError(f"{out} is in use by another sweep (process {holder})") from None
        os.ftruncate(self._lock_fd, 0)
        os.pwrite(self._lock_fd, f"{os.getpid()}\n".encode(), 0)

    def _repair_tail(self) -> None:
        """Drop a torn last row (the file does not end with a newline)."""
        if not os.path.exists(self.path):
            return
        with open(self.path, "rb+") as f:
            data = f.read()
            if data and not data.endswith(b"\n"):
                f.truncate(data.rfind(b"\n") + 1)

    def done(self) -> set[int]:
        """Episodes whose rows are complete."""
        with open(self.path, newline="") as f:
            return {
                int(r["episode"])
                for r in csv.DictReader(f)
                if None not in r and None not in r.values() and str(r.get("episode", "")).isdigit()
            }

    def _write_line(self, values: list[Any]) -> None:
        buf = io.StringIO()
        csv.writer(buf).writerow(values)
        os.write(self._fd, buf.getvalue().encode())  # one write: a row is whole or absent
        os.fsync(self._fd)

    def append(self, row: dict[str, Any]) -> None:
        """Write one row (columns ``fields``; missing ones empty)."""
        self._write_line([row.get(k, "") for k in self.fields])
        self._appended += 1

    def close(self) -> None:
        for name in ("_fd", "_lock_fd"):
            fd = getattr(self, name, None)
            if fd is not None:
                os.close(fd)
                setattr(self, name, None)


def count_rows(path: str) -> int:
    """Whole rows (header excluded) in a results file; 0 if there is none."""
    try:
        with open(path, "rb") as f:
            return max(0, sum(1 for line in f if line.endswith(b"\n")) - 1)
    except OSError:
        return 0


def check_results(path: str, fields: list[str]) -> None:
    """Raise SweepError naming the line where ``path`` is not a results file of these
    ``fields``: a header other than theirs, a row with another number of columns or
    without an episode number, a repeated episode, bytes that are not text. A torn last
    row (no final newline: a write cut short) is not an error; resuming drops it."""
    try:
        with open(path, newline="", encoding="utf-8") as f:
            text = f.read()
    except UnicodeDecodeError:
        raise SweepError(f"{path} is not a text CSV file; move it aside or use --overwrite") from None
    lines = text.split("\n")
    if not text.endswith("\n"):
        lines = lines[:-1]  # the torn last row
    rows = list(csv.reader(lines))
    if not rows or rows[0] != fields:
        raise SweepError(f"{path}: line 1 is not the results header of this version; use --overwrite")
    seen: set[int] = set()
    for i, row in enumerate(rows[1:], 2):
        if not row:
            continue
        ep = row[0] if row else ""
        if len(row) != len(fields) or not ep.isdigit():
            raise SweepError(
                f"{path}: line {i} is not a results row ({len(row)} of {len(fields)} columns, "
                f"episode {ep[:20]!r}); move the file aside or use --overwrite"
            )
        if int(ep) in seen:
            raise SweepError(f"{path}: line {i} repeats episode {ep}; move the file aside or use --overwrite")
        seen.add(int(ep))
