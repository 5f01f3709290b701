"""Offscreen MP4 rendering: MuJoCo's Renderer (EGL, falling back to OSMesa) -> ffmpeg.

Frames are streamed as raw RGB to ffmpeg (the binary of the ``imageio-ffmpeg`` wheel,
H.264, ``yuv420p``), so memory stays flat on long runs. The encoder runs in its own
process group, so a Ctrl-C in the terminal reaches only Python, which then closes the
stream and leaves a playable MP4 of the frames rendered so far. Each frame gets an overlay with the
simulated time and the scenario's phase.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

__all__ = ["make_renderer", "VideoRecorder"]


def make_renderer(model: mujoco.MjModel, height: int, width: int) -> mujoco.Renderer:
    """An offscreen renderer: the backend mujoco was imported with (EGL when octarm_mj
    was imported first), falling back from EGL to OSMesa.

    Raises:
        RuntimeError: one line naming every failure if no backend works.
    """
    import importlib

    errors = []
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:  # noqa: BLE001 - any backend failure falls through
        errors.append(f"{os.environ.get('MUJOCO_GL', 'default')}: {exc}")
    if os.environ.get("MUJOCO_GL", "").lower() != "egl":
        raise RuntimeError(
            "offscreen rendering failed (" + errors[0] + "); set MUJOCO_GL=egl (or osmesa) "
            "before importing mujoco, or use --no-video"
        )
    gl_context = importlib.import_module("mujoco.rendering.classic.gl_context")
    for name in ("osmesa",):
        try:
            backend = importlib.import_module(f"mujoco.{name}")
            gl_context.GLContext = backend.GLContext  # type: ignore[attr-defined]
            os.environ["MUJOCO_GL"] = name
            return mujoco.Renderer(model, height=height, width=width)
        except Exception as exc:  # noqa: BLE001
            errors.append(f"{name}: {exc}")
    raise RuntimeError("offscreen rendering failed (" + "; ".join(errors) + "); use --no-video")


def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1
        return ImageFont.load_default()


class VideoRecorder:
    """Renders frames of a running simulation into an MP4 file.

    Args:
        path: output .mp4. width, height: frame size [px] (>= 640x480). fps: frames/s.
        camera: name of a camera in the model.
    """

    def __init__(
        self,
        path: str,
        *,
        width: int = 640,
        height: int = 480,
        fps: int = 30,
        camera: str = "top",
        snapshots: Sequence[float] = (),
    ) -> None:
        if width < 16 or height < 16 or fps < 1:
            raise ValueError(f"bad video size/fps: {width}x{height} @ {fps}")
        self.path, self.width, self.height, self.fps, self.camera = path, width, height, fps, camera
        self._renderer: mujoco.Renderer | None = None
        self._writer: Any = None
        self._last: np.ndarray = np.zeros((height, width, 3), np.uint8)
        self.render_s = 0.0
        self.n_frames = 0
        self._font = _font(18)
        self._snap = sorted(float(x) for x in snapshots)
        self.snapshot_files: list[str] = []

    def _open(self, model: mujoco.MjModel) -> None:
        import subprocess

        import imageio_ffmpeg

        os.makedirs(os.path.dirname(os.path.abspath(self.path)), exist_ok=True)
        self._renderer = make_renderer(model, self.height, self.width)
        cmd = [
            imageio_ffmpeg.get_ffmpeg_exe(),
            "-y",
            "-loglevel",
            "error",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
            "-s",
            f"{self.width}x{self.height}",
            "-r",
            str(self.fps),
            "-i",
            "-",
            "-c:v",
            "libx264",
            "-pix_fmt",
            "yuv420p",
            "-movflags",
            "+faststart",
            self.path,
        ]
        self._writer = subprocess.Popen(
            cmd,
            stdin=subprocess.PIPE,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            preexec_fn=os.setpgrp,  # its own process group: a Ctrl-C reaches only Python
        )

    def add_frame(self, model: mujoco.MjModel, data: mujoco.MjData, text: Sequence[str]) -> None:
        """Render the current state with an overlay of ``text`` lines."""
        t0 = time.perf_counter()
        if self._renderer is None:
            self._open(model)
        assert self._renderer is not None and self._writer is not None
        self._renderer.update_scene(data, camera=self.camera)
        img = self._renderer.render()
        img = self._overlay(img, text)
        self._last = img
        self._writer.stdin.write(np.ascontiguousarray(img[:, :, :3], dtype=np.uint8).tobytes())
        self.n_frames += 1
        self.render_s += time.perf_counter() - t0

    def _save_png(self, name: str) -> None:
        from PIL import Image

        path = os.path.join(os.path.dirname(os.path.abspath(self.path)), name)
        Image.fromarray(self._last).save(path)
        self.snapshot_files.append(path)

    def _overlay(self, img: np.ndarray, text: Sequence[str]) -> np.ndarray:
        from PIL import Image, ImageDraw

        im = Image.fromarray(img)
        dr = ImageDraw.Draw(im)
        y = 8
        for line in text:
            dr.rectangle([6, y - 2, 14 + 10 * len(line), y + 22], fill=(0, 0, 0))
            dr.text((10, y), line, fill=(255, 255, 255), font=self._font)
            y += 26
        return np.asarray(im)

    def frame_hook(self, phases: Sequence[str]):
        """An ``on_frame(t, model, data, phase)`` callback for :func:`run_mujoco`.

        Frames at the ``snapshots`` times are also written as PNG files next to the video.
        """

        def hook(t: float, model: mujoco.MjModel, data: mujoco.MjData, phase: int) -> None:
            name = phases[phase] if 0 <= phase < len(phases) else str(phase)
            self.add_frame(model, data, [f"t = {t:5.2f} s", f"phase: {name}"])
            while self._snap and t >= self._snap[0] - 1e-9:
                self._snap.pop(0)
                self._save_png(f"frame_{t:05.2f}s.png")

        return hook

    def close(self) -> None:
        """Finish the MP4 (every frame written so far) and free the renderer."""
        if self._writer is not None:
            w, self._writer = self._writer, None
            w.stdin.close()
            err = w.stderr.read().decode(errors="replace").strip()
            if w.wait() != 0:
                raise RuntimeError(
                    f"ffmpeg failed writing {self.path}: {err.splitlines()[-1] if err else w.returncode}"
                )
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
