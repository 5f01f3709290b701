"""Output folders and the environment: a folder holds one run, bad folders and a bad
MUJOCO_GL are refused with one line before anything is simulated."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from _cli import refused

import octarm_mj  # noqa: F401  (MUJOCO_GL before mujoco)
from octarm_mj.cli.run import main as run_main

ROOT = Path(__file__).resolve().parents[2]
TIP = ["--scenario", "tip", "--duration", "0.3", "--quiet", "--no-video"]


def test_unwritable_or_empty_out_is_refused_before_simulating(tmp_path, capsys):
    f = tmp_path / "a_file"
    f.write_text("x")
    assert "a_file" in refused(run_main, [*TIP, "--out", str(f)], capsys)
    assert "a_file" in refused(run_main, [*TIP, "--out", str(f / "sub")], capsys)
    assert "/proc/octarm" in refused(run_main, [*TIP, "--out", "/proc/octarm"], capsys)
    assert "--out" in refused(run_main, [*TIP, "--out", ""], capsys)


@pytest.mark.episode
def test_a_replay_cannot_overwrite_the_run_it_replays(tmp_path, capsys):
    out = tmp_path / "run"
    assert run_main([*TIP, "--out", str(out)]) == 1  # 0.3 s: too short for the 5 s window
    cfg = out / "config.toml"
    before = cfg.read_text()
    assert "replayed" in refused(
        run_main, ["--config", str(cfg), "--seed", "3", "--quiet", "--out", str(out)], capsys
    )
    assert cfg.read_text() == before
    assert run_main(["--config", str(cfg), "--out", str(tmp_path / "replay"), "--quiet"]) == 1


@pytest.mark.episode
def test_a_folder_holds_one_run_and_only_its_files_are_replaced(tmp_path):
    """A run removes the files the folder's earlier run wrote (its manifest) and no
    other: not a user's notes, not images no run of this package listed."""
    out = tmp_path / "run"
    assert run_main(["--scenario", "paper", "--duration", "1", "--quiet", "--out", str(out)]) in (0, 1)
    paper = set(json.loads((out / ".octarm_outputs.json").read_text())["files"])
    assert {"metrics.json", "log.npz", "config.toml"} <= paper and any(n.startswith("fig") for n in paper)
    (out / "notes.txt").write_text("mine")
    (out / "reference_grasp.png").write_text("tracked")
    run_main([*TIP, "--out", str(out)])
    left = set(os.listdir(out))
    tip = set(json.loads((out / ".octarm_outputs.json").read_text())["files"])
    assert not any(n.startswith("fig") for n in left)  # the paper run's figures went
    assert {"notes.txt", "reference_grasp.png"} <= left and not {"notes.txt", "reference_grasp.png"} & tip
    assert left == tip | {"notes.txt", "reference_grasp.png", ".octarm_outputs.json"}
    assert json.loads((out / "metrics.json").read_text())["scenario"] == "tip"


def test_a_folder_another_live_run_writes_into_is_refused(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (out / ".octarm_run.lock").write_text(json.dumps({"pid": sleeper.pid, "before": {}}))
        err = refused(run_main, [*TIP, "--out", str(out)], capsys)
        assert f"process {sleeper.pid}" in err and "another run" in err
        assert sorted(os.listdir(out)) == [".octarm_run.lock"]  # nothing written
    finally:
        sleeper.kill()
        sleeper.wait()


@pytest.mark.parametrize(("success", "code"), [(True, 3), (False, 1)])
def test_a_failed_video_has_its_own_exit_code_and_hides_no_failure(
    tmp_path, capsys, monkeypatch, success, code
):
    from octarm_mj.cli import run as cli_run
    from octarm_mj.scenarios import base

    m = {"scenario": "tip", "status": "ok", "success": success, "reason": "ok" if success else "no contact"}
    m["video_error"] = "the encoder stopped"
    monkeypatch.setattr(cli_run, "_precompile", lambda cfg, say: None)
    monkeypatch.setattr(base, "run_episode", lambda cfg, **kw: dict(m))
    monkeypatch.setattr(cli_run, "summary_lines", lambda m, out: [])
    assert run_main([*TIP, "--out", str(tmp_path / "o")]) == code
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no video: the encoder stopped" in err


def _cli(env_gl: str, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "MUJOCO_GL": env_gl}
    return subprocess.run(
        [sys.executable, "-m", "octarm_mj.cli.run", *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.mark.episode
def test_an_invalid_mujoco_gl_breaks_neither_help_nor_runs_without_video(tmp_path):
    r = _cli("foo", "--help")
    assert r.returncode == 0 and "usage" in r.stdout
    r = _cli("foo", "--scenario", "grasp", "--out", str(tmp_path / "g"))
    assert r.returncode == 2 and "MUJOCO_GL='foo'" in r.stderr and "Traceback" not in r.stderr
    assert r.stderr.count("\n") == 1 and not (tmp_path / "g").exists()
    r = _cli("foo", *TIP, "--out", str(tmp_path / "t"))
    assert r.returncode == 1 and "Traceback" not in r.stderr and (tmp_path / "t" / "metrics.json").exists()


def test_every_arm_parameter_reaches_the_mujoco_plant():
    # Each ArmParams field, changed in the plant's parameters, changes the compiled model
    # (the MuJoCo arm is built from all of them; gravity is the in-plane part of the
    # model's gravity vector).
    import dataclasses

    import mujoco
    import numpy as np

    from octarm_mj import ArmParams, build_mjcf

    base = ArmParams()

    def arrays(p):
        m = mujoco.MjModel.from_xml_string(build_mjcf(p, 3, "arm"))
        return [m.body_mass, m.body_inertia, m.jnt_stiffness, m.dof_damping, m.jnt_range, m.body_pos,
                m.geom_size, m.opt.gravity]  # fmt: skip

    ref = arrays(base)
    for f in dataclasses.fields(ArmParams):
        v = getattr(base, f.name)
        if f.name == "gravity":
            changed = dataclasses.replace(base, gravity=(0.5, -1.0))
        elif f.name == "max_length":
            changed = dataclasses.replace(base, max_length=tuple(x * 1.1 for x in v))
        elif f.name == "min_length":
            changed = dataclasses.replace(base, min_length=tuple(x * 0.9 for x in v))
        else:
            changed = dataclasses.replace(base, **{f.name: tuple(x * 1.1 for x in v)})
        new = arrays(changed)
        assert any(not np.array_equal(a, b) for a, b in zip(ref, new, strict=True)), f.name


def test_a_cylinder_overlapping_the_start_pose_is_refused(capsys, tmp_path):
    # The demonstration placement moved 15 cm toward -y lands on the arm's start pose.
    cfg = tmp_path / "c.toml"
    cfg.write_text('scenario = "grasp"\ncylinder_dy = -0.15\n')
    err = refused(run_main, ["--config", str(cfg), "--no-video", "--out", str(tmp_path / "o")], capsys)
    assert "overlaps the arm's start pose" in err and not (tmp_path / "o").exists()


@pytest.mark.episode
def test_a_gl_backend_that_cannot_render_is_refused_before_simulating(tmp_path):
    """MUJOCO_GL=glfw without a display: a run asked for a video is refused with one line
    before anything is simulated or written; without the video it runs."""
    import time

    t0 = time.perf_counter()
    r = _cli("glfw", "--scenario", "grasp", "--out", str(tmp_path / "g"))
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "no video can be rendered" in r.stderr, (
        r.stderr
    )
    assert not (tmp_path / "g").exists() and time.perf_counter() - t0 < 60
    r = _cli("glfw", *TIP, "--out", str(tmp_path / "t"))
    assert r.returncode == 1 and "Traceback" not in r.stderr and (tmp_path / "t" / "metrics.json").exists()


@pytest.mark.episode
def test_a_full_disk_while_saving_is_one_line_and_leaves_no_partial_file(tmp_path, capsys, monkeypatch):
    """The log's write fails half-way with ENOSPC: one line, exit 1, and no partial
    log.npz, temporary file or metrics.json saying the run finished."""
    from octarm_mj.plant.mujoco import log as mjlog

    def full(log, path, **kw):
        with open(path, "wb") as f:
            f.write(b"PK\x03\x04 half a zip")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(mjlog, "save_log", full)
    out = tmp_path / "t"
    assert run_main([*TIP, "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "No space left on device" in err and str(out) in err, err
    left = set(os.listdir(out))
    assert "log.npz" not in left and not [n for n in left if ".tmp-" in n], left
    if "metrics.json" in left:
        assert json.loads((out / "metrics.json").read_text())["status"] == "running"


@pytest.mark.episode
@pytest.mark.parametrize("scenario", ["tip", "paper"])
def test_a_wall_time_limit_ends_the_simulation_and_keeps_its_log(tmp_path, scenario):
    """--max-wall S: the MuJoCo loop and the analytic plant's end after S s of wall time
    with status "timeout" (a failure, exit 1), keeping every row logged so far."""
    import numpy as np

    out = tmp_path / scenario
    assert (
        run_main(["--scenario", scenario, "--max-wall", "0.3", "--quiet", "--no-video", "--out", str(out)])
        == 1
    )
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "timeout" and m["reason"] == "timeout" and m["success"] is False
    log = np.load(out / "log.npz")
    t = log["time"] if "time" in log.files else log["t"]
    assert str(log["status"]) == "timeout" and 0.0 < t[-1] < 19.0
