"""Offscreen MP4 rendering in a second process: MuJoCo's Renderer (EGL, falling back to
OSMesa) -> ffmpeg.

The simulation only copies each frame's ``qpos`` and overlay text; a worker process (its
own copy of the model) sets the state, renders, draws the overlay and streams raw RGB to
ffmpeg (the binary of the ``imageio-ffmpeg`` wheel, H.264, ``yuv420p``). On a 2-core
machine rendering and simulation then run side by side. At most ``IN_FLIGHT`` frames wait
in the worker's queue; the rest wait as states in the simulating process, so that when
the simulation ends the backlog can be split: the worker renders its first half, this
process the second half into a segment of its own, on both cores, and ffmpeg's concat
demuxer joins the two segments without re-encoding. The frames are rendered without
shadows and reflections (software rendering costs about 3.7x more with them; the top view
needs neither).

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
from collections import deque
from collections.abc import Sequence
from typing import Any

import mujoco

from octarm_mj.render.encoder import RENDER_FLAGS_OFF, Encoder, concat_mp4, make_renderer

__all__ = ["make_renderer", "probe_rendering", "VideoRecorder", "RENDER_FLAGS_OFF"]

#: After an interrupt, the worker renders frames already queued for at most this long
#: [s] (at least one, so that the MP4 plays), then closes the file.
ABORT_BUDGET_S = 2.0

#: Frames queued to the worker at most; the rest of the backlog waits in this process.
IN_FLIGHT = 32

#: A backlog of at least this many frames at the end is rendered by both processes.
SPLIT_MIN = 60


def probe_rendering() -> str | None:
    """Why offscreen rendering cannot work here (one line), or None where it can: an
    8 x 8 frame of an empty model through :func:`make_renderer`, the video worker's own
    way (its fallback from EGL to OSMesa included), before anything is simulated."""
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # (GLFW warns as well as it fails)
            r = make_renderer(mujoco.MjModel.from_xml_string("<mujoco/>"), 8, 8)
            try:
                r.update_scene(mujoco.MjData(r.model))
                r.render()
            finally:
                r.close()
    except Exception as exc:  # noqa: BLE001 - any failure is the answer
        return str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return None


def _worker(model: mujoco.MjModel, args: tuple, frames: Any, results: Any, stop: Any) -> None:
    """The rendering process: frames from ``frames`` until None, ``stop`` or an orphaned
    parent; one result dict on ``results``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    parent = os.getppid()
    try:
        enc = Encoder(model, *args)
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
            if enc.n_frames % 4 == 0:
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
        self._enc: Encoder | None = None
        self._proc: Any = None
        self._sent = 0
        self._closed = False
        self._backlog: deque = deque()  # frames not yet given to the worker
        self._queued = 0  # frames given to the worker
        self._rendered = 0  # frames the worker reported rendered
        self._final: dict[str, Any] | None = None  # the worker's final report
        self._model: mujoco.MjModel | None = None

    def _start(self, model: mujoco.MjModel) -> None:
        self._model = model
        args = (self.path, self.width, self.height, self.fps, self.camera)
        if not self.background:
            try:
                self._enc = Encoder(model, *args)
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
            self._poll()
            if self._final is not None:  # the worker has stopped: close() reports why
                return
            self._backlog.append((t, data.qpos.copy(), tuple(text), snap))
            self._feed()
        self._sent += 1

    def _poll(self) -> None:
        """Read the worker's messages without waiting (progress; its final report)."""
        while self._final is None:
            try:
                r = self._results.get_nowait()
            except queue.Empty:
                return
            if "progress" in r:
                self._rendered = int(r["progress"])
            elif "ready" not in r:
                self._final = r

    def _feed(self) -> None:
        """Move frames from the backlog to the worker while fewer than IN_FLIGHT wait there."""
        while self._backlog and self._queued - self._rendered < IN_FLIGHT:
            self._frames.put(self._backlog.popleft())
            self._queued += 1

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
        rendered while waiting. A backlog of at least :data:`SPLIT_MIN` frames is rendered
        by the worker and this process, half each, and joined.

        Raises:
            KeyboardInterrupt: a signal arrived while waiting; the MP4 is closed first
                (with the frames rendered within :data:`ABORT_BUDGET_S`).
        """
        if self._closed:
            return
        self._closed = True
        t0 = time.perf_counter()
        if self._enc is not None:
            enc, self._enc = self._enc, None
            try:
                self.error = enc.close()
            finally:  # (a signal in the renderer's teardown: the MP4 is closed by then)
                self.n_frames, self.render_s = enc.n_frames, enc.render_s
                self.snapshot_files = enc.snapshots
        elif self._proc is not None:
            self._finish_worker(abort, progress)
        self.wait_s = time.perf_counter() - t0

    def _finish_worker(self, abort: bool, progress: bool) -> None:
        bar = None
        if progress and not abort:
            from tqdm import tqdm

            bar = tqdm(total=self._sent, unit="frame", mininterval=1.0, desc="video")
        interrupted = False
        tail: Encoder | None = None
        tail_path = ""
        if abort:
            self._stop.set()
            self._backlog.clear()  # never rendered: an abort keeps what the worker has
        else:
            self._poll()
            pending = len(self._backlog) + self._queued - self._rendered
            if self._final is None and len(self._backlog) >= SPLIT_MIN:
                # The worker renders up to half the backlog, this process the rest.
                head = self._queued + max(0, pending // 2 - (self._queued - self._rendered))
                d, name = os.path.split(os.path.abspath(self.path))
                tail_path = os.path.join(d, f".{name}.tail.mp4")
                try:
                    try:
                        tail = Encoder(self._model, tail_path, self.width, self.height, self.fps, self.camera)
                    except Exception:  # noqa: BLE001 - no second renderer: the worker renders it all
                        tail = None
                    if tail is not None:
                        self._render_tail(head, tail, bar)
                except KeyboardInterrupt:  # keep what the worker renders within its budget
                    interrupted = True
                    self._stop.set()
                    self._backlog.clear()
        final, stopped = self._drain(bar, ended=tail is not None)
        interrupted = interrupted or stopped
        if bar is not None:
            bar.update(max(0, int(final.get("n_frames", 0)) + (tail.n_frames if tail else 0) - bar.n))
            bar.close()
        self._proc.join(timeout=10)
        self.error = final.get("error") if final else "the rendering process died"
        self.n_frames = int(final.get("n_frames", 0))
        self.render_s = float(final.get("render_s", 0.0))
        self.snapshot_files = list(final.get("snapshots", []))
        if tail is not None:
            try:
                tail_error = tail.close()
            except KeyboardInterrupt:  # its frames are dropped; the worker's part stays
                interrupted, tail_error = True, None
            if not interrupted and self.error is None and tail_error is None and tail.n_frames:
                joined = False
                try:
                    self.error = concat_mp4(self.path, tail_path, self.path + ".joined.mp4")
                    joined = self.error is None
                except KeyboardInterrupt:  # the worker's part stays the video
                    interrupted = True
                if joined:
                    os.replace(self.path + ".joined.mp4", self.path)
                    self.n_frames += tail.n_frames
                    self.render_s += tail.render_s
                    self.snapshot_files += tail.snapshots
            elif tail_error is not None and self.error is None:
                self.error = tail_error
        for f in (tail_path, self.path + ".joined.mp4"):
            if f and os.path.exists(f):
                os.remove(f)
        # Frames the worker did not take (an abort) are dropped: without this the
        # queue's feeder thread would block the exit trying to flush them.
        self._frames.cancel_join_thread()
        self._frames.close()
        self._results.close()
        self._proc = None
        if interrupted:
            raise KeyboardInterrupt

    def _end_queue(self) -> None:
        """Give the worker the rest of the backlog and the end mark."""
        while self._backlog:
            self._frames.put(self._backlog.popleft())
            self._queued += 1
        self._frames.put(None)

    def _render_tail(self, head: int, tail: Encoder, bar: Any) -> None:
        """Give the worker the frames up to number ``head``; render the rest here."""
        to_worker = deque(self._backlog.popleft() for _ in range(head - self._queued))
        rest, self._backlog = self._backlog, to_worker
        self._end_queue()
        for msg in rest:
            tail.frame(*msg)
            self._poll()
            if bar is not None:
                bar.update(self._rendered + tail.n_frames - bar.n)

    def _drain(self, bar: Any, ended: bool) -> tuple[dict[str, Any], bool]:
        """Wait for the worker's final report (sending the backlog and the end mark
        unless ``ended``). Returns it (empty if the worker died) and whether a signal
        arrived."""
        interrupted = False
        if not ended:
            self._end_queue()
        while self._final is None and (self._proc.is_alive() or not self._results.empty()):
            try:
                self._poll()
                if self._final is None:
                    time.sleep(0.02)
                if bar is not None:
                    bar.update(max(0, self._rendered - bar.n))
            except KeyboardInterrupt:  # finish what is rendered, then pass it on
                interrupted = True
                self._stop.set()
        return self._final or {}, interrupted
