"""Scenario ``tip``: the paper's phase 1 (eq. (25)) on the MuJoCo arm.

The controller's model is the configuration's (``cfg.model_params()``), the plant the
N-segment MuJoCo arm built from ``cfg.plant.arm``; the start is the paper scenario's (the
least-squares posture of x_d(0) with the curvatures offset by ``Q0_OFFSET``).
"""

from __future__ import annotations

from typing import Any

import mujoco

from octarm_mj.control.controller import Gains, TaskSpaceController
from octarm_mj.control.subtasks import WeightedSubtask
from octarm_mj.control.trajectory import PaperPath
from octarm_mj.plant.mujoco.hardware import qpos_from_q
from octarm_mj.plant.mujoco.loop import MjLog, run_mujoco
from octarm_mj.plant.mujoco.mjcf import build_mjcf
from octarm_mj.scenarios.base import ScenarioResult, checkpointer, duration_of, gains_name, gains_of, timing
from octarm_mj.scenarios.config import EpisodeConfig
from octarm_mj.scenarios.metrics import adaptation_metrics, fmt_mm, record_adaptation, tip_metrics
from octarm_mj.scenarios.paper import Q0_OFFSET, nominal_posture

__all__ = ["DEFAULT_GAINS", "run", "run_tip", "summary_lines"]

DEFAULT_GAINS = Gains()
POSTURE_GAIN = 1.0  # [1/s] null-space posture gain with the paper's law
ADAPTIVE_POSTURE_GAIN = 30.0  # [1/s] with the stiffness identification (null space held while it converges)


def run_tip(
    cfg: EpisodeConfig, *, progress: bool = False, on_checkpoint: Any = None
) -> tuple[MjLog, str, mujoco.MjModel, TaskSpaceController]:
    """Simulate ``cfg`` (scenario "tip"); returns the log, the MJCF, the model, the controller."""
    p = cfg.plant.arm
    tm = timing(cfg)
    adaptation = cfg.adaptation_gains()
    xml = build_mjcf(
        p, cfg.plant.segments, "arm", timestep=tm.timestep, limit_timeconst=cfg.plant.joint_limit_timeconst
    )
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    qn = nominal_posture(p, PaperPath()(0.0)[0])
    data.qpos[:] = qpos_from_q(model, qn + Q0_OFFSET)
    mujoco.mj_forward(model, data)
    ctrl = TaskSpaceController(
        cfg.model_params(),
        gains_of(cfg, DEFAULT_GAINS),
        PaperPath(),
        WeightedSubtask(
            PaperPath(), 3.0, qn, gain=POSTURE_GAIN if adaptation is None else ADAPTIVE_POSTURE_GAIN
        ),
        observer=cfg.observer(),
        adaptation=adaptation,
    )
    duration = duration_of(cfg)
    assert duration is not None
    log = run_mujoco(
        model,
        data,
        ctrl,
        duration=duration,
        snr_db=cfg.noise.snr_db,
        seed=cfg.seed,
        progress=progress,
        control_dt=tm.control_dt,
        delay_steps=tm.delay_steps,
        on_checkpoint=on_checkpoint,
    )
    record_adaptation(log, ctrl)
    return log, xml, model, ctrl


def run(
    cfg: EpisodeConfig, *, out: str | None = None, video: bool = False, progress: bool = False
) -> ScenarioResult:
    """The registry's entry: simulate ``cfg`` and measure it (``video`` unused)."""
    log, xml, _, _ = run_tip(cfg, progress=progress, on_checkpoint=checkpointer(out))
    m = tip_metrics(
        log,
        gains_name=gains_name(gains_of(cfg, DEFAULT_GAINS)),
        seed=cfg.seed,
        segments=cfg.plant.segments,
        snr_db=cfg.noise.snr_db,
    )
    m.update(adaptation_metrics(cfg, log))

    def figures(o: str) -> list[str]:
        from octarm_mj.render.plots import mujoco_figures

        return mujoco_figures(o, log, "tip", None)

    return ScenarioResult(m, log, model_xml=xml, figures=figures)


def summary_lines(m: dict[str, Any], out: str) -> list[str]:
    """What the command line prints after a tip run."""
    return [
        f"  tip RMS error from 5 s: {fmt_mm(m['tip_rms_error_m'], 3)}, max {fmt_mm(m['tip_max_error_m'], 3)}"
    ]
