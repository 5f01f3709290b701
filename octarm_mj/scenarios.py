"""Scenarios on the MuJoCo plant: ``tip`` (the paper's phase 1) and ``grasp`` (the main job).

``grasp``, step by step:

1. *Approach* (phase 1): the arm starts clear of the cylinder, swung to the right of it;
   under tip control (u = 3) its tip follows a minimum-jerk path toward, and a little
   past, the pose at which the proximal part of the tip section (u ~ 2.1) would touch
   the cylinder on its right side.
2. *Contact* (event): the first arm-cylinder contact that MuJoCo reports ends the approach
   (``--switch-at`` replaces the event by the paper's timed switch). Its material
   coordinate u_c is that of the nearest backbone point to the contact.
3. *Wrap* (phase 2, the paper's grasping mode, structure and gains unchanged): the task
   point moves to u_c and holds the pose it had at contact; the null-space sub-task
   :class:`~octarm_mj.trajectory.CurlSubtask` raises k3 (and lengthens s3 a little) toward
   a curvature slightly tighter than the cylinder's (a squeeze), while s1, s2 are held.
4. *Hold test* (phase 3): a horizontal force on the cylinder, larger than the table's
   friction alone resists (``HOLD_FORCE_FACTOR`` mu m g), for ``PUSH_S`` in each of 8
   directions; the cylinder's largest displacement is measured. A second run with the
   arm's collisions disabled shows that the same force slides the cylinder away.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass
from typing import Any

import mujoco
import numpy as np

from .adaptation import AdaptationGains
from .controller import Gains, TaskSpaceController
from .hardware import arm_index, estimate, material_pose, qpos_from_q
from .kinematics import pose
from .mjcf import DEFAULT_SEGMENTS, TIMESTEP, Cylinder, build_mjcf, collision_radius
from .mjsim import MjLog, run_mujoco
from .observer import ObserverGains
from .paper import Q0_OFFSET, error_stats, nominal_posture
from .params import ArmParams
from .trajectory import ConfigPath, CurlSubtask, HoldPose, PaperPath, WeightedSubtask

__all__ = [
    "GraspConfig",
    "GraspEvents",
    "design_grasp",
    "run_grasp",
    "run_tip",
    "wrap_angle_deg",
    "run_config",
]

PHASES = ("approach", "wrap", "hold test", "done")
HOLD_FORCE_FACTOR = 1.25
PUSH_S = 0.6  # [s] push duration per direction
SETTLE_S = 0.3  # [s] pause between pushes
TIP_POSTURE_GAIN = 1.0  # [1/s] null-space posture gain of the tip scenario (paper's law)
TIP_ADAPTIVE_POSTURE_GAIN = 30.0  # [1/s] the same with the stiffness identification on
GRASP_ADAPTATION = AdaptationGains()  # the grasp's default: stiffness identified online


@dataclass(frozen=True)
class GraspConfig:
    """Geometry and timing of the default grasp.

    Attributes:
        cylinder_radius: [m]; chosen so that the tip section's curvature limit (20 1/m)
            allows a tight wrap: backbone radius R + r_arm ~ 0.057 m -> k ~ 17.5 1/m.
        u_touch: material coordinate planned to touch first.
        q_touch: (6,) configuration at which u_touch touches the cylinder.
        swing: curvature offset of the start configuration (clear of the cylinder) [1/m].
        approach_s: duration of the approach path [s]. overshoot: extra swing past the
            touching configuration (guarantees contact) [1/m].
        wrap_s: time allowed for the wrap before the hold test [s].
        squeeze: target k3 as a multiple of the cylinder-hugging curvature.
        curl_gain, curl_max_rate, curl_ramp: the curl sub-task's position gain [1/s], rate
            clip [1/(m s)] and set-point ramp [1/(m s)] (see CurlSubtask).
        hold_gain: once wrapped, posture gain [1/s] holding s1, s2, s3, k1, k2 (0 = off).
        approach_posture_gain: gain [1/s] of the approach's configuration-path sub-task
            (30: with K_N = 10 a null-space stiffness of 300 1/s^2, which holds the null
            space while the stiffness estimate converges; 2 was enough only for an exact
            model).
        wrap_hold_gains: gains [1/s] holding s1, s2, s3 during the wrap.
        kp, kv, kn: controller gains, the same in every phase: Kp = 400 with Kv = 20
            (damping ratio 0.5: Kv above ~20 destabilizes the 1 kHz loop on MuJoCo, and
            the grip's stiffness grows with Kp), K_N = 10.
        adapt_in_contact: sections whose bending-stiffness estimate keeps adapting after
            contact (with :mod:`octarm_mj.adaptation` on); every other estimate freezes at
            contact, where contact forces read as stiffness. Adapting the bending ones in
            contact turns the cylinder's resistance into a larger bending feed-forward (a
            squeeze bounded by the estimate's upper bound); freezing the axial ones keeps
            the contact's axial loads from over-stretching the sections.
        adaptive_mass_prior: with the stiffness identification on, the controller scales
            its model's masses by this factor [-]. Masses are not identified, and a model
            that over-estimates them scales every gain of eq. (10) up towards the limit the
            MuJoCo arm's fast modes set; 0.85 keeps a +20 % mass error at x1.02.
    """

    cylinder_radius: float = 0.035
    cylinder_mass: float = 0.10
    cylinder_dx: float = 0.0
    cylinder_dy: float = 0.0
    friction: float = 0.5
    u_touch: float = 2.1
    q_touch: tuple = (0.30, 0.28, 0.26, 1.2, 1.0, 0.0)
    swing: tuple = (-0.7, 0.0, 0.0)
    approach_s: float = 3.0
    overshoot: float = 0.25
    wrap_s: float = 6.0
    squeeze: float = 1.15
    curl_gain: float = 20.0
    curl_max_rate: float = 40.0
    curl_ramp: float = 4.0
    hold_gain: float = 10.0
    approach_posture_gain: float = 30.0
    wrap_hold_gains: tuple = (3.0, 3.0, 10.0)
    kp: float = 400.0
    kv: float = 20.0
    kn: float = 10.0
    adapt_in_contact: tuple = (0, 1, 2)
    adaptive_mass_prior: float = 0.85


def design_grasp(params: ArmParams, cfg: GraspConfig) -> tuple[np.ndarray, np.ndarray, Cylinder]:
    """Start configuration, end of the approach path and the cylinder of the grasp.

    The cylinder is placed so that it touches the backbone at u_touch of q_touch on the
    +Z (left, positive-curvature) side: centre = p(u) + (R + r_arm(u)) n, n the left normal.
    """
    qt = np.array(cfg.q_touch, float)
    x = pose(qt, cfg.u_touch)
    n = np.array([-math.sin(x[2]), math.cos(x[2])])
    r_arm = _arm_radius(params, cfg.u_touch)
    c = x[:2] + (cfg.cylinder_radius + r_arm + 0.002) * n + np.array([cfg.cylinder_dx, cfg.cylinder_dy])
    cyl = Cylinder(pos=tuple(c), radius=cfg.cylinder_radius, mass=cfg.cylinder_mass, friction=cfg.friction)
    q0 = qt.copy()
    q0[3:] += np.asarray(cfg.swing)
    q_end = qt.copy()
    q_end[3] += cfg.overshoot
    return q0, q_end, cyl


def _arm_radius(p: ArmParams, u: float) -> float:
    """Collision radius of the arm at material coordinate u (rest geometry, as in mjcf)."""
    sec = min(int(u), 2)
    return collision_radius(p, sum(p.rest_length[:sec]) + (u - sec) * p.rest_length[sec])


def _contact_filter(model: mujoco.MjModel) -> tuple[int, np.ndarray]:
    """Id of the cylinder's side geom and a (ngeom,) mask of the arm's collision geoms."""
    cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "cylinder_grip")
    mask = np.zeros(model.ngeom, dtype=bool)
    mask[arm_index(model).arm_geoms] = True
    return cid, mask


def _contact_arrays(data: mujoco.MjData, filt: tuple[int, np.ndarray]):
    """Arm-cylinder contacts: indices into data.contact, arm geom ids, positions (m, 3),
    signed distances (m,).

    The arm touches the cylinder's side geom ``cylinder_grip`` (a coaxial capsule of the
    cylinder's radius; margin 0, so every reported contact carries force).
    """
    cid, mask = filt  # from _contact_filter
    n = data.ncon
    if n == 0:
        return np.zeros(0, int), np.zeros(0, int), np.zeros((0, 3)), np.zeros(0)
    g = data.contact.geom[:n]
    sel = ((g[:, 0] == cid) & mask[g[:, 1]]) | ((g[:, 1] == cid) & mask[g[:, 0]])
    idx = np.nonzero(sel)[0]
    other = np.where(g[idx, 0] == cid, g[idx, 1], g[idx, 0])
    return idx, other, data.contact.pos[:n][idx].copy(), data.contact.dist[:n][idx].copy()


TOUCH_TOL = 1e-3  # [m] an arm geom within this distance of the cylinder touches it


def touching_points(model: mujoco.MjModel, data: mujoco.MjData, tol: float = TOUCH_TOL) -> list[np.ndarray]:
    """Points where the arm touches the cylinder's side (geometric, from mj_geomDistance).

    For each arm collision geom within ``tol`` of the cylinder's side geom, the nearest
    point on the cylinder. (MuJoCo's active contacts flicker between steps under a
    squeeze; the geometric test is what "the arm's contact points" means for the wrap.)
    """
    cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "cylinder_grip")
    ft = np.zeros(6)
    out = []
    for g in arm_index(model).arm_geoms:
        dist = mujoco.mj_geomDistance(model, data, int(g), cid, 0.01, ft)
        if dist <= tol:
            out.append(ft[3:].copy())
    return out


def wrap_angle_deg(center: np.ndarray, points: list[np.ndarray]) -> float:
    """360 minus the largest angular gap between contact points around the axis [deg].

    (In the plane, a free object is held only if this exceeds 180.)
    """
    if len(points) < 2:
        return 0.0
    ang = np.sort([math.atan2(p[1] - center[1], p[0] - center[0]) for p in points])
    gaps = np.diff(np.concatenate([ang, [ang[0] + 2 * math.pi]]))
    return float(360.0 - math.degrees(gaps.max()))


def _contact_u(model: mujoco.MjModel, data: mujoco.MjData, pos: np.ndarray) -> float:
    """Material coordinate of the backbone point nearest to a world position."""
    us = np.linspace(0.0, 3.0, 601)
    pts = material_pose(model, data, us)
    d = np.hypot(pts[:, 0] - pos[0], pts[:, 1] - pos[1])
    j = int(np.argmin(d))
    lo, hi = us[max(j - 1, 0)], us[min(j + 1, 600)]
    fine = np.linspace(lo, hi, 41)
    pf = material_pose(model, data, fine)
    return float(fine[int(np.argmin(np.hypot(pf[:, 0] - pos[0], pf[:, 1] - pos[1])))])


class GraspEvents:
    """The ``on_step`` hook of the grasp: contact event, wrap, hold test, bookkeeping."""

    def __init__(
        self,
        model: mujoco.MjModel,
        params: ArmParams,
        cfg: GraspConfig,
        cyl: Cylinder,
        *,
        switch_at: float | None = None,
    ) -> None:
        self.model, self.params, self.cfg, self.cyl = model, params, cfg, cyl
        self.switch_at = switch_at
        self.phase = 0
        self.contact_time: float | None = None
        self.contact_u: float | None = None
        self.contact_pose: np.ndarray | None = None
        self.t_wrap_end: float | None = None
        self.cyl_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "cylinder")
        self.hold_ref: np.ndarray | None = None
        self.hold_max_disp = 0.0
        self.force = HOLD_FORCE_FACTOR * cyl.friction * cyl.mass * 9.81
        self.max_penetration = 0.0
        self.wrap_deg = 0.0
        self.wrap_min_during_hold = 360.0
        self.n_contacts = 0
        self.contact_force: list[float] = []
        self.t_done: float | None = None
        self._buf = np.zeros(6)
        self._filter = _contact_filter(model)
        self._k = 0

    def _update_contacts(self, data: mujoco.MjData) -> list[np.ndarray]:
        idx, _, pos, dist = _contact_arrays(data, self._filter)
        if len(dist):
            self.max_penetration = max(self.max_penetration, float(-dist.min()))
        f = 0.0
        buf = self._buf
        for i in idx:
            mujoco.mj_contactForce(self.model, data, int(i), buf)
            f += abs(buf[0])
        self.contact_force.append(f)
        return list(pos)

    def __call__(
        self, t: float, model: mujoco.MjModel, data: mujoco.MjData, ctrl: TaskSpaceController
    ) -> int:
        cs = self._update_contacts(data)
        self._k += 1
        center = data.xpos[self.cyl_body][:2]
        if self.phase == 0:
            hit = (self.switch_at is None and len(cs) > 0) or (
                self.switch_at is not None and t >= self.switch_at - 1e-9
            )
            if hit:
                self._start_wrap(t, model, data, ctrl, cs)
        elif self.phase == 1:
            if self.t_wrap_end is not None and t >= self.t_wrap_end:
                touch = touching_points(model, data)
                self.wrap_deg = wrap_angle_deg(center, touch)
                self.n_contacts = len(touch)
                # The wrap is done: hold the configuration the curl does not drive
                # (s1, s2, s3, k1, k2) where it is; the curl keeps squeezing along k3.
                sub = ctrl.subtask
                if isinstance(sub, CurlSubtask) and self.cfg.hold_gain > 0:
                    qh, _ = estimate(model, data)
                    sub.q_hold = qh.copy()
                    hg = self.cfg.hold_gain
                    sub.hold_gain = np.array([hg, hg, hg, hg, hg, 0.0])
                self.hold_ref = center.copy()
                self.t_hold0 = t
                self.phase = 2
        elif self.phase == 2:
            self.hold_max_disp = max(self.hold_max_disp, float(np.linalg.norm(center - self.hold_ref)))
            if self._k % 10 == 0:
                self.wrap_min_during_hold = min(
                    self.wrap_min_during_hold, wrap_angle_deg(center, touching_points(model, data))
                )
            k = int((t - self.t_hold0) // (PUSH_S + SETTLE_S))
            in_push = (t - self.t_hold0) - k * (PUSH_S + SETTLE_S) < PUSH_S
            data.xfrc_applied[self.cyl_body] = 0.0
            if k < 8 and in_push:
                a = k * math.pi / 4
                data.xfrc_applied[self.cyl_body, :2] = self.force * np.array([math.cos(a), math.sin(a)])
            if k >= 8:
                self.phase = 3
                self.t_done = t
        return self.phase

    def _start_wrap(self, t, model, data, ctrl, cs) -> None:
        qh, _ = estimate(model, data)
        if getattr(ctrl, "adaptation", None) is not None:
            # Contact forces read as stiffness: the axial estimates keep what the free
            # approach identified; the bending ones (the tip section's is not even seen
            # before the curl, k3 ~ 0) keep adapting, absorbing the cylinder's resistance
            # into the bending feed-forward (GraspConfig.adapt_in_contact).
            ctrl.adaptation.freeze(keep=tuple((0, int(i)) for i in self.cfg.adapt_in_contact))
        if cs:
            us = [_contact_u(model, data, p) for p in cs]
            u_c = float(np.median(us))
        else:
            u_c = self.cfg.u_touch
        u_c = float(np.clip(u_c, 2.02, 2.6))
        self.contact_time, self.contact_u = t, u_c
        ctrl.set_task_point(u_c)
        self.contact_pose = pose(qh, u_c)
        ctrl.trajectory = HoldPose(tuple(self.contact_pose))
        r = self.cyl.radius + _arm_radius(self.params, 2.0 + 0.5 * (u_c - 2.0 + 1.0))
        k_target = min(self.cfg.squeeze / r, 0.97 * self.params.max_curvature[2])
        drive = np.zeros(6)
        drive[5] = 1.0
        ctrl.subtask = CurlSubtask(
            u_c,
            drive,
            k_target,
            gain=self.cfg.curl_gain,
            max_rate=self.cfg.curl_max_rate,
            ramp=self.cfg.curl_ramp,
            fixed=(2,),
            weights=(100.0, 100.0, 100.0, 1.0, 1.0, 1.0),
            hold=(tuple(qh), tuple(self.cfg.wrap_hold_gains) + (0.0, 0.0, 0.0)),
        )
        self.t_wrap_end = t + self.cfg.wrap_s
        self.phase = 1


def build_grasp_model(
    params: ArmParams, cfg: GraspConfig, segments: int, timestep: float = TIMESTEP
) -> tuple[str, mujoco.MjModel, Cylinder, np.ndarray, np.ndarray]:
    q0, q_end, cyl = design_grasp(params, cfg)
    xml = build_mjcf(params, segments, "grasp", cylinder=cyl, timestep=timestep)
    return xml, mujoco.MjModel.from_xml_string(xml), cyl, q0, q_end


def run_grasp(
    *,
    params: ArmParams | None = None,
    cfg: GraspConfig | None = None,
    segments: int = DEFAULT_SEGMENTS,
    seed: int = 0,
    snr_db: float | None = 60.0,
    switch_at: float | None = None,
    duration: float | None = None,
    progress: bool = False,
    on_frame=None,
    frame_dt: float | None = None,
    timestep: float = TIMESTEP,
    controller_params: ArmParams | None = None,
    control_dt: float = 1e-3,
    delay_steps: int = 0,
    on_checkpoint=None,
    observer: ObserverGains | None = None,
    adaptation: AdaptationGains | None = GRASP_ADAPTATION,
) -> tuple[MjLog, GraspEvents, str, mujoco.MjModel]:
    """Run the grasp; returns the log, the event record, the MJCF text and the model.

    By default the controller identifies the arm's stiffness online
    (:mod:`octarm_mj.adaptation`); ``adaptation=None`` runs the paper's law as printed.
    """
    p = params if params is not None else ArmParams()
    c = cfg if cfg is not None else GraspConfig()
    xml, model, cyl, q0, q_end = build_grasp_model(p, c, segments, timestep)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    data.qpos[:] = qpos_from_q(model, q0, qpos=data.qpos)
    mujoco.mj_forward(model, data)
    traj = ConfigPath(tuple(q0), tuple(q_end), 0.5, c.approach_s)
    gains = Gains(kp=(c.kp,) * 3, kv=(c.kv,) * 3, kn=(c.kn,) * 6)
    model_p = controller_params if controller_params is not None else p
    if adaptation is not None and c.adaptive_mass_prior != 1.0:
        model_p = model_p.scaled(mass=c.adaptive_mass_prior)
    ctrl = TaskSpaceController(
        model_p,
        gains,
        traj,
        WeightedSubtask(traj, 3.0, traj, gain=c.approach_posture_gain),
        observer=observer,
        adaptation=adaptation,
    )
    ev = GraspEvents(model, p, c, cyl, switch_at=switch_at)
    hold_s = 8 * (PUSH_S + SETTLE_S)
    if duration is None:
        duration = c.approach_s + 0.5 + c.wrap_s + hold_s + 1.0
    log = run_mujoco(
        model,
        data,
        ctrl,
        duration=duration,
        control_dt=control_dt,
        delay_steps=delay_steps,
        on_checkpoint=on_checkpoint,
        snr_db=snr_db,
        seed=seed,
        on_step=ev,
        on_frame=on_frame,
        frame_dt=frame_dt,
        progress=progress,
        stop=lambda: "hold test finished" if ev.phase == 3 else None,
    )
    log.extra["n_singular"] = ctrl.n_singular
    _record_adaptation(log, ctrl)
    return log, ev, xml, model


def slide_without_arm(xml: str, cyl: Cylinder, force: float, *, duration: float = PUSH_S) -> float:
    """Displacement [m] of the cylinder pushed by ``force`` with the arm's collisions off."""
    model = mujoco.MjModel.from_xml_string(xml)
    ix = arm_index(model)
    model.geom_contype[ix.arm_geoms] = 0
    model.geom_conaffinity[ix.arm_geoms] = 0
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_forward(model, data)
    b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "cylinder")
    p0 = data.xpos[b][:2].copy()
    while data.time < duration:
        data.xfrc_applied[b, :2] = (force, 0.0)
        mujoco.mj_step(model, data)
    return float(np.linalg.norm(data.xpos[b][:2] - p0))


def contact_point_drift(log: MjLog, ev: GraspEvents) -> float:
    """Largest distance [m] of the MuJoCo pose of u_c from its pose at contact.

    Over the control steps that start in the wrap or hold phase (the log's ``x_mj`` is the
    MuJoCo pose of the task point, which is u_c from the switch on).
    """
    if ev.contact_pose is None or len(log.t) < 2:
        return float("nan")
    prev = log.phase[:-1]
    rows = np.nonzero((prev == 1) | (prev == 2))[0] + 1
    if not len(rows):
        return float("nan")
    return float(np.max(np.linalg.norm(log.x_mj[rows, :2] - ev.contact_pose[:2], axis=1)))


def grasp_metrics(
    log: MjLog, ev: GraspEvents, *, seed: int, segments: int, snr_db: float | None, slide_m: float
) -> dict[str, Any]:
    drift = contact_point_drift(log, ev)
    sim_t = float(log.t[-1] - log.t[0]) if len(log.t) else 0.0
    success = bool(
        log.status in ("ok", "stopped")
        and ev.phase == 3
        and ev.wrap_deg >= 180.0
        and ev.hold_max_disp <= 0.01
    )
    reason = (
        "ok"
        if success
        else (
            "diverged"
            if log.status == "diverged"
            else "no contact"
            if ev.contact_time is None
            else "wrap below 180 deg"
            if ev.wrap_deg < 180.0
            else "slipped"
            if ev.hold_max_disp > 0.01
            else "incomplete"
        )
    )
    return {
        "scenario": "grasp",
        "status": log.status,
        "message": log.message,
        "success": success,
        "reason": reason,
        "seed": seed,
        "segments": segments,
        "snr_db": snr_db,
        "duration_s": sim_t,
        "wall_s": log.wall_s,
        "realtime_factor": sim_t / log.wall_s if log.wall_s > 0 else float("nan"),
        "contact_time_s": ev.contact_time,
        "contact_u": ev.contact_u,
        "wrap_angle_deg": ev.wrap_deg,
        "wrap_angle_min_during_hold_deg": ev.wrap_min_during_hold if ev.phase >= 2 else None,
        "contact_point_drift_m": drift,
        "hold_test_force_N": ev.force,
        "table_friction_limit_N": ev.cyl.friction * ev.cyl.mass * 9.81,
        "hold_test_max_displacement_m": ev.hold_max_disp if ev.phase >= 2 else None,
        "slide_without_arm_m": slide_m,
        "n_contacts": ev.n_contacts,
        "max_penetration_m": ev.max_penetration,
        "warnings": log.warnings,
        "n_singular_steps": int(log.singular.sum()),
        "cylinder": asdict(ev.cyl),
    }


def run_tip(
    *,
    params: ArmParams | None = None,
    segments: int = DEFAULT_SEGMENTS,
    seed: int = 0,
    snr_db: float | None = 60.0,
    gains: Gains | None = None,
    duration: float = 20.0,
    progress: bool = False,
    timestep: float = TIMESTEP,
    controller_params: ArmParams | None = None,
    control_dt: float = 1e-3,
    delay_steps: int = 0,
    on_checkpoint=None,
    observer: ObserverGains | None = None,
    adaptation: AdaptationGains | None = None,
    posture_gain: float | None = None,
) -> tuple[MjLog, str, mujoco.MjModel]:
    """The paper's phase 1 (eq. (25)) on the MuJoCo arm.

    ``adaptation`` turns on the online stiffness identification; ``posture_gain`` [1/s]
    (default 1, or 30 with the identification: it needs the null space held while it
    converges) is the gain of the null-space posture sub-task.
    """
    if posture_gain is None:
        posture_gain = TIP_POSTURE_GAIN if adaptation is None else TIP_ADAPTIVE_POSTURE_GAIN
    p = params if params is not None else ArmParams()
    xml = build_mjcf(p, segments, "arm", timestep=timestep)
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    qn = nominal_posture(p, PaperPath()(0.0)[0])
    data.qpos[:] = qpos_from_q(model, qn + Q0_OFFSET)
    mujoco.mj_forward(model, data)
    ctrl = TaskSpaceController(
        controller_params if controller_params is not None else p,
        gains if gains is not None else Gains(),
        PaperPath(),
        WeightedSubtask(PaperPath(), 3.0, qn, gain=posture_gain),
        observer=observer,
        adaptation=adaptation,
    )
    log = run_mujoco(
        model,
        data,
        ctrl,
        duration=duration,
        snr_db=snr_db,
        seed=seed,
        progress=progress,
        control_dt=control_dt,
        delay_steps=delay_steps,
        on_checkpoint=on_checkpoint,
    )
    _record_adaptation(log, ctrl)
    return log, xml, model


def _record_adaptation(log: MjLog, ctrl: TaskSpaceController) -> None:
    """The final stiffness estimate (relative to the model) into ``log.extra``."""
    ad = ctrl.adaptation
    if ad is not None:
        log.extra["stiffness_estimate"] = {"bending": ad.rho[0].tolist(), "axial": ad.rho[1].tolist()}


def _adaptation_metrics(cfg: Any, log: MjLog) -> dict[str, Any]:
    """Whether the identification ran, what it found and the truth (plant / model)."""
    est = log.extra.get("stiffness_estimate")
    return {
        "adaptation": est is not None,
        "stiffness_estimate_over_model": est,
        "stiffness_plant_over_model": {
            "bending": [1.0 / x for x in cfg.model_bending_scale],
            "axial": [1.0 / x for x in cfg.model_axial_scale],
        },
    }


def tip_metrics(
    log: MjLog, *, gains_name: str, seed: int, segments: int, snr_db: float | None
) -> dict[str, Any]:
    t = log.t
    w = t >= 5.0
    en = np.linalg.norm(log.x_d[:, :2] - log.x_mj[:, :2], axis=1)
    sim_t = float(t[-1]) if len(t) else 0.0
    return {
        "scenario": "tip",
        "status": log.status,
        "message": log.message,
        "gains": gains_name,
        "seed": seed,
        "segments": segments,
        "snr_db": snr_db,
        "duration_s": sim_t,
        "wall_s": log.wall_s,
        "realtime_factor": sim_t / log.wall_s if log.wall_s > 0 else float("nan"),
        **error_stats(en, w),
        "psi_rms_error_rad": float(np.sqrt(np.mean((log.x_d[w, 2] - log.x_mj[w, 2]) ** 2)))
        if w.any()
        else float("nan"),
        "peak_ctrl": np.nanmax(np.abs(log.ctrl), axis=0).tolist() if len(t) else [],
        "warnings": log.warnings,
    }


def _write_common(out: str, log: MjLog, xml: str, metrics: dict[str, Any]) -> None:
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, "metrics.json"), "w") as f:
        json.dump(metrics, f, indent=2, default=float)
    log.save(os.path.join(out, "log.npz"))
    with open(os.path.join(out, "model.xml"), "w") as f:
        f.write(xml)


def _mujoco_plots(
    out: str,
    log: MjLog,
    name: str,
    t_switch: float | None,
    contact_force: list[float] | None = None,
) -> list[str]:
    from . import plots

    t = log.t
    files = [
        plots.time_series(
            os.path.join(out, f"{name}_errors.png"),
            t,
            [
                ("e_X, e_Z [m]", log.x_d[:, :2] - log.x_mj[:, :2], ["e_X", "e_Z"]),
                ("e_psi [rad]", (log.x_d[:, 2] - log.x_mj[:, 2])[:, None], ["e_psi"]),
            ],
            title=f"{name}: task errors of the task point (MuJoCo pose)",
            t_switch=t_switch,
        ),
        plots.time_series(
            os.path.join(out, f"{name}_configuration.png"),
            t,
            [
                ("s [m]", log.q_hat[:, :3], ["s1", "s2", "s3"]),
                ("k [1/m]", log.q_hat[:, 3:], ["k1", "k2", "k3"]),
            ],
            title=f"{name}: section lengths and curvatures (estimator)",
            t_switch=t_switch,
        ),
        plots.time_series(
            os.path.join(out, f"{name}_inputs.png"),
            t,
            [
                ("f [N]", log.ctrl[:, :3], ["f1", "f2", "f3"]),
                ("m [N m]", log.ctrl[:, 3:6], ["m1", "m2", "m3"]),
            ],
            title=f"{name}: actuator inputs",
            t_switch=t_switch,
        ),
    ]
    if contact_force is not None and len(contact_force) == len(t):
        files.append(
            plots.time_series(
                os.path.join(out, f"{name}_contact_force.png"),
                t,
                [("normal force [N]", np.asarray(contact_force)[:, None], ["arm-cylinder"])],
                title=f"{name}: arm-cylinder contact force",
                t_switch=t_switch,
            )
        )
    return files


def run_config(
    cfg: Any,
    *,
    out: str | None = None,
    video: bool = False,
    progress: bool = False,
    switch_at: float | None = None,
) -> dict[str, Any]:
    """Run one :class:`~octarm_mj.config.EpisodeConfig`; write outputs to ``out`` if given.

    Returns the metrics (with ``reason`` and ``status``); never raises for a failed run.
    """
    import dataclasses

    from .config import save_config

    t0 = time.perf_counter()
    plant, model_p = cfg.plant, cfg.model_params()
    cdt = 1.0 / cfg.control_hz
    ts = min(TIMESTEP, cdt)
    delay = int(round(cfg.actuator_delay_s / cdt))
    if out:
        os.makedirs(out, exist_ok=True)
        save_config(cfg, os.path.join(out, "config.toml"))
    if cfg.scenario == "paper":
        from .paper import paper_metrics, run_paper, write_outputs

        gains = _gains(cfg, Gains())
        log_p, scen = run_paper(
            gains=gains,
            params=plant,
            controller_params=model_p,
            seed=cfg.seed,
            snr_db=cfg.snr_db,
            duration=cfg.duration or 40.0,
            dt=cdt,
            switch_at=switch_at or 20.0,
            progress=progress,
            observer=cfg.observer(),
        )
        m = paper_metrics(
            log_p,
            scen,
            gains_name=_gains_name(gains),
            gains=gains,
            seed=cfg.seed,
            snr_db=cfg.snr_db,
            duration=cfg.duration or 40.0,
        )
        m["reason"] = "ok" if log_p.status == "ok" else log_p.status
        if out:
            write_outputs(out, log_p, scen, m)
        return m
    if cfg.scenario == "tip":
        gains = _gains(cfg, Gains())
        log, xml, _ = run_tip(
            params=plant,
            controller_params=model_p,
            segments=cfg.segments,
            seed=cfg.seed,
            snr_db=cfg.snr_db,
            gains=gains,
            duration=cfg.duration or 20.0,
            progress=progress,
            timestep=ts,
            control_dt=cdt,
            delay_steps=delay,
            on_checkpoint=_checkpointer(out),
            observer=cfg.observer(),
            adaptation=cfg.adaptation_gains(),
        )
        m = tip_metrics(
            log, gains_name=_gains_name(gains), seed=cfg.seed, segments=cfg.segments, snr_db=cfg.snr_db
        )
        err = m["tip_rms_error_m"]
        if log.status != "ok":
            m["reason"] = log.status
        elif err > 0.01:  # the robustness target: tip RMS error <= 1 cm
            m["reason"] = "tracking error above 1 cm"
        else:
            m["reason"] = "ok"
        m["success"] = m["reason"] == "ok"
        m.update(_adaptation_metrics(cfg, log))
        if out:
            _write_common(out, log, xml, m)
            _mujoco_plots(out, log, "tip", None)
        return m
    gc = GraspConfig()
    gc = dataclasses.replace(
        gc,
        cylinder_radius=cfg.cylinder_radius,
        cylinder_mass=cfg.cylinder_mass,
        friction=cfg.cylinder_friction,
        cylinder_dx=cfg.cylinder_dx,
        cylinder_dy=cfg.cylinder_dy,
        kp=cfg.kp if cfg.kp is not None else gc.kp,
        kv=cfg.kv if cfg.kv is not None else gc.kv,
        kn=cfg.kn if cfg.kn is not None else gc.kn,
    )
    rec = None
    if video and out:
        from .video import VideoRecorder

        rec = VideoRecorder(os.path.join(out, "grasp.mp4"), snapshots=(0.0, 2.5, 5.0, 8.0, 12.0))
    log, ev, xml, model = run_grasp(
        params=plant,
        controller_params=model_p,
        cfg=gc,
        segments=cfg.segments,
        seed=cfg.seed,
        snr_db=cfg.snr_db,
        switch_at=switch_at,
        duration=cfg.duration,
        progress=progress,
        on_frame=None if rec is None else rec.frame_hook(PHASES),
        frame_dt=None if rec is None else 1.0 / rec.fps,
        timestep=ts,
        control_dt=cdt,
        delay_steps=delay,
        on_checkpoint=_checkpointer(out),
        observer=cfg.observer(),
        adaptation=cfg.adaptation_gains(),
    )
    render_s = 0.0
    if rec is not None:
        rec.close()
        render_s = rec.render_s
    slide = slide_without_arm(xml, ev.cyl, ev.force)
    m = grasp_metrics(log, ev, seed=cfg.seed, segments=cfg.segments, snr_db=cfg.snr_db, slide_m=slide)
    m["wall_s"] = max(log.wall_s - render_s, 1e-9)
    m["realtime_factor"] = m["duration_s"] / m["wall_s"]
    m["video_s"] = render_s
    m["total_wall_s"] = time.perf_counter() - t0
    m.update(_adaptation_metrics(cfg, log))
    if rec is not None:
        m["video"] = os.path.join(out or ".", "grasp.mp4")
    if out:
        _write_common(out, log, xml, m)
        _mujoco_plots(out, log, "grasp", ev.contact_time, ev.contact_force)
    return m


def _checkpointer(out: str | None):
    """Write the log so far (uncompressed, fast) and a "running" metrics.json to ``out``."""
    if not out:
        return None

    def write(log: MjLog) -> None:
        log.save(os.path.join(out, "log.npz"), compressed=False)
        with open(os.path.join(out, "metrics.json"), "w") as f:
            json.dump({"status": "running", "simulated_s": float(log.t[-1]) if len(log.t) else 0.0}, f)

    return write


def _gains(cfg: Any, default: Gains) -> Gains:
    kp = cfg.kp if cfg.kp is not None else default.kp[0]
    kv = cfg.kv if cfg.kv is not None else default.kv[0]
    kn = cfg.kn if cfg.kn is not None else default.kn[0]
    return Gains(kp=(kp,) * 3, kv=(kv,) * 3, kn=(kn,) * 6)


def _gains_name(g: Gains) -> str:
    return f"Kp={g.kp[0]:g}, Kv={g.kv[0]:g}, K_N={g.kn[0]:g}"


def summary_lines(m: dict[str, Any], out: str) -> list[str]:
    """The few lines the command line prints after a run."""
    sc = m["scenario"]
    msg = f": {m['message']}" if m.get("message") else ""
    lines = [f"{sc}: {m.get('reason', m['status'])} ({m['status']}{msg})"]
    if sc == "grasp":
        hd = m.get("hold_test_max_displacement_m") or 0.0
        lines.append(
            f"  contact at t={m['contact_time_s']} s, u_c={m['contact_u']}; "
            f"wrap {m['wrap_angle_deg']:.0f} deg; hold displacement {1e3 * hd:.2f} mm under "
            f"{m['hold_test_force_N']:.2f} N (without the arm: {1e3 * m['slide_without_arm_m']:.0f} mm)"
        )
    elif sc in ("tip", "paper"):
        rms, mx = 1e3 * m["tip_rms_error_m"], 1e3 * m["tip_max_error_m"]
        lines.append(f"  tip RMS error 5-20 s: {rms:.3f} mm, max {mx:.3f} mm")
        if sc == "paper":
            lines.append(f"  grasp-point drift 20-40 s: {1e3 * m['grasp_point_drift_m']:.3f} mm")
    lines.append(f"  {m['realtime_factor']:.1f}x real time (without video); outputs in {out}")
    return lines
