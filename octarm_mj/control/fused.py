"""The controller's compiled step: eqs. (9)-(11) and everything around them in one call.

:meth:`TaskSpaceController.torque <octarm_mj.control.controller.TaskSpaceController.torque>`
runs, per call, the trajectory x_d(t), the integral's set-point shift, the sub-task
g(t), the model terms with the identified stiffness, the law of eqs. (9)-(11), the
disturbance observer, the vent, the stiffness identification and the integral's update.
When every one of these is a component defined in this package (the trajectories of
:mod:`octarm_mj.control.trajectory`, the sub-tasks of :mod:`octarm_mj.control.subtasks` and sums of up to
three of them), :func:`fused_kernel` does all of it in one compiled call on the
components' own parameter and state arrays; otherwise (a user's own callable) the
controller calls each piece from Python. Both paths call the same compiled kernels in
the same order, so they give the same torques (``tests/test_fused.py``).

A :class:`FusedPlan` binds one controller's components; the controller rebuilds it when
a component is replaced (new trajectory, sub-task, gains, task point, integral or vent).
The components' parameters are arrays too (a sub-task repacks its own when one of its
attributes is set; the trajectories are frozen), read at every call. Their states (the integral, observer,
identification, vent, curl ramp and path shift) are arrays that both paths update in
place, so a controller may switch between the paths at any call.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
from numba import njit, typeof, types
from numba.extending import typeof_impl

from octarm_mj.control.adaptation import adaptation_kernel, adapted_arrays_kernel
from octarm_mj.control.integral import integral_update_kernel
from octarm_mj.control.law import law_kernel
from octarm_mj.control.observer import observer_error, observer_kernel
from octarm_mj.control.subtask_kernels import MAX_PARTS, SUB_NP, SUB_ZERO, subtask_kernel
from octarm_mj.control.subtasks import subtask_spec
from octarm_mj.control.trajectory import NO_SHIFT, trajectory_kernel, trajectory_spec
from octarm_mj.control.vent import vent_kernel
from octarm_mj.model.dynamics import GAUSS_NODES, GAUSS_WEIGHTS
from octarm_mj.util.validation import all_finite, bad_state

__all__ = [
    "FusedPlan", "capture_unraisable", "fused_kernel", "fused_step_address", "status_message", "STATUS_OK",
    "NON_FINITE_TORQUE",
]  # fmt: skip

STATUS_OK = 0
# status codes of fused_kernel
NON_FINITE_STATE, NON_POSITIVE_LENGTH, PREDICTED_LENGTH, NON_FINITE_TORQUE = 1, 2, 3, 4
OBSERVER_ERROR, ADAPTATION_ERROR = 10, 20  # + the observer's own status (1 or 2)


@njit(cache=True)
def fused_kernel(
    t, q, qd, cp, arr, grav, nodes, weights, kp, kv, kn,
    tk, tp, ts, sk, sp0, sp1, sp2, s0, s1, s2,
    ip, ist, op, ost, base, ap, ast, rho, frozen, aop, aost, vp, vst,
    tau, info, obs, xd, qdd_cmd, e,
):  # fmt: skip  # pragma: no cover - compiled
    """One control step. cp = [lookahead h [s], predict (a previous call exists), section,
    fraction of the task point, sigma_min, lambda_max, compensate G, compensate D,
    integral on, observer on, identification on, vent on, the task inverse's W^-1 (6,)];
    the other inputs are the components' arrays (see :class:`FusedPlan`). Writes tau (6,),
    info (23,), obs (18,) as the law does, xd (3, 3) the trajectory, qdd_cmd (6,), e (3,)
    the error to the trajectory; returns a status (0: fine)."""
    bad = bad_state(q, qd)
    if bad != 0:
        return bad
    h = cp[0]
    qv = q
    qdv = qd
    if h > 0.0 and cp[1] != 0.0:
        qv = q + h * qd + (0.5 * h * h) * qdd_cmd
        qdv = qd + h * qdd_cmd
        t = t + h
        for i in range(3):
            if qv[i] <= 0:
                return PREDICTED_LENGTH
    trajectory_kernel(tk, tp, ts, t, xd)
    has_integ, has_obs, has_adapt, has_vent = cp[8] != 0.0, cp[9] != 0.0, cp[10] != 0.0, cp[11] != 0.0
    x_set = xd[0].copy()
    if has_integ:
        for i in range(3):
            x_set[i] = xd[0, i] + ip[i] * ist[i]
    gg = np.empty((2, 6))
    subtask_kernel(sk, sp0, sp1, sp2, s0, s1, s2, t, qv, qdv, gg)
    if has_adapt:
        a = np.empty_like(base)
        adapted_arrays_kernel(base, rho, a)
    else:
        a = arr
    law_kernel(
        a, grav, nodes, weights, qv, qdv, int(cp[2]), cp[3], x_set, xd[1].copy(), xd[2].copy(),
        kp, kv, kn, gg[0].copy(), gg[1].copy(), cp[4], cp[5], cp[6] != 0.0, cp[7] != 0.0,
        cp[12:18].copy(), tau, info, obs,
    )  # fmt: skip
    if has_obs:
        st = observer_kernel(op, ost, t, obs[0:6], obs[6:12], obs[12:18])
        if st != 0:
            return OBSERVER_ERROR + st
        for i in range(6):
            tau[i] -= ost[32 + i]
    if has_vent:
        vent_kernel(vp, vst, t, tau)
    if has_obs:
        for i in range(6):
            ost[20 + i] = tau[i]
    if has_adapt:
        st = adaptation_kernel(base, ap, ast, rho, frozen, aop, aost, t, qv, obs)
        if st != 0:
            return ADAPTATION_ERROR + st
        for i in range(6):
            aost[20 + i] = tau[i]
    for i in range(6):
        qdd_cmd[i] = info[17 + i]
    for i in range(3):
        e[i] = info[6 + i] - ip[i] * ist[i] if has_integ else info[6 + i]
    if has_integ:
        integral_update_kernel(ip, ist, t, e)
    if not all_finite(tau):
        return NON_FINITE_TORQUE
    return STATUS_OK


_NONE1 = np.zeros(1)
_NONE_P = np.zeros(SUB_NP)
_NONE39 = np.zeros(39)
_NONE11 = np.zeros(11)
_NONE_RHO = np.ones((2, 3))
_NONE_FROZEN = np.ones((2, 3), dtype=bool)


class FusedPlan:
    """One controller's components bound to :func:`fused_kernel`.

    Built by :meth:`build`; :meth:`step` runs one call. The plan holds references to the
    components' live state arrays, so it must be rebuilt when a component is replaced
    (the controller keys its plan on the components' identities).
    """

    def __init__(self, ctrl: Any, tr: tuple, parts: list) -> None:
        p = ctrl.params
        integ, ob, ad, vent = ctrl.integral, ctrl.observer, ctrl.adaptation, ctrl._vent
        self.cp = np.array(
            [
                ctrl.lookahead, 0.0, ctrl._sec, ctrl._f, ctrl.sigma_min, ctrl.lambda_max,
                float(ctrl.compensate_gravity), float(ctrl.compensate_damping),
                float(integ is not None), float(ob is not None), float(ad is not None),
                float(vent is not None), *ctrl._winv,
            ]
        )  # fmt: skip
        kinds = np.full(MAX_PARTS, SUB_ZERO, dtype=np.int64)
        params = [_NONE_P, _NONE_P, _NONE_P]
        states = [_NONE1, _NONE1, _NONE1]
        self._shifts: list[tuple[np.ndarray, np.ndarray]] = []
        for k, (kind, par, state, shift) in enumerate(parts):
            kinds[k] = kind
            params[k] = par
            states[k] = state
            if shift is not NO_SHIFT:
                self._shifts.append((par, shift))
        self.xd = np.empty((3, 3))
        self.e = np.empty(3)
        self.args = (
            self.cp, p.arrays, p.gravity_array, GAUSS_NODES, GAUSS_WEIGHTS,
            ctrl._kp, ctrl._kv, ctrl._kn,
            tr[0], tr[1], tr[2], kinds, params[0], params[1], params[2], states[0], states[1], states[2],
            integ.params if integ else _NONE11, integ.state if integ else _NONE11,
            ob.params if ob else _NONE39, ob.state if ob else _NONE39,
            ad._base if ad else p.arrays, ad.params if ad else _NONE11, ad.state if ad else _NONE1,
            ad.rho if ad else _NONE_RHO, ad.frozen if ad else _NONE_FROZEN,
            ad.observer.params if ad else _NONE39, ad.observer.state if ad else _NONE39,
            vent.params if vent else _NONE11, vent.state if vent else _NONE11,
            ctrl._tau, ctrl._info, ctrl._obs, self.xd, ctrl._qdd_cmd, self.e,
        )  # fmt: skip

    @staticmethod
    def build(ctrl: Any) -> FusedPlan | None:
        """The plan of the controller's current components, or None if one of them is
        not a compiled component (the controller then runs the Python path)."""
        tr = trajectory_spec(ctrl.trajectory)
        parts = subtask_spec(ctrl.subtask)
        if tr is None or parts is None:
            return None
        return FusedPlan(ctrl, tr, parts)

    def step(self, t: float, q: np.ndarray, qd: np.ndarray, *, predict: bool) -> int:
        """Run :func:`fused_kernel` (``predict``: a previous call succeeded, so lookahead
        may use its commanded acceleration); returns its status."""
        self.cp[1] = 1.0 if predict else 0.0
        for par, shift in self._shifts:
            par[38:44] = shift  # a weighted part's trajectory shift, as steered
        return int(fused_kernel(t, q, qd, *self.args))


class StepAddress(types.WrapperAddressProtocol):
    """One compiled overload of :func:`fused_kernel` as a first-class function: the
    address of its C wrapper and its signature (numba's wrapper address protocol)."""

    def __init__(self, address: int, signature: Any) -> None:
        self._address, self._signature = address, signature
        self.numba_type = types.FunctionType(signature)

    def __wrapper_address__(self) -> int:
        return self._address

    def signature(self) -> Any:
        return self._signature


@typeof_impl.register(StepAddress)
def _typeof_step_address(val: StepAddress, c: Any) -> Any:
    """Its numba type, built once: numba's own typeof for the protocol builds a
    FunctionType from the signature at every call of a kernel that takes it (about
    0.1 ms for this signature, once per compiled stretch of the MuJoCo loop)."""
    return val.numba_type


_ADDRESSES: dict[tuple, StepAddress] = {}


def fused_step_address(args: tuple) -> StepAddress:
    """:func:`fused_kernel` for the types of ``args`` (t, q, qd, then
    :attr:`FusedPlan.args`), compiled or loaded from numba's cache once per process, as
    a first-class function. A compiled caller that takes it as an argument calls it
    through its address; calling the kernel by name would link a copy of it into the
    caller's module, which numba optimizes again (seconds of compile time). An exception
    raised inside a call made this way does not propagate: numba hands it to
    ``sys.unraisablehook`` and the call returns 0 (:class:`~octarm_mj.plant.mujoco.stretches.Blocks`
    catches it there)."""
    tys = tuple(typeof(a) for a in args)
    found = _ADDRESSES.get(tys)
    if found is None:
        if tys not in fused_kernel.overloads:
            fused_kernel.compile(tys)
        cres: Any = fused_kernel.overloads[tys]
        address = cres.library.get_pointer_to_function(cres.fndesc.llvm_cfunc_wrapper_name)
        found = _ADDRESSES[tys] = StepAddress(address, cres.signature)
    return found


_CAPTURE = threading.local()  # this thread's list while capture_unraisable is active
_PREVIOUS_HOOK: Any = None


def _unraisable(u: Any) -> None:
    """sys.unraisablehook while installed: into this thread's capture list, if any; else
    to the hook it replaced."""
    into = getattr(_CAPTURE, "into", None)
    if into is not None:
        into.append(u.exc_value)
    elif _PREVIOUS_HOOK is not None:
        _PREVIOUS_HOOK(u)


@contextmanager
def capture_unraisable(into: list) -> Iterator[None]:
    """Within the block, exceptions handed to ``sys.unraisablehook`` on this thread (those
    raised inside a call through :func:`fused_step_address`) are appended to ``into``
    instead of printed; other threads' go to the hook as before. The first use installs a
    hook that forwards everything else to the one it replaced."""
    global _PREVIOUS_HOOK
    if sys.unraisablehook is not _unraisable:
        _PREVIOUS_HOOK, sys.unraisablehook = sys.unraisablehook, _unraisable
    outer = getattr(_CAPTURE, "into", None)
    _CAPTURE.into = into
    try:
        yield
    finally:
        _CAPTURE.into = outer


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
