"""The video's split finish: a backlog rendered by the worker and this process, joined."""

import subprocess

import imageio_ffmpeg
import mujoco
import numpy as np
import pytest

from octarm_mj.plant.mujoco.mjcf import build_mjcf
from octarm_mj.render import video

W, H, N = 160, 120, 40


def _record(path, monkeypatch, *, background: bool, split_min: int):
    monkeypatch.setattr(video, "SPLIT_MIN", split_min)
    monkeypatch.setattr(video, "IN_FLIGHT", 4)
    m = mujoco.MjModel.from_xml_string(build_mjcf(scene="grasp"))
    d = mujoco.MjData(m)
    rec = video.VideoRecorder(str(path), width=W, height=H, snapshots=(1.0,), background=background)
    for i in range(N):
        d.time = i / 30
        d.qpos[-7:-5] = (0.2 + 0.02 * i, -0.3 + 0.015 * i)  # the cylinder crosses the view
        rec.add_frame(m, d, [f"frame {i}"])
    rec.close()
    return rec


def _frames(path) -> np.ndarray:
    cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-loglevel", "error", "-i", str(path)]
    r = subprocess.run([*cmd, "-f", "rawvideo", "-pix_fmt", "rgb24", "-"], capture_output=True, check=True)
    return np.frombuffer(r.stdout, np.uint8).reshape(-1, H, W, 3).astype(float)


@pytest.mark.episode
def test_a_split_backlog_gives_every_frame_in_order(tmp_path, monkeypatch):
    # The reference renders every frame in this process, one encoder; the split run
    # queues all 40 frames ahead of its worker (at most 4 in flight), so at the end the
    # worker renders the first half and this process the rest, joined by ffmpeg. Every
    # frame of the joined MP4 must match the reference's same frame better than its
    # neighbours (the cylinder moves 2.5 cm, about 3 px, per frame; H.264 differences
    # between the encodings are far smaller), and nothing may be left beside it.
    ref = _record(tmp_path / "ref" / "v.mp4", monkeypatch, background=False, split_min=10**9)
    rec = _record(tmp_path / "split" / "v.mp4", monkeypatch, background=True, split_min=10)
    assert ref.error is None and rec.error is None, (ref.error, rec.error)
    assert rec.n_frames == ref.n_frames == N
    a, b = _frames(tmp_path / "ref" / "v.mp4"), _frames(tmp_path / "split" / "v.mp4")
    assert len(a) == len(b) == N
    err = np.abs(a[:, None] - b[None]).mean(axis=(2, 3, 4))  # (ref frame, split frame)
    assert np.array_equal(err.argmin(axis=0), np.arange(N)), err.argmin(axis=0)
    assert sorted(p.name for p in (tmp_path / "split").iterdir()) == ["frame_01.00s.png", "v.mp4"]
    assert [p.rsplit("/", 1)[-1] for p in rec.snapshot_files] == ["frame_01.00s.png"]


def test_a_signal_inside_a_ctypes_gl_call_is_a_keyboard_interrupt():
    """A Ctrl-C landing while ctypes converts an EGL call's arguments reaches Python as
    ctypes.ArgumentError; the encoder raises it as KeyboardInterrupt (which the run's
    interrupt handling expects), and any other ArgumentError as it was."""
    import ctypes

    import pytest

    from octarm_mj.render.encoder import interruptible_gl

    with pytest.raises(KeyboardInterrupt):
        with interruptible_gl():
            raise ctypes.ArgumentError("argument 1: KeyboardInterrupt: signal 2")
    with pytest.raises(ctypes.ArgumentError):
        with interruptible_gl():
            raise ctypes.ArgumentError("argument 1: TypeError: wrong type")
