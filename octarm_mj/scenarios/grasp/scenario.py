"""Scenario ``grasp`` (the main job): approach a cylinder, wrap it on contact, hold it.

1. *Approach* (phase 0): the arm starts clear of the cylinder, swung to the right of it;
   under tip control (u = 3) it follows a minimum-jerk path in configuration space
   (tracked as its tip image) toward, and a little past, the configuration at which the
   proximal part of the tip section (u ~ 2.1) touches the cylinder (:mod:`.design`).
2. *Contact* (event): the first arm-cylinder contact MuJoCo reports ends the approach
   (``switch_at`` replaces the event by the paper's timed switch).
3. *Wrap* (phase 1, the paper's grasping mode, structure and gains unchanged): the task
   point moves to u_c and holds its pose; the null-space sub-task curls k3
   (:mod:`octarm_mj.scenarios.grasp.events`).
4. *Hold test* (phase 2): pushes on the cylinder in 8 directions
   (:mod:`octarm_mj.scenarios.grasp.hold`); then the same push with the arm's collisions off.
5. *Grip test* (phase 3, ``cfg.grip_test``): a ramped push in each of 8 directions
   until the cylinder slips 1 cm: the grip's strength beyond the table's friction.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from types import SimpleNamespace
from typing import Any

import mujoco
import numpy as np

from octarm_mj.control.trajectory import ConfigPath
from octarm_mj.planning.planner import GraspObject, GraspPlan, InfeasiblePlacement, clearance, plan_grasp
from octarm_mj.plant.mujoco.hardware import qpos_from_q
from octarm_mj.plant.mujoco.loop import MjLog, run_mujoco
from octarm_mj.plant.mujoco.mjcf import Cylinder, build_mjcf
from octarm_mj.scenarios.base import (
    ScenarioResult,
    checkpointer,
    gains_of,
    infeasible_result,
    path_controller,
    timing,
)
from octarm_mj.scenarios.calibration import calibrate_stiffness
from octarm_mj.scenarios.config import EpisodeConfig
from octarm_mj.scenarios.grasp.design import (
    CALIBRATION_TIMES,
    GRASP_GAINS,
    GraspTuning,
    design_grasp,
    planned_tuning,
)
from octarm_mj.scenarios.grasp.events import PHASES, GraspEvents
from octarm_mj.scenarios.grasp.hold import (
    GRIP_MAX_NET,
    GRIP_SETTLE_S,
    N_PUSHES,
    RAMP_RATE,
    hold_duration,
    slide_without_arm,
)
from octarm_mj.scenarios.metrics import (
    adaptation_metrics,
    fmt_mm,
    grasp_metrics,
    limit_line,
    record_adaptation,
    saturation_line,
)

__all__ = ["build_grasp_model", "check", "plan_of", "run", "run_grasp", "summary_lines"]

SNAPSHOTS = (0.0, 2.5, 5.0, 8.0, 12.0)  # [s] video frames also written as PNG


def plan_of(cfg: EpisodeConfig) -> GraspPlan | None:
    """The grasp plan of ``cfg``'s object (None for the demonstration placement).

    Planned on the controller's model. Raises InfeasiblePlacement.
    """
    if cfg.object.x is None or cfg.object.y is None:
        return None
    obj = GraspObject(cfg.object.x, cfg.object.y, cfg.object.radius, cfg.object.mass, cfg.object.friction)
    return plan_grasp(cfg.model_params(), obj)


def check(cfg: EpisodeConfig) -> None:
    """Raise ValueError naming why ``cfg``'s placement cannot be grasped (before simulating):
    the planner's reason, or a cylinder that overlaps the arm's start pose."""
    try:
        plan = plan_of(cfg)
        if plan is None:
            q0, _, cyl = design_grasp(cfg.plant.arm, cfg, GraspTuning())
            gap = float(
                clearance(
                    cfg.plant.arm, q0, SimpleNamespace(x=cyl.pos[0], y=cyl.pos[1], radius=cyl.radius)
                ).min()
            )
            if gap < 0.0:
                raise ValueError(
                    f"the cylinder at ({cyl.pos[0]:.3f}, {cyl.pos[1]:.3f}) m overlaps the arm's start pose "
                    f"by {1e3 * -gap:.0f} mm (cylinder_dx, cylinder_dy move it from its designed place)"
                )
    except InfeasiblePlacement as exc:
        raise ValueError(
            f"the object at ({cfg.object.x:g}, {cfg.object.y:g}) m cannot be grasped: {exc}"
        ) from None


def build_grasp_model(
    cfg: EpisodeConfig,
    tuning: GraspTuning,
    plan: GraspPlan | None = None,
    *,
    goal: tuple[float, float] | None = None,
) -> tuple[str, mujoco.MjModel, Cylinder, Any, Any]:
    """MJCF text, compiled model, cylinder, start configuration and approach end of ``cfg``
    (of its ``plan`` if given, else of the demonstration design)."""
    if plan is None:
        q0, q_end, cyl = design_grasp(cfg.plant.arm, cfg, tuning)
    else:
        assert cfg.object.x is not None and cfg.object.y is not None
        pos = (cfg.object.x + cfg.object.dx, cfg.object.y + cfg.object.dy)
        cyl = Cylinder(pos=pos, radius=cfg.object.radius, mass=cfg.object.mass, friction=cfg.object.friction)
        q0, q_end = np.asarray(plan.q_start), np.asarray(plan.q_end)
    xml = build_mjcf(
        cfg.plant.arm,
        cfg.plant.segments,
        "grasp",
        cylinder=cyl,
        timestep=timing(cfg).timestep,
        goal=goal,
        limit_timeconst=cfg.plant.joint_limit_timeconst,
    )
    return xml, mujoco.MjModel.from_xml_string(xml), cyl, q0, q_end


def default_duration(tuning: GraspTuning, *, grip_test: bool = True) -> float:
    """Simulated time [s] that covers approach, wrap, hold test (and grip test) with margin."""
    grip = N_PUSHES * (GRIP_MAX_NET / RAMP_RATE + GRIP_SETTLE_S + 0.01) if grip_test else 0.0
    return tuning.approach_s + 0.5 + tuning.wrap_s + hold_duration() + grip + 1.0


def run_grasp(
    cfg: EpisodeConfig | None = None,
    *,
    tuning: GraspTuning | None = None,
    progress: bool = False,
    on_frame: Any = None,
    frame_dt: float | None = None,
    on_checkpoint: Any = None,
    plan: GraspPlan | None = None,
    events: Any = None,
    goal: tuple[float, float] | None = None,
) -> tuple[MjLog, GraspEvents, str, mujoco.MjModel]:
    """Run the grasp of ``cfg`` (default: ``EpisodeConfig()``); returns the log, the event
    record, the MJCF text and the model.

    With ``cfg.controller.adaptation`` unset the controller identifies the arm's stiffness online
    (:mod:`octarm_mj.control.adaptation`) and takes its masses as ``tuning.adaptive_mass_prior``
    x its model's; ``adaptation=False`` runs the paper's law as printed. With an object
    (``cfg.object.x``, ``object_y``) the grasp follows ``plan`` (default: planned here).
    ``events(model, params, tuning, cylinder)`` builds the state machine (default: the
    grasp's :class:`GraspEvents`); ``goal`` marks a carry's goal in the scene.
    """
    cfg = cfg if cfg is not None else EpisodeConfig()
    tn = tuning if tuning is not None else GraspTuning()
    if plan is None:
        plan = plan_of(cfg)
    if plan is not None:
        tn = planned_tuning(tn, plan, cfg.model_params(), radius=cfg.object.radius)
    tm = timing(cfg)
    xml, model, cyl, q0, q_end = build_grasp_model(cfg, tn, plan, goal=goal)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    data.qpos[:] = qpos_from_q(model, q0, qpos=data.qpos)
    mujoco.mj_forward(model, data)
    traj = ConfigPath(tuple(q0), tuple(q_end), 0.5, tn.approach_s)
    ctrl = path_controller(
        cfg,
        gains_of(cfg, GRASP_GAINS),
        traj,
        mass_prior=tn.adaptive_mass_prior,
        posture_gain=tn.approach_posture_gain,
    )
    if events is None:
        ev = GraspEvents(
            model, cfg.plant.arm, tn, cyl, switch_at=cfg.timing.switch_at, grip_test=cfg.grip_test
        )
    else:
        ev = events(model, cfg.plant.arm, tn, cyl)
    cal = _calibrate(cfg, tn, ctrl, q0)
    log = run_mujoco(
        model,
        data,
        ctrl,
        duration=cfg.timing.duration
        if cfg.timing.duration is not None
        else getattr(ev, "duration", None) or default_duration(tn, grip_test=cfg.grip_test),
        control_dt=tm.control_dt,
        delay_steps=tm.delay_steps,
        on_checkpoint=on_checkpoint,
        snr_db=cfg.noise.snr_db,
        seed=cfg.seed,
        on_step=ev,
        on_frame=on_frame,
        frame_dt=frame_dt,
        progress=progress,
        stop=lambda: "finished" if ev.done else None,
    )
    log.extra["n_singular"] = ctrl.n_singular
    if cal is not None:
        log.extra.update(calibration=cal.as_dict(), calibration_wall_s=cal.wall_s)
    record_adaptation(log, ctrl)
    return log, ev, xml, model


def _calibrate(cfg: EpisodeConfig, tn: GraspTuning, ctrl: Any, q0: np.ndarray) -> Any:
    """The stiffness calibration on a free move through the touch to the start, where the
    tuning asks for one and the controller identifies (its result starts the
    identification), or None."""
    if not (tn.calibrate and ctrl.adaptation is not None):
        return None
    cal = calibrate_stiffness(
        cfg,
        q0,
        gains=ctrl.gains,
        mass_prior=tn.adaptive_mass_prior,
        posture_gain=tn.approach_posture_gain,
        via=np.asarray(tn.q_touch, float),
        **CALIBRATION_TIMES,
    )
    if cal.status == "ok":
        ctrl.adaptation.start_from(cal.rho)
    return cal


def run_recorded(
    cfg: EpisodeConfig,
    *,
    out: str | None,
    video: bool,
    progress: bool,
    plan: GraspPlan | None,
    name: str,
    phases: tuple[str, ...],
    snapshots: tuple[float, ...],
    events: Any = None,
    goal: tuple[float, float] | None = None,
) -> tuple[MjLog, Any, str, Callable[[], dict[str, Any]]]:
    """:func:`run_grasp` with checkpoints into ``out`` and, with ``video``, ``out/NAME.mp4``
    (phases in the overlay, PNG snapshots, rendered in a second process); returns the log,
    the events, the MJCF and a function that waits for the video (call it after any other
    post-run work, which then overlaps the rendering) and returns its metrics
    (``video_s``: rendering time [s], ``video_wait_s``: how long the run waited for it
    [s], ``video_frames``, ``video_error``: one line or None)."""
    rec = None
    if video and out:
        from octarm_mj.render.video import VideoRecorder

        rec = VideoRecorder(os.path.join(out, f"{name}.mp4"), snapshots=snapshots)
    log, ev, xml, _ = run_grasp(
        cfg,
        progress=progress,
        on_frame=None if rec is None else rec.frame_hook(phases),
        frame_dt=None if rec is None else 1.0 / rec.fps,
        on_checkpoint=checkpointer(out),
        plan=plan,
        events=events,
        goal=goal,
    )

    def finish_video() -> dict[str, Any]:
        if rec is None:
            return {}
        try:
            rec.close(abort=log.status == "interrupted", progress=progress)
        except KeyboardInterrupt:
            log.status, log.message = "interrupted", "interrupted while the video was finishing"
        return {
            "video_s": rec.render_s,
            "video_wait_s": rec.wait_s,
            "video_frames": rec.n_frames,
            "video_error": rec.error,
        }

    return log, ev, xml, finish_video


def run(
    cfg: EpisodeConfig, *, out: str | None = None, video: bool = False, progress: bool = False
) -> ScenarioResult:
    """The registry's entry: the grasp of ``cfg``, its slide-without-arm check, its metrics;
    with ``video`` and ``out``, ``out/grasp.mp4`` and PNG snapshots."""
    t0 = time.perf_counter()
    try:
        plan = plan_of(cfg)
    except InfeasiblePlacement as exc:
        return infeasible_result(cfg, exc)
    log, ev, xml, finish_video = run_recorded(
        cfg,
        out=out,
        video=video,
        progress=progress,
        plan=plan,
        name="grasp",
        phases=PHASES,
        snapshots=SNAPSHOTS,
    )
    slide = float("nan")
    if log.status != "interrupted":
        try:
            slide = slide_without_arm(xml, ev.force)
        except KeyboardInterrupt:
            log.status, log.message = "interrupted", "interrupted after the simulation"
    video_info = finish_video()
    m = grasp_metrics(
        log, ev, seed=cfg.seed, segments=cfg.plant.segments, snr_db=cfg.noise.snr_db, slide_m=slide
    )
    return finish(
        m, cfg, log, ev, xml, plan, name="grasp", video_info=video_info, t0=t0, out=out, video=video
    )


def finish(
    m: dict[str, Any],
    cfg: EpisodeConfig,
    log: MjLog,
    ev: Any,
    xml: str,
    plan: GraspPlan | None,
    *,
    name: str,
    video_info: dict[str, Any],
    t0: float,
    out: str | None,
    video: bool,
) -> ScenarioResult:
    """The metrics every grasp-like run adds (timing without the rendering, the
    identification, the plan, the video) and its result with its figures."""
    m["wall_s"] = max(log.wall_s, 1e-9)
    m["realtime_factor"] = m["duration_s"] / m["wall_s"]
    m["physics_wall_s"] = log.physics_s  # of wall_s, the time in mj_step
    m["wall_over_physics"] = m["wall_s"] / log.physics_s if log.physics_s > 0 else float("nan")
    m["video_s"] = 0.0
    m.update(video_info)
    m["total_wall_s"] = time.perf_counter() - t0
    m.update(adaptation_metrics(cfg, log))
    m.update({k: log.extra.get(k) for k in ("calibration", "calibration_wall_s")})
    m["plan"] = plan.as_dict() if plan is not None else None
    if video and out and not m.get("video_error"):
        m["video"] = os.path.join(out, f"{name}.mp4")

    def figures(o: str) -> list[str]:
        from octarm_mj.render.plots import mujoco_figures

        return mujoco_figures(o, log, name, ev.contact_time, ev.contact_force)

    return ScenarioResult(m, log, model_xml=xml, figures=figures)


def summary_lines(m: dict[str, Any], out: str) -> list[str]:
    """What the command line prints after a grasp."""
    if m.get("plan"):
        pl = m["plan"]
        side = "left" if pl["side"] > 0 else "right"
        lines0 = [
            f"  plan ({pl['plan_ms']:.0f} ms): wrap on the arm's {side} at u = {pl['u_touch']:.2f}, "
            f"k3 set point {pl['k_wrap']:.1f} 1/m"
        ]
    else:
        lines0 = []
    if cal := m.get("calibration"):
        est = ", ".join(f"{x:.2f}" for x in cal["bending"])
        lines0.append(
            f"  calibration ({cal['sim_s']:.0f} s free move to the start): EI estimate {est} x the model"
        )
    if m.get("status") == "infeasible":
        return lines0
    if m.get("contact_time_s") is None:
        return [*lines0, "  no contact with the cylinder"]
    lines = [*lines0, f"  contact at t = {m['contact_time_s']:.3f} s, u_c = {m['contact_u']:.3f}"]
    if m.get("wrap_angle_deg") is not None:
        lines.append(
            f"  wrap {m['wrap_angle_deg']:.0f} deg (largest gap inside it "
            f"{m['wrap_inner_gap_deg']:.0f} deg); "
            f"penetration {fmt_mm(m['max_penetration_m'])}"
        )
    if m.get("hold_test_max_displacement_m") is not None:
        lines.append(
            f"  hold test: moved {fmt_mm(m['hold_test_max_displacement_m'])} under "
            f"{m['hold_test_force_N']:.2f} N ({m['hold_test_arm_force_N']:.2f} N beyond the table's "
            f"friction; without the arm it slides {fmt_mm(m['slide_without_arm_m'], 0)})"
        )
    if m.get("grip_net_force_N") is not None:
        g = m["grip_net_force_N"]
        ge = ">= " if all(m["grip_capped"]) else ""
        lines.append(
            f"  grip test: holds {ge}{m['grip_min_net_force_N']:.2f} N beyond friction in every direction "
            f"(per direction {', '.join(f'{x:.2f}' for x in g)} N)"
        )
    return [*lines, *limit_line(m), *saturation_line(m)]
