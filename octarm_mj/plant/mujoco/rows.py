"""One row of the MuJoCo loop's compiled stretches, in named pieces: the argument groups
of :func:`~octarm_mj.plant.mujoco.stretches.block_kernel` (:class:`RunArgs`,
:class:`MjArrays`, :class:`IoArrays`, :class:`PoseArrays`, :class:`LogArrays`), a
scenario's :class:`CompiledHook`, and the row's small kernels: the integral's measured
pose, the log row, the warning check.
"""

from __future__ import annotations

import math
from collections import namedtuple
from typing import Any, NamedTuple, cast

import numpy as np
from numba import njit

from octarm_mj.control.integral import integral_measure_kernel
from octarm_mj.control.law import info_slots
from octarm_mj.control.observer import observer_slots
from octarm_mj.model.arm import task_point
from octarm_mj.model.kinematics import split_u
from octarm_mj.plant.mujoco.hardware import applied_kernel, material_pose_gather
from octarm_mj.plant.mujoco.log import LOG_COLUMNS
from octarm_mj.plant.mujoco.plant_io import _actuate
from octarm_mj.util.compiled import FunctionAddress

__all__ = [
    "NO_HOOK_ARGS", "CompiledHook", "IoArrays", "LogArrays", "MjArrays", "PoseArrays", "RunArgs",
    "actuate_row", "log_state", "log_task", "measured_pose", "no_row_hook", "warned",
]  # fmt: skip


class RunArgs(NamedTuple):
    """A stretch's rows and clock: the timespec ``tspec`` at address ``tspec_ptr`` (the
    clock's), mjModel and mjData addresses, physics steps per row ``n_sub``, the timestep
    ``h`` [s], rows k0 .. k1 - 1 of a run of n + 1, no row at or after MuJoCo time
    ``t_stop`` [s], MuJoCo's time at row k0 ``t_now`` [s], the run's start ``t0_sim`` [s],
    whether the integral's measured pose is updated, whether row k1 - 1 gets its physics
    step, whether the caller has sensed row k0 (``sensed``), and the warning counters at
    the run's start ``warn0``."""

    tspec: np.ndarray
    tspec_ptr: int
    m_ptr: int
    d_ptr: int
    n_sub: int
    h: float
    k0: int
    k1: int
    n: int
    t_stop: float
    t_now: float
    t0_sim: float
    measured: bool
    step_last: bool
    sensed: bool
    warn0: np.ndarray


class MjArrays(NamedTuple):
    """Views of MuJoCo's arrays: qpos, qvel, ctrl, the arm's motor indices ``act``, the
    warning counters, xpos."""

    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    act: np.ndarray
    warn: np.ndarray
    xpos: np.ndarray


class IoArrays(NamedTuple):
    """The estimator's joint indices (hq, sq, hd, sd) and rest lengths, the noise (on,
    its ratio, the noise block z from row zk), the estimate and the measurement (q, qd,
    qm, qdm), the motors' ranges, the controls c, the applied torque and the observers'
    states that are told it, and the integral's state that is told whether a motor was
    clipped (size 1: none)."""

    hq: np.ndarray
    sq: np.ndarray
    hd: np.ndarray
    sd: np.ndarray
    L0: np.ndarray
    noise: bool
    ratio: float
    z: np.ndarray
    zk: int
    q: np.ndarray
    qd: np.ndarray
    qm: np.ndarray
    qdm: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    c: np.ndarray
    tau_app: np.ndarray
    obs_state: np.ndarray
    ad_state: np.ndarray
    int_state: np.ndarray


class PoseArrays(NamedTuple):
    """What MuJoCo's pose of the task point is gathered from: the point's bodies, the
    hinges' qpos indices, the task point u."""

    point_body: np.ndarray
    hinge_qpos: np.ndarray
    u_pose: np.ndarray


# The run's log rows (:class:`~octarm_mj.plant.mujoco.log.MjLog`'s arrays of one row per
# control step), by MjLog's names.
LogArrays: Any = cast(Any, namedtuple)("LogArrays", LOG_COLUMNS)


class CompiledHook(NamedTuple):
    """A scenario's per-row work inside the stretches: ``fn(t, args) -> bool`` as a
    first-class function (:func:`~octarm_mj.util.compiled.function_address`), called
    first in each row at MuJoCo time t [s]; True hands the row, untouched, back to the
    Python hook. ``args``: its arrays (any tuple the function takes)."""

    fn: FunctionAddress
    args: tuple


@njit(cache=True)
def no_row_hook(t, args):  # pragma: no cover - compiled
    """The hook of a run without compiled events: nothing to do."""
    return False


NO_HOOK_ARGS = (np.zeros(1),)


@njit(cache=True)
def measured_pose(q, nsec, u_pose, x_mj, ist):  # pragma: no cover - compiled
    """The integral's measured pose: MuJoCo's, plus the sensor noise as the controller's
    own pose carries it (TaskIntegral.measure of pose(q) - x_mj, x_mj (m,)); False if it
    failed (a non-finite pose, or one of the nsec lengths of q not > 0)."""
    m, n = x_mj.shape[0], q.shape[0]
    for i in range(nsec):
        if not (q[i] > 0.0):
            return False
    sec, f = split_u(u_pose[0])
    kin = np.empty((2 + 2 * m, n))
    task_point(q, np.zeros(n), sec, f, kin)
    o = np.empty(m)
    for i in range(m):
        o[i] = kin[0, i] - x_mj[i]
        if not math.isfinite(o[i]):
            return False
    integral_measure_kernel(ist, o)
    return True


@njit(cache=True)
def log_task(k, mj, s, pose, lg):  # pragma: no cover - compiled
    """Row k of the log's task-space columns and MuJoCo's pose of the task point."""
    info, xd, e = s.out.info, s.out.xd, s.out.e
    m, n = e.shape[0], s.out.tau.shape[0]
    sx, _, _, sen, _, _, _, _ = info_slots(m, n)
    for i in range(m):
        lg.x[k, i] = info[sx + i]
        lg.x_d[k, i] = xd[0, i]
        lg.e[k, i] = e[i]
    for i in range(n):
        lg.e_N[k, i] = info[sen + i]
    material_pose_gather(mj.xpos, mj.qpos, pose.point_body, pose.hinge_qpos, pose.u_pose, lg.x_mj[k : k + 1])


@njit(cache=True)
def log_state(k, mj, io, s, pose, lg):  # pragma: no cover - compiled
    """Row k's state, controls, estimate, measurement and torque."""
    lg.u[k] = pose.u_pose[0]
    n = io.q.shape[0]
    lg.singular[k] = s.out.info[info_slots(s.out.e.shape[0], n)[5]] > 0.0
    for i in range(mj.qpos.shape[0]):
        lg.qpos[k, i] = mj.qpos[i]
    for i in range(mj.qvel.shape[0]):
        lg.qvel[k, i] = mj.qvel[i]
    for i in range(mj.ctrl.shape[0]):
        lg.ctrl[k, i] = mj.ctrl[i]
    for i in range(n):
        lg.q_hat[k, i] = io.q[i]
        lg.qd_hat[k, i] = io.qd[i]
        lg.q_meas[k, i] = io.qm[i]
        lg.tau[k, i] = s.out.tau[i]


@njit(cache=True)
def warned(warn, warn0):  # pragma: no cover - compiled
    """Whether any MuJoCo warning counter differs from the run's start."""
    for i in range(warn.shape[0]):
        if warn[i] != warn0[i]:
            return True
    return False


@njit(cache=True)
def actuate_row(io, mj, tau):  # pragma: no cover - compiled
    """The motors' controls for torque ``tau`` (n,) into MuJoCo's ctrl, and the torque
    they apply told to the observers (their states' applied-torque entries), whether a
    motor was clipped told to the integral (its state's last entry)."""
    n = tau.shape[0]
    st = observer_slots(n)[5]
    clipped = _actuate(io.qm, tau, io.lo, io.hi, io.c)
    if io.int_state.shape[0] > 1:
        io.int_state[io.int_state.shape[0] - 1] = 1.0 if clipped else 0.0
    for i in range(mj.act.shape[0]):
        mj.ctrl[mj.act[i]] = io.c[i]
    applied_kernel(io.qm, io.c, io.tau_app)
    if io.obs_state.shape[0] > 1:
        for i in range(n):
            io.obs_state[st + i] = io.tau_app[i]
    if io.ad_state.shape[0] > 1:
        for i in range(n):
            io.ad_state[st + i] = io.tau_app[i]
