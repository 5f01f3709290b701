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

What every step does between the transitions is compiled, once, in
:mod:`octarm_mj.scenarios.grasp.events_compiled`, on the state array this class is a face
of; the loop's compiled stretches and the steps taken here in Python run the same kernels.
"""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from octarm_mj.control.controller import TaskSpaceController
from octarm_mj.control.subtasks import CurlSubtask
from octarm_mj.control.trajectory import HoldPose, ShiftedPath
from octarm_mj.model.kinematics import pose
from octarm_mj.model.params import ArmParams
from octarm_mj.planning.planner import WRAP_CURVATURE_CAP, mid_arc_hug_radius
from octarm_mj.planning.wrap import CURL_FIXED, CURL_WEIGHTS
from octarm_mj.plant.mujoco.hardware import estimate
from octarm_mj.plant.mujoco.mjcf import Cylinder
from octarm_mj.plant.mujoco.mjraw import RawContacts, raw_arm_contacts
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
from octarm_mj.scenarios.grasp.design import GraspTuning, start_hold
from octarm_mj.scenarios.grasp.events_compiled import (
    DUE_END_WRAP,
    DUE_GRIP_OVER,
    DUE_PUSHES_OVER,
    DUE_START_WRAP,
    DUE_STEER,
    FORCE,
    GRIP0,
    HOLD_MAX,
    MAX_PEN,
    MOVED,
    NCF,
    PHASE,
    REF,
    STATE_SIZE,
    STEER,
    SWITCH_AT,
    T_HOLD0,
    T_WRAP_END,
    WRAP_MIN,
    GraspRowArrays,
    K,
    grasp_book,
    grasp_due,
    grasp_hook,
    grasp_phase_step,
)
from octarm_mj.scenarios.grasp.hold import G, GripTest, hold_force
from octarm_mj.util.compiled import function_address

__all__ = ["APPROACH", "DONE", "GRIP", "HOLD", "PHASES", "WRAP", "GraspEvents"]

HOLD_CENTRE_SHIFT_MAX = 0.03  # [m] largest shift of the held point's set point by the centre
PHASES = ("approach", "wrap", "hold test", "grip test", "done")
APPROACH, WRAP, HOLD, GRIP, DONE = range(5)


def _state_slot(i: int, doc: str, *, pair: bool = False, optional: bool = False) -> Any:
    """A property over slot i of the hook's state array (two slots with ``pair``; nan
    reads as None with ``optional``)."""

    def get(self: GraspEvents) -> Any:
        st = self._st
        if pair:
            return None if st[i] != st[i] else st[i : i + 2].copy()
        v = float(st[i])
        return None if optional and v != v else v

    def put(self: GraspEvents, v: Any) -> None:
        if pair:
            self._st[i : i + 2] = (math.nan, math.nan) if v is None else v
        else:
            self._st[i] = math.nan if v is None else v

    return property(get, put, doc=doc)


class GraspEvents:
    """The ``on_step`` hook of the grasp: contact event, wrap, hold test, bookkeeping.

    Its per-step state is one float array, the compiled kernels'
    (:mod:`octarm_mj.scenarios.grasp.events_compiled`); this class is their face and makes
    the transitions.

    Attributes (read after the run): phase; contact_time [s], contact_u, contact_pose (3,);
    wrap_deg and wrap_inner_gap_deg (force-carrying contacts at the end of the wrap),
    wrap_touch_deg (geometric touching points, 1 mm); wrap_min_during_hold_deg;
    moved_before_wrap [m] (the cylinder's largest displacement during the approach);
    hold_max_disp [m]; max_penetration [m]; n_contacts; contact_force (per step) [N];
    force (the hold test's push) [N]; grip (the :class:`~octarm_mj.scenarios.grasp.hold.
    GripTest`).
    """

    # the phases whose steps the compiled stretches may take (events_compiled.grasp_hook)
    COMPILED_PHASES: tuple[int, ...] = (APPROACH, WRAP, HOLD, GRIP)

    phase = property(
        lambda self: int(self._st[PHASE]),
        lambda self, v: self._st.__setitem__(PHASE, v),
        doc="The phase (PHASES; a subclass may add its own after WRAP).",
    )
    switch_at = _state_slot(SWITCH_AT, "Time [s] of a timed switch to the wrap, or None.", optional=True)
    t_wrap_end = _state_slot(T_WRAP_END, "When the wrap ends [s], None before contact.", optional=True)
    t_hold0 = _state_slot(T_HOLD0, "When the hold test began [s].")
    force = _state_slot(FORCE, "The hold test's push [N].")
    hold_ref = _state_slot(REF, "The cylinder's centre (2,) [m] when the hold test began.", pair=True)
    max_penetration = _state_slot(MAX_PEN, "The largest arm-cylinder penetration [m].")
    moved_before_wrap = _state_slot(MOVED, "The cylinder's largest displacement [m] before the wrap.")
    hold_max_disp = _state_slot(HOLD_MAX, "The cylinder's largest displacement [m] in the hold test.")
    wrap_min_during_hold = _state_slot(WRAP_MIN, "The smallest wrap angle [deg] in the hold test.")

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
        self._st = np.full(STATE_SIZE, math.nan)
        st = self._st
        st[[PHASE, T_HOLD0, MAX_PEN, MOVED, HOLD_MAX, K, NCF, STEER]] = 0.0
        st[WRAP_MIN] = 360.0
        self.switch_at = switch_at
        self.force = hold_force(cyl)
        self.grip_test = grip_test
        self.grip = GripTest(cyl.friction * cyl.mass * G, st[GRIP0:])
        self.t_hold_end: float | None = None
        self.contact_time: float | None = None
        self.contact_u: float | None = None
        self.contact_pose: np.ndarray | None = None
        self.cyl_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "cylinder")
        self.wrap_deg = 0.0
        self.wrap_inner_gap_deg = 0.0
        self.wrap_touch_deg = 0.0
        self.n_contacts = 0
        self._cf = np.zeros(4096)  # contact_force, grown as needed
        self.t_done: float | None = None
        self._filter = ContactFilter(model)
        self._pos, self._f = np.zeros((64, 3)), np.zeros(64)  # contact scratch, grown as needed
        self._idx = np.arange(64)
        self._window = ContactWindow()
        self._raw: Any = None  # mjraw.RawContacts (False: not readable)
        self._hook_fn: Any = None  # grasp_hook as a first-class function, for its arrays' types
        self._hold_path: ShiftedPath | None = None  # the held point's set point, shifted
        self._centre0: np.ndarray | None = None
        self._t_steer = 0.0

    @property
    def steps(self) -> int:
        """Control steps taken."""
        return int(self._st[K])

    @property
    def contact_force(self) -> np.ndarray:
        """Total arm-cylinder normal force [N] per call (per control step)."""
        return self._cf[: int(self._st[NCF])]

    def _cf_room(self, rows: int) -> None:
        n = int(self._st[NCF])
        if n + rows > len(self._cf):
            cf = np.zeros(max(2 * len(self._cf), n + rows))
            cf[:n] = self._cf[:n]
            self._cf = cf

    def _raw_contacts(self, data: mujoco.MjData) -> Any:
        """MuJoCo's contacts read straight from ``data`` (RawContacts), or None where its
        struct is not readable."""
        if self._raw is None or (self._raw and self._raw.data is not data):
            self._raw = RawContacts.make(data) or False
        raw = self._raw
        return raw if raw and raw.check() else None

    def compiled_events(self, data: mujoco.MjData) -> CompiledHook | None:
        """The hook of one compiled stretch of the loop (:func:`~octarm_mj.scenarios.grasp.
        events_compiled.grasp_hook` on its arrays, the state array among them), or None
        where the stretch cannot take this hook's steps (a phase outside
        ``COMPILED_PHASES``, a subclass that does not declare them, MuJoCo's struct not
        readable)."""
        # A subclass (which may change what a step does) runs compiled only in the phases
        # it declares its steps to be the grasp's own (COMPILED_PHASES in its class body).
        if type(self) is not GraspEvents and "COMPILED_PHASES" not in type(self).__dict__:
            return None
        if self.phase not in self.COMPILED_PHASES:
            return None
        raw = self._raw_contacts(data)
        if raw is None:
            return None
        self._cf_room(MAX_BLOCK + 1)
        f, w = self._filter, self._window
        args = GraspRowArrays(
            self._st, raw.ncon, raw.contact, raw.efc_force, raw.lay, f.cylinder, f.arm, f.elliptic,
            self._pos, self._f, self._idx, w.pos, w.f, w.cnt, w.meta, self._cf,
            data.xpos, data.xfrc_applied, self.cyl_body,
        )  # fmt: skip
        if self._hook_fn is None:  # (typing the arrays costs ~0.2 ms: once; their types stay)
            self._hook_fn = function_address(grasp_hook, (0.0, args))
        return CompiledHook(self._hook_fn, args)

    @property
    def done(self) -> bool:
        """The schedule is over (the run may stop)."""
        return self.phase == DONE

    def _read_contacts(self, data: mujoco.MjData) -> tuple[int, float]:
        """The arm-cylinder contacts into the buffers (grown to take them): their number m
        (positions ``self._pos[:m]``, normal forces ``self._f[:m]`` [N]) and the smallest
        signed distance [m]; the record has room for one more step."""
        n = data.ncon
        if len(self._pos) < n:
            self._pos, self._f, self._idx = np.zeros((2 * n, 3)), np.zeros(2 * n), np.arange(2 * n)
        raw, f = self._raw_contacts(data), self._filter
        if raw is not None:
            m, dmin = raw_arm_contacts(
                raw.ncon,
                raw.contact,
                raw.efc_force,
                raw.lay,
                f.cylinder,
                f.arm,
                f.elliptic,
                self._pos,
                self._f,
            )
        else:
            m, dmin = arm_contacts(self.model, data, f, self._pos, self._f)
        self._window.ensure_cap(m)
        self._cf_room(1)
        return int(m), float(dmin)

    def _book(self, m: int, dmin: float) -> None:
        w = self._window
        grasp_book(self._st, m, dmin, self._pos, self._f, self._idx, w.pos, w.f, w.cnt, w.meta, self._cf)

    def record_step(self, data: mujoco.MjData) -> int:
        """A step's record in any phase (contacts, penetration, contact window, contact
        force, step count; :func:`~octarm_mj.scenarios.grasp.events_compiled.grasp_book`),
        for a subclass's own phases; returns the number of contacts."""
        m, dmin = self._read_contacts(data)
        self._book(m, dmin)
        return m

    def __call__(
        self, t: float, model: mujoco.MjModel, data: mujoco.MjData, ctrl: TaskSpaceController
    ) -> int:
        cx, cy = float(data.xpos[self.cyl_body, 0]), float(data.xpos[self.cyl_body, 1])
        m, dmin = self._read_contacts(data)
        due = grasp_due(t, self._st, m, cx, cy)
        self._book(m, dmin)
        w = self._window
        grasp_phase_step(t, self._st, cx, cy, w.pos, w.f, w.cnt, w.meta, data.xfrc_applied, self.cyl_body)
        center = np.array([cx, cy])
        if due & DUE_START_WRAP:
            self._start_wrap(t, model, data, ctrl, self._pos[:m])
        elif due & DUE_END_WRAP:
            self._end_wrap(t, model, data, ctrl, center)
        if due & DUE_STEER:
            self._steer_hold(t, model, data)
        if due & DUE_PUSHES_OVER:
            self.t_hold_end = t
            if self.grip_test:
                self.phase = GRIP
            else:
                self._finish(t)
        if due & DUE_GRIP_OVER:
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
        start_hold(ctrl, self.tuning, model)
        self.hold_ref = center.copy()
        if self.tuning.hold_centre_gain > 0 and self.contact_u is not None:
            self._hold_path = ShiftedPath(ctrl.trajectory, HOLD_CENTRE_SHIFT_MAX)
            ctrl.trajectory = self._hold_path
            self._centre0 = self._centre(model, data)
            self._st[STEER] = 1.0  # (the compiled steps leave the centre feedback's updates to Python)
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
