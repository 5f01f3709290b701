"""What renders a frame and writes it: MuJoCo's offscreen Renderer (EGL, falling back to
OSMesa), the text overlay, the ffmpeg pipe (the binary of the ``imageio-ffmpeg`` wheel,
H.264, ``yuv420p``) and the join of two MP4 segments. Used by :mod:`octarm_mj.render.video` in
its worker process and, for the second half of a backlog, in the simulating process.
"""

from __future__ import annotations

import copy
import ctypes
import os
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import mujoco
import numpy as np

__all__ = ["RENDER_FLAGS_OFF", "RENDER_QUALITY", "Encoder", "concat_mp4", "make_renderer"]

#: Scene flags switched off in every frame (their cost, not their look, decided it).
RENDER_FLAGS_OFF = (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION)

#: The video's rendering quality (``model.vis.quality``, set on the encoder's own copy of
#: the model): no multisampling and capsules of 16 x 10 facets instead of MuJoCo's 4x
#: multisampling and 28 x 16. In software rendering this cuts the cost of a 640x480 frame
#: of the grasp scene about 3x (docs/performance.md); at this size the difference shows
#: only as slightly jagged outlines.
RENDER_QUALITY = {"offsamples": 0, "numslices": 16, "numstacks": 10}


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
    raise RuntimeError(
        "offscreen rendering failed (" + "; ".join(errors) + "); install Mesa's EGL or OSMesa "
        "(libegl1 / libosmesa6) or use --no-video"
    )


def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1
        return ImageFont.load_default()


def _overlay(img: np.ndarray, text: Sequence[str], font: Any) -> np.ndarray:
    from PIL import Image, ImageDraw

    im = Image.fromarray(img)
    dr = ImageDraw.Draw(im)
    y = 8
    for line in text:
        dr.rectangle([6, y - 2, 14 + 10 * len(line), y + 22], fill=(0, 0, 0))
        dr.text((10, y), line, fill=(255, 255, 255), font=font)
        y += 26
    return np.asarray(im)


def _ffmpeg(path: str, width: int, height: int, fps: int):
    import subprocess

    import imageio_ffmpeg

    cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-loglevel", "error", "-f", "rawvideo"]
    cmd += ["-pix_fmt", "rgb24", "-s", f"{width}x{height}", "-r", str(fps), "-i", "-"]
    cmd += ["-c:v", "libx264", "-preset", "veryfast", "-pix_fmt", "yuv420p"]
    cmd += ["-movflags", "+faststart", path]
    return subprocess.Popen(
        cmd,
        stdin=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        preexec_fn=os.setpgrp,  # its own process group: a Ctrl-C reaches only Python
    )


def concat_mp4(first: str, second: str, out: str) -> str | None:
    """Join two MP4 segments of the same encoding into ``out`` (stream copy, no
    re-encoding); an error line, or None."""
    import subprocess

    import imageio_ffmpeg

    listing = out + ".txt"
    with open(listing, "w") as f:
        for seg in (first, second):
            f.write("file '" + os.path.abspath(seg).replace("'", "'\\''") + "'\n")
    cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-loglevel", "error", "-f", "concat", "-safe", "0"]
    cmd += ["-i", listing, "-c", "copy", "-movflags", "+faststart", out]
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, preexec_fn=os.setpgrp)
    finally:
        os.remove(listing)
    if r.returncode != 0:
        err = r.stderr.strip().splitlines()
        return f"ffmpeg failed joining the video's segments: {err[-1] if err else r.returncode}"
    return None


@contextmanager
def interruptible_gl() -> Iterator[None]:
    """Let a Ctrl-C through the OpenGL calls: a KeyboardInterrupt raised while ctypes
    converts a call's arguments (EGL and OSMesa are called through ctypes) reaches the
    caller as ``ctypes.ArgumentError("argument 1: KeyboardInterrupt: ...")``; it is
    raised again as the KeyboardInterrupt it is, so that the run's interrupt handling
    sees it."""
    try:
        yield
    except ctypes.ArgumentError as exc:
        if "KeyboardInterrupt" in str(exc):
            raise KeyboardInterrupt from exc
        raise


class Encoder:
    """Renderer + overlay + ffmpeg pipe into ``path``, in whichever process renders.

    :meth:`frame` renders one state (``qpos``, simulated time [s], overlay lines, an
    optional PNG name written next to the video); ``n_frames``, ``render_s`` [s] and
    ``snapshots`` (PNG paths) count what it did.
    """

    def __init__(self, model: mujoco.MjModel, path: str, width: int, height: int, fps: int, camera: str):
        model = copy.copy(model)  # (a deep copy: its quality settings are the video's own)
        for k, v in RENDER_QUALITY.items():
            setattr(model.vis.quality, k, v)
        self.model, self.path, self.camera = model, path, camera
        self.data = mujoco.MjData(model)
        with interruptible_gl():
            self.renderer = make_renderer(model, height, width)
        self.font = _font(18)
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        self.writer = _ffmpeg(path, width, height, fps)
        self.n_frames = 0
        self.render_s = 0.0
        self.snapshots: list[str] = []

    def frame(self, t: float, qpos: np.ndarray, text: Sequence[str], snapshot: str | None) -> None:
        t0 = time.perf_counter()
        d = self.data
        d.qpos[:] = qpos
        d.time = t
        mujoco.mj_forward(self.model, d)
        self.renderer.update_scene(d, camera=self.camera)
        for f in RENDER_FLAGS_OFF:
            self.renderer.scene.flags[f] = 0
        with interruptible_gl():
            rgb = self.renderer.render()
        img = _overlay(rgb, text, self.font)
        assert self.writer.stdin is not None
        self.writer.stdin.write(np.ascontiguousarray(img[:, :, :3], dtype=np.uint8).tobytes())
        if snapshot:
            from PIL import Image

            p = os.path.join(os.path.dirname(os.path.abspath(self.path)), snapshot)
            Image.fromarray(img).save(p)
            self.snapshots.append(p)
        self.n_frames += 1
        self.render_s += time.perf_counter() - t0

    def close(self) -> str | None:
        """Finish the MP4; an error line, or None."""
        err_line = None
        w = self.writer
        assert w.stdin is not None and w.stderr is not None
        try:
            w.stdin.close()
        except BrokenPipeError:
            pass
        err = w.stderr.read().decode(errors="replace").strip()
        w.stderr.close()
        if w.wait() != 0 and self.n_frames > 0:
            err_line = f"ffmpeg failed writing {self.path}: {err.splitlines()[-1] if err else w.returncode}"
        interrupted = False
        try:
            with interruptible_gl():
                self.renderer.close()
        except KeyboardInterrupt:  # (raised again once the file is settled)
            interrupted = True
        if self.n_frames == 0:  # nothing rendered: no file rather than one that does not play
            try:
                os.remove(self.path)
            except FileNotFoundError:
                pass
        if interrupted:
            raise KeyboardInterrupt
        return err_line
