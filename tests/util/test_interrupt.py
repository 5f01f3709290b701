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
