"""The grasp's state machine, run before every control step (``on_step`` of run_mujoco).

Phases: 0 approach, 1 wrap, 2 hold test, 3 grip test, 4 done.

* approach -> wrap: on the first arm-cylinder contact MuJoCo reports (or at
  ``switch_at``, the paper's timed switch). The task point moves to u_c, the material
  coordinate of the backbone point nearest to the contacts (median over them, clipped to
  ``GraspTuning.u_range``), and holds its pose at contact; the null-space sub-task
  becomes :class:`~octarm_mj.control.subtasks.CurlSubtask` (k3 toward a squeeze of the
  cylinder; s1, s2, s3 held); the adaptation's estimates freeze except the bending ones
  of ``GraspTuning.adapt_in_contact``.
* wrap -> hold test: ``wrap_s`` after contact. The wrap angle is measured; the posture
  the curl does not drive is held from then on.
* hold test -> grip test: after the 8 pushes of :mod:`octarm_mj.scenarios.grasp.hold`.
* grip test -> done: after the 8 force ramps (or at once, with ``grip_test=False``).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import mujoco
import numpy as np

from octarm_mj.control.controller import TaskSpaceController
from octarm_mj.control.subtasks import CurlSubtask
from octarm_mj.control.trajectory import HoldPose, ShiftedPath
from octarm_mj.model.kinematics import pose
from octarm_mj.model.linalg3 import pairwise_sum
from octarm_mj.model.params import ArmParams
from octarm_mj.planning.planner import WRAP_CURVATURE_CAP, mid_arc_hug_radius
from octarm_mj.planning.wrap import CURL_FIXED, CURL_WEIGHTS
from octarm_mj.plant.mujoco.hardware import estimate
from octarm_mj.plant.mujoco.mjcf import Cylinder
from octarm_mj.plant.mujoco.mjraw import RawContacts
from octarm_mj.plant.mujoco.rows import CompiledHook
from octarm_mj.plant.mujoco.stretches import MAX_BLOCK
from octarm_mj.scenarios.grasp.contact import (
    ContactFilter,
    ContactWindow,
    arm_contacts,
    contact_u,
    measured_centre,
    touching_points,
    wrap_gaps_deg,
)
from octarm_mj.scenarios.grasp.design import GraspTuning
from octarm_mj.scenarios.grasp.events_compiled import (
    HOLD_EVERY,
    HOLD_MAX,
    MAX_PEN,
    MOVED,
    NCF,
    STATE_SIZE,
    WRAP_MIN,
    GraspRowArrays,
    K,
    grasp_hook,
)
from octarm_mj.scenarios.grasp.hold import G, GripTest, hold_force, planar_distance, push
from octarm_mj.util.compiled import function_address

__all__ = ["APPROACH", "DONE", "GRIP", "HOLD", "PHASES", "WRAP", "GraspEvents"]

HOLD_CENTRE_SHIFT_MAX = 0.03  # [m] largest shift of the held point's set point by the centre
PHASES = ("approach", "wrap", "hold test", "grip test", "done")
APPROACH, WRAP, HOLD, GRIP, DONE = range(5)


class GraspEvents:
    """The ``on_step`` hook of the grasp: contact event, wrap, hold test, bookkeeping.

    Attributes (read after the run): phase; contact_time [s], contact_u, contact_pose (3,);
    wrap_deg and wrap_inner_gap_deg (force-carrying contacts at the end of the wrap),
    wrap_touch_deg (geometric touching points, 1 mm); wrap_min_during_hold_deg;
    moved_before_wrap [m] (the cylinder's largest displacement during the approach);
    hold_max_disp [m]; max_penetration [m]; n_contacts; contact_force (per step) [N];
    force (the hold test's push) [N].
    """

    # the phases whose steps the compiled stretches may take (events_compiled.grasp_hook)
    COMPILED_PHASES: tuple[int, ...] = (APPROACH, WRAP, HOLD, GRIP)

    def __init__(
        self,
        model: mujoco.MjModel,
        params: ArmParams,
        tuning: GraspTuning,
        cyl: Cylinder,
        *,
        switch_at: float | None = None,
        grip_test: bool = True,
    ) -> None:
        self.model, self.params, self.tuning, self.cyl = model, params, tuning, cyl
        self.switch_at = switch_at
        self.grip_test = grip_test
        self.grip = GripTest(cyl.friction * cyl.mass * G)
        self.t_hold_end: float | None = None
        self.phase = APPROACH
        self.contact_time: float | None = None
        self.contact_u: float | None = None
        self.contact_pose: np.ndarray | None = None
        self.t_wrap_end: float | None = None
        self.t_hold0 = 0.0
        self.cyl_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "cylinder")
        self.hold_ref: np.ndarray | None = None
        self.hold_max_disp = 0.0
        self.force = hold_force(cyl)
        self.max_penetration = 0.0
        self.wrap_deg = 0.0
        self.wrap_inner_gap_deg = 0.0
        self.wrap_touch_deg = 0.0
        self.wrap_min_during_hold = 360.0
        self.n_contacts = 0
        self._cf = np.zeros(4096)  # contact_force, grown as needed
        self._ncf = 0
        self.t_done: float | None = None
        self._filter = ContactFilter(model)
        self._pos, self._f = np.zeros((64, 3)), np.zeros(64)  # contact scratch, grown as needed
        self._idx = np.arange(64)
        self._window = ContactWindow()
        self._k = 0
        self._obj0: np.ndarray | None = None
        self.moved_before_wrap = 0.0
        self._raw: Any = None  # mjraw.RawContacts (False: not readable), for compiled stretches
        self._st: np.ndarray | None = None
        self._hook_fn: Any = None  # grasp_hook as a first-class function, for its arrays' types
        self._hold_path: ShiftedPath | None = None  # the held point's set point, shifted
        self._centre0: np.ndarray | None = None
        self._t_steer = 0.0

    @property
    def contact_force(self) -> np.ndarray:
        """Total arm-cylinder normal force [N] per call (per control step)."""
        return self._cf[: self._ncf]

    def _cf_room(self, rows: int) -> None:
        if self._ncf + rows > len(self._cf):
            cf = np.zeros(max(2 * len(self._cf), self._ncf + rows))
            cf[: self._ncf] = self._cf[: self._ncf]
            self._cf = cf

    def compiled_events(self, data: mujoco.MjData) -> CompiledHook | None:
        """The hook of one compiled stretch of the loop (:func:`~octarm_mj.scenarios.grasp.
        events_compiled.grasp_hook` on its arrays, the state packed into them), or None where
        the stretch cannot take this hook's steps (a phase outside ``COMPILED_PHASES``, a
        subclass that does not declare them, MuJoCo's struct not readable, the grip test
        while the centre feedback steers the held point). Call
        :meth:`compiled_done` after the stretch."""
        # A subclass (which may change what a step does) runs compiled only in the phases
        # it declares its steps to be the grasp's own (COMPILED_PHASES in its class body).
        if type(self) is not GraspEvents and "COMPILED_PHASES" not in type(self).__dict__:
            return None
        if self.phase not in self.COMPILED_PHASES or (self.phase == GRIP and self._hold_path is not None):
            return None  # (the grip test's steps steer the held point: Python's)
        if self._raw is None or (self._raw and self._raw.data is not data):
            self._raw = RawContacts.make(data) or False
        raw = self._raw
        if not raw or not raw.check():
            return None
        st = self._st if self._st is not None else np.zeros(STATE_SIZE)
        self._st = st
        nan = math.nan
        g = self.grip
        st[:] = (
            self.phase,
            nan if self.switch_at is None else self.switch_at,
            nan if self.t_wrap_end is None else self.t_wrap_end,
            self.t_hold0,
            self.force,
            *(self._obj0 if self._obj0 is not None else (nan, nan)),
            *(self.hold_ref if self.hold_ref is not None else (nan, nan)),
            self.max_penetration,
            self.moved_before_wrap,
            self.hold_max_disp,
            self._k,
            self._ncf,
            g.k,
            nan if g._t0 is None else g._t0,
            *(g._ref if g._ref is not None else (nan, nan)),
            nan if g._settle_until is None else g._settle_until,
            g.friction_limit,
            self.wrap_min_during_hold,
            float(self._hold_path is not None and self._centre0 is not None),
        )
        self._cf_room(MAX_BLOCK + 1)
        f, w = self._filter, self._window
        args = GraspRowArrays(
            st, raw.ncon, raw.contact, raw.efc_force, raw.lay, f.cylinder, f.arm, f.elliptic,
            self._pos, self._f, self._idx, w.pos, w.f, w.cnt, w.meta, self._cf,
            data.xpos, data.xfrc_applied, self.cyl_body,
        )  # fmt: skip
        if self._hook_fn is None:  # (typing the arrays costs ~0.2 ms: once; their types stay)
            self._hook_fn = function_address(grasp_hook, (0.0, args))
        return CompiledHook(self._hook_fn, args)

    def compiled_done(self) -> None:
        """Take back the state a compiled stretch advanced."""
        st = self._st
        assert st is not None
        self.max_penetration = float(st[MAX_PEN])
        self.moved_before_wrap = float(st[MOVED])
        self.hold_max_disp = float(st[HOLD_MAX])
        self.wrap_min_during_hold = float(st[WRAP_MIN])
        self._k, self._ncf = int(st[K]), int(st[NCF])

    @property
    def done(self) -> bool:
        """The schedule is over (the run may stop)."""
        return self.phase == DONE

    def _update_contacts(self, data: mujoco.MjData) -> np.ndarray:
        n = data.ncon
        if len(self._pos) < n:
            self._pos, self._f, self._idx = np.zeros((2 * n, 3)), np.zeros(2 * n), np.arange(2 * n)
        m, dmin = arm_contacts(self.model, data, self._filter, self._pos, self._f)
        pos, f = self._pos[:m], self._f[:m]
        if m:
            self.max_penetration = max(self.max_penetration, -dmin)
        self._window.add(pos, f)
        # f.sum() in numpy's own order, without numpy's per-call cost (<= 128 contacts)
        self._cf_room(1)
        self._cf[self._ncf] = float(pairwise_sum(self._f, self._idx[:m]) if m <= 128 else f.sum())
        self._ncf += 1
        return pos

    def __call__(
        self, t: float, model: mujoco.MjModel, data: mujoco.MjData, ctrl: TaskSpaceController
    ) -> int:
        cs = self._update_contacts(data)
        self._k += 1
        center = data.xpos[self.cyl_body][:2]
        if self._obj0 is None:
            self._obj0 = center.copy()
        if self.phase == APPROACH:
            self.moved_before_wrap = max(self.moved_before_wrap, planar_distance(center, self._obj0))
            hit = (self.switch_at is None and len(cs) > 0) or (
                self.switch_at is not None and t >= self.switch_at - 1e-9
            )
            if hit:
                self._start_wrap(t, model, data, ctrl, cs)
        elif self.phase == WRAP:
            if self.t_wrap_end is not None and t >= self.t_wrap_end:
                self._end_wrap(t, model, data, ctrl, center)
        elif self.phase == HOLD:
            self.hold_max_disp = max(self.hold_max_disp, planar_distance(center, self.hold_ref))  # type: ignore[arg-type]
            if self._k % HOLD_EVERY == 0:
                self.wrap_min_during_hold = min(self.wrap_min_during_hold, self._window.wrap_deg(center))
                self._steer_hold(t, model, data)
            data.xfrc_applied[self.cyl_body] = 0.0
            f = push(t - self.t_hold0, self.force)
            if f is None:
                self.t_hold_end = t
                if self.grip_test:
                    self.phase = GRIP
                else:
                    self._finish(t)
            else:
                data.xfrc_applied[self.cyl_body, :2] = f
        elif self.phase == GRIP:
            if self._k % HOLD_EVERY == 0:
                self._steer_hold(t, model, data)
            data.xfrc_applied[self.cyl_body] = 0.0
            data.xfrc_applied[self.cyl_body, :2] = self.grip.step(t, center)
            if self.grip.done:
                self._finish(t)
        return self.phase

    def _finish(self, t: float) -> None:
        """The schedule is over at t: the centre feedback's set point stays where it is."""
        self.phase, self.t_done = DONE, t
        if self._hold_path is not None:
            self._hold_path.steer(t, np.zeros(2))

    def _end_wrap(self, t, model, data, ctrl, center) -> None:
        touch = touching_points(model, data)
        self.wrap_touch_deg = wrap_gaps_deg(center, touch)[0]
        self.wrap_deg, self.wrap_inner_gap_deg = wrap_gaps_deg(center, self._window.points())
        self.n_contacts = len(touch)
        # The wrap is done: hold the configuration the curl does not drive (s1, s2, s3,
        # k1, k2) where it is; the curl keeps squeezing along k3.
        sub = ctrl.subtask
        if isinstance(sub, CurlSubtask) and self.tuning.hold_gain > 0:
            qh, _ = estimate(model, data)
            sub.q_hold = qh.copy()
            hg = self.tuning.hold_gain
            sub.hold_gain = np.array([hg, hg, hg, hg, hg, 0.0])
        if self.tuning.hold_kp is not None:
            ctrl.set_gains(replace(ctrl.gains, kp=(self.tuning.hold_kp,) * 3))
        if self.tuning.hold_ki > 0:
            ctrl.set_integral(
                self.tuning.hold_ki, limit=self.tuning.hold_ki_limit, measured=self.tuning.hold_ki_measured
            )
        self.hold_ref = center.copy()
        if self.tuning.hold_centre_gain > 0 and self.contact_u is not None:
            self._hold_path = ShiftedPath(ctrl.trajectory, HOLD_CENTRE_SHIFT_MAX)
            ctrl.trajectory = self._hold_path
            self._centre0 = self._centre(model, data)
            self._t_steer = t
        self.t_hold0 = t
        self.phase = HOLD

    def _centre(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """The object's centre [m] (2,) as the arm's measured shape shows it."""
        assert self.contact_u is not None
        return measured_centre(model, data, self.params, self.contact_u, self.cyl.radius, self.tuning.side)

    def _steer_hold(self, t: float, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """The object's centre fed back onto the held point's set point
        (``GraspTuning.hold_centre_gain``): its shift moves to reach gain x (c_0 - c),
        clipped, by the next update (HOLD_EVERY control steps on, as long as since the
        last). The first update's rate is set over the time since the hold began (1 to
        HOLD_EVERY steps) and runs for a whole interval: it overshoots its target, a
        fraction of a millimetre then, by up to HOLD_EVERY times."""
        path, c0 = self._hold_path, self._centre0
        if path is None or c0 is None:
            return
        gain = self.tuning.hold_centre_gain
        target = np.clip(gain * (c0 - self._centre(model, data)), -path.limit, path.limit)
        path.steer(t, (target - path.shift(t)[0]) / (t - self._t_steer))
        self._t_steer = t

    def _start_wrap(self, t, model, data, ctrl, cs) -> None:
        qh, _ = estimate(model, data)
        tn = self.tuning
        if getattr(ctrl, "adaptation", None) is not None:
            # Contact forces read as stiffness: the axial estimates keep what the free
            # approach identified; the bending ones (the tip section's is not even seen
            # before the curl, k3 ~ 0) keep adapting, absorbing the cylinder's resistance
            # into the bending feed-forward (GraspTuning.adapt_in_contact).
            ctrl.adaptation.freeze(keep=tuple((0, int(i)) for i in tn.adapt_in_contact))
        if len(cs):
            u_c = float(np.median([contact_u(model, data, p) for p in cs]))
        else:
            u_c = tn.u_touch
        u_c = float(np.clip(u_c, *tn.u_range))
        self.contact_time, self.contact_u = t, u_c
        ctrl.set_task_point(u_c)
        if tn.contact_task_weights is not None:
            ctrl.set_task_weights(tn.contact_task_weights)
        self.contact_pose = pose(qh, u_c)
        ctrl.trajectory = HoldPose(tuple(self.contact_pose))
        if tn.k_wrap is not None:
            k_target = tn.k_wrap
        else:
            r = mid_arc_hug_radius(self.params, self.cyl.radius, u_c)
            k_target = tn.side * min(tn.squeeze / r, WRAP_CURVATURE_CAP * self.params.max_curvature[2])
        drive = np.zeros(6)
        drive[5] = 1.0
        ctrl.subtask = CurlSubtask(
            u_c,
            drive,
            k_target,
            gain=tn.curl_gain,
            max_rate=tn.curl_max_rate,
            ramp=tn.curl_ramp,
            fixed=CURL_FIXED,
            weights=CURL_WEIGHTS,
            hold=(tuple(qh), tuple(tn.wrap_hold_gains) + (0.0, 0.0, 0.0)),
        )
        self.t_wrap_end = t + tn.wrap_s
        self.phase = WRAP
