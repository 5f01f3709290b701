"""The plant loop on MuJoCo: estimator -> controller -> actuator map -> physics (ZOH).

Per control period ``control_dt`` (default 1 ms): read q-hat and its rate from the segment
joints (:func:`octarm_mj.plant.mujoco.hardware.estimate`), add sensor noise (as in the analytic
simulation), call the *same* :class:`~octarm_mj.control.controller.TaskSpaceController` that drives
the analytic model, map its tau to the six motors by virtual work, clip to the motors'
ranges, and hold the controls over ``control_dt / timestep`` physics steps
(``implicitfast``). Contact, friction and the discretized backbone's extra modes are
MuJoCo's and unknown to the controller.

A run stops with ``status = "diverged"`` when MuJoCo reports a warning (e.g. bad
acceleration, which makes MuJoCo reset the state), the state turns non-finite, or the
controller raises; the log up to that moment is kept.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from octarm_mj.control.controller import TaskSpaceController
from octarm_mj.model.kinematics import pose
from octarm_mj.plant.common import save_log, warm_up
from octarm_mj.plant.mujoco.hardware import arm_index, estimate, material_pose, material_pose_gather
from octarm_mj.plant.mujoco.plant_io import PlantIO
from octarm_mj.plant.mujoco.stretches import DONE, MEASURE_ERROR, NON_FINITE_STATE, RAISED, WARNING
from octarm_mj.plant.mujoco.stretches import Blocks as _Blocks
from octarm_mj.util.validation import all_finite

__all__ = ["MjLog", "run_mujoco", "mujoco_warnings"]


def mujoco_warnings(data: mujoco.MjData) -> dict[str, int]:
    """Non-zero MuJoCo warning counters by name."""
    out = {}
    for i in range(len(data.warning)):
        n = int(data.warning[i].number)
        if n:
            out[mujoco.mjtWarning(i).name] = n
    return out


@dataclass
class MjLog:
    """Time series of one MuJoCo run, one row per control step.

    Attributes:
        t: (n,) [s]. qpos, qvel: (n, nq), (n, nv) MuJoCo state. ctrl: (n, nu) motor controls
        [N, N m]. q_hat, qd_hat: (n, 6) estimator (noise-free); q_meas: (n, 6) what the
        controller saw. tau: (n, 6). x, x_d, e: (n, 3) the controller's task point pose,
        desired pose, error. x_mj: (n, 3) MuJoCo's pose of the task point. u: (n,) task
        point. e_N: (n, 6). singular: (n,) bool. phase: (n,) int (scenario-defined).
        status, message, wall_s, warnings: how it ended. physics_s: wall time [s] spent in
        ``mj_step`` (so wall_s / physics_s is the loop's cost over its own physics).
    """

    t: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    q_hat: np.ndarray
    qd_hat: np.ndarray
    q_meas: np.ndarray
    tau: np.ndarray
    x: np.ndarray
    x_d: np.ndarray
    e: np.ndarray
    x_mj: np.ndarray
    u: np.ndarray
    e_N: np.ndarray
    singular: np.ndarray
    phase: np.ndarray
    status: str = "ok"
    message: str = ""
    wall_s: float = 0.0
    physics_s: float = 0.0
    warnings: dict[str, int] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)

    def save(self, path: str, *, compressed: bool = True) -> None:
        """Write every array (plus ``time``, status and message) to an ``.npz`` file."""
        save_log(self, path, compressed=compressed, time=self.t)


Hook = Callable[[float, mujoco.MjModel, mujoco.MjData, Any], int | None]
FrameHook = Callable[[float, mujoco.MjModel, mujoco.MjData, int], None]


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
        controller: the task-space controller; None applies zero controls.
        duration: simulated time [s]. control_dt: control period [s] (a multiple of the
            model's timestep).
        snr_db: sensor noise SNR [dB] or None. seed: noise seed.
        on_step: ``f(t, model, data, controller) -> phase | None`` called before every
            control step (contact events, phase switches, external forces); its return
            value is logged as the phase.
        on_frame: ``g(t, model, data, phase)`` called every ``frame_dt`` [s] (video).
        progress: show a progress bar.
        stop: ``h() -> reason | None`` checked after every control step; a reason ends
            the run early with status "stopped" (e.g. an early success criterion). With
            a hook that has compiled events (the grasp's), only after the steps the hook
            makes in Python: stop() may change only there.
        delay_steps: actuator delay in control periods (the controls computed at step k
            reach the motors at step k + delay_steps; zeros before).
        on_checkpoint: called with the log so far (status "running") every
            ``checkpoint_dt`` simulated seconds, so that a crash loses at most that much.

    A Ctrl-C ends the run with status "interrupted" and the log so far.

    Returns:
        :class:`MjLog`.
    """
    ix = arm_index(model)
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
    pending = [np.zeros(len(ix.act)) for _ in range(delay_steps)]
    report_applied = bool(getattr(controller, "wants_applied", False))
    n = int(round(duration / control_dt))
    io = PlantIO(model, snr_db=snr_db, seed=seed)
    u_pose = np.full(1, 3.0)  # the task point whose MuJoCo pose is logged
    L: dict[str, Any] = {
        "qpos": np.full((n + 1, model.nq), np.nan),
        "qvel": np.full((n + 1, model.nv), np.nan),
        "ctrl": np.full((n + 1, model.nu), np.nan),
    }
    for k6 in ("q_hat", "qd_hat", "q_meas", "tau", "e_N"):
        L[k6] = np.full((n + 1, 6), np.nan)
    for k3 in ("x", "x_d", "e", "x_mj"):
        L[k3] = np.full((n + 1, 3), np.nan)
    t0_sim = float(data.time)
    t_arr = t0_sim + np.arange(n + 1) * control_dt
    u_arr = np.full(n + 1, np.nan)
    sing = np.zeros(n + 1, dtype=bool)
    phase_arr = np.zeros(n + 1, dtype=int)
    status, message = "ok", ""
    last = n
    phase = 0
    next_frame = t0_sim
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n, unit="step", mininterval=1.0, desc="mujoco")
    base_warn = {i: int(data.warning[i].number) for i in range(len(data.warning))}
    blocks = _Blocks.make(model, data, controller, io, L, u_arr, sing, ix, n_sub=n_sub, n=n, t0_sim=t0_sim)
    if blocks is not None and delay_steps:
        blocks = None
    if controller is not None:
        # Compile the numba kernels (first call only), outside the timed loop: torque()
        # on a copy of the controller, then the compiled stretches' kernel, which calls
        # the same compiled step (compiling that step first and linking it takes a
        # third less time than compiling it as the stretches' callee).
        warm_up(controller, *estimate(model, data))
        if blocks is not None:
            blocks.warm()
        spare = PlantIO(model, snr_db=snr_db, seed=0)  # the same for the loop's own kernels
        spare.sense(data)
        spare.applied(spare.actuate(np.zeros(6)))
    wall0 = time.perf_counter()
    tau = np.zeros(6)
    every = max(int(round(checkpoint_dt / control_dt)), 1)

    physics_s = 0.0

    def _make_log(m: int, st: str, msg: str) -> MjLog:
        return MjLog(
            t=t_arr[:m],
            u=u_arr[:m],
            singular=sing[:m],
            phase=phase_arr[:m],
            status=st,
            message=msg,
            wall_s=time.perf_counter() - wall0,
            warnings=mujoco_warnings(data),
            physics_s=physics_s + (blocks.physics_s if blocks is not None else 0.0),
            extra={"compiled_rows": compiled_rows} if compiled_rows else {},
            **{kk: v[:m] for kk, v in L.items()},
        )

    def _after_step(r: int, t_row: float, t_expect: float) -> str | None:
        """Why the physics step after row r (at MuJoCo time t_row, expected to end at
        t_expect) ends the run, or None. MuJoCo resets the state (time too) on a bad
        acceleration; the counters are read every 50 steps and at any sign of trouble
        (they are slow to read)."""
        reset = abs(data.time - t_expect) > 1e-6
        new_warn = {}
        if reset or r % 50 == 0:
            new_warn = {
                mujoco.mjtWarning(i).name: int(data.warning[i].number) - base_warn[i]
                for i in range(len(data.warning))
                if int(data.warning[i].number) > base_warn[i]
            }
        if new_warn or reset:
            # (MuJoCo has reset data.time on a bad acceleration: report the row's time.)
            msg = f"t={t_row:.4f} s: MuJoCo warning {new_warn or 'state reset'}"
            if texts:
                msg += f" ({texts[-1].split('. The simulation')[0]})"
            return msg
        if not (all_finite(data.qpos) and all_finite(data.qvel)):
            return f"t={data.time:.4f} s: non-finite state"
        return None

    l_qpos, l_qvel, l_ctrl = L["qpos"], L["qvel"], L["ctrl"]
    xpos, qpos = data.xpos, data.qpos  # views of MuJoCo's arrays, updated in place
    point_body, hinge_qpos = np.ascontiguousarray(ix.point_body), np.ascontiguousarray(ix.hinge_qpos)
    l_qhat, l_qdhat, l_qmeas, l_tau = L["q_hat"], L["qd_hat"], L["q_meas"], L["tau"]
    k = 0
    # MuJoCo's warnings (printed to stdout by default) are collected instead: the loop
    # reports them as its divergence, with the text.
    texts: list[str] = []
    prev_handler = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(texts.append)
    # A hook with compiled events (the grasp's) decides per step inside the stretch; the
    # run's stop() may then change only where the hook runs in Python (its transitions).
    compiled_events = getattr(on_step, "compiled_events", None)
    blocks_on = blocks is not None and (stop is None or compiled_events is not None)
    quiet_until = getattr(on_step, "quiet_until", None)
    t_quiet = math.inf if (on_step is None or compiled_events is not None) else -math.inf
    compiled_rows = 0
    try:
        while k <= n:
            if blocks_on and blocks is not None and data.time < t_quiet:
                k_next = ((k // every) + 1) * every if on_checkpoint is not None else n + 1
                t_stop = t_quiet
                if on_frame is not None and frame_dt is not None:
                    t_stop = min(t_stop, next_frame - 1e-9)  # the frame's row runs in Python
                events = compiled_events(data) if compiled_events is not None else None
                res = None
                if compiled_events is None or events is not None:
                    res = blocks.run(k, min(k_next, n + 1), t_stop, events)
                    if events is not None:
                        on_step.compiled_done()  # type: ignore[union-attr]
                if res is not None:
                    rows, code = res
                    compiled_rows += rows
                    phase_arr[k : k + rows] = phase
                    tau = controller._tau.copy() if controller is not None else tau
                    if bar is not None:
                        bar.update(min(rows, n - k))
                    k += rows
                    blocks.in_call = False
                    r = k - 1  # the last row logged
                    if code >= 0:  # the controller's error at row k (not logged)
                        assert controller is not None
                        status, last = "diverged", k - 1
                        message = f"t={float(data.time):.4f} s: {blocks.message(code)}"
                        break
                    if code in (MEASURE_ERROR, RAISED):  # the measured pose, or the step, at row k
                        status, last = "diverged", k - 1
                        err = blocks.measure_message() if code == MEASURE_ERROR else blocks.raised
                        message = f"t={float(data.time):.4f} s: {err}"
                        break
                    if code == NON_FINITE_STATE:
                        status, message, last = "diverged", f"t={data.time:.4f} s: non-finite state", r
                        break
                    if code == WARNING:
                        # The row's step changed a warning counter: the Python loop's checks
                        # decide, and the rest of the run stays in Python.
                        blocks_on = False
                        why = _after_step(r, blocks.t_row, blocks.t_after)
                        if why is not None:
                            status, message, last = "diverged", why, r
                            break
                    if k > n:
                        break
                    if on_checkpoint is not None and rows > 0 and k % every == 0:
                        on_checkpoint(_make_log(k, "running", ""))
                    if rows > 0 and code in (DONE, WARNING):
                        continue
            t = float(data.time)
            io.sense(data)
            qh, qdh = io.q, io.qd
            try:
                if on_step is not None:
                    ph = on_step(t, model, data, controller)
                    if ph is not None:
                        phase = int(ph)
                    if quiet_until is not None:
                        t_quiet = quiet_until(t)
                fast = None
                if blocks is not None:  # this step's control through the compiled kernel
                    fast = blocks.run(k, k + 1, math.inf, None, step=False, sensed=True)
                    blocks.in_call = False  # (the row is this step's; its record follows)
                if fast is not None and blocks is not None:
                    if fast[1] == RAISED:
                        raise blocks.raised
                    if fast[1] >= 0 or fast[1] == MEASURE_ERROR:
                        err = blocks.message(fast[1]) if fast[1] >= 0 else blocks.measure_message()
                        raise ValueError(err)
                    tau, qm = controller._tau.copy(), io.qm  # type: ignore[union-attr]
                elif controller is not None:
                    qm, qdm = io.qm, io.qdm
                    tau = controller.torque(t - t0_sim, qm, qdm)
                    c = io.actuate(tau)
                    if delay_steps:
                        pending.append(c.copy())
                        c = pending.pop(0)
                    data.ctrl[ix.act] = c
                    if report_applied:
                        controller.applied(io.applied(c))
                    st = getattr(controller, "state", None)
                    if st is not None:
                        L["x"][k], L["x_d"][k], L["e"][k], L["e_N"][k] = st.x, st.x_d, st.e, st.e_N
                        u_pose[0] = st.u
                        material_pose_gather(xpos, qpos, point_body, hinge_qpos, u_pose, L["x_mj"][k : k + 1])
                        u_arr[k], sing[k] = st.u, st.singular
                        integ = getattr(controller, "integral", None)
                        if integ is not None and integ.measured:
                            # The measured pose: MuJoCo's, plus the sensor noise as the
                            # controller's own pose carries it (x - pose(q_hat)).
                            integ.measure(pose(qh, st.u) - L["x_mj"][k])
                    else:
                        L["x_mj"][k] = material_pose(model, data, 3.0)
                else:
                    qm = qh
            except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
                status, message, last = "diverged", f"t={t:.4f} s: {exc}", k - 1
                break
            l_qpos[k], l_qvel[k], l_ctrl[k] = data.qpos, data.qvel, data.ctrl
            l_qhat[k], l_qdhat[k], l_qmeas[k], l_tau[k] = qh, qdh, qm, tau
            phase_arr[k] = phase
            if on_frame is not None and frame_dt is not None and t >= next_frame - 1e-9:
                on_frame(t, model, data, phase)
                next_frame += frame_dt
            if k == n:
                break
            t_expect = data.time + n_sub * h
            tp = time.perf_counter()
            mujoco.mj_step(model, data, n_sub)
            physics_s += time.perf_counter() - tp
            why = _after_step(k, t, t_expect)
            if why is not None:
                status, message, last = "diverged", why, k
                break
            if stop is not None:
                reason = stop()
                if reason:
                    status, message, last = "stopped", reason, k
                    break
            if on_checkpoint is not None and (k + 1) % every == 0:
                on_checkpoint(_make_log(k + 1, "running", ""))
            if bar is not None:
                bar.update(1)
            k += 1
    except KeyboardInterrupt:
        if blocks is not None:  # a stretch's rows already logged when the Ctrl-C landed
            k_done = blocks.rows_logged_by(k)
            phase_arr[k:k_done] = phase
            k = k_done
        status, last = "interrupted", max(k - 1, -1)
        message = f"t={float(data.time):.4f} s: interrupted"
    finally:
        mujoco.set_mju_user_warning(prev_handler)
    if bar is not None:
        if status == "stopped":  # ended early by design: the job is complete
            bar.update(bar.total - bar.n)
        bar.close()
    return _make_log(last + 1, status, message)
