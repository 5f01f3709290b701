"""SIGINT and SIGTERM as one interruption: both raise KeyboardInterrupt in the main
thread, and the signal is remembered so that the command line exits 130 (SIGINT) or 143
(SIGTERM). The loops catch the interruption and return the log so far with status
"interrupted"; the command line writes what it has and says so.

Python swallows an exception raised where it cannot propagate (a fork's at-fork
callbacks, ``__del__``): a signal landing there is still remembered (``last_signal``) and
its report is kept off stderr, so the command line can tell the run was interrupted even
when the run itself went on to its end.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator

__all__ = [
    "interruptible", "last_signal", "exit_code", "sigint_ignored", "signals_held", "quiet_exit", "quiet_main",
    "run_held", "wall_limit",
    "past_wall_limit",
]  # fmt: skip

_last: list[int] = []


def _handler(signum: int, frame: object) -> None:
    _last.append(signum)
    raise KeyboardInterrupt(f"signal {signum}")


@contextlib.contextmanager
def interruptible() -> Iterator[None]:
    """Within the block, SIGINT and SIGTERM raise KeyboardInterrupt (main thread only)."""
    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    old_hook = sys.unraisablehook
    _last.clear()

    def hook(u: object) -> None:
        if not (isinstance(getattr(u, "exc_value", None), KeyboardInterrupt) and _last):
            old_hook(u)  # type: ignore[arg-type]

    for s in old:
        signal.signal(s, _handler)
    sys.unraisablehook = hook
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        sys.unraisablehook = old_hook


def last_signal() -> int | None:
    """The signal that interrupted the last ``interruptible`` block, if any."""
    return _last[0] if _last else None


def exit_code() -> int:
    """128 + the signal number (130 for SIGINT, 143 for SIGTERM)."""
    return 128 + (last_signal() or signal.SIGINT)


@contextlib.contextmanager
def sigint_ignored() -> Iterator[None]:
    """Within the block, processes started inherit an ignored SIGINT, and a SIGINT to
    this process is held back and delivered when the block ends (main thread only;
    elsewhere a no-op).

    A terminal's Ctrl-C reaches the whole process group, and only the parent, which shuts
    its children down, should handle it (e.g. a sweep's Dask workers). The signal is
    blocked as well as ignored: Linux keeps a blocked signal pending even where it is
    ignored, so a Ctrl-C while the children start is not lost but reaches the parent's
    handler once the block has restored it. (The mask is the calling thread's and the
    threads it starts: a thread started before the block, which does not block the
    signal, would take it, ignored; the command lines start their libraries' threads with
    it blocked, :mod:`octarm_mj.cli`.)
    """
    main = threading.current_thread() is threading.main_thread()
    old = None
    if main:
        # multiprocessing's resource tracker unblocks SIGINT in the thread that starts it:
        # started here first, it is running already when the children start.
        from multiprocessing import resource_tracker

        resource_tracker.ensure_running()
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        if main:
            signal.signal(signal.SIGINT, old)
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


@contextlib.contextmanager
def signals_held() -> Iterator[list[int]]:
    """Within the block SIGINT and SIGTERM wait (main thread; the block must not be cut
    short, e.g. a folder's manifest being written); at its end the signals that arrived
    are taken and listed in the yielded list, not raised."""
    got: list[int] = []
    sigs = {signal.SIGINT, signal.SIGTERM}
    if threading.current_thread() is not threading.main_thread():
        yield got
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
    try:
        yield got
    finally:
        for s in sorted(signal.sigpending() & sigs):
            signal.sigwait({s})
            got.append(int(s))
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def run_held(fn: Callable[[], object]) -> list[int]:
    """``fn()`` with SIGINT and SIGTERM held (:func:`signals_held`); returns the signals
    that arrived, as numbers. A signal that lands in the instant before they are held
    (Python's default handler restored, the block not yet entered) is noted too and the
    block entered again, so ``fn`` runs once, whole, whatever arrives."""
    got: list[int] = []
    done = False
    while True:
        try:
            with signals_held() as held:
                if not done:
                    fn()
                    done = True
        except KeyboardInterrupt:  # (before the hold, or just after it: fn is not run twice)
            got.append(exit_code() - 128)
            continue
        return got + held


def quiet_main(main: Callable[[], int]) -> None:
    """A command line's ``__main__``: exit with ``main()``'s code; a SIGINT that escapes
    ``main`` after its outputs are complete exits with 128 + the signal, one that arrives
    later (the interpreter's own shutdown) is ignored (:func:`quiet_exit`); no traceback."""
    try:
        code = main()
    except KeyboardInterrupt:
        code = exit_code()
    quiet_exit(code)


def quiet_exit(code: int) -> None:
    """Exit with ``code``; a SIGINT from here on (the interpreter's own shutdown, after a
    command line's outcome is printed) is ignored instead of printing a traceback."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    raise SystemExit(code)


_deadline: list[tuple[float, float]] = []  # (wall-clock deadline, the limit [s])


@contextlib.contextmanager
def wall_limit(seconds: float | None) -> Iterator[None]:
    """Within the block, the simulation loops end once ``seconds`` [s] of wall time have
    passed (:func:`past_wall_limit`; None: no limit), keeping everything logged so far."""
    if seconds is None:
        yield
        return
    _deadline.append((time.perf_counter() + float(seconds), float(seconds)))
    try:
        yield
    finally:
        _deadline.pop()


def past_wall_limit() -> float | None:
    """The limit [s] of the innermost :func:`wall_limit` if its time is up, else None."""
    if not _deadline:
        return None
    end, seconds = _deadline[-1]
    return seconds if time.perf_counter() > end else None
