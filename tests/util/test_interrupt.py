"""Signals as interruptions (octarm_mj.util.interrupt)."""

from __future__ import annotations

import subprocess
import sys

CODE = """
import os, signal, subprocess, sys
from octarm_mj.util.interrupt import interruptible, last_signal, sigint_ignored

reached = []
before = signal.getsignal(2)
try:
    with interruptible():
        with sigint_ignored():
            child = subprocess.Popen([sys.executable, "-c",
                "import signal, sys; sys.exit(int(signal.getsignal(2) == signal.SIG_IGN))"])
            from multiprocessing import resource_tracker

            resource_tracker.ensure_running()  # (as a Dask cluster's start does; it unblocks signals)
            os.kill(os.getpid(), signal.SIGINT)
            reached.append(child.wait(timeout=60))  # the signal waits for the block's end
        reached.append("after")
except KeyboardInterrupt:
    blocked = signal.SIGINT in signal.pthread_sigmask(signal.SIG_BLOCK, set())
    print("interrupted", reached, last_signal(), blocked, signal.getsignal(2) is before)
"""


def test_a_sigint_while_children_start_is_held_and_then_delivered():
    """A SIGINT inside sigint_ignored() (a sweep starting its Dask workers) is neither
    lost nor seen by a child started there: it interrupts the parent when the block ends,
    and the signal's handling is as before. (In a process of its own: the signal mask is
    per thread, and a test runner's threads would take the signal.)"""
    r = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == "interrupted [1] 2 False True", (r.stdout, r.stderr)


def test_run_held_runs_its_block_once_whatever_lands_before_the_hold(monkeypatch):
    """A SIGINT in the instant before the signals are held (Python's handler raises
    KeyboardInterrupt there, as when a run's outcome has just been printed) is noted and
    the block entered again: the manifest-writing function runs once, whole."""
    import contextlib

    from octarm_mj.util import interrupt

    real = interrupt.signals_held
    raised = []

    @contextlib.contextmanager
    def lands_first():
        if not raised:
            raised.append(1)
            raise KeyboardInterrupt
        with real() as held:
            yield held

    monkeypatch.setattr(interrupt, "signals_held", lands_first)
    calls = []
    assert interrupt.run_held(lambda: calls.append(1)) == [interrupt.exit_code() - 128]
    assert calls == [1]


def test_quiet_main_turns_a_late_sigint_into_its_exit_code():
    """A KeyboardInterrupt that escapes a command line's main (a signal after its outputs
    were finished) exits with 128 + the signal, no traceback."""
    code = (
        "from octarm_mj.util.interrupt import quiet_main\n"
        "def main():\n    raise KeyboardInterrupt\n"
        "quiet_main(main)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 130 and "Traceback" not in r.stderr, (r.returncode, r.stderr)
