"""The MuJoCo loop's compiled stretches: many control steps, ``mj_step`` included, per call.

Where no Python code has to run between two control steps (no event hook, or a hook that
says it is quiet until a time, :attr:`QuietHook.quiet_until`), :func:`run_mujoco
<octarm_mj.plant.mujoco.loop.run_mujoco>` runs whole stretches of steps in one compiled call,
:func:`block_kernel`: estimator and sensor noise (:mod:`octarm_mj.plant.mujoco.plant_io`'s kernels),
the controller's compiled step (:func:`~octarm_mj.control.fused.fused_kernel`), the actuator map,
the observer's applied torque, the log row, the MuJoCo pose of the task point and
``mj_step`` itself, called through ``ctypes`` on the same ``libmujoco`` the Python
bindings loaded. The arithmetic and its order are those of the Python loop, and MuJoCo is
deterministic, so a run gives the same log bit for bit either way
(``tests/plant/test_loop.py``).

A stretch returns to Python at its end (a hook's next call, a frame, a checkpoint, the
next noise block, at most :data:`MAX_BLOCK` steps), when the controller reports an error,
and when any MuJoCo warning counter changes; the Python loop then does what it always
does (messages, divergence, the hook). Only Linux, where the loaded library can be found
in ``/proc/self/maps``, gets the compiled stretches; elsewhere the loop stays in Python.
"""

from __future__ import annotations

import math
from typing import Any, Protocol

import numpy as np
from numba import njit

from octarm_mj.control.fused import CP_PREDICT, CP_SECTIONS, NON_FINITE_TORQUE, STATUS_OK, fused_step_address
from octarm_mj.control.law import info_slots
from octarm_mj.plant.mujoco.log import LOG_COLUMNS
from octarm_mj.plant.mujoco.plant_io import _sense
from octarm_mj.plant.mujoco.rows import (
    NO_HOOK_ARGS,
    CompiledHook,
    IoArrays,
    LogArrays,
    MjArrays,
    PoseArrays,
    RunArgs,
    actuate_row,
    log_state,
    log_task,
    measured_pose,
    no_row_hook,
    warned,
)  # fmt: skip
from octarm_mj.util.compiled import capture_unraisable, entry_point, function_address
from octarm_mj.util.validation import all_finite

from .mjraw import ARENA_GUARD, CLOCK_MONOTONIC, addresses, clock_function, mj_step_function

__all__ = ["MAX_BLOCK", "Blocks", "CompiledHook", "QuietHook", "block_kernel", "no_row_hook"]

MAX_BLOCK = 50  # control steps per compiled call at most (Ctrl-C and progress stay responsive)
# block_kernel's stop codes (>= 0: the controller's status of the step it stopped at)
DONE, WARNING, NON_FINITE_STATE, HANDBACK, AT_STOP_TIME, MEASURE_ERROR, RAISED = -1, -2, -3, -4, -5, -6, -7


class QuietHook(Protocol):
    """An ``on_step`` hook that can say how long it has nothing to do."""

    def __call__(self, t: float, model: Any, data: Any, controller: Any) -> int | None: ...

    def quiet_until(self, t: float) -> float:
        """The earliest time [s] (MuJoCo's clock) at which the hook must be called again,
        given it was just called at ``t``; calls before then would do nothing."""
        ...


@njit(cache=True)
def block_kernel(
    step, fstep, clock, hook, hook_args, r, mj, io, pose, lg, s, out
):  # pragma: no cover - compiled
    """Control steps r.k0 .. r.k1 - 1 of run_mujoco, fewer where one stops it: no row at
    or after MuJoCo time ``r.t_stop`` [s], and row r.n gets no physics step. Each row:
    the scenario's ``hook(t, hook_args)`` (True: hand the row back), sense, the
    controller's compiled step ``fstep(t, qm, qdm, s)`` (a first-class function on its
    :class:`~octarm_mj.control.fused.StepArrays`), actuate, log, ``r.n_sub`` calls
    ``step(m_ptr, d_ptr)``. ``r``, ``mj``, ``io``, ``pose``, ``lg``: :class:`RunArgs`,
    :class:`MjArrays`, :class:`IoArrays`, :class:`PoseArrays`, :class:`LogArrays`.

    Writes out = [rows logged, MuJoCo time after them, singular steps, MuJoCo time of the
    last row begun, wall time in ``step`` [s]] (``clock`` fills ``r.tspec``). Returns
    DONE; WARNING (a counter differs from warn0 after the row's physics step);
    NON_FINITE_STATE (the step left qpos or qvel non-finite); HANDBACK (the hook handed
    the row, not logged, to Python); AT_STOP_TIME (the row is at or after ``t_stop``);
    MEASURE_ERROR (the measured pose failed; the row not logged); RAISED (``fstep``
    raised at that row, not logged); or the controller's status at the row it stopped at
    (that row not logged)."""
    info, e, tau = s.out.info, s.out.e, s.out.tau
    i_lam = info_slots(e.shape[0], tau.shape[0])[5]
    n_sing, k, t, t_row, phys, code = 0, r.k0, r.t_now, r.t_now, 0.0, DONE
    while k < r.k1:
        if not (t < r.t_stop):
            code = AT_STOP_TIME
            break
        if hook(t, hook_args):
            code = HANDBACK
            break
        t_row = t
        if not (r.sensed and k == r.k0):  # (else the caller has sensed row k0)
            row = io.z[io.zk + (k - r.k0) - (1 if r.sensed else 0)] if io.noise else io.q
            _sense(mj.qpos, mj.qvel, io.hq, io.sq, io.hd, io.sd, io.L0, io.noise, io.ratio, row,
                   io.q, io.qd, io.qm, io.qdm)  # fmt: skip
        if k > r.k0:
            s.cp[CP_PREDICT] = 1.0  # the previous step succeeded: lookahead may use its acceleration
        e[0] = math.nan  # fstep writes e last: still NaN after a return of 0, it raised
        status = fstep(t - r.t0_sim, io.qm, io.qdm, s)
        if status == STATUS_OK and not (e[0] == e[0]):
            code = RAISED
            break
        if status != STATUS_OK:
            if status == NON_FINITE_TORQUE and info[i_lam] > 0.0:
                n_sing += 1
            code = status
            break
        if info[i_lam] > 0.0:
            n_sing += 1
        actuate_row(io, mj, tau)
        log_task(k, mj, s, pose, lg)
        if r.measured and not measured_pose(
            io.q, int(s.cp[CP_SECTIONS]), pose.u_pose, lg.x_mj[k], s.integ.state
        ):
            code = MEASURE_ERROR
            break
        log_state(k, mj, io, s, pose, lg)
        if k == r.n or (k == r.k1 - 1 and not r.step_last):
            k += 1
            break
        clock(CLOCK_MONOTONIC, r.tspec_ptr)
        c0 = r.tspec[0] + 1e-9 * r.tspec[1]
        for _ in range(r.n_sub):
            step(r.m_ptr, r.d_ptr)
            t += r.h
        clock(CLOCK_MONOTONIC, r.tspec_ptr)
        phys += (r.tspec[0] + 1e-9 * r.tspec[1]) - c0
        k += 1
        if warned(mj.warn, r.warn0):
            code = WARNING
            break
        if not (all_finite(mj.qpos) and all_finite(mj.qvel)):
            code = NON_FINITE_STATE
            break
    out[0], out[1], out[2], out[3], out[4] = k - r.k0, t, n_sing, t_row, phys
    return code


class Blocks:
    """One run_mujoco run's compiled stretches: the arrays :func:`block_kernel` works on,
    bound once; :meth:`run` runs one stretch from row k."""

    def __init__(self, model, data, controller, io, log, u_arr, sing, ix, *, n_sub, n, t0_sim) -> None:  # type: ignore[no-untyped-def]
        self.step = mj_step_function()
        self.narena = int(model.narena)
        self.ptrs = addresses(model, data)
        self.data, self.controller, self.io = data, controller, io
        self.n_sub, self.h, self.n, self.t0_sim = n_sub, float(model.opt.timestep), n, t0_sim
        self.act = np.ascontiguousarray(ix.act, dtype=np.int64)
        self.warn = data.warning.number  # a view of MuJoCo's counters
        self.warn0 = self.warn.copy()  # the run's own start: any change hands over to Python
        self.u_pose = np.zeros(1)
        self.pose = PoseArrays(
            np.ascontiguousarray(ix.point_body), np.ascontiguousarray(ix.hinge_qpos), self.u_pose
        )
        self.logs = LogArrays(**{key: log[key] for key in LOG_COLUMNS[:-2]}, u=u_arr, singular=sing)
        self.mj = MjArrays(data.qpos, data.qvel, data.ctrl, self.act, self.warn, data.xpos)
        self.no_hook = CompiledHook(function_address(no_row_hook, (0.0, NO_HOOK_ARGS)), NO_HOOK_ARGS)
        self.out = np.zeros(5)
        self.clock = clock_function()
        self.ts = np.zeros(2, dtype=np.int64)
        self.ts_ptr = int(self.ts.ctypes.data)
        self.physics_s, self.t_row, self.t_after = 0.0, 0.0, 0.0
        self._status_args: tuple = ()
        self._measure_row, self.k_start, self.in_call = 0, 0, False
        self._plan: Any = None
        self._fstep: Any = None  # the plan's fused_kernel as a first-class function
        self._entries: dict[tuple, Any] = {}  # block_kernel's compiled entries (_kernel)
        self.raised: BaseException = RuntimeError()  # what it raised (code RAISED)

    def rows_logged_by(self, k: int) -> int:
        """The rows logged before row k, counting those of a compiled call that returned
        but whose rows the caller has not recorded yet (``in_call``; a Ctrl-C)."""
        return max(k, self.k_start + int(self.out[0])) if self.in_call else k

    @staticmethod
    def make(model, data, controller, io, log, u_arr, sing, ix, *, n_sub, n, t0_sim) -> Blocks | None:  # type: ignore[no-untyped-def]
        """The run's stretches, or None where they cannot run: no library, or a controller
        other than a :class:`~octarm_mj.control.controller.TaskSpaceController` itself (a subclass
        may change what a step does, so it keeps the Python loop)."""
        from octarm_mj.control.controller import TaskSpaceController

        if (
            mj_step_function() is None
            or clock_function() is None
            or type(controller) is not TaskSpaceController
        ):
            return None
        return Blocks(model, data, controller, io, log, u_arr, sing, ix, n_sub=n_sub, n=n, t0_sim=t0_sim)

    def run(
        self,
        k: int,
        k1: int,
        t_stop: float,
        hook: CompiledHook | None = None,
        *,
        step: bool = True,
        sensed: bool = False,
    ) -> tuple[int, int] | None:
        """Rows k .. k1 - 1 (fewer: see :func:`block_kernel`); returns (rows logged, code),
        or None when the controller's step is not compiled whole (a trajectory or
        sub-task of the user's own).
        ``hook``: the scenario's compiled per-row work (its ``compiled_events(data)``), or
        None."""
        c = self.controller
        plan = c.compiled_plan()
        integ = c.integral
        if plan is None:
            return None
        d = self.data
        if d.maxuse_arena + d.maxuse_stack > ARENA_GUARD * self.narena:
            return None  # (see mjraw.mj_step_function: a fatal error must reach Python)
        io = self.io
        z, zk, avail = io.noise_rows()
        k1 = min(k1, k + MAX_BLOCK, k + avail + (1 if sensed else 0))
        plan.cp[CP_PREDICT] = 1.0 if c.n_calls > 0 else 0.0
        self.u_pose[0] = c.u
        ob, ad = c.observer, c.adaptation
        t_now = float(d.time)
        hq, sq, hd, sd = io._idx
        self.out[0] = 0.0
        # until the caller has recorded the rows (clears in_call), a Ctrl-C keeps them too
        self.k_start, self.in_call = k, True
        if plan is not self._plan:
            self._plan, self._fstep = plan, fused_step_address((0.0, io.qm, io.qdm, plan.args))
        hook = hook if hook is not None else self.no_hook
        r = RunArgs(
            self.ts, self.ts_ptr, self.ptrs[0], self.ptrs[1], self.n_sub, self.h, k, k1, self.n, t_stop,
            t_now, self.t0_sim, integ is not None and integ.measured, step, sensed, self.warn0,
        )  # fmt: skip
        ioa = IoArrays(
            hq, sq, hd, sd, io._L0, io.noise, io._ratio, z, zk, io.q, io.qd, io.qm, io.qdm, io.lo, io.hi,
            io.ctrl, io.tau_applied, ob.state if ob is not None else _NONE,
            ad.observer.state if ad is not None else _NONE, integ.state if integ is not None else _NONE,
        )  # fmt: skip
        args = (self.step, self._fstep, self.clock, hook.fn, hook.args, r, self.mj, ioa, self.pose, self.logs,
                plan.args, self.out)  # fmt: skip
        raised: list[BaseException | None] = []  # (see util.compiled.function_address)
        with capture_unraisable(raised):
            code = self._kernel(plan, hook, args)(*args)
        rows, t_end, n_sing = int(self.out[0]), float(self.out[1]), int(self.out[2])
        self.physics_s += float(self.out[4])
        code = int(code)
        if raised and code != RAISED:
            code = RAISED  # (a raise the kernel's marker missed: caught at the stretch's end)
        if code == RAISED:
            self.raised = raised[0] if raised and raised[0] is not None else RuntimeError("the step failed")
        touched = rows + (1 if code >= 0 or code in (MEASURE_ERROR, RAISED) else 0)
        io.consume(touched - (1 if sensed and touched > 0 else 0))
        self._book(plan, k, rows, code, n_sing, t_end)
        self.t_row = self._last_row_time(k, rows, t_end)
        self.t_after = t_end
        if code >= 0:
            self._status_args = (code, t_end - self.t0_sim, io.qm.copy(), io.qdm.copy())
        if code == MEASURE_ERROR:
            self._measure_row = k + rows
        return rows, code

    def _book(self, plan: Any, k: int, rows: int, code: int, n_sing: int, t_end: float) -> None:
        """The controller's record of a stretch's calls, as torque() keeps it: the counts,
        and the state of the last call."""
        c = self.controller
        c.used_compiled = True
        if (code >= 0 and code != NON_FINITE_TORQUE) or code == RAISED:  # the failed call kept no record
            c.n_calls += rows
            c.n_singular += n_sing
        elif rows or code in (NON_FINITE_TORQUE, MEASURE_ERROR):
            extra = code in (NON_FINITE_TORQUE, MEASURE_ERROR)
            called = rows + (1 if extra else 0)
            singular_last = c.last_step_singular
            c.n_calls += called - 1
            c.n_singular += n_sing - int(singular_last)
            t_last = t_end if extra else self._last_row_time(k, rows, t_end)
            t_ctrl = t_last - self.t0_sim
            if c.lookahead > 0.0 and c.n_calls > 0:
                t_ctrl += c.lookahead
            c.record_step(t_ctrl, plan.xd[0], plan.e)

    def _kernel(self, plan: Any, hook: CompiledHook, args: tuple) -> Any:
        """block_kernel's compiled entry for these argument types, typed once per plan and
        hook, kept for each pair a run alternates between (numba's dispatcher would type the
        named argument groups field by field in Python at every stretch, about 2 ms); the
        groups' own fields keep their types within a run."""
        key = (id(plan), id(hook.fn), type(hook.args))
        found = self._entries.get(key)
        if found is None:
            if len(self._entries) > 16:  # (plans of a long run: keep the table small)
                self._entries.clear()
            # the plan and the hook's function kept alive with it, so their ids stay theirs
            found = self._entries[key] = (entry_point(block_kernel, args), plan, hook.fn)
        return found[0]

    def warm(self) -> None:
        """Compile the kernel (a stretch of no rows) before the run is timed."""
        self.run(0, 0, 0.0, None, step=False)

    def _last_row_time(self, k: int, rows: int, t_end: float) -> float:
        """MuJoCo's time at the last row logged (before its physics step)."""
        return t_end if rows == 0 else float(self.out[3])

    def measure_message(self) -> str:
        """The text of the error the integral's measured pose raised (the Python path's)."""
        from octarm_mj.model.kinematics import pose

        k, c = self._measure_row, self.controller
        try:
            c.integral.measure(pose(self.io.q, c.u) - self.logs.x_mj[k])
        except ValueError as exc:
            return str(exc)
        return "the measured pose could not be computed"

    def message(self, code: int) -> str:
        """The text of the controller's error the last stretch stopped at."""
        from octarm_mj.control.fused import status_message

        status, t, q, qd = self._status_args
        if status == NON_FINITE_TORQUE and self.controller.lookahead > 0.0 and self.controller.n_calls > 1:
            t += self.controller.lookahead
        return status_message(self.controller, status, t, q, qd)


_NONE = np.zeros(1)
