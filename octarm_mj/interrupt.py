"""SIGINT and SIGTERM as one interruption: both raise KeyboardInterrupt in the main
thread, and the signal is remembered so that the command line exits 130 (SIGINT) or 143
(SIGTERM). The loops catch the interruption and return the log so far with status
"interrupted"; the command line writes what it has and says so.
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator

__all__ = ["interruptible", "last_signal", "exit_code"]

_last: list[int] = []


def _handler(signum: int, frame: object) -> None:
    _last.append(signum)
    raise KeyboardInterrupt(f"signal {signum}")


@contextlib.contextmanager
def interruptible() -> Iterator[None]:
    """Within the block, SIGINT and SIGTERM raise KeyboardInterrupt (main thread only)."""
    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    _last.clear()
    for s in old:
        signal.signal(s, _handler)
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def last_signal() -> int | None:
    """The signal that interrupted the last ``interruptible`` block, if any."""
    return _last[0] if _last else None


def exit_code() -> int:
    """128 + the signal number (130 for SIGINT, 143 for SIGTERM)."""
    return 128 + (last_signal() or signal.SIGINT)
