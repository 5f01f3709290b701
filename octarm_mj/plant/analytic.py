"""Simulation of the analytic model (eq. (4)) under a controller.

Integrator: classical 4th-order Runge-Kutta with a fixed step ``dt / substeps`` (default
``dt = 1 ms``, 1 substep). Control: by default a zero-order hold, the controller is
called once per ``dt`` on the *measured* state (true state plus optional sensor noise)
and its torque is held over the step, as a digital controller at 1 kHz would be. With
``continuous=True`` the law is evaluated at every RK4 stage on the true state
(continuous-time control, used by the tests of Theorems 1 and 2).

Sensor noise: additive white Gaussian noise with MATLAB ``awgn(x, snr, 'measured')``
semantics, applied at every control step to four signals separately: the section lengths,
the curvatures, and their two rates (each a 3-vector). The noise variance of a signal is
``mean(x**2) / 10**(snr/10)``. (One awgn call on all of q would scale the length noise with
the curvatures, mixing units: at |k| ~ 5 1/m it would put 3 mm of noise on every length.)
Seeded.

A Ctrl-C ends the run with status "interrupted" and the log so far. A run that diverges
(non-finite state, the arm far outside its physical range: a length
below half its minimum or above 1.5 times its maximum, or a curvature above twice its
limit, or the controller raising) stops
with ``status = "diverged"`` and a message; the log up to that point is kept.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit

from octarm_mj.control.controller import ControllerState, TaskSpaceController
from octarm_mj.model.dynamics import GAUSS_NODES, GAUSS_WEIGHTS, model_terms
from octarm_mj.model.kinematics import pose
from octarm_mj.model.params import ArmParams
from octarm_mj.plant.common import awgn, save_log, warm_up
from octarm_mj.util.interrupt import past_wall_limit
from octarm_mj.util.validation import check_q, check_qd

__all__ = ["SimLog", "simulate", "rk4_step"]


@njit(cache=True)
def _qdd(arr, grav, q, qd, tau, damping):  # pragma: no cover - compiled
    M, V, G, B, E, D = model_terms(arr, grav, q, qd, GAUSS_NODES, GAUSS_WEIGHTS, True)
    rhs = tau - V @ qd - G - B - E
    if damping:
        rhs -= D
    return np.linalg.solve(M, rhs)


@njit(cache=True)
def _rk4(arr, grav, q, qd, tau, h, damping):  # pragma: no cover - compiled
    a1 = _qdd(arr, grav, q, qd, tau, damping)
    q2 = q + 0.5 * h * qd
    v2 = qd + 0.5 * h * a1
    a2 = _qdd(arr, grav, q2, v2, tau, damping)
    q3 = q + 0.5 * h * v2
    v3 = qd + 0.5 * h * a2
    a3 = _qdd(arr, grav, q3, v3, tau, damping)
    q4 = q + h * v3
    v4 = qd + h * a3
    a4 = _qdd(arr, grav, q4, v4, tau, damping)
    qn = q + h / 6.0 * (qd + 2 * v2 + 2 * v3 + v4)
    vn = qd + h / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
    return qn, vn


def rk4_step(
    params: ArmParams,
    q: np.ndarray,
    qd: np.ndarray,
    tau: np.ndarray,
    h: float,
    *,
    damping: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """One RK4 step of eq. (4) with constant tau over the step of h [s]."""
    return _rk4(
        params.arrays,
        params.gravity_array,
        np.asarray(q, float),
        np.asarray(qd, float),
        np.asarray(tau, float),
        float(h),
        bool(damping),
    )


@dataclass
class SimLog:
    """Time series of one run (row k is time ``t[k]``, the start of control step k).

    Attributes:
        t: (n,) [s]. q, qd: (n, 6) true state. q_meas, qd_meas: (n, 6) what the
        controller saw. tau: (n, 6) [N, N m^2]. x, x_dot, x_d, e: (n, 3) task point pose,
        rate, desired pose and error (eq. (7)) as the controller saw them; e_true: (n, 3) the
        error of the true task point. e_N: (n, 6) eq. (9). u: (n,) task point.
        singular: (n,) DLS active. x_tip, x_mid: (n, 3) pose of u = 3 and u = 2.5 (true).
        status: "ok" or "diverged"; message: why it stopped; wall_s: wall time [s].
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    q_meas: np.ndarray
    qd_meas: np.ndarray
    tau: np.ndarray
    x: np.ndarray
    x_dot: np.ndarray
    x_d: np.ndarray
    e: np.ndarray
    e_true: np.ndarray
    e_N: np.ndarray
    u: np.ndarray
    singular: np.ndarray
    x_tip: np.ndarray
    x_mid: np.ndarray
    status: str = "ok"
    message: str = ""
    wall_s: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)

    def save(self, path: str) -> None:
        """Write every array to an ``.npz`` file (plus status and message)."""
        save_log(self, path)


_NO_STATE = ControllerState(u=3.0)  # logged for controllers without a `state`

_FIELDS6 = ("q", "qd", "q_meas", "qd_meas", "tau", "e_N")
_FIELDS3 = ("x", "x_dot", "x_d", "e", "e_true", "x_tip", "x_mid")


def _end_of_step(
    q: np.ndarray, qd: np.ndarray, lim: tuple[np.ndarray, np.ndarray, np.ndarray], t_next: float
) -> tuple[str, str] | None:
    """Why the run ends after the step to t_next [s]: (status, message) for a state out of
    the plant's range (diverged) or the wall-time limit (timeout), else None."""
    why = _out_of_range(q, qd, *lim, t_next)
    if why is not None:
        return "diverged", why
    limit = past_wall_limit()
    if limit is not None:
        return "timeout", f"t={t_next:.4f} s: the wall-time limit of {limit:g} s was reached"
    return None


def simulate(
    plant: ArmParams,
    controller: TaskSpaceController,
    q0: Any,
    qd0: Any | None = None,
    *,
    duration: float,
    dt: float = 1e-3,
    substeps: int = 1,
    snr_db: float | None = None,
    seed: int = 0,
    continuous: bool = False,
    plant_damping: bool = True,
    on_step: Callable[[float, np.ndarray, np.ndarray, TaskSpaceController], None] | None = None,
    progress: bool = False,
) -> SimLog:
    """Run the controller on the analytic plant ``plant`` for ``duration`` seconds.

    Args:
        plant: the true arm (the controller holds its own model, which may differ).
        controller: called as ``controller.torque(t, q_meas, qd_meas)``.
        q0, qd0: initial state (6,) [m, 1/m] and rate (default 0).
        duration: simulated time [s]. dt: control period [s] (1 kHz default).
        substeps: RK4 steps per control period.
        snr_db: sensor noise SNR [dB] (None: no noise). seed: noise seed.
        continuous: evaluate the law inside every RK4 stage on the true state (no noise).
        plant_damping: include the plant's Rayleigh damping.
        on_step: hook ``f(t, q_meas, qd_meas, controller)`` called before every control
            step (scenario phase switches). progress: show a progress bar.

    Returns the :class:`SimLog`; ``status == "diverged"`` if the run had to stop early.
    """
    q, qd = _check(plant, q0, qd0, duration, dt, substeps, snr_db)
    rng, n, h = np.random.default_rng(seed), int(round(duration / dt)), dt / substeps
    log: dict[str, Any] = {k: np.full((n + 1, 6), np.nan) for k in _FIELDS6}
    log.update({k: np.full((n + 1, 3), np.nan) for k in _FIELDS3})
    u_arr, sing = np.full(n + 1, np.nan), np.zeros(n + 1, dtype=bool)
    arr, grav = plant.arrays, plant.gravity_array
    lim = _range_limits(plant)
    bar = _progress_bar(n) if progress else None
    _warm(controller, q, qd, arr, grav, h, plant_damping)
    wall0 = time.perf_counter()
    status, message, last, k = "ok", "", n, -1
    try:
        for k in range(n + 1):
            t = k * dt
            try:
                qm, qdm = (awgn(x, snr_db, rng, groups=2) if snr_db is not None else x for x in (q, qd))
                if on_step is not None:
                    on_step(t, qm, qdm, controller)
                tau = controller.torque(t, qm, qdm)
            except (ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
                status, message, last = "diverged", f"t={t:.4f} s: {exc}", k - 1
                break
            st = getattr(controller, "state", None) or _NO_STATE
            _log_row(log, k, q, qd, qm, qdm, tau, st)
            u_arr[k], sing[k] = st.u, st.singular
            if k == n:
                break
            try:
                q, qd = _advance(plant, controller, q, qd, tau, t, h, substeps, continuous, plant_damping)
            except (ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
                status, message, last = "diverged", f"t={t:.4f} s: {exc}", k
                break
            end = _end_of_step(q, qd, lim, t + dt)
            if end is not None:
                (status, message), last = end, k
                break
            if bar is not None:
                bar.update(1)
    except KeyboardInterrupt:
        status, last = "interrupted", max(k - 1, -1)
        message = f"t={k * dt:.4f} s: interrupted"
    if bar is not None:
        bar.close()
    m, wall = last + 1, time.perf_counter() - wall0
    cols = {k: v[:m] for k, v in log.items()}
    return SimLog(t=(np.arange(n + 1) * dt)[:m], u=u_arr[:m], singular=sing[:m], status=status,
                  message=message, wall_s=wall, **cols)  # fmt: skip


def _range_limits(plant: ArmParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Divergence: far outside the arm's limits (the analytic model itself has none):
    lengths below half their minimum or above 1.5 x their maximum [m], |k| above twice
    its limit [1/m]."""
    lo, hi = 0.5 * np.asarray(plant.min_length), 1.5 * np.asarray(plant.max_length)
    return lo, hi, 2.0 * np.asarray(plant.max_curvature)


def _progress_bar(n: int) -> Any:
    from tqdm import tqdm

    return tqdm(total=n, unit="step", mininterval=1.0, desc="simulate")


def _warm(controller: Any, q, qd, arr, grav, h: float, plant_damping: bool) -> None:  # type: ignore[no-untyped-def]
    """Compile the controller's and the plant's kernels outside the timed loop."""
    warm_up(controller, q, qd)
    try:
        _rk4(arr, grav, q, qd, np.zeros(6), h, plant_damping)
    except np.linalg.LinAlgError:
        pass  # the loop will meet the same error and report it


def _advance(
    plant, controller, q, qd, tau, t: float, h: float, substeps: int, continuous: bool, damping: bool
):  # type: ignore[no-untyped-def]
    """The state one control period on: ``substeps`` RK4 steps of h [s] from time t [s],
    under the held tau or (``continuous``) the law at every stage."""
    arr, grav = plant.arrays, plant.gravity_array
    for j in range(substeps):
        if continuous:
            q, qd = _rk4_continuous(plant, controller, q, qd, t + j * h, h, damping)
        else:
            q, qd = _rk4(arr, grav, q, qd, tau, h, damping)
    return q, qd


def _check(plant: Any, q0: Any, qd0: Any, duration: Any, dt: Any, substeps: Any, snr_db: Any) -> tuple:
    """The initial state (q, qd) as checked copies, or ValueError naming the first bad
    argument of :func:`simulate`."""
    if not isinstance(plant, ArmParams):
        raise ValueError(f"plant must be an ArmParams, got {type(plant).__name__}")
    q = check_q(q0, "q0").copy()
    qd = np.zeros(6) if qd0 is None else check_qd(qd0, "qd0").copy()
    for name, val in (("duration", duration), ("dt", dt)):
        if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0):
            raise ValueError(f"{name} must be a positive number [s], got {val!r}")
    if not (isinstance(substeps, int) and substeps >= 1):
        raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
    if snr_db is not None and not (snr_db > 0):
        raise ValueError(f"snr_db must be > 0 dB, got {snr_db!r}")
    return q, qd


def _log_row(log: dict[str, Any], k: int, q, qd, qm, qdm, tau, st) -> None:  # type: ignore[no-untyped-def]
    """Row k: the state, the measurement, the torque, the controller's task-space state
    and the true poses of the tip, the mid point and the task point."""
    log["q"][k], log["qd"][k] = q, qd
    log["q_meas"][k], log["qd_meas"][k] = qm, qdm
    log["tau"][k], log["e_N"][k] = tau, st.e_N
    log["x"][k], log["x_dot"][k], log["x_d"][k], log["e"][k] = st.x, st.x_dot, st.x_d, st.e
    tm = pose(q, np.array([3.0, 2.5, st.u]))
    log["x_tip"][k], log["x_mid"][k] = tm[0], tm[1]
    log["e_true"][k] = st.x_d - tm[2]


def _out_of_range(q, qd, lo, hi, kmax, t: float) -> str | None:  # type: ignore[no-untyped-def]
    """Why the state at time t [s] ends the run (non-finite, or far outside the arm's
    range: lengths outside [lo, hi] [m], |k| above kmax [1/m]), or None."""
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
        return f"t={t:.4f} s: non-finite state"
    if np.any(q[:3] < lo) or np.any(q[:3] > hi) or np.any(np.abs(q[3:]) > kmax):
        return (
            f"t={t:.4f} s: the arm left its physical range (lengths in "
            f"[{lo.min():.3f}, {hi.max():.3f}] m, |k| <= 2 x limit), q={q.round(4).tolist()}"
        )
    return None


def _rk4_continuous(
    plant: ArmParams,
    ctrl: TaskSpaceController,
    q: np.ndarray,
    qd: np.ndarray,
    t: float,
    h: float,
    damping: bool,
) -> tuple[np.ndarray, np.ndarray]:
    arr, grav = plant.arrays, plant.gravity_array

    def acc(tt: float, qq: np.ndarray, vv: np.ndarray) -> np.ndarray:
        return _qdd(arr, grav, qq, vv, ctrl.torque(tt, qq, vv), damping)

    a1 = acc(t, q, qd)
    q2, v2 = q + 0.5 * h * qd, qd + 0.5 * h * a1
    a2 = acc(t + 0.5 * h, q2, v2)
    q3, v3 = q + 0.5 * h * v2, qd + 0.5 * h * a2
    a3 = acc(t + 0.5 * h, q3, v3)
    q4, v4 = q + h * v3, qd + h * a3
    a4 = acc(t + h, q4, v4)
    return (
        q + h / 6.0 * (qd + 2 * v2 + 2 * v3 + v4),
        qd + h / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4),
    )
