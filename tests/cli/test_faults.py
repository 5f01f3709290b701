"""Faults injected into the real command line (subprocesses in their own process group,
as a terminal's Ctrl-C reaches the whole foreground group): an interrupted run exits 130
(SIGINT) or 143 (SIGTERM) without a traceback, and keeps everything logged so far: the
log up to the interruption, metrics saying "interrupted", a playable MP4."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


def _start(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "octarm_mj.cli.run", *args],
        cwd=ROOT,
        preexec_fn=os.setpgrp,  # a process group of its own, like a foreground job
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_for(path: Path, timeout: float) -> None:
    t0 = time.perf_counter()
    while not path.exists():
        assert time.perf_counter() - t0 < timeout, f"{path} never appeared"
        time.sleep(0.1)


@pytest.mark.episode
@pytest.mark.parametrize(
    ("sig", "video"), [(signal.SIGINT, True), (signal.SIGTERM, False)], ids=["SIGINT-video", "SIGTERM"]
)
def test_a_signal_during_a_grasp_keeps_log_metrics_and_video(tmp_path, sig, video):
    out = tmp_path / "g"
    p = _start("--scenario", "grasp", "--out", str(out), "--quiet", *([] if video else ["--no-video"]))
    _wait_for(out / "log.part00000.npz", 120)  # the first checkpoint: 1 s simulated (and rendered)
    os.killpg(p.pid, sig)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 128 + sig and "Traceback" not in err, err
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "interrupted" and m["reason"] == "interrupted" and m["success"] is False
    log = np.load(out / "log.npz")
    assert str(log["status"]) == "interrupted" and log["time"][-1] >= 0.99  # at least the checkpoint
    assert not list(out.glob("grasp_*.png"))  # no plots for an interrupted run
    assert not list(out.glob("log.part*.npz"))  # the whole log replaced the checkpoints
    if not video:
        return
    import imageio_ffmpeg

    probe = subprocess.run(
        [imageio_ffmpeg.get_ffmpeg_exe(), "-i", str(out / "grasp.mp4")], capture_output=True, text=True
    )
    assert "Video: h264" in probe.stderr and "Duration: 00:00:0" in probe.stderr, probe.stderr


@pytest.mark.episode
def test_a_signal_after_the_simulation_keeps_the_whole_log_and_a_playable_video(tmp_path):
    # SIGINT while the run checks the slide without the arm or waits for the video
    # worker to catch up: the whole simulated log is kept and the MP4 plays.
    out = tmp_path / "g"
    p = _start("--scenario", "grasp", "--duration", "6", "--out", str(out), "--quiet")
    _wait_for(out / "log.part00005.npz", 120)  # 6 s simulated: the loop is ending
    time.sleep(0.5)
    os.killpg(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130 and "Traceback" not in err, err
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "interrupted" and m["success"] is False
    log = np.load(out / "log.npz")
    assert log["time"][-1] >= 5.9
    import imageio_ffmpeg

    probe = subprocess.run(
        [imageio_ffmpeg.get_ffmpeg_exe(), "-i", str(out / "grasp.mp4")], capture_output=True, text=True
    )
    assert "Video: h264" in probe.stderr, probe.stderr


@pytest.mark.episode
def test_an_aborted_video_with_a_long_backlog_exits(tmp_path):
    # 3000 frames queued far ahead of the renderer, then an abort: the worker stops
    # within its budget, the MP4 plays, and the process exits (the frames never taken
    # must not block the exit in the queue's feeder thread).
    code = f"""
import octarm_mj, mujoco
from octarm_mj.plant.mujoco.mjcf import build_mjcf
from octarm_mj.render.video import VideoRecorder
m = mujoco.MjModel.from_xml_string(build_mjcf(scene="grasp"))
d = mujoco.MjData(m)
mujoco.mj_forward(m, d)
rec = VideoRecorder({str(tmp_path / "v.mp4")!r})
for i in range(3000):
    d.time = i / 30
    rec.add_frame(m, d, ["t"])
rec.close(abort=True)
print(rec.n_frames, rec.error)
"""
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    n, error = r.stdout.split()
    assert 1 <= int(n) < 3000 and error == "None", r.stdout
    import imageio_ffmpeg

    probe = subprocess.run(
        [imageio_ffmpeg.get_ffmpeg_exe(), "-i", str(tmp_path / "v.mp4")], capture_output=True, text=True
    )
    assert "Video: h264" in probe.stderr, probe.stderr


SWEEP_ARGV = ["--scenario", "tip", "--samples", "10", "--duration", "2", "--workers", "1"]


def _start_sweep(out: Path, *, stdout: int) -> subprocess.Popen:
    """The 10-episode tip sweep into ``out``, in a process group of its own."""
    return subprocess.Popen(
        [sys.executable, "-m", "octarm_mj.cli.sweep", *SWEEP_ARGV, "--out", str(out)],
        cwd=ROOT,
        preexec_fn=os.setpgrp,
        stdout=stdout,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_for_rows(p: subprocess.Popen, out: Path, n: int) -> Path:
    """Wait (at most 120 s) until ``out/results.csv`` holds a header and ``n`` rows."""
    csv_path = out / "results.csv"
    t0 = time.perf_counter()
    while not (csv_path.exists() and csv_path.read_text().count("\n") >= n + 1):
        assert p.poll() is None, p.stderr.read() if p.stderr else ""
        assert time.perf_counter() - t0 < 120, "no rows within 120 s"
        time.sleep(0.05)
    return csv_path


@pytest.mark.episode
def test_a_killed_sweep_resumes_without_losing_or_repeating_a_row(tmp_path):
    # SIGKILL (no handler can run) of the sweep and its Dask workers mid-sweep, then
    # --resume: every row written before the kill is kept byte for byte, the missing
    # episodes run, none twice.
    out = tmp_path / "s"
    p = _start_sweep(out, stdout=subprocess.DEVNULL)
    csv_path = _wait_for_rows(p, out, 2)
    os.killpg(p.pid, signal.SIGKILL)
    p.wait(timeout=30)
    before = csv_path.read_text()
    before = before[: before.rfind("\n") + 1]  # whole rows only (a torn one is re-run)
    n_before = before.count("\n") - 1
    assert 2 <= n_before < 10, before
    r = subprocess.run(
        [sys.executable, "-m", "octarm_mj.cli.sweep", *SWEEP_ARGV, "--out", str(out), "--resume"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    after = csv_path.read_text()
    assert after.startswith(before)
    episodes = [line.split(",")[0] for line in after.splitlines()[1:]]
    assert sorted(episodes, key=int) == [str(i) for i in range(10)]


@pytest.mark.episode
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_an_interrupted_sweep_says_what_it_kept(tmp_path, sig):
    # A signal to the sweep's process group mid-sweep: exit 128 + signal, no traceback or
    # warning, one line naming the rows kept and how to resume; the rows are on disk.
    out = tmp_path / "s"
    p = _start_sweep(out, stdout=subprocess.PIPE)
    csv_path = _wait_for_rows(p, out, 1)
    os.killpg(p.pid, sig)
    stdout, stderr = p.communicate(timeout=60)
    assert p.returncode == 128 + sig, (p.returncode, stderr)
    assert "Traceback" not in stderr and "Warning" not in stderr, stderr
    n = csv_path.read_text().count("\n") - 1
    assert 1 <= n < 10
    assert f"sweep interrupted: {n} of 10 episodes are in {out}/results.csv" in stdout, stdout
    assert "--resume" in stdout


@pytest.mark.episode
@pytest.mark.parametrize("delay", [0.4, 0.8, 1.5, 2.5])
def test_a_sigint_at_any_moment_of_a_sweeps_start_ends_it_cleanly(tmp_path, delay):
    """SIGINT before the episodes are drawn, while the Dask workers start and as the
    first episodes run: exit 130, no traceback, one line saying what was kept. (A signal
    in the interpreter's own start-up, its first tenths of a second on a loaded machine,
    ends it as the signal ends any program: killed by SIGINT, which a shell reports as
    130 too.)"""
    out = tmp_path / "s"
    p = _start_sweep(out, stdout=subprocess.PIPE)
    time.sleep(delay)
    os.killpg(p.pid, signal.SIGINT)
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode in (130, -signal.SIGINT) and "Traceback" not in stderr, (p.returncode, stderr)
    assert "Warning" not in stderr and "WARNING" not in stderr, stderr
    assert "sweep interrupted" in stdout or p.returncode == -signal.SIGINT, (stdout, stderr)
    assert not (out / "results.csv").exists() or "--resume" in stdout


@pytest.mark.episode
def test_a_signal_python_swallows_is_still_remembered():
    # A signal whose KeyboardInterrupt is raised where Python cannot propagate it (here
    # in __del__; in a run, in a fork's at-fork callbacks) is swallowed; the interruption
    # is still recorded, so the command line exits 130, and no report reaches stderr.
    code = """
import os, signal
from octarm_mj.util.interrupt import interruptible, last_signal
class Bomb:
    def __del__(self):
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(100000):  # the handler runs here, inside __del__
            pass
with interruptible():
    b = Bomb()
    del b  # no KeyboardInterrupt here: it was raised, and swallowed, in __del__
print(last_signal())
"""
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.split() == [str(int(signal.SIGINT))], (r.stdout, r.stderr)
    assert "Traceback" not in r.stderr and "Exception ignored" not in r.stderr, r.stderr


def _consistent(out: Path) -> str:
    """The folder's state after a killed or finished run, or an AssertionError: a final
    metrics.json only beside a whole log.npz that agrees with it."""
    if not (out / "metrics.json").exists():
        return "no metrics"
    m = json.loads((out / "metrics.json").read_text())  # whole: written atomically
    if m["status"] == "running":
        return "running"
    log = np.load(out / "log.npz")
    assert str(log["status"]) in (m["status"], "ok"), (m["status"], str(log["status"]))
    assert abs(float(log["time"][-1]) - m["duration_s"]) < 0.01, (float(log["time"][-1]), m["duration_s"])
    return m["status"]


@pytest.mark.episode
def test_a_run_killed_at_random_moments_leaves_a_consistent_folder(tmp_path):
    """SIGKILL (no handler runs) at 10 seeded moments of a tip run into one folder: each
    time the folder is consistent (metrics.json absent, "running", or final beside its
    whole log), and the next run into it removes what the killed one left and ends with a
    consistent folder too; a user's file in it is never touched."""
    out = tmp_path / "t"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    args = ("--scenario", "tip", "--duration", "3", "--no-video", "--quiet", "--out", str(out))
    seen = set()
    for delay in np.random.default_rng(7).uniform(0.5, 5.0, 10):
        p = _start(*args)
        time.sleep(float(delay))
        p.kill()
        p.communicate(timeout=60)
        seen.add(_consistent(out))
        assert (out / "notes.txt").read_text() == "mine"
    p = _start(*args)
    _, err = p.communicate(timeout=300)
    assert p.returncode in (0, 1) and "Traceback" not in err, err
    assert _consistent(out) not in ("no metrics", "running")
    assert not list(out.glob("log.part*.npz")) and not list(out.glob("*.tmp-*"))
    listed = json.loads((out / ".octarm_outputs.json").read_text())["files"]
    assert "notes.txt" not in listed and "metrics.json" in listed and "log.npz" in listed
    assert (out / "notes.txt").read_text() == "mine"
    assert len(seen) >= 2, seen  # the moments reached more than one state


@pytest.mark.episode
@pytest.mark.parametrize("delay", [0.0, 0.005, 0.05])
def test_a_sigint_as_a_run_prints_its_outcome_leaves_no_traceback(tmp_path, delay):
    """SIGINT just after the outcome's first line: the outputs stay complete, the folder's
    manifest is written and its lock released, no traceback, exit 1 (the outcome, a
    too-short tip run) or 130 (interrupted after the run)."""
    out = tmp_path / "t"
    p = _start("--scenario", "tip", "--duration", "0.3", "--quiet", "--out", str(out))
    assert p.stdout is not None
    assert p.stdout.readline().startswith("tip: failed")
    time.sleep(delay)
    os.killpg(p.pid, signal.SIGINT)
    stdout, stderr = p.communicate(timeout=60)
    assert p.returncode in (1, 130) and "Traceback" not in stderr, (p.returncode, stderr)
    assert (out / ".octarm_outputs.json").exists() and not (out / ".octarm_run.lock").exists()
    assert json.loads((out / "metrics.json").read_text())["scenario"] == "tip"


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="reads Linux's /proc")
def test_the_blas_threads_leave_the_signals_to_the_main_thread():
    # numpy's and scipy's BLAS start threads at import; started under the command lines'
    # block they never take SIGINT (taken while a sweep ignores it for its workers, the
    # signal was lost and the sweep ran on).
    code = """
import glob, signal, threading
import octarm_mj.cli
main = threading.get_native_id()
blocked = {}
for t in glob.glob("/proc/self/task/*"):
    line = next(l for l in open(t + "/status") if l.startswith("SigBlk"))
    blocked[int(t.rsplit("/", 1)[1])] = int(line.split()[1], 16) & (1 << (signal.SIGINT - 1)) != 0
assert len(blocked) >= 2, blocked  # the BLAS threads exist
assert not blocked.pop(main) and all(blocked.values()), blocked
print("ok")
"""
    # two BLAS threads asked for (a Dask cluster started in this process sets the thread
    # counts to 1 in its environment, and a one-core machine would start none)
    env = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")}
    env["OPENBLAS_NUM_THREADS"] = "2"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, env=env)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr
