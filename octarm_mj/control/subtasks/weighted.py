"""The weighted sub-task: unit-consistent redundancy resolution, g = J_W^# xdot_d +
(I - J_W^# J) K (q* - q)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from octarm_mj.control.subtasks.base import SUB_NP, default_weights
from octarm_mj.control.trajectory import (
    NO_SHIFT,
    TRAJ_NP,
    ConfigPath,
    config_path_kernel,
    trajectory_kernel,
    trajectory_spec,
)
from octarm_mj.model.arm import task_point
from octarm_mj.model.dims import PLANAR, ArmDims
from octarm_mj.model.kinematics import split_u
from octarm_mj.model.linalg3 import inverse, mat_mul, right_inverse
from octarm_mj.util.validation import check_vec, read_only, refuse_rebinding

__all__ = ["KIND", "WeightedSubtask", "weighted_kernel", "weighted_rest_kernel"]

KIND = 3  # its kind in the compiled step
SEC, FRAC, M = 0, 1, 2  # parameter slots: the task point's section and fraction, m; then weighted_slots
NO_TRAJECTORY, PYTHON_TRAJECTORY = -2.0, -1.0  # TRAJ_KIND of none and of one evaluated in Python
_WEIGHTED_PARAMS = frozenset(("q_target", "gain"))
_WEIGHTED_FIXED = frozenset(("trajectory", "path", "u", "winv", "_sec", "_f", "shift", "params", "m"))


@njit(cache=True, inline="always")
def weighted_slots(n):  # pragma: no cover - compiled
    """The slots after SEC, FRAC, M for n joint coordinates: 1/weights (n), K (n), q* (n),
    whether q* moves on a ConfigPath, the trajectory's kind, its parameters (TRAJ_NP),
    the ConfigPath's parameters (TRAJ_NP)."""
    w = 3
    return w, w + n, w + 2 * n, w + 3 * n, w + 3 * n + 1, w + 3 * n + 2, w + 3 * n + 2 + TRAJ_NP


@njit(cache=True, inline="always")
def _weighted_kernel(q, qd, sec, f, v, a, winv, y, yd, out):  # pragma: no cover - compiled
    """g = J_W^# v + P_W y and its rate (given y_dot) of WeightedSubtask into out (2, n):
    J_W^# = W^-1 J^T S^-1, S = J W^-1 J^T, so g = J_W^# (v - J y) + y and
    g_dot = d/dt J_W^# (v - J y) + J_W^# (a - Jd y - J y_dot) + y_dot; v, a (m,)."""
    m, n = v.shape[0], q.shape[0]
    kin = np.empty((2 + 2 * m, n))
    task_point(q, qd, sec, f, kin)
    J = kin[2 : 2 + m]
    Jd = kin[2 + m :]
    JW = np.empty((2, m, n))  # J W^-1, Jd W^-1
    for r in range(m):
        for c in range(n):
            JW[0, r, c] = J[r, c] * winv[c]
            JW[1, r, c] = Jd[r, c] * winv[c]
    S = np.empty((m, m))  # J W^-1 J^T
    mat_mul(JW[0], J.T, S)
    Si = np.empty((m, m))
    inverse(S, Si)
    Jw = np.empty((2, n, m))  # J_W^#, its rate
    right_inverse(JW[0], JW[1], J, Jd, Si, Jw[0], Jw[1])
    w = np.empty((2, m))
    for i in range(m):
        jy = 0.0
        jdy = 0.0
        jyd = 0.0
        for c in range(n):
            jy += J[i, c] * y[c]
            jdy += Jd[i, c] * y[c]
            jyd += J[i, c] * yd[c]
        w[0, i] = v[i] - jy
        w[1, i] = a[i] - jdy - jyd
    for i in range(n):
        g = 0.0
        gd = 0.0
        for k in range(m):
            g += Jw[0, i, k] * w[0, k]
            gd += Jw[1, i, k] * w[0, k] + Jw[0, i, k] * w[1, k]
        out[0, i] = g + y[i]
        out[1, i] = gd + yd[i]


@njit(cache=True, inline="always")
def weighted_rest_kernel(p, t, q, qd, v, a, out):  # pragma: no cover - compiled
    """g, g_dot into out (2, n) for the parameters p (the slots above) at time t [s] and
    q, qd (n,), given the trajectory's xdot_d, xddot_d (m,)."""
    n = q.shape[0]
    WINV, GAIN, Q_TARGET, HAS_PATH, _, _, PATH = weighted_slots(n)
    gain = p[GAIN : GAIN + n]
    if p[HAS_PATH] != 0.0:
        cfg = np.empty((3, n))
        config_path_kernel(p[PATH : PATH + TRAJ_NP], t, cfg)
        y = cfg[1] + gain * (cfg[0] - q)
        yd = cfg[2] + gain * (cfg[1] - qd)
    else:
        y = gain * (p[Q_TARGET : Q_TARGET + n] - q)
        yd = -gain * qd
    _weighted_kernel(q, qd, int(p[SEC]), p[FRAC], v, a, p[WINV : WINV + n].copy(), y, yd, out)


@njit(cache=True, inline="always")
def weighted_kernel(p, shift, t, q, qd, out):  # pragma: no cover - compiled
    """:func:`weighted_rest_kernel` with its trajectory evaluated here (its kind >= 0) or
    absent (``NO_TRAJECTORY``); ``shift`` the trajectory's live shift state (6,)."""
    n, m = q.shape[0], int(p[M])
    _, _, _, _, TRAJ_KIND, TRAJ, _ = weighted_slots(n)
    if p[TRAJ_KIND] >= 0.0:
        tr = np.empty((3, m))
        trajectory_kernel(int(p[TRAJ_KIND]), p[TRAJ : TRAJ + TRAJ_NP], shift, t, n, tr)
        v = tr[1].copy()
        a = tr[2].copy()
    else:
        v = np.zeros(m)
        a = np.zeros(m)
    weighted_rest_kernel(p, t, q, qd, v, a, out)


class WeightedSubtask:
    """Unit-consistent redundancy resolution as a sub-task.

        g = J_W^# xdot_d + (I - J_W^# J) K (q* - q),   J_W^# = W^-1 J^T (J W^-1 J^T)^-1

    The paper's J+ (eq. (27)) and its projector P = I - J+ J are Euclidean in q, which
    mixes metres and 1/m: on the OctArm, J+ moves the tip mostly by shifting length between
    sections, and a posture term K (q* - q) projected by P trades length deviations for
    curvature ones (it can even push the lengths away from q*). With this g, both parts of
    g lie where eq. (11) passes them unchanged (J J_W^# = I, so P J_W^# v = J_W^# v - J+ v;
    and I - J_W^# J maps into the null space of J), and the closed loop with e_N -> 0 moves
    as qd = J_W^# xdot_d + P_W K (q* - q), P_W = I - J_W^# J: the W-weighted resolution,
    with the W-norm of q - q* non-increasing through the null space. g_dot is exact along
    the motion (from J and Jdot).

    With a moving target q*(t) (a :class:`ConfigPath`), the posture term becomes
    P_W (q*_dot + K (q* - q)); when x_d(t) is the image of q*(t) (J q*_dot = xdot_d),
    g = q*_dot + P_W K (q* - q): the arm follows the configuration path itself.

    Args:
        trajectory: x_d(t) -> (x_d, xd_dot, xd_ddot) (the controller's), or None for
            a pure posture term.
        u: task point (material coordinate).
        q_target: q* (n,), or a :class:`ConfigPath`. gain: K [1/s] (scalar or (n,)).
        weights: (n,) W (large = move less); default lengths 100, curvatures 1
            (a 1 cm length change costs as much as a 0.1 1/m curvature change).
        dims: the arm's dimensions.
    """

    def __init__(
        self,
        trajectory,
        u: float,
        q_target,
        *,
        gain=1.0,
        weights=None,
        dims: ArmDims = PLANAR,
    ) -> None:
        from octarm_mj.util.validation import check_u

        check_u(u)
        n = dims.n_q
        self.m = dims.n_task
        self.trajectory = trajectory
        self.u = float(u)
        self.path = q_target if isinstance(q_target, ConfigPath) else None
        self.q_target = np.asarray(self.path.q_b, float) if self.path else check_vec(q_target, n, "q_target")
        if self.q_target.shape != (n,):
            raise ValueError(
                f"WeightedSubtask's path has {self.q_target.shape[0]} coordinates; the arm has {n}"
            )
        self.gain = np.broadcast_to(np.asarray(gain, float), (n,)).copy()
        if np.any(~np.isfinite(self.gain)) or np.any(self.gain < 0):
            raise ValueError(f"WeightedSubtask.gain must be >= 0, got {gain!r}")
        w = check_vec(default_weights(dims) if weights is None else weights, n, "weights")
        if np.any(w <= 0):
            raise ValueError(f"WeightedSubtask.weights must be > 0, got {w.tolist()}")
        self.winv = 1.0 / w
        self._sec, self._f = split_u(self.u)
        for name in ("q_target", "gain", "winv"):
            object.__setattr__(self, name, read_only(getattr(self, name), n, name))
        self.params = np.zeros(SUB_NP)
        self._pack()

    def _pack(self) -> None:
        p = self.params
        n = len(self.winv)
        WINV, GAIN, Q_TARGET, HAS_PATH, TRAJ_KIND, TRAJ, PATH = weighted_slots(n)
        p[SEC], p[FRAC], p[M] = self._sec, self._f, self.m
        p[WINV : WINV + n] = self.winv
        p[GAIN : GAIN + n] = self.gain
        p[Q_TARGET : Q_TARGET + n] = self.q_target
        p[HAS_PATH] = 0.0 if self.path is None else 1.0
        p[TRAJ_KIND] = NO_TRAJECTORY
        self.__dict__["shift"] = NO_SHIFT  # the trajectory's live shift state
        if self.trajectory is not None:
            spec = trajectory_spec(self.trajectory)
            p[TRAJ_KIND] = PYTHON_TRAJECTORY if spec is None else spec[0]
            if spec is not None:
                p[TRAJ : TRAJ + TRAJ_NP] = spec[1]
                self.__dict__["shift"] = spec[2]
        if self.path is not None:
            p[PATH : PATH + TRAJ_NP] = self.path.params

    def compiled_parts(self) -> list[tuple[int, np.ndarray, np.ndarray]] | None:
        """Its part of the compiled step: (kind, parameters, state = its trajectory's live
        shift), or None where its trajectory is evaluated in Python."""
        if self.params[weighted_slots(len(self.winv))[4]] == PYTHON_TRAJECTORY:
            return None
        return [(KIND, self.params, self.__dict__["shift"])]

    def __setattr__(self, name: str, value: Any) -> None:
        # As CurlSubtask: q_target and gain may be set after construction (checked and
        # repacked); the trajectory, path, task point and weights are fixed.
        if "params" in self.__dict__:
            refuse_rebinding(self, name, _WEIGHTED_FIXED)
            n = len(self.winv)
            if name == "q_target":
                value = read_only(value, n, "q_target")
            elif name == "gain":
                value = read_only(np.broadcast_to(np.asarray(value, float), (n,)), n, "gain")
                if np.any(value < 0):
                    raise ValueError(f"WeightedSubtask.gain must be >= 0, got {value.tolist()}")
        object.__setattr__(self, name, value)
        if name in _WEIGHTED_PARAMS and "params" in self.__dict__:
            self._pack()

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.trajectory is not None:
            _, v, a = self.trajectory(t)
        else:
            v, a = np.zeros(self.m), np.zeros(self.m)
        out = np.empty((2, len(self.winv)))
        weighted_rest_kernel(
            self.params,
            float(t),
            np.asarray(q, float),
            np.asarray(qd, float),
            np.ascontiguousarray(v, float),
            np.ascontiguousarray(a, float),
            out,
        )
        return out[0], out[1]
