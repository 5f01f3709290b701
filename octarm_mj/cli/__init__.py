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

import os
import signal
import threading


def _import_blas() -> None:
    """numpy and scipy.linalg imported with SIGINT and SIGTERM blocked in this thread
    (the main thread only; the mask is restored after). A signal that arrived meanwhile
    then ends the process by its default action (killed by it, no traceback), as it
    would end any program still starting."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "pthread_sigmask"):
        return
    sigs = {signal.SIGINT, signal.SIGTERM}
    old = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
    try:
        import numpy  # noqa: F401
        import scipy.linalg  # noqa: F401
    finally:
        got = sorted(signal.sigpending() & sigs)
        if got:  # a Ctrl-C while the command starts: it ends as it ends any program
            signal.sigwait({got[0]})
            signal.signal(got[0], signal.SIG_DFL)
            signal.pthread_sigmask(signal.SIG_SETMASK, old)
            os.kill(os.getpid(), got[0])
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


_import_blas()
