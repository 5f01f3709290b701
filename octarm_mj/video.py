"""Offscreen MP4 rendering in a second process: MuJoCo's Renderer (EGL, falling back to
OSMesa) -> ffmpeg.

The simulation only copies each frame's ``qpos`` and overlay text into a queue; a worker
process (its own copy of the model) sets the state, renders, draws the overlay and streams
raw RGB to ffmpeg (the binary of the ``imageio-ffmpeg`` wheel, H.264, ``yuv420p``). On a
2-core machine rendering and simulation then run side by side, and memory stays flat on
long runs. The frames are rendered without shadows and reflections (software rendering
costs about 3.7x more with them; the top view needs neither).

Signals: the worker ignores SIGINT/SIGTERM and ffmpeg runs in its own process group, so
a Ctrl-C reaches only the simulation, which then stops the worker; the worker closes the
stream and leaves a playable MP4 of the frames rendered so far. The worker also stops if
its parent dies.
"""

from __future__ import annotations

import os
import queue
import signal
import time
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

__all__ = ["make_renderer", "VideoRecorder", "RENDER_FLAGS_OFF"]

#: After an interrupt, the worker renders frames already queued for at most this long
#: [s] (at least one, so that the MP4 plays), then closes the file.
ABORT_BUDGET_S = 2.0

#: Scene flags switched off in every frame (their cost, not their look, decided it).
RENDER_FLAGS_OFF = (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION)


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


class _Encoder:
    """Renderer + overlay + ffmpeg pipe, in whichever process renders."""

    def __init__(self, model: mujoco.MjModel, path: str, width: int, height: int, fps: int, camera: str):
        self.model, self.path, self.camera = model, path, camera
        self.data = mujoco.MjData(model)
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
        img = _overlay(self.renderer.render(), text, self.font)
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
        if w.wait() != 0 and self.n_frames > 0:
            err_line = f"ffmpeg failed writing {self.path}: {err.splitlines()[-1] if err else w.returncode}"
        self.renderer.close()
        if self.n_frames == 0:  # nothing rendered: no file rather than one that does not play
            try:
                os.remove(self.path)
            except FileNotFoundError:
                pass
        return err_line


def _worker(model: mujoco.MjModel, args: tuple, frames: Any, results: Any, stop: Any) -> None:
    """The rendering process: frames from ``frames`` until None, ``stop`` or an orphaned
    parent; one result dict on ``results``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    parent = os.getppid()
    try:
        enc = _Encoder(model, *args)
    except Exception as exc:  # noqa: BLE001 - reported to the parent as one line
        results.put({"error": str(exc).splitlines()[0] if str(exc) else type(exc).__name__})
        return
    results.put({"ready": True})
    error = None
    deadline = None  # after a stop: render what is queued for at most ABORT_BUDGET_S
    try:
        while True:
            if deadline is None and stop.is_set():
                deadline = time.perf_counter() + ABORT_BUDGET_S
            if deadline is not None and enc.n_frames > 0 and time.perf_counter() > deadline:
                break
            try:
                msg = frames.get(timeout=0.5)
            except queue.Empty:
                if deadline is not None or os.getppid() != parent:
                    break
                continue
            if msg is None:
                break
            enc.frame(*msg)
            if enc.n_frames % 15 == 0:
                results.put({"progress": enc.n_frames})
    except Exception as exc:  # noqa: BLE001
        error = f"rendering failed: {exc}"
    close_error = enc.close()
    results.put(
        {
            "error": error or close_error,
            "n_frames": enc.n_frames,
            "render_s": enc.render_s,
            "snapshots": enc.snapshots,
        }
    )


class VideoRecorder:
    """Renders frames of a running simulation into an MP4 file, in a second process.

    Args:
        path: output .mp4. width, height: frame size [px] (>= 16). fps: frames/s.
        camera: name of a camera in the model. snapshots: simulated times [s] whose frames
        are also written as ``frame_TT.TTs.png`` next to the video.
        background: render in a worker process (default); False renders in this process,
        between simulation steps.

    After :meth:`close`: ``n_frames``, ``render_s`` (the worker's rendering time [s]),
    ``wait_s`` (how long the simulation waited for the worker at the end [s]),
    ``snapshot_files`` and ``error`` (one line, or None: the video failed, the run did not).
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
        background: bool = True,
    ) -> None:
        if width < 16 or height < 16 or fps < 1:
            raise ValueError(f"bad video size/fps: {width}x{height} @ {fps}")
        self.path, self.width, self.height, self.fps, self.camera = path, width, height, fps, camera
        self.background = bool(background)
        self.render_s = 0.0
        self.wait_s = 0.0
        self.n_frames = 0
        self.error: str | None = None
        self._snap = sorted(float(x) for x in snapshots)
        self.snapshot_files: list[str] = []
        self._enc: _Encoder | None = None
        self._proc: Any = None
        self._sent = 0
        self._closed = False

    def _start(self, model: mujoco.MjModel) -> None:
        args = (self.path, self.width, self.height, self.fps, self.camera)
        if not self.background:
            try:
                self._enc = _Encoder(model, *args)
            except RuntimeError as exc:
                self.error = str(exc)
            return
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        self._frames, self._results, self._stop = ctx.Queue(), ctx.Queue(), ctx.Event()
        self._proc = ctx.Process(
            target=_worker, args=(model, args, self._frames, self._results, self._stop), daemon=True
        )
        # Started with SIGINT and SIGTERM ignored, which the new interpreter inherits (it
        # then installs no KeyboardInterrupt handler): a Ctrl-C in the terminal during its
        # start-up cannot kill it with a traceback.
        old = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            self._proc.start()
        finally:
            for s, h in old.items():
                signal.signal(s, h)

    def add_frame(self, model: mujoco.MjModel, data: mujoco.MjData, text: Sequence[str]) -> None:
        """Queue (or render) the current state with an overlay of ``text`` lines."""
        if self._closed or self.error is not None:
            return
        if self._enc is None and self._proc is None:
            self._start(model)
            if self.error is not None:
                return
        snap = None
        t = float(data.time)
        while self._snap and t >= self._snap[0] - 1e-9:
            self._snap.pop(0)
            snap = f"frame_{t:05.2f}s.png"
        if self._enc is not None:
            self._enc.frame(t, data.qpos, tuple(text), snap)
        else:
            self._frames.put((t, data.qpos.copy(), tuple(text), snap))
        self._sent += 1

    def frame_hook(self, phases: Sequence[str]):
        """An ``on_frame(t, model, data, phase)`` callback for :func:`run_mujoco`."""

        def hook(t: float, model: mujoco.MjModel, data: mujoco.MjData, phase: int) -> None:
            name = phases[phase] if 0 <= phase < len(phases) else str(phase)
            self.add_frame(model, data, [f"t = {t:5.2f} s", f"phase: {name}"])

        return hook

    def close(self, *, abort: bool = False, progress: bool = False) -> None:
        """Finish the MP4. ``abort`` (an interrupted run): render the frames already queued
        for at most :data:`ABORT_BUDGET_S` (at least one), not all of them. Sets ``error``
        instead of raising. No frame rendered: no file. ``progress``: a bar of the frames
        rendered while waiting.

        Raises:
            KeyboardInterrupt: a signal arrived while waiting; the MP4 is closed first
                (with the frames rendered within :data:`ABORT_BUDGET_S`).
        """
        if self._closed:
            return
        self._closed = True
        t0 = time.perf_counter()
        if self._enc is not None:
            self.error = self._enc.close()
            self.n_frames, self.render_s = self._enc.n_frames, self._enc.render_s
            self.snapshot_files = self._enc.snapshots
            self._enc = None
        elif self._proc is not None:
            if abort:
                self._stop.set()
            self._frames.put(None)
            final: dict[str, Any] = {}
            interrupted = False
            bar = None
            if progress and not abort:
                from tqdm import tqdm

                bar = tqdm(total=self._sent, unit="frame", mininterval=1.0, desc="video")
            while self._proc.is_alive() or not self._results.empty():
                try:
                    r = self._results.get(timeout=0.5)
                except queue.Empty:
                    continue
                except KeyboardInterrupt:  # finish what is rendered, then pass it on
                    interrupted = True
                    self._stop.set()
                    continue
                if "progress" in r:
                    if bar is not None:
                        bar.update(r["progress"] - bar.n)
                    continue
                if "ready" not in r:
                    final = r
                    break
            if bar is not None:
                bar.update(int(final.get("n_frames", bar.n)) - bar.n)
                bar.close()
            self._proc.join(timeout=10)
            self.error = final.get("error") if final else "the rendering process died"
            self.n_frames = int(final.get("n_frames", 0))
            self.render_s = float(final.get("render_s", 0.0))
            self.snapshot_files = list(final.get("snapshots", []))
            # Frames the worker did not take (an abort) are dropped: without this the
            # queue's feeder thread would block the exit trying to flush them.
            self._frames.cancel_join_thread()
            self._frames.close()
            self._results.close()
            self._proc = None
            self.wait_s = time.perf_counter() - t0
            if interrupted:
                raise KeyboardInterrupt
        self.wait_s = time.perf_counter() - t0
