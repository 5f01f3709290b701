"""What every scenario shares: its result, the output files, checkpoints and timing.

A scenario module exposes ``run(cfg, *, out=None, video=False, progress=False)``, which
simulates one :class:`~octarm_mj.scenarios.config.EpisodeConfig` and returns a
:class:`ScenarioResult`, and ``summary_lines(metrics, out)``, the lines the command line
prints. :func:`run_episode` runs any registered scenario by its configuration's name.
"""

from __future__ import annotations

import glob
import os
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from octarm_mj.control.controller import Gains, TaskSpaceController
from octarm_mj.plant.mujoco.mjcf import TIMESTEP
from octarm_mj.scenarios import get, info
from octarm_mj.scenarios.config import EpisodeConfig, save_config
from octarm_mj.util import outputs
from octarm_mj.util.outputs import atomic_path, write_json

__all__ = [
    "ScenarioResult",
    "Timing",
    "checkpointer",
    "gains_of",
    "follow_path",
    "gains_name",
    "infeasible_result",
    "path_controller",
    "run_episode",
    "timing",
    "write_metrics",
]


@dataclass
class ScenarioResult:
    """One finished episode.

    Attributes:
        metrics: everything measured (JSON-serializable; ``status``, ``reason`` and
            ``success`` always present).
        log: the time series (:class:`~octarm_mj.plant.analytic.SimLog` or
            :class:`~octarm_mj.plant.mujoco.loop.MjLog`); None if nothing was simulated.
        model_xml: the exact MJCF of a MuJoCo run (None on the analytic plant).
        figures: ``f(out) -> [paths]`` writing the scenario's figures.
    """

    metrics: dict[str, Any]
    log: Any
    model_xml: str | None = None
    figures: Callable[[str], list[str]] | None = field(default=None, repr=False)

    def write(self, out: str) -> list[str]:
        """metrics.json, log.npz, model.xml (MuJoCo) and the figures into ``out``."""
        os.makedirs(out, exist_ok=True)
        if self.log is None:  # nothing was simulated
            return [write_metrics(out, self.metrics)]
        path = os.path.join(out, "log.npz")
        # The log is compressed in a thread (zlib releases the GIL) while the figures plot;
        # each file appears whole (atomic_path), and metrics.json last: a reader never sees
        # a finished run's metrics beside a missing or partial log.
        errors: list[BaseException] = []

        def save(log: Any = self.log) -> None:
            try:
                with atomic_path(path) as tmp:
                    log.save(tmp)
            except BaseException as exc:  # noqa: BLE001 - re-raised below
                errors.append(exc)

        saver = threading.Thread(target=save, name="log.npz")
        saver.start()
        try:
            files = self._write_rest(out)
        finally:
            saver.join()
        if errors:
            raise errors[0]
        _remove_chunks(out)  # the whole log replaces the checkpoints
        return [write_metrics(out, self.metrics), path, *files]

    def _write_rest(self, out: str) -> list[str]:
        assert self.log is not None
        files: list[str] = []
        if self.model_xml is not None:
            path = os.path.join(out, "model.xml")
            with atomic_path(path) as tmp, open(tmp, "w") as f:
                f.write(self.model_xml)
            files.append(path)
        if self.figures is not None and len(self.log.t) > 2 and self.metrics.get("status") != "interrupted":
            try:
                files += self.figures(out)
            except KeyboardInterrupt:  # the run's data is written; only the figures are cut short
                self.metrics.update(status="interrupted", reason="interrupted", success=False)
                self.metrics["message"] = "interrupted while plotting"
                write_metrics(out, self.metrics)
        return files


def write_metrics(out: str, metrics: dict[str, Any]) -> str:
    """``out/metrics.json`` (non-finite floats as JSON ``NaN``); returns its path."""
    path = os.path.join(out, "metrics.json")
    write_json(path, metrics)
    return path


@dataclass(frozen=True)
class Timing:
    """control_dt [s], MuJoCo timestep [s] (min(1 ms, control period)), delay [steps]."""

    control_dt: float
    timestep: float
    delay_steps: int


def timing(cfg: EpisodeConfig) -> Timing:
    cdt = 1.0 / cfg.timing.control_hz
    return Timing(cdt, min(TIMESTEP, cdt), int(round(cfg.timing.actuator_delay_s / cdt)))


def gains_of(cfg: EpisodeConfig, default: Gains) -> Gains:
    """The configuration's gains, each unset one taken from the scenario's ``default``."""
    kp = cfg.controller.kp if cfg.controller.kp is not None else default.kp[0]
    kv = cfg.controller.kv if cfg.controller.kv is not None else default.kv[0]
    kn = cfg.controller.kn if cfg.controller.kn is not None else default.kn[0]
    return Gains(kp=(kp,) * 3, kv=(kv,) * 3, kn=(kn,) * 6)


def path_controller(
    cfg: EpisodeConfig,
    gains: Gains,
    path: Any,
    *,
    mass_prior: float | tuple,
    posture_gain: float,
    adaptation: Any = None,
) -> TaskSpaceController:
    """The controller of ``cfg`` following a configuration path (its tip image as the
    task, the path itself as the weighted null-space sub-task with ``posture_gain``
    [1/s]), with the episode's observer and identification (``adaptation``: other
    :class:`~octarm_mj.control.adaptation.AdaptationGains` than the episode's); with the
    identification on, its model's masses scaled by ``mass_prior`` [-]. A running one is
    moved onto another path by :func:`follow_path`."""
    if adaptation is None:
        adaptation = cfg.adaptation_gains()
    model_p = cfg.model_params()
    if adaptation is not None and mass_prior != 1.0:
        model_p = model_p.scaled(mass=mass_prior)
    return TaskSpaceController(
        model_p,
        gains,
        path,
        _path_subtask(path, posture_gain),
        observer=cfg.observer(),
        adaptation=adaptation,
    )


def _path_subtask(path: Any, posture_gain: float) -> Any:
    from octarm_mj.control.subtasks import WeightedSubtask

    return WeightedSubtask(path, 3.0, path, gain=posture_gain)


def follow_path(ctrl: TaskSpaceController, path: Any, *, posture_gain: float) -> None:
    """Set a :func:`path_controller`'s path: its tip image as the task and the path as
    the weighted sub-task, as that function builds them."""
    ctrl.trajectory = path
    ctrl.subtask = _path_subtask(path, posture_gain)


def gains_name(g: Gains) -> str:
    return f"Kp={g.kp[0]:g}, Kv={g.kv[0]:g}, K_N={g.kn[0]:g}"


CHUNK = "log.part{:05d}.npz"  # a checkpoint's new rows
CHUNK_GLOB = "log.part*.npz"


def checkpointer(out: str | None) -> Callable[[Any], None] | None:
    """Append the rows logged since the last checkpoint to ``out`` as one chunk file
    (uncompressed; O(new rows) per checkpoint) and write a "running" metrics.json.

    A killed run leaves the chunks (read them with :func:`load_partial_log`); a run
    that ends writes ``log.npz`` whole and removes them.
    """
    if not out:
        return None
    done = {"rows": 0, "chunks": 0}

    def write(log: Any) -> None:
        n0, n1 = done["rows"], len(log.t)
        if n1 > n0:
            arrays: dict[str, Any] = {
                k: v[n0:n1] for k, v in log.__dict__.items() if isinstance(v, np.ndarray)
            }
            arrays["time"] = log.t[n0:n1]
            with atomic_path(os.path.join(out, CHUNK.format(done["chunks"]))) as tmp, open(tmp, "wb") as f:
                np.savez(f, **arrays)
            done["rows"], done["chunks"] = n1, done["chunks"] + 1
        write_json(
            os.path.join(out, "metrics.json"),
            {
                "status": "running",
                "simulated_s": float(log.t[-1]) if len(log.t) else 0.0,
                "partial_log": f"{CHUNK_GLOB} (octarm_mj.scenarios.base.load_partial_log)",
            },
        )

    return write


def load_partial_log(out: str) -> dict[str, np.ndarray]:
    """The rows a killed run's checkpoints left in ``out``, joined in order (name -> array)."""
    parts = sorted(glob.glob(os.path.join(out, CHUNK_GLOB)))
    if not parts:
        raise FileNotFoundError(f"no checkpoint chunks ({CHUNK_GLOB}) in {out!r}")
    loaded = [np.load(p) for p in parts]
    return {k: np.concatenate([d[k] for d in loaded]) for k in loaded[0].files}


def _remove_chunks(out: str) -> None:
    for p in glob.glob(os.path.join(out, CHUNK_GLOB)):
        os.remove(p)


def duration_of(cfg: EpisodeConfig) -> float | None:
    """The configuration's simulated time [s], or the scenario's default."""
    return cfg.timing.duration if cfg.timing.duration is not None else info(cfg.scenario).default_duration


def prepare_out(out: str, *, config_path: str | None = None) -> list[str]:
    """Make ``out`` ready for a run and lock it for this process
    (:func:`octarm_mj.util.outputs.begin`; release it with
    :func:`~octarm_mj.util.outputs.finish`); returns the files of the folder's earlier run
    it removed (exactly the files that run wrote; nothing else in the folder is touched).

    Raises ValueError (one line) for an empty name, a folder that cannot be created or
    written, one that holds the configuration being replayed, or one another live run
    is writing into.
    """
    if not out:
        raise ValueError("--out must name a folder, got ''")
    if config_path and os.path.dirname(os.path.abspath(config_path)) == os.path.abspath(out):
        raise ValueError(
            f"--out {out!r} holds the configuration being replayed ({config_path}); choose another --out"
        )
    try:
        return outputs.begin(out)  # (creates the folder and its lock: it must be writable)
    except OSError as exc:
        raise ValueError(f"cannot write the output folder {out!r}: {exc.strerror or exc}") from None


def run_episode(
    cfg: EpisodeConfig | dict[str, Any],
    *,
    out: str | None = None,
    video: bool = False,
    progress: bool = False,
) -> dict[str, Any]:
    """Run one episode; returns its metrics (and writes its outputs to ``out`` if given).

    ``out`` receives ``config.toml`` (the configuration, for a replay) before the run and
    the scenario's outputs after it. Never raises for a failed or diverged episode: the
    metrics say why (``reason``).
    """
    if isinstance(cfg, dict):
        cfg = EpisodeConfig.from_dict(cfg)
    if not out:
        return get(cfg.scenario).run(cfg, out=None, video=video, progress=progress).metrics
    mine = not outputs.holds(out)  # (the command line locks the folder itself)
    if mine:
        outputs.begin(out)
    try:
        save_config(cfg, os.path.join(out, "config.toml"))
        res = get(cfg.scenario).run(cfg, out=out, video=video, progress=progress)
        res.write(out)
    finally:
        if mine:
            outputs.finish(out)
    return res.metrics


def infeasible_result(cfg: EpisodeConfig, exc: Any) -> ScenarioResult:
    """The result of a placement the planner rejected (nothing simulated); ``exc`` an
    :class:`~octarm_mj.planning.planner.InfeasiblePlacement`."""
    m = {
        "scenario": cfg.scenario,
        "status": "infeasible",
        "message": str(exc),
        "success": False,
        "reason": f"infeasible placement: {exc.reason}",
        "ran_to_end": False,
        "criteria": {},
        "seed": cfg.seed,
        "object": [cfg.object.x, cfg.object.y, cfg.object.radius],
    }
    return ScenarioResult(m, None)
