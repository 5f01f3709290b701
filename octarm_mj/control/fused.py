"""The controller's compiled step: eqs. (9)-(11) and everything around them in one call.

:meth:`TaskSpaceController.torque <octarm_mj.control.controller.TaskSpaceController.torque>`
runs, per call, the trajectory x_d(t), the integral's set-point shift, the sub-task
g(t), the model terms with the identified stiffness, the law of eqs. (9)-(11), the
disturbance observer, the vent, the stiffness identification and the integral's update.
:func:`fused_kernel` does all of it in one compiled call on the components' own
parameter and state arrays. A trajectory or sub-task that is not one of this package's
(the trajectories of :mod:`octarm_mj.control.trajectory`, the sub-tasks of
:mod:`octarm_mj.control.subtasks` and sums of up to three of them) is *given*: the
controller calls it from Python at the state :func:`predicted_state` gives and hands its
values in (``TRAJ_GIVEN``, ``SUB_GIVEN``); everything else is the same compiled call.

A :class:`FusedPlan` binds one controller's components; the controller rebuilds it when
a component is replaced (new trajectory, sub-task, gains, task point, integral or vent).
The components' parameters are arrays too (a sub-task repacks its own when one of its
attributes is set; the trajectories are frozen), read at every call. Their states (the integral, observer,
identification, vent, curl ramp and path shift) are arrays the step updates in place.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numba import njit

from octarm_mj.control.adaptation import adaptation_kernel, adapted_arrays_kernel
from octarm_mj.control.integral import integral_update_kernel
from octarm_mj.control.law import info_slots, law_kernel
from octarm_mj.control.observer import observer_error, observer_kernel, observer_slots
from octarm_mj.control.subtasks import MAX_PARTS, SUB_GIVEN, SUB_NP, SUB_ZERO, subtask_kernel, subtask_spec
from octarm_mj.control.trajectory import NO_SHIFT, TRAJ_GIVEN, TRAJ_NP, trajectory_kernel, trajectory_spec
from octarm_mj.control.vent import vent_kernel
from octarm_mj.model.dynamics import GAUSS_NODES, GAUSS_WEIGHTS
from octarm_mj.util.compiled import FunctionAddress, capture_unraisable, entry_point, function_address
from octarm_mj.util.validation import all_finite, bad_state

__all__ = [
    "CP_PREDICT", "CP_SECTIONS", "CP_WINV",
    "FusedPlan", "StepArrays", "capture_unraisable", "fused_kernel", "fused_step_address", "predicted_state",
    "status_message", "STATUS_OK", "NON_FINITE_TORQUE",
]  # fmt: skip

STATUS_OK = 0
# status codes of fused_kernel
NON_FINITE_STATE, NON_POSITIVE_LENGTH, PREDICTED_LENGTH, NON_FINITE_TORQUE = 1, 2, 3, 4
OBSERVER_ERROR, ADAPTATION_ERROR = 10, 20  # + the observer's own status (1 or 2)
# the slots of StepArrays.cp that callers outside this module read or set
CP_PREDICT, CP_SECTIONS, CP_WINV = 1, 12, 13


class ModelArrays(NamedTuple):
    """The model's packed parameters (:attr:`ArmParams.arrays`), gravity and the Gauss
    nodes and weights of its integrals."""

    arr: np.ndarray
    grav: np.ndarray
    nodes: np.ndarray
    weights: np.ndarray


class GainArrays(NamedTuple):
    """The diagonals of K_p, K_v (m,) and K_N (n,) of eqs. (10)-(11)."""

    kp: np.ndarray
    kv: np.ndarray
    kn: np.ndarray


class TrajectoryArrays(NamedTuple):
    """The trajectory's kind, parameters and state (:func:`trajectory_spec`)."""

    kind: np.ndarray
    params: np.ndarray
    state: np.ndarray


class SubtaskArrays(NamedTuple):
    """Up to :data:`MAX_PARTS` sub-task parts: their kinds, parameters and states."""

    kinds: np.ndarray
    p0: np.ndarray
    p1: np.ndarray
    p2: np.ndarray
    s0: np.ndarray
    s1: np.ndarray
    s2: np.ndarray


class ComponentArrays(NamedTuple):
    """A component's parameters and state (integral, observer, vent)."""

    params: np.ndarray
    state: np.ndarray


class AdaptationArrays(NamedTuple):
    """The stiffness identification: the model's unadapted arrays, its parameters and
    state, the identified factors rho (2, sections), which are frozen, and its observer."""

    base: np.ndarray
    params: np.ndarray
    state: np.ndarray
    rho: np.ndarray
    frozen: np.ndarray
    obs_params: np.ndarray
    obs_state: np.ndarray


class StepOutputs(NamedTuple):
    """What one step writes: tau (n,), info (:class:`~octarm_mj.control.law.InfoSlots`),
    obs (3 n,) as the law does, xd (3, m) the trajectory, qdd_cmd (n,), e (m,) the error
    to the trajectory, g (2, n) the sub-task's g and g_dot. A trajectory or sub-task
    given by the caller (``TRAJ_GIVEN``, ``SUB_GIVEN``) is read from xd or g instead."""

    tau: np.ndarray
    info: np.ndarray
    obs: np.ndarray
    xd: np.ndarray
    qdd_cmd: np.ndarray
    e: np.ndarray
    g: np.ndarray


class StepArrays(NamedTuple):
    """Everything :func:`fused_kernel` reads and writes besides (t, q, qd), by component.
    ``cp`` = [lookahead h [s], predict (a previous call exists), section, fraction of the
    task point, sigma_min, lambda_max, compensate G, compensate D, integral on, observer
    on, identification on, vent on, the number of sections, the task inverse's W^-1 (n,)]."""

    cp: np.ndarray
    model: ModelArrays
    gains: GainArrays
    traj: TrajectoryArrays
    sub: SubtaskArrays
    integ: ComponentArrays
    obs: ComponentArrays
    adapt: AdaptationArrays
    vent: ComponentArrays
    out: StepOutputs


@njit(cache=True)
def predicted_state(t, q, qd, cp, qdd_cmd):  # pragma: no cover - compiled
    """The state the step works on: (status, t, q, qd) as measured, or with a lookahead
    h = cp[0] [s] after a previous call (cp[1] != 0) predicted h ahead on the commanded
    acceleration qdd_cmd (n,). A status != 0: a bad state (non-finite, a length <= 0,
    a predicted length <= 0; the lengths are q's first cp[CP_SECTIONS] entries)."""
    nsec = int(cp[CP_SECTIONS])
    bad = bad_state(q, qd, nsec)
    qv = q
    qdv = qd
    if bad != 0:
        return bad, t, qv, qdv
    h = cp[0]
    if h > 0.0 and cp[CP_PREDICT] != 0.0:
        qv = q + h * qd + (0.5 * h * h) * qdd_cmd
        qdv = qd + h * qdd_cmd
        t = t + h
        for i in range(nsec):
            if qv[i] <= 0:
                return PREDICTED_LENGTH, t, qv, qdv
    return 0, t, qv, qdv


@njit(cache=True)
def fused_kernel(t, q, qd, s):  # pragma: no cover - compiled
    """One step at t [s] on the measured q, qd (n,) and the components' arrays ``s``
    (:class:`StepArrays`); writes ``s.out``, returns a status (0: fine)."""
    n, m = q.shape[0], s.out.e.shape[0]
    cp, ad, o = s.cp, s.adapt, s.out
    arr, grav, nodes, weights = s.model.arr, s.model.grav, s.model.nodes, s.model.weights
    kp, kv, kn, ip, ist = s.gains.kp, s.gains.kv, s.gains.kn, s.integ.params, s.integ.state
    op, ost, vp, vst = s.obs.params, s.obs.state, s.vent.params, s.vent.state
    base, ap, ast, rho, frozen, aop, aost = ad.base, ad.params, ad.state, ad.rho, ad.frozen, ad.obs_params, ad.obs_state  # noqa: E501  # fmt: skip
    tau, info, obs, xd, qdd_cmd, e = o.tau, o.info, o.obs, o.xd, o.qdd_cmd, o.e
    bad, t, qv, qdv = predicted_state(t, q, qd, cp, qdd_cmd)
    if bad != 0:
        return bad
    if s.traj.kind != TRAJ_GIVEN:
        trajectory_kernel(s.traj.kind, s.traj.params, s.traj.state, t, n, xd)
    has_integ, has_obs, has_adapt, has_vent = cp[8] != 0.0, cp[9] != 0.0, cp[10] != 0.0, cp[11] != 0.0
    x_set = xd[0].copy()
    if has_integ:
        for i in range(m):
            x_set[i] = xd[0, i] + ip[i] * ist[i]
    gg = o.g
    sb = s.sub
    if sb.kinds[0] != SUB_GIVEN:
        subtask_kernel(sb.kinds, sb.p0, sb.p1, sb.p2, sb.s0, sb.s1, sb.s2, t, qv, qdv, gg)
    if has_adapt:
        a = np.empty_like(base)
        adapted_arrays_kernel(base, rho, a)
    else:
        a = arr
    law_kernel(
        a, grav, nodes, weights, qv, qdv, int(cp[2]), cp[3], x_set, xd[1].copy(), xd[2].copy(),
        kp, kv, kn, gg[0].copy(), gg[1].copy(), cp[4], cp[5], cp[6] != 0.0, cp[7] != 0.0,
        cp[CP_WINV : CP_WINV + n].copy(), tau, info, obs,
    )  # fmt: skip
    o_slots = observer_slots(n)
    o_tau, o_est = o_slots[5], o_slots[7]
    if has_obs:
        st = observer_kernel(op, ost, t, obs[0:n], obs[n : 2 * n], obs[2 * n : 3 * n])
        if st != 0:
            return OBSERVER_ERROR + st
        for i in range(n):
            tau[i] -= ost[o_est + i]
    if has_vent:
        vent_kernel(vp, vst, t, qv, tau)
    if has_obs:
        for i in range(n):
            ost[o_tau + i] = tau[i]
    if has_adapt:
        st = adaptation_kernel(base, ap, ast, rho, frozen, aop, aost, t, qv, obs)
        if st != 0:
            return ADAPTATION_ERROR + st
        for i in range(n):
            aost[o_tau + i] = tau[i]
    _, _, i_e, _, _, _, i_qdd, _ = info_slots(m, n)
    for i in range(n):
        qdd_cmd[i] = info[i_qdd + i]
    for i in range(m):
        e[i] = info[i_e + i] - ip[i] * ist[i] if has_integ else info[i_e + i]
    if has_integ:
        integral_update_kernel(ip, ist, t, e)
    if not all_finite(tau):
        return NON_FINITE_TORQUE
    return STATUS_OK


_NONE1 = np.zeros(1)
_NONE_P = np.zeros(SUB_NP)
_NONE_TP = np.zeros(TRAJ_NP)
_NONE_RHO = np.ones((2, 1))  # (the placeholders of a component that is off: never read)
_NONE_FROZEN = np.ones((2, 1), dtype=bool)


class FusedPlan:
    """One controller's components bound to :func:`fused_kernel`.

    Built by :meth:`build`; :meth:`step` runs one call. The plan holds references to the
    components' live state arrays, so it must be rebuilt when a component is replaced
    (the controller keys its plan on the components' identities).
    """

    traj_given = False
    sub_given = False

    def __init__(self, ctrl: Any, tr: tuple, parts: list) -> None:
        p = ctrl.params
        dims = p.dims
        integ, ob, ad, vent = ctrl.integral, ctrl.observer, ctrl.adaptation, ctrl._vent
        self.cp = np.array(
            [
                ctrl.lookahead, 0.0, ctrl._sec, ctrl._f, ctrl.sigma_min, ctrl.lambda_max,
                float(ctrl.compensate_gravity), float(ctrl.compensate_damping),
                float(integ is not None), float(ob is not None), float(ad is not None),
                float(vent is not None), float(dims.sections), *ctrl._winv,
            ]
        )  # fmt: skip
        kinds = np.full(MAX_PARTS, SUB_ZERO, dtype=np.int64)
        params = [_NONE_P, _NONE_P, _NONE_P]
        states = [_NONE1, _NONE1, _NONE1]
        for k, (kind, par, state) in enumerate(parts):
            kinds[k] = kind
            params[k] = par
            states[k] = state
        self.xd = np.empty((3, dims.n_task))
        self.e = np.empty(dims.n_task)
        self.g = np.empty((2, dims.n_q))
        self._entry: Any = None  # fused_kernel's entry for this plan's argument types
        self.args = StepArrays(
            self.cp,
            ModelArrays(p.arrays, p.gravity_array, GAUSS_NODES, GAUSS_WEIGHTS),
            GainArrays(ctrl._kp, ctrl._kv, ctrl._kn),
            TrajectoryArrays(tr[0], tr[1], tr[2]),
            SubtaskArrays(kinds, params[0], params[1], params[2], states[0], states[1], states[2]),
            ComponentArrays(integ.params, integ.state) if integ else ComponentArrays(_NONE1, _NONE1),
            ComponentArrays(ob.params, ob.state) if ob else ComponentArrays(_NONE1, _NONE1),
            AdaptationArrays(
                ad._base, ad.params, ad.state, ad.rho, ad.frozen, ad.observer.params, ad.observer.state
            )
            if ad
            else AdaptationArrays(p.arrays, _NONE1, _NONE1, _NONE_RHO, _NONE_FROZEN, _NONE1, _NONE1),
            ComponentArrays(vent.params, vent.state) if vent else ComponentArrays(_NONE1, _NONE1),
            StepOutputs(ctrl._tau, ctrl._info, ctrl._obs, self.xd, ctrl._qdd_cmd, self.e, self.g),
        )

    @staticmethod
    def build(ctrl: Any, *, given: bool = False) -> FusedPlan:
        """The plan of the controller's current components. A trajectory or sub-task that
        is not one of this package's (or every one, with ``given``) is given: the caller
        evaluates it before each step (:meth:`given_state`, then :meth:`give`)."""
        tr = None if given else trajectory_spec(ctrl.trajectory)
        parts = None if given else subtask_spec(ctrl.subtask)
        plan = FusedPlan(
            ctrl,
            (TRAJ_GIVEN, _NONE_TP, NO_SHIFT) if tr is None else tr,
            [(SUB_GIVEN, _NONE_P, _NONE1)] if parts is None else parts,
        )
        plan.traj_given, plan.sub_given = tr is None, parts is None
        return plan

    @property
    def compiled(self) -> bool:
        """Whether the whole step is compiled (no piece given by the caller)."""
        return not (self.traj_given or self.sub_given)

    def given_state(self, t: float, q: np.ndarray, qd: np.ndarray, *, predict: bool) -> tuple:
        """(status, t, q, qd) at which the given pieces are evaluated for a step at t [s]
        on the measured q, qd (n,) (:func:`predicted_state`, as the step computes it)."""
        self.cp[CP_PREDICT] = 1.0 if predict else 0.0
        return predicted_state(t, q, qd, self.cp, self.args.out.qdd_cmd)

    def give(self, x: Any = None, g: Any = None) -> None:
        """The given pieces' values for the coming step: x = (x_d, xd_dot, xd_ddot), each
        (m,) [the task pose's units and rates]; g = (g, g_dot), each (n,)."""
        if x is not None:
            for i in range(3):
                self.xd[i] = x[i]
        if g is not None:
            self.g[0], self.g[1] = g[0], g[1]

    def step(self, t: float, q: np.ndarray, qd: np.ndarray, *, predict: bool) -> int:
        """Run :func:`fused_kernel` (``predict``: a previous call succeeded, so lookahead
        may use its commanded acceleration); returns its status."""
        self.cp[CP_PREDICT] = 1.0 if predict else 0.0
        if not (q.flags.writeable and qd.flags.writeable):  # (another array type: dispatch)
            return int(fused_kernel(t, q, qd, self.args))
        if self._entry is None:  # t float, q and qd C-contiguous float (n,): the controller's
            self._entry = entry_point(fused_kernel, (t, q, qd, self.args))
        return int(self._entry(t, q, qd, self.args))


def fused_step_address(args: tuple) -> FunctionAddress:
    """:func:`fused_kernel` for the types of ``args`` (t, q, qd, then
    :attr:`FusedPlan.args`) as a first-class function
    (:func:`~octarm_mj.util.compiled.function_address`)."""
    return function_address(fused_kernel, args)


def status_message(ctrl: Any, status: int, t: float, q: np.ndarray, qd: np.ndarray) -> str:
    """The message the Python path raises for a :func:`fused_kernel` status."""
    if status == NON_FINITE_STATE:
        return f"controller got non-finite state at t={t}: q={q}, qd={qd}"
    if status == NON_POSITIVE_LENGTH:
        return f"controller got non-positive section length at t={t}: q={q}"
    if status == PREDICTED_LENGTH:
        return f"predicted section length non-positive at t={t + ctrl.lookahead}: q={q}"
    if status == NON_FINITE_TORQUE:
        return f"controller produced a non-finite torque at t={t}"
    ob = ctrl.observer if status < ADAPTATION_ERROR else ctrl.adaptation.observer
    return observer_error(ob.state, ob.params, t, status % 10)
