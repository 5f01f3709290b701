"""The command lines: one episode (:mod:`.run`), a sweep (:mod:`.sweep`), the benchmark
(:mod:`.bench`, :mod:`.bench_loop`) and the gains table (:mod:`.gains_table`). They are
run as ``python -m octarm_mj.run`` (``.sweep``, ``.bench``, ``.gains_table``).

The top floor: may import every layer.

Importing this package first imports numpy and scipy with SIGINT and SIGTERM blocked
(:func:`_import_blas`): their BLAS libraries start worker threads at import, and a
thread inherits its creator's signal mask. Blocked there, a terminal's Ctrl-C reaches
the main thread, where Python handles it, and is never taken by a BLAS thread while a
command line ignores the signal for its children (:func:`~octarm_mj.util.interrupt.sigint_ignored`),
which would lose it.
"""

from __future__ import annotations

import signal
import threading


def _import_blas() -> None:
    """numpy and scipy.linalg imported with SIGINT and SIGTERM blocked in this thread
    (the main thread only; the mask is restored after)."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "pthread_sigmask"):
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        import numpy  # noqa: F401
        import scipy.linalg  # noqa: F401
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


_import_blas()
