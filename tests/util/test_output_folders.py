"""Output folders as transactions (octarm_mj.util.outputs): the lock, the manifest, atomic
writes. No simulation: the folder's files stand in for a run's."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from octarm_mj.util import outputs


def _files(d) -> list[str]:
    return sorted(p.name for p in d.iterdir())


def test_a_run_removes_exactly_the_files_its_predecessor_listed(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    for name in ("metrics.json", "grasp.mp4", "grasp_errors.png", "notes.txt", "reference.png"):
        (out / name).write_text("old")
    (out / outputs.MANIFEST).write_text(
        json.dumps({"files": ["metrics.json", "grasp.mp4", "grasp_errors.png"]})
    )
    removed = outputs.begin(str(out))
    assert sorted(os.path.basename(p) for p in removed) == ["grasp.mp4", "grasp_errors.png", "metrics.json"]
    assert _files(out) == [outputs.LOCK, "notes.txt", "reference.png"]  # a user's files stay
    (out / "metrics.json").write_text("new")
    (out / "tip_errors.png").write_text("new")
    assert outputs.finish(str(out)) == ["metrics.json", "tip_errors.png"]
    assert json.loads((out / outputs.MANIFEST).read_text()) == {"files": ["metrics.json", "tip_errors.png"]}
    assert outputs.LOCK not in _files(out)


def test_a_folder_without_a_manifest_keeps_every_file(tmp_path):
    # e.g. tracked reference images beside an earlier run's metrics.json
    out = tmp_path / "reference"
    out.mkdir()
    for name in ("metrics.json", "grasp_0.png", "grasp.mp4"):
        (out / name).write_text("tracked")
    assert outputs.begin(str(out)) == []
    assert _files(out) == [outputs.LOCK, "grasp.mp4", "grasp_0.png", "metrics.json"]
    outputs.finish(str(out))


def test_the_manifest_cannot_name_a_file_outside_the_folder(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (tmp_path / "precious.txt").write_text("keep")
    (out / "sub").mkdir()
    names = ["../precious.txt", str(tmp_path / "precious.txt"), "sub", "", ".."]
    (out / outputs.MANIFEST).write_text(json.dumps({"files": names}))
    assert outputs.begin(str(out)) == []
    assert (tmp_path / "precious.txt").read_text() == "keep" and (out / "sub").is_dir()
    outputs.finish(str(out))


def test_a_live_run_holds_the_folder_and_a_dead_ones_files_are_removed(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (out / outputs.LOCK).write_text(json.dumps({"pid": sleeper.pid, "before": {}}))
        with pytest.raises(ValueError, match=f"process {sleeper.pid}") as info:
            outputs.begin(str(out))
        assert "\n" not in str(info.value)
        assert (out / "notes.txt").exists()
    finally:
        sleeper.kill()
        sleeper.wait()
    # The holder died mid-run: the files it wrote (not in its snapshot, or changed) go.
    before = {"notes.txt": [4, os.stat(out / "notes.txt").st_mtime_ns]}
    (out / outputs.LOCK).write_text(json.dumps({"pid": sleeper.pid, "before": before}))
    (out / "log.part00000.npz").write_text("partial")
    removed = outputs.begin(str(out))
    assert [os.path.basename(p) for p in removed] == ["log.part00000.npz"]
    assert (out / "notes.txt").read_text() == "mine"
    assert outputs.holds(str(out))
    outputs.finish(str(out))
    assert not outputs.holds(str(out))


def test_finish_is_a_no_op_without_the_lock(tmp_path):
    (tmp_path / "a.txt").write_text("x")
    assert outputs.finish(str(tmp_path)) == []
    assert _files(tmp_path) == ["a.txt"]


def test_an_atomic_write_leaves_the_old_file_whole_when_it_fails(tmp_path):
    path = tmp_path / "metrics.json"
    outputs.write_json(str(path), {"status": "ok"})
    with pytest.raises(OSError), outputs.atomic_path(str(path)) as tmp, open(tmp, "w") as f:
        f.write('{"status": "runn')
        raise OSError(28, "No space left on device")
    assert json.loads(path.read_text()) == {"status": "ok"}
    assert _files(tmp_path) == ["metrics.json"]  # no temporary file left behind
