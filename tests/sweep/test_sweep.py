"""A sweep loses nothing and mixes nothing: it refuses to overwrite a folder's results,
to resume a different design, to share a folder with a running sweep, and to wait on an
unreachable scheduler; a torn last row is dropped and its episode runs again."""

from __future__ import annotations

import fcntl
import json
import os
import time

import pytest
from _cli import refused

import octarm_mj  # noqa: F401  (MUJOCO_GL before mujoco)
from octarm_mj.cli.sweep import main
from octarm_mj.sweep import FIELDS
from octarm_mj.sweep.store import ResultsStore, SweepError

TIP = ["--scenario", "tip", "--samples", "2", "--duration", "0.3", "--workers", "1"]


@pytest.mark.episode
def test_a_finished_sweep_is_kept_and_resumed(tmp_path, capsys):
    out = str(tmp_path / "s")
    assert main([*TIP, "--out", out]) == 0
    rows = (tmp_path / "s" / "results.csv").read_text()
    assert rows.count("\n") == 3  # header and 2 rows
    # a fresh sweep into the same folder refuses, and the rows stay
    assert "--overwrite" in refused(main, [*TIP, "--out", out], capsys)
    assert (tmp_path / "s" / "results.csv").read_text() == rows
    # --resume with another design names the field
    assert "seed" in refused(main, [*TIP, "--out", out, "--resume", "--seed", "3"], capsys)
    assert "samples" in refused(
        main, [*TIP[:2], "--samples", "3", *TIP[4:], "--out", out, "--resume"], capsys
    )
    # the same design resumes with nothing to run
    assert main([*TIP, "--out", out, "--resume"]) == 0
    assert (tmp_path / "s" / "results.csv").read_text() == rows
    manifest = json.loads((tmp_path / "s" / "manifest.json").read_text())
    assert manifest["seed"] == 0 and manifest["samples"] == 2 and "version" in manifest


def test_a_torn_last_row_is_dropped_and_its_episode_reruns(tmp_path):
    design = {"samples": 3}
    st = ResultsStore(str(tmp_path), design, FIELDS)
    st.append({"episode": 0, "success": True, "reason": "ok"})
    st.append({"episode": 1, "success": False, "reason": "slipped"})
    st.close()
    with open(tmp_path / "results.csv", "a") as f:
        f.write("2,0.93,1.1")  # the power failed mid-row
    st = ResultsStore(str(tmp_path), design, FIELDS, resume=True)
    assert st.done() == {0, 1}
    assert (tmp_path / "results.csv").read_text().endswith("\n")
    st.append({"episode": 2, "success": True, "reason": "ok"})
    st.close()
    assert ResultsStore(str(tmp_path), design, FIELDS, resume=True).done() == {0, 1, 2}


def test_a_second_sweep_into_a_busy_folder_refuses(tmp_path, capsys):
    fd = os.open(tmp_path / ".lock", os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX)
    os.write(fd, b"4242\n")
    try:
        with pytest.raises(SweepError, match="4242"):
            ResultsStore(str(tmp_path), {}, FIELDS)
        assert "in use" in refused(main, [*TIP, "--out", str(tmp_path)], capsys)
    finally:
        os.close(fd)
    ResultsStore(str(tmp_path), {}, FIELDS).close()  # free again


@pytest.mark.episode
def test_an_unreachable_scheduler_fails_fast_with_one_line(tmp_path, capsys):
    t0 = time.perf_counter()
    err = refused(main, [*TIP, "--out", str(tmp_path / "s"), "--scheduler", "tcp://127.0.0.1:9"], capsys)
    assert "127.0.0.1:9" in err and time.perf_counter() - t0 < 15.0


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--samples", "1000000000"], "--samples"),
        (["--samples", "0"], "--samples"),
        (["--resume", "--overwrite"], "--overwrite"),
        (["--out", ""], "--out"),
        (["--out", "/proc/octarm"], "/proc/octarm"),
    ],
)
def test_bad_sweep_options_give_one_line(argv, needle, capsys):
    assert needle in refused(main, [*TIP, *argv], capsys)


def test_the_cluster_teardown_is_quiet_and_complete():
    """close_quietly: the workers are asked to silence ``distributed`` first, its logger
    here sits at CRITICAL while client and cluster close, then returns to its level; a
    worker that cannot answer does not keep the cluster open."""
    import logging

    from octarm_mj.sweep.cluster import close_quietly

    log = logging.getLogger("distributed")
    seen = []

    class Fake:
        def __init__(self, name, fail=False):
            self.name, self.fail = name, fail

        def run(self, fn):
            seen.append(("run", self.name))
            if self.fail:
                raise OSError("worker gone")

        def close(self):
            seen.append(("close", self.name, log.level))

    before = log.level
    log.setLevel(logging.INFO)
    try:
        close_quietly(Fake("client", fail=True), Fake("cluster"))
        assert seen == [
            ("run", "client"),
            ("close", "client", logging.CRITICAL),
            ("close", "cluster", logging.CRITICAL),
        ]
        assert log.level == logging.INFO
        seen.clear()
        close_quietly(Fake("client"), None)  # an external scheduler's workers are not ours
        assert seen == [("close", "client", logging.CRITICAL)]
    finally:
        log.setLevel(before)


def _results(out, lines: list[str] | bytes) -> str:
    os.makedirs(out, exist_ok=True)
    path = os.path.join(out, "results.csv")
    with open(path, "wb") as f:
        f.write(lines if isinstance(lines, bytes) else ("\n".join(lines) + "\n").encode())
    return path


ROW = ",".join(["0"] + ["x"] * (len(FIELDS) - 1))
BAD_RESULTS = [
    ("garbage-row", [",".join(FIELDS), ROW, "not,a,row"], "line 3"),
    ("no-episode-number", [",".join(FIELDS), ",".join(["abc"] + ["x"] * (len(FIELDS) - 1))], "line 2"),
    ("repeated-episode", [",".join(FIELDS), ROW, ROW], "repeats episode 0"),
    ("bad-header", ["episode,what", "0,1"], "line 1"),
    ("binary", b"\x00\xff\xfe\x89PNG\r\n" * 40, "not a text CSV"),
]


@pytest.mark.parametrize(("lines", "needle"), [r[1:] for r in BAD_RESULTS], ids=[r[0] for r in BAD_RESULTS])
def test_a_results_file_that_does_not_parse_is_refused_by_line(tmp_path, capsys, lines, needle):
    out = str(tmp_path / "s")
    path = _results(out, lines)
    before = open(path, "rb").read()
    assert needle in refused(main, [*TIP, "--out", out, "--resume"], capsys)
    assert open(path, "rb").read() == before  # kept as it was, for the user to look at


def test_resume_needs_a_sweep_and_a_design_must_apply(tmp_path, capsys):
    out = tmp_path / "none"
    assert "no sweep to continue" in refused(main, [*TIP, "--out", str(out), "--resume"], capsys)
    assert not out.exists()  # nothing created
    err = refused(
        main, ["--scenario", "paper", "--design", "objects", "--samples", "2", "--out", str(out)], capsys
    )
    assert "does not apply to --scenario paper" in err and not out.exists()


def test_a_sweep_whose_every_episode_crashed_exits_1(tmp_path, capsys, monkeypatch):
    from octarm_mj.cli import sweep as cli_sweep

    def fake_run(eps, out, **kw):  # two crashed rows, as episode_row writes them
        rows = [",".join(FIELDS)]
        for e in eps:
            r = {k: "" for k in FIELDS} | {
                "episode": str(e["episode"]),
                "reason": "crashed",
                "success": "False",
            }
            rows.append(",".join(r[k] for k in FIELDS))
        return _results(out, rows)

    monkeypatch.setattr(cli_sweep, "run_sweep", fake_run)
    assert main([*TIP, "--out", str(tmp_path / "s")]) == 1
    err = capsys.readouterr().err
    assert "every episode crashed" in err and err.count("\n") == 1


@pytest.mark.episode
def test_max_wall_ends_each_episode_and_is_part_of_the_design(tmp_path, capsys):
    """--max-wall S: each episode's simulation ends after S s of wall time (its row's
    reason: timeout); resuming with another limit is refused, as any other design change."""
    import csv

    out = str(tmp_path / "s")
    argv = ["--scenario", "tip", "--samples", "2", "--duration", "20", "--workers", "1", "--out", out]
    assert main([*argv, "--max-wall", "0.2"]) == 0
    with open(os.path.join(out, "results.csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["reason"] for r in rows] == ["timeout", "timeout"], [r["reason"] for r in rows]
    assert "max_wall" in refused(main, [*argv, "--resume", "--max-wall", "5"], capsys)


@pytest.mark.episode
def test_starting_the_cluster_leaves_this_processs_environment_as_it_was(monkeypatch):
    # Dask's nannies set their workers' thread counts (OMP_NUM_THREADS=1, ...) in the
    # parent's os.environ before spawning them; a Python caller's environment is its own.
    from octarm_mj.sweep.cluster import close_quietly, start_local_cluster

    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "2")
    before = dict(os.environ)
    cluster, client = start_local_cluster(1)
    try:
        assert dict(os.environ) == before
    finally:
        close_quietly(client, cluster)
