"""The grasp's design: its tuning constants, the cylinder's placement, the approach.

The cylinder itself (radius, mass, friction, offset) and the gains are fields of the
episode (:class:`~octarm_mj.scenarios.config.EpisodeConfig`); :class:`GraspTuning` holds what the
grasp strategy fixes: the touching configuration it plans around, the approach, the
wrap's curl and the contact-time adaptation choices.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import mujoco
import numpy as np

from octarm_mj.control.controller import Gains, TaskSpaceController
from octarm_mj.model.kinematics import pose
from octarm_mj.model.params import ArmParams
from octarm_mj.planning.planner import WRAP_CURVATURE_CAP, GraspPlan, mid_arc_hug_radius
from octarm_mj.planning.wrap import CURL_WEIGHTS
from octarm_mj.plant.mujoco.hardware import arm_index
from octarm_mj.plant.mujoco.mjcf import Cylinder, collision_radius
from octarm_mj.scenarios.config import EpisodeConfig

__all__ = [
    "CALIBRATION_TIMES", "GRASP_GAINS", "GraspTuning", "arm_radius", "capped_curl_gain", "design_grasp",
    "planned_tuning", "start_hold",
]  # fmt: skip

# Kp = 400 with Kv = 20 (damping ratio 0.5), K_N = 10: the approach and the wrap (the hold
# has its own Kp and Kv below). Much larger Kv destabilizes the 1 kHz loop on MuJoCo (40 in
# the hold rang it at the control rate).
GRASP_GAINS = Gains(kp=(400.0,) * 3, kv=(20.0,) * 3, kn=(10.0,) * 6)


# The hold and contact choices of every grasp (GraspTuning's defaults; planned_tuning
# sets them too):
# - the hold is stiffer: K_p = 800 (the held point's stiffness is K_p times its task-space
#   inertia, ~0.3 kg) with integral action (K_I = 2000 1/s^3, a time constant K_p / K_I of
#   0.4 s) and K_v = 25: the loop s^3 + K_v s^2 + K_p s + K_I then has its oscillating pair
#   at damping ratio 0.41 (0.32 with the approach's K_v = 20, where a push in the grip test
#   rang the held point at 4 Hz until the object had moved 1 cm; K_v = 30 left too little
#   margin at the 1 kHz rate against a model mass 20 % high), all on the held point's
#   measured pose: neither the table's
#   friction (keeping the object where a push left it) nor the arm's deformation within a
#   section under load (unseen by the constant-curvature estimate) lets the point give way;
#   the object's centre (the arm's measured shape) is fed back onto the held point's set
#   point, against the wrap's own give under a push;
# - from contact on, the task inverse is weighted as the curl is (CURL_WEIGHTS: a 1 cm
#   length change costs as much as 0.1 1/m of curvature): the Euclidean J+ puts the held
#   point's correction mostly into the lengths, which run to their limits within the
#   first half second of a wrap and leave the error no way to close.
PLANNED_HOLD_KP = 800.0
PLANNED_HOLD_KI = 2000.0
PLANNED_HOLD_KV = 25.0
# - from the end of the wrap the tip section's bending motor is held at 90 % of its capacity
#   (SectionGrip) instead of the squeeze the blocked curl's null-space loop sets, M P K_N
#   (g - qd): that one scales with the model's mass matrix and ran the motor into its limit
#   (for two thirds of the hold, its clipped command chattering against the object); the
#   held moment grips the same with any model error and leaves the motor 10 % in reserve.
PLANNED_GRIP_MOMENT_FRACTION = 0.9
GRIP_RAMP_S = 0.3  # [s] the tip moment's ramp from the law's value to the grip's
PLANNED_HOLD_CENTRE_GAIN = 2.0
PLANNED_CONTACT_TASK_WEIGHTS = CURL_WEIGHTS


@dataclass(frozen=True)
class GraspTuning:
    """Design constants of the grasp strategy (not episode inputs).

    Attributes:
        u_touch: material coordinate planned to touch first.
        q_touch: (6,) configuration at which u_touch touches the cylinder.
        swing: curvature offset of the start configuration (clear of the cylinder) [1/m].
        approach_s: duration of the approach path [s]. overshoot: extra swing past the
            touching configuration (guarantees contact) [1/m].
        wrap_s: time allowed for the wrap before the hold test [s].
        squeeze: target k3 as a multiple of the cylinder-hugging curvature.
        curl_gain, curl_max_rate, curl_ramp: the curl sub-task's position gain [1/s], rate
            clip [1/(m s)] and set-point ramp [1/(m s)] (see CurlSubtask).
        u_range: the contact's material coordinate is clipped to this range before it
            becomes the task point (the proximal tip section: the curl of k3 must have a
            free distal part to wrap with).
        hold_gain: once wrapped, posture gain [1/s] holding s1, s2, s3, k1, k2 (0 = off).
        approach_posture_gain: gain [1/s] of the approach's configuration-path sub-task
            (with K_N = 10 a null-space stiffness of 300 1/s^2, which holds the null space
            while the stiffness estimate converges).
        wrap_hold_gains: gains [1/s] holding s1, s2, s3 during the wrap.
        adapt_in_contact: sections whose bending-stiffness estimate keeps adapting after
            contact (with :mod:`octarm_mj.control.adaptation` on); every other estimate freezes at
            contact, where contact forces read as stiffness. Adapting the bending ones in
            contact turns the cylinder's resistance into a larger bending feed-forward (a
            squeeze bounded by the estimate's upper bound); freezing the axial ones keeps
            the contact's axial loads from over-stretching the sections.
        adaptive_mass_prior: with the stiffness identification on, the controller scales
            its model's masses by this factor [-] (one, or one per section). Masses are not
            identified, and a model that over-estimates them scales every gain of eq. (10)
            up towards the limit the MuJoCo arm's fast modes set; 0.85 keeps a +20 % mass
            error at x1.02.
        side: +1 the cylinder on the arm's left (wrapped with positive k3), -1 on its right.
        k_wrap: the wrap's k3 set point [1/m] (None: side x min(squeeze / (R + r_arm),
            WRAP_CURVATURE_CAP k_max), r_arm half-way between u_c and the tip).
        hold_ki: from the end of the wrap, integral action K_I [1/s^3] on the held
            point's pose (:meth:`TaskSpaceController.set_integral`; 0 = off), the set
            point shifted by at most ``hold_ki_limit`` [m, m, rad]; with
            ``hold_ki_measured`` on the held point's measured (MuJoCo) pose, held where
            it was at the end of the wrap (:class:`~octarm_mj.control.integral.TaskIntegral`);
            with ``hold_ki_anti_windup`` it does not grow while a motor is clipped.
        hold_kp, hold_kv: from the end of the wrap, this Kp [1/s^2] and Kv [1/s] on all
            three task axes (K_N unchanged; None = the episode's gain throughout).
        grip_moment_fraction: from the end of the wrap, the tip section's bending motor
            held at this fraction of its capacity, signed as the wrap
            (:meth:`TaskSpaceController.set_grip`, reached over ``GRIP_RAMP_S``); None: the
            law's moment (the squeeze the curl's null-space loop sets).
        calibrate: with the identification on, first identify the stiffness on a free
            move from rest to the start configuration (:mod:`octarm_mj.scenarios.calibration`)
            and start the grasp's identification from that estimate.
        hold_centre_gain: from the end of the wrap, feedback of the object's centre onto
            the held point's set point [-] (0 = off): every ``events_compiled.HOLD_EVERY`` control
            steps its planar shift is steered to reach hold_centre_gain x (c_0 - c) by
            the next update, c the centre as the arm's measured shape shows it
            (:func:`~octarm_mj.scenarios.grasp.contact.measured_centre`), c_0 its value at
            the end of the wrap; each component within +-``HOLD_CENTRE_SHIFT_MAX``.
        contact_task_weights: from contact on, the metric W (6,) of the task inverse
            (:meth:`TaskSpaceController.set_task_weights`: J_W^# in place of eq. (27)'s
            J+; large = move less), or None for J+ throughout.
    """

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
    u_range: tuple = (2.02, 2.6)
    hold_gain: float = 10.0
    approach_posture_gain: float = 30.0
    wrap_hold_gains: tuple = (3.0, 3.0, 10.0)
    adapt_in_contact: tuple = (0, 1, 2)
    adaptive_mass_prior: float | tuple = 0.85
    side: int = 1
    k_wrap: float | None = None
    hold_ki: float = PLANNED_HOLD_KI
    hold_kp: float | None = PLANNED_HOLD_KP
    hold_kv: float | None = PLANNED_HOLD_KV
    grip_moment_fraction: float | None = PLANNED_GRIP_MOMENT_FRACTION
    hold_ki_limit: tuple = (0.02, 0.02, 0.2)
    hold_ki_measured: bool = True
    hold_ki_anti_windup: bool = False
    calibrate: bool = False
    hold_centre_gain: float = PLANNED_HOLD_CENTRE_GAIN
    contact_task_weights: tuple | None = PLANNED_CONTACT_TASK_WEIGHTS


def design_grasp(
    params: ArmParams, cfg: EpisodeConfig, tuning: GraspTuning
) -> tuple[np.ndarray, np.ndarray, Cylinder]:
    """Start configuration (6,), end of the approach path (6,) and the cylinder.

    The cylinder (``cfg.cylinder_*``) is placed so that it touches the backbone at
    ``u_touch`` of ``q_touch`` on the +Z (left, positive-curvature) side, 2 mm clear:
    centre = p(u) + (R + r_arm(u) + 0.002) n, n the left normal, then shifted by
    (``cylinder_dx``, ``cylinder_dy``) [m].
    """
    qt = np.array(tuning.q_touch, float)
    x = pose(qt, tuning.u_touch)
    n = np.array([-math.sin(x[2]), math.cos(x[2])])
    r_arm = arm_radius(params, tuning.u_touch)
    c = x[:2] + (cfg.object.radius + r_arm + 0.002) * n + np.array([cfg.object.dx, cfg.object.dy])
    cyl = Cylinder(pos=tuple(c), radius=cfg.object.radius, mass=cfg.object.mass, friction=cfg.object.friction)
    q0 = qt.copy()
    q0[3:] += np.asarray(tuning.swing)
    q_end = qt.copy()
    q_end[3] += tuning.overshoot
    return q0, q_end, cyl


def arm_radius(p: ArmParams, u: float) -> float:
    """Collision radius [m] of the arm at material coordinate u (rest geometry, as in mjcf)."""
    sec = min(int(u), 2)
    return collision_radius(p, sum(p.rest_length[:sec]) + (u - sec) * p.rest_length[sec])


# A planned grasp's own choices (docs/planner.md), beside the hold and contact ones every
# grasp shares (above GraspTuning):
# - the stiffness is calibrated on a free move before the object is placed, from rest
#   through the touching configuration to the start (CALIBRATION_TIMES [s]): the prior's
#   missing elastic force would throw the approach off its path;
# - in contact only the tip section's bending estimate keeps adapting: the planned
#   touching configurations load sections 1-2, whose estimates otherwise absorb the
#   contact forces and rise above the plant's, a negative spring that flips the arm.
PLANNED_ADAPT_IN_CONTACT = (2,)
PLANNED_CALIBRATE = True
CALIBRATION_TIMES = {"move_s": 2.0, "via_hold_s": 1.5, "via_move_s": 1.5, "hold_s": 2.0}


# Where the tip section's curvature limit caps the wrap's set point (WRAP_CURVATURE_CAP of
# k_max: cylinders up to about 32 mm), the set point exceeds the hug curvature by far less
# than the 15 % of larger cylinders, and the tip section thins toward its end, so the
# hug's curvature grows along the arc. With K = 20 1/s the curl then asks, at the hug
# half-way along the arc, for a rate K (|k_wrap| - k_hug) of 28 1/(m s) at R = 32 mm,
# 22 at 31 mm and less below, negative under about 28 mm (uncapped wraps: 25-30), and the
# squeeze of eq. (11), M P K_N (g - qd), with it. There K is raised so that this rate is
# the clip r_max, at most CAPPED_CURL_GAIN_MAX (docs/planner.md, Method item 5).
CAPPED_CURL_GAIN_MAX = 60.0  # [1/s]


def capped_curl_gain(params: ArmParams, tuning: GraspTuning, plan: GraspPlan, radius: float) -> float:
    """The curl's position gain [1/s] for ``plan``: ``tuning.curl_gain``, or where the
    curvature limit caps the wrap's set point, r_max / (|k_wrap| - k_hug) within
    [``tuning.curl_gain``, CAPPED_CURL_GAIN_MAX] (the maximum where the set point is at or
    below k_hug), k_hug = 1 / (R + r_arm) [1/m] half-way from u_c to the tip, R = ``radius``
    [m] the object's."""
    k_max = params.max_curvature[2]
    if abs(plan.k_wrap) < WRAP_CURVATURE_CAP * k_max - 1e-9:
        return tuning.curl_gain
    k_hug = 1.0 / mid_arc_hug_radius(params, radius, plan.u_touch)
    excess = abs(plan.k_wrap) - k_hug
    gain = tuning.curl_max_rate / excess if excess > 0 else CAPPED_CURL_GAIN_MAX
    return float(max(tuning.curl_gain, min(CAPPED_CURL_GAIN_MAX, gain)))


def planned_tuning(tuning: GraspTuning, plan: GraspPlan, params: ArmParams, *, radius: float) -> GraspTuning:
    """``tuning`` with the plan's touching configuration, contact, side, wrap set point and
    curl gain (:func:`capped_curl_gain`; ``params`` the controller's model, ``radius`` [m]
    the object's), and the
    planned grasp's calibration, contact adaptation, contact task weights and hold gains."""
    return replace(
        tuning,
        curl_gain=capped_curl_gain(params, tuning, plan, radius),
        q_touch=plan.q_touch,
        u_touch=plan.u_touch,
        side=plan.side,
        k_wrap=plan.k_wrap,
        adapt_in_contact=PLANNED_ADAPT_IN_CONTACT,
        hold_kp=PLANNED_HOLD_KP,
        hold_kv=PLANNED_HOLD_KV,
        grip_moment_fraction=PLANNED_GRIP_MOMENT_FRACTION,
        hold_ki=PLANNED_HOLD_KI,
        calibrate=PLANNED_CALIBRATE,
        hold_ki_measured=True,
        hold_centre_gain=PLANNED_HOLD_CENTRE_GAIN,
        contact_task_weights=PLANNED_CONTACT_TASK_WEIGHTS,
    )


def start_hold(ctrl: TaskSpaceController, tuning: GraspTuning, model: mujoco.MjModel) -> None:
    """What the end of the wrap changes in the controller for the hold: the tip section's
    grip moment (``grip_moment_fraction`` of its motor's capacity, read from ``model``'s
    actuator range, signed as the wrap), the hold's K_p and K_v, and its integral action."""
    if tuning.grip_moment_fraction is not None:
        cap = float(model.actuator_ctrlrange[arm_index(model).act[5], 1])
        ctrl.set_grip(2, moment=tuning.side * tuning.grip_moment_fraction * cap, ramp_s=GRIP_RAMP_S)
    if tuning.hold_kp is not None or tuning.hold_kv is not None:
        g = ctrl.gains
        kp = g.kp if tuning.hold_kp is None else (tuning.hold_kp,) * 3
        kv = g.kv if tuning.hold_kv is None else (tuning.hold_kv,) * 3
        ctrl.set_gains(replace(g, kp=kp, kv=kv))
    if tuning.hold_ki > 0:
        ctrl.set_integral(
            tuning.hold_ki,
            limit=tuning.hold_ki_limit,
            measured=tuning.hold_ki_measured,
            anti_windup=tuning.hold_ki_anti_windup,
        )
