"""The carry's state machine (``on_step`` of run_mujoco): the grasp's approach and wrap,
then carry, release and retract; records the object's path, slip, tilt and release.

While carried, the object's centre as the arm's measured shape shows it (:func:`measured_centre`)
is fed back: the held point's path is shifted so that
this centre follows the object's path to the goal, where it holds ``CARRY_SETTLE_S``
before the release. The release holds the held point where the model sees it and vents the tip
section (:meth:`~octarm_mj.control.controller.TaskSpaceController.set_vent`)."""

from __future__ import annotations

import math
from dataclasses import replace

import mujoco
import numpy as np

from octarm_mj.control.controller import TaskSpaceController
from octarm_mj.control.subtasks import CurlSubtask, PostureSubtask, SumSubtask, WeightedSubtask
from octarm_mj.control.trajectory import ConfigPath, HoldPose, MinJerk, ShiftedPath
from octarm_mj.model.kinematics import pose
from octarm_mj.model.params import ArmParams
from octarm_mj.planning.planner import GraspObject, clearance, plan_grasp
from octarm_mj.plant.mujoco.hardware import arm_index, estimate, material_pose
from octarm_mj.plant.mujoco.mjcf import Cylinder
from octarm_mj.scenarios.grasp.contact import measured_centre
from octarm_mj.scenarios.grasp.design import GraspTuning
from octarm_mj.scenarios.grasp.events import GraspEvents

__all__ = ["CARRY_PHASES", "CarryEvents", "in_held_frame", "measured_centre", "surface_gap"]

CARRY_PHASES = ("approach", "wrap", "carry", "release", "retract", "done")
APPROACH, WRAP, CARRY, RELEASE, RETRACT, DONE = range(6)
CARRY_SPEED = 0.05  # [m/s] average speed of the carry's minimum-jerk path
CARRY_SETTLE_S = 2.0  # [s] hold at the goal before the release
CARRY_POSTURE_GAIN = 2.0  # [1/s] drift of the null space toward the goal's planned posture
CENTRE_GAIN = 2.0  # [1/s] feedback of the believed centre's error onto the held point's path
CENTRE_SHIFT_MAX = 0.03  # [m] largest shift of the held point's path
CENTRE_EVERY = 10  # control steps between centre updates
VENT_BEND_S = 1.5  # [s] the tip section's moment ramps to zero over this, its axial force held,
VENT_AXIAL_S = 1.5  # [s] then its axial force over this
RELEASE_POSTURE_GAIN = 2.0  # [1/s] sections 1-2 held at their posture during the release
# [1/s] the law's K_v from the release on: with the hold's K_v = 20 the vented arm's 1 kHz
# loop oscillates at half the control rate, the moments slamming between their limits
RELEASE_KV = 10.0
# control steps with no force between the arm and the object after which the release ends
# and the retract begins (the tip section still venting): lingering, the arm's uncurling
# tip section is chased by sections 1-2 and its base pushes the object it has let go
RELEASE_CLEAR_STEPS = 100
RETRACT_S = 3.0  # [s] the configuration path to the retract's end
RETRACT_GRID = 13  # (k1, k2) grid points per axis searched for the retract's end
RETRACT_CLEAR = 0.07  # [m] the arm's clearance from the object there, on the model
RETRACT_PATH_CLEAR = 0.01  # [m] ... and on the way


def _rot(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s], [s, c]])


def in_held_frame(centre: np.ndarray, held: np.ndarray) -> np.ndarray:
    """A point ``centre`` (2,) [m] in the frame of the held pose ``held`` (x, y, psi)
    [m, m, rad]: a grasp that turns and moves with the held point leaves it unchanged."""
    return _rot(-float(held[2])) @ (np.asarray(centre, float)[:2] - np.asarray(held, float)[:2])


def surface_gap(model: mujoco.MjModel, data: mujoco.MjData, cutoff: float = 0.5) -> float:
    """Smallest distance [m] between the arm's collision geoms and the cylinder's side."""
    cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "cylinder_grip")
    ft = np.zeros(6)
    return min(
        mujoco.mj_geomDistance(model, data, int(g), cid, cutoff, ft) for g in arm_index(model).arm_geoms
    )


class CarryEvents(GraspEvents):
    """The carry's state machine: the grasp's approach and wrap, then carry, release and
    retract (phases ``CARRY_PHASES``). Records the object's path, slip, tilt and release."""

    # The approach and the wrap are the grasp's steps (plus the free arm's estimate, which
    # only the contact's step, a Python one, leaves behind): the compiled stretches take them.
    COMPILED_PHASES = (APPROACH, WRAP)

    def __init__(
        self,
        model: mujoco.MjModel,
        params: ArmParams,
        tuning: GraspTuning,
        cyl: Cylinder,
        *,
        goal,
        planned_center,
    ) -> None:
        super().__init__(model, params, tuning, cyl, grip_test=False)
        self.goal = np.asarray(goal, float)
        self.planned_center = tuple(planned_center)
        self.c_start: np.ndarray | None = None
        self.t_carry0 = self.t_carry_end = self.t_release_end = self.t_retract_end = math.inf
        self.carry_T = 1.0
        self.track_err: list[float] = []
        self.slip_max = 0.0
        self.tilt_max_deg = 0.0
        self.release_ref: np.ndarray | None = None
        self.release_move = 0.0
        self.final_gap: float | None = None
        self.final_center: np.ndarray | None = None
        self._rel0: np.ndarray | None = None
        self._path: ShiftedPath | None = None
        self._c_release: np.ndarray | None = None  # the believed centre when the release began
        self._c_est0: np.ndarray | None = None  # the believed centre when the carry began
        self.centre_error: float | None = None  # |believed - true centre| at the release [m]
        self._rho_free: np.ndarray | None = None
        self._rho_contact: np.ndarray | None = None  # the estimate when the release began
        self.t_release0 = 0.0
        self.t_retract0 = math.inf
        self._n_clear = 0  # consecutive release steps without arm-object force
        self.duration = tuning.approach_s + 0.5 + tuning.wrap_s + 25.0  # upper bound [s]

    @property
    def done(self) -> bool:
        return self.phase == DONE

    def _tilt_deg(self, data: mujoco.MjData) -> float:
        z = data.xmat[self.cyl_body].reshape(3, 3)[:, 2]
        return math.degrees(math.acos(min(1.0, abs(float(z[2])))))

    def __call__(
        self, t: float, model: mujoco.MjModel, data: mujoco.MjData, ctrl: TaskSpaceController
    ) -> int:
        if self.phase in (APPROACH, WRAP):
            ad = getattr(ctrl, "adaptation", None)
            if self.phase == APPROACH and ad is not None:
                self._rho_free = ad.rho.copy()  # the estimate of the free arm, before contact
            ph = super().__call__(t, model, data, ctrl)  # approach, contact, wrap
            if ph == CARRY:  # the grasp's wrap just ended (its hold phase has CARRY's number)
                self._start_carry(t, model, data, ctrl)
            return self.phase
        self.record_step(data)
        center = data.xpos[self.cyl_body][:2].copy()
        self.tilt_max_deg = max(self.tilt_max_deg, self._tilt_deg(data))
        if self.phase == CARRY:
            s = min(max((t - self.t_carry0) / self.carry_T, 0.0), 1.0)
            s = s**3 * (10 - 15 * s + 6 * s * s)
            assert self.c_start is not None and self._rel0 is not None
            self.track_err.append(
                float(np.linalg.norm(center - (self.c_start + s * (self.goal - self.c_start))))
            )
            if self.steps % 10 == 0:
                self.slip_max = max(
                    self.slip_max, float(np.linalg.norm(self._held_rel(model, data) - self._rel0))
                )
            if self.steps % CENTRE_EVERY == 0:
                self._feed_back_centre(t, s, model, data)
            if t >= self.t_carry_end:
                qh, _ = estimate(model, data)
                c_est = self._centre(model, data)
                self.centre_error = float(np.linalg.norm(c_est - center))
                self._c_release = c_est
                self._start_release(t, qh, ctrl)
                self.release_ref = center
        elif self.phase in (RELEASE, RETRACT):
            assert self.release_ref is not None
            self.release_move = max(self.release_move, float(np.linalg.norm(center - self.release_ref)))
            self._ramp_estimate(t, ctrl)
            if self.phase == RELEASE:
                self._n_clear = self._n_clear + 1 if self.contact_force[-1] <= 0.0 else 0
                if t >= self.t_release_end or self._n_clear >= RELEASE_CLEAR_STEPS:
                    self._start_retract(t, model, data, ctrl)
            elif t >= self.t_retract_end:
                self.final_gap = surface_gap(model, data)
                self.final_center = center
                self.phase = DONE
        return self.phase

    def _start_carry(self, t, model, data, ctrl) -> None:
        """The carry's path, from what the controller knows (its model, the plan and the
        estimator and the arm's measured shape; never the object's true pose): the object
        is believed where it was planned,
        fixed in the frame of the held point's pose at contact. The held point's end pose
        is the one the planner gives for a grasp (same side) at the goal, psi included,
        shifted so that the believed object centre lands on the goal."""
        center = data.xpos[self.cyl_body][:2].copy()  # for the metrics only
        self.c_start = center
        self._rel0 = self._held_rel(model, data)
        assert self.contact_u is not None and self.contact_pose is not None
        x0 = np.asarray(ctrl.trajectory(t)[0])  # the held pose
        xc = self.contact_pose
        body = _rot(-xc[2]) @ (np.asarray(self.planned_center) - xc[:2])  # object in the held frame
        gplan = plan_grasp(
            self.params,
            GraspObject(
                float(self.goal[0]), float(self.goal[1]), self.cyl.radius, self.cyl.mass, self.cyl.friction
            ),
            side=self.tuning.side,
        )
        qh, _ = estimate(model, data)
        qg = np.array(gplan.q_touch)
        qg[2], qg[5] = qh[2], qh[5]  # the wrap's tip section as it is
        psi1 = float(pose(qg, self.contact_u)[2])
        x1 = np.r_[self.goal - _rot(psi1) @ body, psi1]
        self.carry_T = max(
            3.0, float(np.linalg.norm(self.goal - np.asarray(self.planned_center))) / CARRY_SPEED
        )
        self._path = ShiftedPath(MinJerk(tuple(x0), tuple(x1), t, self.carry_T), CENTRE_SHIFT_MAX)
        ctrl.trajectory = self._path
        self._c_est0 = self._centre(model, data)
        # The curl keeps squeezing, without its posture hold (the configuration at the end
        # of the wrap: it would pull the arm back toward where the carry began, against
        # the carry's own posture drift); the moving task point is resolved with the
        # lengths weighted (as in the approach), the posture drifting toward the goal's plan.
        if isinstance(ctrl.subtask, CurlSubtask):
            ctrl.subtask.hold_gain = np.zeros(6)
        ctrl.subtask = SumSubtask(
            ctrl.subtask, WeightedSubtask(self._path, self.contact_u, qg, gain=CARRY_POSTURE_GAIN)
        )
        self.t_carry0 = t
        self.t_carry_end = t + self.carry_T + CARRY_SETTLE_S
        self.phase = CARRY

    def _held_rel(self, model, data) -> np.ndarray:
        """The object's centre in the held point's frame (:func:`in_held_frame`), both
        MuJoCo's: its change over the carry is the object's slip in the grasp."""
        x = material_pose(model, data, np.array([self.contact_u]))[0]
        return in_held_frame(data.xpos[self.cyl_body][:2], x)

    def _retract_target(self, q: np.ndarray, obj: GraspObject) -> np.ndarray:
        """Where the retract goes, on the model: from configuration q with the tip section
        at rest (vented), the (k1, k2) on a grid over their limits nearest to q whose every
        backbone point ends ``RETRACT_CLEAR`` from ``obj`` (the object where the model
        believes it) and stays ``RETRACT_PATH_CLEAR`` from it on the straight path there
        (sampled beyond its first fifth, which starts at the object); where no grid point
        qualifies, the clearest one. The grid spans the limits themselves."""
        p = self.params
        q_from = np.array(q, float)
        q_from[2], q_from[5] = p.rest_length[2], 0.0
        lo, hi = p.q_lower(), p.q_upper()
        best, best_cost, clearest, clearest_gap = None, math.inf, q_from, -math.inf
        for k1 in np.linspace(lo[3], hi[3], RETRACT_GRID):
            for k2 in np.linspace(lo[4], hi[4], RETRACT_GRID):
                q = q_from.copy()
                q[3], q[4] = k1, k2
                gap = float(clearance(p, q, obj).min())
                if gap > clearest_gap:
                    clearest, clearest_gap = q, gap
                cost = math.hypot(k1 - q_from[3], k2 - q_from[4])
                if gap < RETRACT_CLEAR or cost >= best_cost:
                    continue
                path = (clearance(p, q_from + f * (q - q_from), obj).min() for f in (0.2, 0.4, 0.6, 0.8))
                if min(path) >= RETRACT_PATH_CLEAR:
                    best, best_cost = q, cost
        return best if best is not None else clearest

    def _feed_back_centre(self, t: float, s: float, model, data) -> None:
        """Shift the held point's path so that the believed centre follows the object's
        path (from the believed centre at the carry's start to the goal, on the path's
        minimum-jerk profile s): d_dot = CENTRE_GAIN (c_path - c_believed), each component
        of d held within +-``CENTRE_SHIFT_MAX``."""
        assert self._path is not None and self._c_est0 is not None
        c_path = self._c_est0 + s * (self.goal - self._c_est0)
        self._path.steer(t, CENTRE_GAIN * (c_path - self._centre(model, data)))

    def _start_release(self, t: float, qh: np.ndarray, ctrl: TaskSpaceController) -> None:
        """Let go: the held point stays where the model sees it now (no set-point jump),
        the integral is removed, K_v drops to ``RELEASE_KV``, sections 1-2 hold their
        posture, and the tip section is
        vented (its moment, then its axial force ramp to zero): it uncurls and shortens
        on its own elasticity instead of being driven open against the object's friction.
        qh: the estimated configuration now (6,)."""
        assert self.contact_u is not None
        ctrl.trajectory = HoldPose(tuple(float(v) for v in pose(qh, self.contact_u)))
        g = RELEASE_POSTURE_GAIN
        ctrl.subtask = PostureSubtask(tuple(qh), (g, g, 0.0, g, g, 0.0))
        # Less damping (RELEASE_KV); set_gains also removes the integral: letting go, no
        # integral pulls the object.
        ctrl.set_gains(replace(ctrl.gains, kv=(RELEASE_KV,) * 3))
        ad = getattr(ctrl, "adaptation", None)
        if ad is not None:
            # In contact the bending estimates absorbed the object's resistance (the
            # squeeze); to let go, the model returns to the free arm's estimate, linearly
            # over the moment's ramp.
            self._rho_contact = ad.rho.copy()
            ad.freeze(keep=())
        ctrl.set_vent(2, bend_s=VENT_BEND_S, axial_s=VENT_AXIAL_S)
        self.t_release0 = t
        self._n_clear = 0
        self.t_release_end = t + VENT_BEND_S + VENT_AXIAL_S + 1.0
        self.phase = RELEASE

    def _ramp_estimate(self, t: float, ctrl: TaskSpaceController) -> None:
        """The stiffness estimate from the contact's to the free arm's over the moment's
        ramp (``VENT_BEND_S``)."""
        ad = getattr(ctrl, "adaptation", None)
        if ad is None or self._rho_free is None or self._rho_contact is None:
            return
        a = min(1.0, (t - self.t_release0) / VENT_BEND_S)
        ad.rho[:] = self._rho_contact + a * (self._rho_free - self._rho_contact)

    def _start_retract(self, t, model, data, ctrl) -> None:
        """Back off along a configuration path to the retract's end (clear of the object
        on the model), the tip section still venting. It begins once the arm has let go
        (``RELEASE_CLEAR_STEPS`` steps without force on the object) or at the release's
        end, and ends no earlier than the vent."""
        assert self._c_release is not None and self.contact_u is not None
        c = self._c_release
        obj = GraspObject(float(c[0]), float(c[1]), self.cyl.radius, self.cyl.mass, self.cyl.friction)
        qh, _ = estimate(model, data)
        q_back = self._retract_target(qh, obj)
        path = ConfigPath(tuple(qh), tuple(q_back), t, RETRACT_S, self.contact_u)
        ctrl.trajectory = path
        ctrl.subtask = WeightedSubtask(path, self.contact_u, path, gain=RELEASE_POSTURE_GAIN)
        self.t_retract_end = max(t + RETRACT_S, self.t_release0 + VENT_BEND_S + VENT_AXIAL_S) + 0.5
        self.t_retract0 = t
        self.phase = RETRACT
