"""A sweep on a real Dask cluster: a scheduler and two workers as separate processes on
localhost (as on a cluster's nodes), one of them killed mid-sweep."""

from __future__ import annotations

import csv
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
ARGV = ["--scenario", "tip", "--samples", "10", "--duration", "5", "--seed", "5"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _dask(*args: str) -> subprocess.Popen:
    exe = Path(sys.executable).with_name("dask")
    return subprocess.Popen(
        [str(exe), *args],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        preexec_fn=os.setpgrp,
    )


def _rows(path: Path) -> dict[str, dict[str, str]]:
    """The results by episode, without the columns that time the run."""
    with open(path, newline="") as f:
        return {
            r["episode"]: {k: v for k, v in r.items() if "wall" not in k and "realtime" not in k}
            for r in csv.DictReader(f)
        }


@pytest.mark.episode
def test_a_sweep_on_a_real_cluster_survives_a_lost_worker_and_matches_a_local_run(tmp_path):
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [_dask("scheduler", "--host", "127.0.0.1", "--port", str(port), "--dashboard-address", ":0")]
    try:
        for name in ("w1", "w2"):
            procs.append(
                _dask("worker", address, "--nthreads", "1", "--name", name, "--dashboard-address", ":0")
            )
        from distributed import Client

        with Client(address, timeout=60) as c:
            c.wait_for_workers(2, timeout=120)
        out = tmp_path / "cluster"
        sweep = subprocess.Popen(
            [sys.executable, "-m", "octarm_mj.cli.sweep", *ARGV, "--scheduler", address, "--out", str(out)],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        results = out / "results.csv"
        t0 = time.perf_counter()
        while not (results.exists() and results.read_text().count("\n") >= 3):  # header + 2 rows
            assert sweep.poll() is None, sweep.communicate()
            assert time.perf_counter() - t0 < 240, "no rows within 240 s"
            time.sleep(0.1)
        os.killpg(procs[1].pid, signal.SIGKILL)  # worker w1 dies mid-sweep
        assert sweep.poll() is None and results.read_text().count("\n") - 1 < 10  # (mid-sweep indeed)
        stdout, stderr = sweep.communicate(timeout=600)
        assert sweep.returncode == 0 and "Traceback" not in stderr, (stdout, stderr)
    finally:
        for p in procs:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            p.wait(timeout=30)
    local = tmp_path / "local"
    r = subprocess.run(
        [sys.executable, "-m", "octarm_mj.cli.sweep", *ARGV, "--workers", "2", "--out", str(local)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    got, want = _rows(out / "results.csv"), _rows(local / "results.csv")
    assert sorted(got, key=int) == [str(i) for i in range(10)]  # every episode once
    assert got == want  # the same rows, whichever worker ran them
