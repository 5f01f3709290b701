"""The carry's state machine (``on_step`` of run_mujoco): the grasp's approach and wrap,
then carry, release and retract; records the object's path, slip, tilt and release."""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from ..controller import TaskSpaceController
from ..hardware import arm_index, estimate, material_pose
from ..kinematics import pose
from ..mjcf import Cylinder
from ..params import ArmParams
from ..planner import GraspObject, plan_grasp
from ..subtasks import CurlSubtask, SumSubtask, WeightedSubtask
from ..trajectory import MinJerk
from .design import GraspTuning
from .events import GraspEvents

__all__ = ["CARRY_PHASES", "CarryEvents", "surface_gap"]

CARRY_PHASES = ("approach", "wrap", "carry", "release", "retract", "done")
APPROACH, WRAP, CARRY, RELEASE, RETRACT, DONE = range(6)
CARRY_SPEED = 0.05  # [m/s] average speed of the carry's minimum-jerk path
CARRY_SETTLE_S = 1.0  # [s] hold at the goal before the release
CARRY_POSTURE_GAIN = 2.0  # [1/s] drift of the null space toward the goal's planned posture
UNCURL_RATE = 4.0  # [1/(m s)] ramp of the k3 set point back to 0
RETRACT_M = 0.10  # [m] the held point's back-off
RETRACT_S = 2.0  # [s]


def _rot(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s], [s, c]])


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
        self._curl: Any = None
        self._rho_free: np.ndarray | None = None
        self._rho_contact: np.ndarray | None = None  # the estimate when the release began
        self.t_release0 = 0.0
        self.uncurl_s = 0.0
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
        self._update_contacts(data)
        self._k += 1
        center = data.xpos[self.cyl_body][:2].copy()
        self.tilt_max_deg = max(self.tilt_max_deg, self._tilt_deg(data))
        if self.phase == CARRY:
            s = min(max((t - self.t_carry0) / self.carry_T, 0.0), 1.0)
            s = s**3 * (10 - 15 * s + 6 * s * s)
            assert self.c_start is not None and self._rel0 is not None
            self.track_err.append(
                float(np.linalg.norm(center - (self.c_start + s * (self.goal - self.c_start))))
            )
            if self._k % 10 == 0:
                p = material_pose(model, data, np.array([self.contact_u]))[0, :2]
                self.slip_max = max(self.slip_max, float(np.linalg.norm((center - p) - self._rel0)))
            if t >= self.t_carry_end:
                self._start_release(t, model, data, ctrl)
                self.release_ref = center
        elif self.phase in (RELEASE, RETRACT):
            assert self.release_ref is not None
            self.release_move = max(self.release_move, float(np.linalg.norm(center - self.release_ref)))
            self._ramp_estimate(t, ctrl)
            if self.phase == RELEASE and t >= self.t_release_end:
                self._start_retract(t, ctrl)
            elif self.phase == RETRACT and t >= self.t_retract_end:
                self.final_gap = surface_gap(model, data)
                self.final_center = center
                self.phase = DONE
        return self.phase

    def _start_carry(self, t, model, data, ctrl) -> None:
        """The carry's path, from what the controller knows (its model, the plan and the
        estimator; never MuJoCo's truth): the object is believed where it was planned,
        fixed in the frame of the held point's pose at contact. The held point's end pose
        is the one the planner gives for a grasp (same side) at the goal, psi included,
        shifted so that the believed object centre lands on the goal."""
        center = data.xpos[self.cyl_body][:2].copy()  # for the metrics only
        self.c_start = center
        p = material_pose(model, data, np.array([self.contact_u]))[0, :2]
        self._rel0 = center - p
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
        ctrl.trajectory = MinJerk(tuple(x0), tuple(x1), t, self.carry_T)
        # The curl keeps squeezing; the moving task point is resolved with the lengths
        # weighted (as in the approach), the posture drifting toward the goal's plan.
        self._curl = ctrl.subtask
        ctrl.subtask = SumSubtask(
            self._curl, WeightedSubtask(ctrl.trajectory, self.contact_u, qg, gain=CARRY_POSTURE_GAIN)
        )
        self.t_carry0 = t
        self.t_carry_end = t + self.carry_T + CARRY_SETTLE_S
        self.phase = CARRY

    def _start_release(self, t, model, data, ctrl) -> None:
        qh, _ = estimate(model, data)
        sub = self._curl
        assert self.contact_u is not None
        hold = (tuple(qh), (10.0, 10.0, 10.0, 10.0, 10.0, 0.0))
        ctrl.subtask = CurlSubtask(
            self.contact_u,
            (0, 0, 0, 0, 0, 1.0),
            0.0,
            gain=getattr(sub, "gain", 20.0),
            max_rate=getattr(sub, "max_rate", 40.0),
            ramp=UNCURL_RATE,
            fixed=(2,),
            weights=(100.0, 100.0, 100.0, 1.0, 1.0, 1.0),
            hold=hold,
        )
        if self.tuning.hold_ki > 0:
            ctrl.set_integral(0.0, limit=1.0)  # letting go: no integral pulling the object
        ad = getattr(ctrl, "adaptation", None)
        if ad is not None:
            # In contact the bending estimates absorbed the object's resistance (the
            # squeeze); to let go, the model returns to the free arm's estimate, linearly
            # while the curl set point ramps to straight (at once, the tip section's
            # feed-forward would drop while it is still curled: it snaps open, k3 from
            # -16 to +14 1/m within 0.25 s in the default carry, and flings the object).
            self._rho_contact = ad.rho.copy()
            ad.freeze(keep=())
        self.t_release0 = t
        self.uncurl_s = abs(float(qh[5])) / UNCURL_RATE
        self.t_release_end = t + self.uncurl_s + 1.0
        self.phase = RELEASE

    def _ramp_estimate(self, t: float, ctrl: TaskSpaceController) -> None:
        """The stiffness estimate from the contact's to the free arm's over the uncurl."""
        ad = getattr(ctrl, "adaptation", None)
        if ad is None or self._rho_free is None or self._rho_contact is None:
            return
        a = min(1.0, (t - self.t_release0) / self.uncurl_s) if self.uncurl_s > 0 else 1.0
        ad.rho[:] = self._rho_contact + a * (self._rho_free - self._rho_contact)

    def _start_retract(self, t, ctrl) -> None:
        x0 = np.asarray(ctrl.trajectory(t)[0])
        n = np.array([-math.sin(x0[2]), math.cos(x0[2])])
        x1 = x0.copy()
        x1[:2] -= self.tuning.side * RETRACT_M * n
        ctrl.trajectory = MinJerk(tuple(x0), tuple(x1), t, RETRACT_S)
        self.t_retract_end = t + RETRACT_S + 0.5
        self.phase = RETRACT
