"""The plant loop on MuJoCo: estimator -> controller -> actuator map -> physics (ZOH).

Per control period ``control_dt`` (default 1 ms): read q-hat and its rate from the segment
joints (:func:`octarm_mj.plant.mujoco.hardware.estimate`), add sensor noise (as in the
analytic simulation), call the *same* :class:`~octarm_mj.control.controller.TaskSpaceController`
that drives the analytic model, map its tau to the six motors by virtual work, clip to
the motors' ranges, and hold the controls over ``control_dt / timestep`` physics steps
(``implicitfast``). Contact, friction and the discretized backbone's extra modes are
MuJoCo's and unknown to the controller.

The loop knows no scenario: a scenario passes in its ``on_step`` hook (and, for the
compiled stretches, the hook's :class:`~octarm_mj.plant.mujoco.rows.CompiledHook`; see
:func:`run_mujoco`). Rows where no Python code must run go through the compiled
stretches (:mod:`octarm_mj.plant.mujoco.stretches`), bit-identical to the Python rows.

A run stops with ``status = "diverged"`` when MuJoCo reports a warning (e.g. bad
acceleration, which makes MuJoCo reset the state), the state turns non-finite, or the
controller raises; the log up to that moment is kept.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

from octarm_mj.control.controller import TaskSpaceController
from octarm_mj.model.arm import task_pose
from octarm_mj.plant.common import warm_up
from octarm_mj.plant.mujoco.hardware import arm_index, estimate, material_pose, material_pose_gather
from octarm_mj.plant.mujoco.log import MjLog, log_arrays, mujoco_warnings, step_trouble
from octarm_mj.plant.mujoco.plant_io import PlantIO
from octarm_mj.plant.mujoco.stretches import DONE, MEASURE_ERROR, NON_FINITE_STATE, RAISED, WARNING, Blocks
from octarm_mj.util.interrupt import past_wall_limit

__all__ = ["MjLog", "run_mujoco", "mujoco_warnings"]

Hook = Callable[[float, mujoco.MjModel, mujoco.MjData, Any], int | None]
FrameHook = Callable[[float, mujoco.MjModel, mujoco.MjData, int], None]
_STOP, _CONTINUE = "stop", "continue"  # a step's verdicts: the run ends; rows ran, next pass


def run_mujoco(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    controller: TaskSpaceController | None,
    *,
    duration: float,
    control_dt: float = 1e-3,
    snr_db: float | None = None,
    seed: int = 0,
    on_step: Hook | None = None,
    on_frame: FrameHook | None = None,
    frame_dt: float | None = None,
    progress: bool = False,
    stop: Callable[[], str | None] | None = None,
    delay_steps: int = 0,
    on_checkpoint: Callable[[MjLog], None] | None = None,
    checkpoint_dt: float = 1.0,
) -> MjLog:
    """Run the controller on MuJoCo for ``duration`` seconds from the current ``data``.

    Args:
        model, data: a compiled octarm model and its state (modified in place).
        controller: the task-space controller, or any object with ``torque(t, q, qd) ->
            tau`` (6,); None applies zero controls.
        duration: simulated time [s]. control_dt: control period [s] (a multiple of the
            model's timestep).
        snr_db: sensor noise SNR [dB] or None. seed: noise seed.
        on_step: ``f(t, model, data, controller) -> phase | None`` called before every
            control step (contact events, phase switches, external forces); its return
            value is logged as the phase. Optional attributes: ``quiet_until(t) ->
            t_next`` (nothing to do before MuJoCo time t_next [s]) and
            ``compiled_events(data) -> CompiledHook | None``, optionally with
            ``compiled_done()`` (its per-row work inside the compiled stretches;
            docs/architecture.md).
        on_frame: ``g(t, model, data, phase)`` called every ``frame_dt`` [s] (video).
        progress: show a progress bar.
        stop: ``h() -> reason | None`` checked after every control step; a reason ends
            the run early with status "stopped" (e.g. an early success criterion). With
            a hook that has compiled events, only after the steps the hook makes in
            Python: stop() may change only there.
        delay_steps: actuator delay in control periods (the controls computed at step k
            reach the motors at step k + delay_steps; zeros before).
        on_checkpoint: called with the log so far (status "running") every
            ``checkpoint_dt`` simulated seconds, so that a crash loses at most that much.

    A Ctrl-C ends the run with status "interrupted" and the log so far.

    Returns:
        :class:`MjLog`.
    """
    run = _Run(model, data, controller, duration=duration, control_dt=control_dt, snr_db=snr_db, seed=seed,
               on_step=on_step, on_frame=on_frame, frame_dt=frame_dt, stop=stop, delay_steps=delay_steps,
               on_checkpoint=on_checkpoint, checkpoint_dt=checkpoint_dt)  # fmt: skip
    run.warm()
    run.start(progress)
    prev_handler = mujoco.get_mju_user_warning()
    # MuJoCo's warnings (printed to stdout by default) are collected instead: the loop
    # reports them as its divergence, with the text.
    mujoco.set_mju_user_warning(run.texts.append)
    try:
        while run.k <= run.n:
            limit = past_wall_limit()
            if limit is not None:
                t = float(run.data.time)
                run.end("timeout", f"t={t:.4f} s: the wall-time limit of {limit:g} s was reached", run.k - 1)
                break
            verdict = run.stretch()
            if verdict == _STOP:
                break
            if verdict is None and run.python_row() == _STOP:
                break
    except KeyboardInterrupt:
        run.interrupted()
    finally:
        mujoco.set_mju_user_warning(prev_handler)
    return run.finish()


class _Run:
    """One run of :func:`run_mujoco`: its arrays, its state and its steps."""

    def __init__(self, model, data, controller, *, duration, control_dt, snr_db, seed, on_step, on_frame,
                 frame_dt, stop, delay_steps, on_checkpoint, checkpoint_dt) -> None:  # type: ignore[no-untyped-def]  # fmt: skip
        self.ix = ix = arm_index(model)
        _check(model, control_dt, duration, snr_db, delay_steps)
        self.model, self.data, self.controller = model, data, controller
        self.on_step, self.on_frame, self.frame_dt, self.stop = on_step, on_frame, frame_dt, stop
        self.on_checkpoint = on_checkpoint
        self.h = model.opt.timestep
        self.n_sub = int(round(control_dt / self.h))
        self.pending = [np.zeros(len(ix.act)) for _ in range(delay_steps)]
        self.delay_steps = delay_steps
        self.report_applied = bool(getattr(controller, "wants_applied", False))
        self.n = n = int(round(duration / control_dt))
        self.io = PlantIO(model, snr_db=snr_db, seed=seed)
        self.snr_db = snr_db
        self.u_pose = np.full(1, 3.0)  # the task point whose MuJoCo pose is logged
        self.dims = ix.dims
        self.L = log_arrays(model, n, ix.dims)
        self.t0_sim = float(data.time)
        self.t_arr = self.t0_sim + np.arange(n + 1) * control_dt
        self.u_arr = np.full(n + 1, np.nan)
        self.sing = np.zeros(n + 1, dtype=bool)
        self.phase_arr = np.zeros(n + 1, dtype=int)
        self.status, self.message, self.last, self.phase, self.k = "ok", "", n, 0, 0
        self.next_frame = self.t0_sim
        self.base_warn = {i: int(data.warning[i].number) for i in range(len(data.warning))}
        blocks = Blocks.make(model, data, controller, self.io, self.L, self.u_arr, self.sing, ix,
                             n_sub=self.n_sub, n=n, t0_sim=self.t0_sim)  # fmt: skip
        self.blocks = None if delay_steps else blocks
        self.tau = np.zeros(ix.dims.n_q)
        self.every = max(int(round(checkpoint_dt / control_dt)), 1)
        self.physics_s, self.compiled_rows, self.bar = 0.0, 0, None
        self.texts: list[str] = []
        self.point_body = np.ascontiguousarray(ix.point_body)
        self.hinge_qpos = np.ascontiguousarray(ix.hinge_qpos)
        # A hook with compiled events (the grasp's) decides per step inside the stretch; the
        # run's stop() may then change only where the hook runs in Python (its transitions).
        self.compiled_events = getattr(on_step, "compiled_events", None)
        self.blocks_on = self.blocks is not None and (stop is None or self.compiled_events is not None)
        self.quiet_until = getattr(on_step, "quiet_until", None)
        self.t_quiet = math.inf if (on_step is None or self.compiled_events is not None) else -math.inf

    def warm(self) -> None:
        """Compile the numba kernels (first call only), outside the timed loop: torque()
        on a copy of the controller, then the compiled stretches' kernel, which calls the
        same compiled step (compiling that step first and linking it takes a third less
        time than compiling it as the stretches' callee)."""
        if self.controller is None:
            return
        warm_up(self.controller, *estimate(self.model, self.data))
        if self.blocks is not None:
            self.blocks.warm()
        spare = PlantIO(self.model, snr_db=self.snr_db, seed=0)  # the same for the loop's own kernels
        spare.sense(self.data)
        spare.applied(spare.actuate(np.zeros(self.dims.n_q)))

    def start(self, progress: bool) -> None:
        """The progress bar (``progress``) and the wall clock."""
        if progress:
            from tqdm import tqdm

            self.bar = tqdm(total=self.n, unit="step", mininterval=1.0, desc="mujoco")
        self.wall0 = time.perf_counter()

    def make_log(self, m: int, status: str, message: str) -> MjLog:
        """The first m rows as an :class:`MjLog`."""
        b = self.blocks
        return MjLog(
            t=self.t_arr[:m], u=self.u_arr[:m], singular=self.sing[:m], phase=self.phase_arr[:m],
            status=status, message=message, wall_s=time.perf_counter() - self.wall0,
            warnings=mujoco_warnings(self.data),
            physics_s=self.physics_s + (b.physics_s if b is not None else 0.0),
            extra={"compiled_rows": self.compiled_rows} if self.compiled_rows else {},
            **{kk: v[:m] for kk, v in self.L.items()},
        )  # fmt: skip

    def end(self, status: str, message: str, last: int) -> str:
        """The run ends with ``status``; rows up to ``last`` are kept."""
        self.status, self.message, self.last = status, message, last
        return _STOP

    def after_step(self, r: int, t_row: float, t_expect: float) -> str | None:
        """Why the physics step after row r ends the run, or None (:func:`step_trouble`)."""
        return step_trouble(self.data, self.base_warn, self.texts, r, t_row, t_expect)

    def stretch(self) -> str | None:
        """Rows through the compiled stretches where they may run: ``_STOP`` (the run
        ends), ``_CONTINUE`` (rows ran; next loop pass), or None (this row runs in Python)."""
        b, data = self.blocks, self.data
        if not (self.blocks_on and b is not None and data.time < self.t_quiet):
            return None
        k, n = self.k, self.n
        k_next = ((k // self.every) + 1) * self.every if self.on_checkpoint is not None else n + 1
        t_stop = self.t_quiet
        if self.on_frame is not None and self.frame_dt is not None:
            t_stop = min(t_stop, self.next_frame - 1e-9)  # the frame's row runs in Python
        hook = self.compiled_events(data) if self.compiled_events is not None else None
        res = None
        if self.compiled_events is None or hook is not None:
            res = b.run(k, min(k_next, n + 1), t_stop, hook)
            done = getattr(self.on_step, "compiled_done", None)
            if hook is not None and done is not None:
                done()
        if res is None:
            return None
        return self.stretch_done(*res)

    def stretch_done(self, rows: int, code: int) -> str | None:
        """Take a stretch's rows and act on its stop code (as :func:`stretch`)."""
        b, c = self.blocks, self.controller
        assert b is not None
        self.compiled_rows += rows
        self.phase_arr[self.k : self.k + rows] = self.phase
        self.tau = c.last_torque if c is not None else self.tau
        if self.bar is not None:
            self.bar.update(min(rows, self.n - self.k))
        self.k += rows
        b.in_call = False
        k, r, now = self.k, self.k - 1, float(self.data.time)  # (r: the last row logged)
        if code >= 0:  # the controller's error at row k (not logged)
            return self.end("diverged", f"t={now:.4f} s: {b.message(code)}", k - 1)
        if code in (MEASURE_ERROR, RAISED):  # the measured pose, or the step, at row k
            err = b.measure_message() if code == MEASURE_ERROR else b.raised
            return self.end("diverged", f"t={now:.4f} s: {err}", k - 1)
        if code == NON_FINITE_STATE:
            return self.end("diverged", f"t={self.data.time:.4f} s: non-finite state", r)
        if code == WARNING:
            # The row's step changed a warning counter: the Python loop's checks decide,
            # and the rest of the run stays in Python.
            self.blocks_on = False
            why = self.after_step(r, b.t_row, b.t_after)
            if why is not None:
                return self.end("diverged", why, r)
        if k > self.n:
            return _STOP
        if self.on_checkpoint is not None and rows > 0 and k % self.every == 0:
            self.on_checkpoint(self.make_log(k, "running", ""))
        return _CONTINUE if rows > 0 and code in (DONE, WARNING) else None

    def python_row(self) -> str | None:
        """One control step in Python: hook, sense, control, actuate, log, frame, physics."""
        t, k = float(self.data.time), self.k
        self.io.sense(self.data)
        qh, qdh = self.io.q, self.io.qd
        try:
            if self.on_step is not None:
                ph = self.on_step(t, self.model, self.data, self.controller)
                if ph is not None:
                    self.phase = int(ph)
                if self.quiet_until is not None:
                    self.t_quiet = self.quiet_until(t)
            qm = self.control(t, k, qh)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            return self.end("diverged", f"t={t:.4f} s: {exc}", k - 1)
        L, data = self.L, self.data
        L["qpos"][k], L["qvel"][k], L["ctrl"][k] = data.qpos, data.qvel, data.ctrl
        L["q_hat"][k], L["qd_hat"][k], L["q_meas"][k], L["tau"][k] = qh, qdh, qm, self.tau
        self.phase_arr[k] = self.phase
        if self.on_frame is not None and self.frame_dt is not None and t >= self.next_frame - 1e-9:
            self.on_frame(t, self.model, data, self.phase)
            self.next_frame += self.frame_dt
        if k == self.n:
            return _STOP
        return self.physics(k, t)

    def control(self, t: float, k: int, qh: np.ndarray) -> np.ndarray:
        """Row k's control at MuJoCo time t [s]: the torque into ``self.tau``, the motors'
        controls into MuJoCo, the task-space log columns; returns what the controller saw."""
        b, c, io = self.blocks, self.controller, self.io
        fast = None
        if b is not None:  # this step's control through the compiled kernel
            fast = b.run(k, k + 1, math.inf, None, step=False, sensed=True)
            b.in_call = False  # (the row is this step's; its record follows)
        if fast is not None and b is not None:
            if fast[1] == RAISED:
                raise b.raised
            if fast[1] >= 0 or fast[1] == MEASURE_ERROR:
                raise ValueError(b.message(fast[1]) if fast[1] >= 0 else b.measure_message())
            self.tau = c.last_torque  # type: ignore[union-attr]
            return io.qm
        if c is None:
            return qh
        self.tau = c.torque(t - self.t0_sim, io.qm, io.qdm)
        ctrl = io.actuate(self.tau)
        integ = getattr(c, "integral", None)
        if integ is not None:
            integ.motors_clipped(io.clipped)
        if self.delay_steps:
            self.pending.append(ctrl.copy())
            ctrl = self.pending.pop(0)
        self.data.ctrl[self.ix.act] = ctrl
        if self.report_applied:
            c.applied(io.applied(ctrl))
        self.log_task(k, qh)
        return io.qm

    def log_task(self, k: int, qh: np.ndarray) -> None:
        """Row k's task-space columns from the controller's ``state``, if it has one, and
        MuJoCo's pose of the task point (the integral's measured pose from it)."""
        L, st = self.L, getattr(self.controller, "state", None)
        if st is None:
            L["x_mj"][k] = material_pose(self.model, self.data, float(self.dims.sections))
            return
        L["x"][k], L["x_d"][k], L["e"][k], L["e_N"][k] = st.x, st.x_d, st.e, st.e_N
        self.u_pose[0] = st.u
        d = self.data
        material_pose_gather(
            d.xpos, d.qpos, self.point_body, self.hinge_qpos, self.u_pose, L["x_mj"][k : k + 1]
        )
        self.u_arr[k], self.sing[k] = st.u, st.singular
        integ = getattr(self.controller, "integral", None)
        if integ is not None and integ.measured:
            # The measured pose: MuJoCo's, plus the sensor noise as the controller's own
            # pose carries it (x - pose(q_hat)).
            integ.measure(task_pose(qh, st.u, self.dims) - L["x_mj"][k])

    def physics(self, k: int, t: float) -> str | None:
        """The physics step after row k (at MuJoCo time t [s]) and what may end the run
        after it: a warning or a non-finite state, ``stop()``; then the checkpoint."""
        t_expect = self.data.time + self.n_sub * self.h
        tp = time.perf_counter()
        mujoco.mj_step(self.model, self.data, self.n_sub)
        self.physics_s += time.perf_counter() - tp
        why = self.after_step(k, t, t_expect)
        if why is not None:
            return self.end("diverged", why, k)
        if self.stop is not None:
            reason = self.stop()
            if reason:
                return self.end("stopped", reason, k)
        if self.on_checkpoint is not None and (k + 1) % self.every == 0:
            self.on_checkpoint(self.make_log(k + 1, "running", ""))
        if self.bar is not None:
            self.bar.update(1)
        self.k += 1
        return None

    def interrupted(self) -> None:
        """A Ctrl-C: keep every row logged so far, a stretch's too."""
        k = self.k
        if self.blocks is not None:  # a stretch's rows already logged when the Ctrl-C landed
            k_done = self.blocks.rows_logged_by(k)
            self.phase_arr[k:k_done] = self.phase
            k = self.k = k_done
        self.end("interrupted", f"t={float(self.data.time):.4f} s: interrupted", max(k - 1, -1))

    def finish(self) -> MjLog:
        """Close the progress bar; the log of the rows kept."""
        if self.bar is not None:
            if self.status == "stopped":  # ended early by design: the job is complete
                self.bar.update(self.bar.total - self.bar.n)
            self.bar.close()
        return self.make_log(self.last + 1, self.status, self.message)


def _check(model: mujoco.MjModel, control_dt: Any, duration: Any, snr_db: Any, delay_steps: Any) -> None:
    """ValueError naming the first bad argument of :func:`run_mujoco`."""
    h = model.opt.timestep
    if not (isinstance(control_dt, (int, float)) and control_dt > 0):
        raise ValueError(f"control_dt must be > 0 [s], got {control_dt!r}")
    n_sub = int(round(control_dt / h))
    if n_sub < 1 or abs(n_sub * h - control_dt) > 1e-9:
        raise ValueError(f"control_dt={control_dt} must be a multiple of the timestep {h}")
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be > 0 [s], got {duration!r}")
    if snr_db is not None and not snr_db > 0:
        raise ValueError(f"snr_db must be > 0 dB, got {snr_db!r}")
    if isinstance(delay_steps, bool) or not isinstance(delay_steps, int) or delay_steps < 0:
        raise ValueError(f"delay_steps must be an integer >= 0, got {delay_steps!r}")
