"""The curl sub-task of the grasping mode: curl the arm about a held task point, inside
the null space."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from octarm_mj.control.subtasks.base import SUB_NP, default_weights
from octarm_mj.model.arm import task_point
from octarm_mj.model.dims import PLANAR, ArmDims
from octarm_mj.model.kinematics import split_u
from octarm_mj.model.linalg3 import inverse, mat_mul, mat_mul_bt_rate, mat_vec
from octarm_mj.util.validation import check_vec, read_only, refuse_rebinding

__all__ = ["KIND", "CurlSubtask", "curl_direction_kernel", "curl_kernel", "curl_slots"]

KIND = 2  # its kind in the compiled step


@njit(cache=True, inline="always")
def curl_slots(n):  # pragma: no cover - compiled
    """The parameter slots for n joint coordinates: the drive direction d (n), the number
    of free coordinates, their indices (n) and 1/weights (n), the task point's section
    and fraction, the lead coordinate, the target, gain, max rate and ramp (NaN: none),
    the hold posture (n) and gains (n), the task dimension m."""
    return (0, n, n + 1, 2 * n + 1, 3 * n + 1, 3 * n + 2, 3 * n + 3, 3 * n + 4, 3 * n + 5, 3 * n + 6,
            3 * n + 7, 3 * n + 8, 4 * n + 8, 5 * n + 8)  # fmt: skip


@njit(cache=True, inline="always")
def curl_direction_kernel(q, qd, sec, f, d, free, winv_f, m, out):  # pragma: no cover - compiled
    """Null-space direction n and its rate of CurlSubtask into out (2, n): n = d + y on the
    free columns, y = W_f^-1 A^T S^-1 b the weighted least-squares correction that keeps the
    task point still (J n = 0), A the free columns of J (m, n), S = A W_f^-1 A^T, b = -J d."""
    nq = q.shape[0]
    kin = np.empty((2 + 2 * m, nq))
    task_point(q, qd, sec, f, kin)
    J, Jd = kin[2 : 2 + m], kin[2 + m :]
    nf = free.shape[0]
    A = np.empty((4, m, nf))  # A, Ad, A W^-1, Ad W^-1
    for r in range(m):
        for c in range(nf):
            A[0, r, c] = J[r, free[c]]
            A[1, r, c] = Jd[r, free[c]]
            A[2, r, c] = A[0, r, c] * winv_f[c]
            A[3, r, c] = A[1, r, c] * winv_f[c]
    v = np.empty((4, m))  # b, bd, lambda, lambda_dot
    for r in range(m):
        sb = 0.0
        sbd = 0.0
        for c in range(nq):
            sb += J[r, c] * d[c]
            sbd += Jd[r, c] * d[c]
        v[0, r] = -sb
        v[1, r] = -sbd
    S = np.empty((3, m, m))  # S, S_dot, S^-1
    mat_mul(A[2], A[0].T, S[0])
    mat_mul_bt_rate(A[2], A[3], A[0], A[1], S[1])
    inverse(S[0], S[2])
    mat_vec(S[2], v[0], v[2])
    for i in range(m):
        sd = 0.0
        for k in range(m):
            sd += S[1, i, k] * v[2, k]
        v[1, i] -= sd
    mat_vec(S[2], v[1], v[3])
    for i in range(nq):
        out[0, i] = d[i]
        out[1, i] = 0.0
    for c in range(nf):
        y = 0.0
        yd = 0.0
        for k in range(m):
            y += A[2, k, c] * v[2, k]
            yd += A[3, k, c] * v[2, k] + A[2, k, c] * v[3, k]
        out[0, free[c]] += y
        out[1, free[c]] = yd


@njit(cache=True, inline="always")
def curl_kernel(p, state, t, q, qd, out):  # pragma: no cover - compiled
    """g, g_dot into out (2, n) for the parameters p (:func:`curl_slots`) and the ramp's
    state = [t0 (NaN: not started), c0] at time t [s] and q, qd (n,)."""
    n = q.shape[0]
    DRIVE, N_FREE, FREE, WINV, SEC, FRAC, LEAD, TARGET, GAIN, MAX_RATE, RAMP, Q_HOLD, HOLD_GAIN, M = (
        curl_slots(n)
    )
    nf = int(p[N_FREE])
    free = np.empty(nf, np.int64)
    winv = np.empty(nf)
    for c in range(nf):
        free[c] = int(p[FREE + c])
        winv[c] = p[WINV + c]
    d = p[DRIVE : DRIVE + n].copy()
    nn = np.empty((2, n))
    curl_direction_kernel(q, qd, int(p[SEC]), p[FRAC], d, free, winv, int(p[M]), nn)
    lead = int(p[LEAD])
    dl = d[lead]
    c = q[lead] / dl
    cd = qd[lead] / dl
    target, gain, rmax, ramp = p[TARGET], p[GAIN], p[MAX_RATE], p[RAMP]
    if ramp != ramp:
        cs, csd = target / dl, 0.0
    else:
        if state[0] != state[0]:
            state[0], state[1] = t, c
        c_end = target / dl
        span = c_end - state[1]
        tau = abs(span) / ramp
        if tau <= 0 or t - state[0] >= tau:
            cs, csd = c_end, 0.0
        else:
            cs = state[1] + span * (t - state[0]) / tau
            csd = span / tau
    raw = csd + gain * (cs - c)
    r = min(max(raw, -rmax), rmax)
    rd = gain * (csd - cd) if abs(raw) < rmax else 0.0
    for i in range(n):
        lam = p[HOLD_GAIN + i]
        out[0, i] = r * nn[0, i] + lam * (p[Q_HOLD + i] - q[i])
        out[1, i] = rd * nn[0, i] + r * nn[1, i] - lam * qd[i]


_CURL_PARAMS = frozenset(("target", "gain", "max_rate", "ramp", "q_hold", "hold_gain"))  # settable
_CURL_FIXED = frozenset(("u", "drive", "lead", "free", "winv", "_sec", "_f", "state", "params", "m"))


class CurlSubtask:
    """Grasping-mode sub-task: curl the arm about a held task point, inside the null space.

    g = r(q) n(q), where n is the null-space direction of the task Jacobian J(q, u) (m, n)
    that moves the *driven* coordinates at unit rate (``drive``, e.g. k3), keeps the
    ``fixed`` coordinates still (e.g. the tip section's length) and moves the remaining
    ones by the weighted minimum-norm amount that keeps the task point's pose:
    J_F y = -J d, y = W^-1 J_F^T (J_F W^-1 J_F^T)^-1 (-J d), n = d + y. Because J n = 0,
    P g = g, so Theorem 2 gives qd's null-space part -> g exactly. The rate
    r = clip(K (c* - c), +-r_max) drives the first driven coordinate c to c*. g_dot is the
    exact derivative along the motion (from J and Jdot). Where the curl is blocked (by
    the object), qd cannot follow g and the null-space loop of eq. (11) presses with
    M P K_N (g - qd): the grasp's squeeze grows with K r_max.

    Args:
        u: material coordinate of the held point (the controller's task point).
        drive: (n,) direction of the driven coordinates (e.g. unit k3).
        target: c* [units of the first driven coordinate].
        gain: K [1/s]. max_rate: r_max.
        fixed: indices held still (besides the driven ones).
        weights: (n,) metric W on the free coordinates (large = move less); default
            lengths 100, curvatures 1.
        ramp: if given, the set point c*(t) moves from the value at the first call to
            ``target`` at this rate [units of c per s], and r = c*_dot + K (c* - c) (a
            stiff position loop on a smooth set point); else c* = target.
        hold: optional (q_hold (n,), gain (n,) [1/s]): an added posture term
            Lambda (q_hold - q) (e.g. on the section lengths) that keeps the coordinates
            the curl does not drive from drifting; it is projected by P like any g.
        dims: the arm's dimensions.
    """

    def __init__(
        self,
        u: float,
        drive,
        target: float,
        *,
        gain: float = 1.0,
        max_rate: float = 2.0,
        fixed: tuple[int, ...] = (),
        weights=None,
        hold: tuple | None = None,
        ramp: float | None = None,
        dims: ArmDims = PLANAR,
    ) -> None:
        from octarm_mj.util.validation import check_u

        check_u(u)
        n, self.m = dims.n_q, dims.n_task
        self.u = float(u)
        self.drive = check_vec(drive, n, "drive")
        if not np.any(self.drive != 0):
            raise ValueError("CurlSubtask.drive must not be all zero")
        self.lead = int(np.argmax(np.abs(self.drive)))
        self.target = float(target)
        if not (gain > 0 and max_rate > 0):
            raise ValueError(f"CurlSubtask gain and max_rate must be > 0, got {gain}, {max_rate}")
        self.gain, self.max_rate = float(gain), float(max_rate)
        w = check_vec(default_weights(dims) if weights is None else weights, n, "weights")
        if np.any(w <= 0):
            raise ValueError(f"CurlSubtask.weights must be > 0, got {w.tolist()}")
        self.free = np.array([i for i in range(n) if self.drive[i] == 0 and i not in fixed], dtype=np.int64)
        if len(self.free) < self.m:
            raise ValueError(f"CurlSubtask needs >= {self.m} free coordinates, got {self.free.tolist()}")
        self.winv = 1.0 / w[self.free]
        self._sec, self._f = split_u(self.u)
        if ramp is not None and not (np.isfinite(ramp) and ramp > 0):
            raise ValueError(f"CurlSubtask.ramp must be > 0, got {ramp!r}")
        self.ramp = None if ramp is None else float(ramp)
        self.state = np.array([np.nan, 0.0])  # [t0 of the ramp (NaN: not started), c0]
        self.q_hold = np.zeros(n)
        self.hold_gain = np.zeros(n)
        if hold is not None:
            self.q_hold = check_vec(hold[0], n, "hold q")
            self.hold_gain = np.broadcast_to(np.asarray(hold[1], float), (n,)).copy()
            if np.any(~np.isfinite(self.hold_gain)) or np.any(self.hold_gain < 0):
                raise ValueError(f"CurlSubtask hold gain must be >= 0, got {hold[1]!r}")
        for name in ("drive", "winv", "q_hold", "hold_gain"):
            object.__setattr__(self, name, read_only(getattr(self, name), len(getattr(self, name)), name))
        self.free.setflags(write=False)
        self.params = np.zeros(SUB_NP)
        self._pack()

    def _pack(self) -> None:
        p = self.params
        n, nf = len(self.drive), len(self.free)
        DRIVE, N_FREE, FREE, WINV, SEC, FRAC, LEAD, TARGET, GAIN, MAX_RATE, RAMP, Q_HOLD, HOLD_GAIN, M = (
            curl_slots(n)
        )
        p[DRIVE : DRIVE + n] = self.drive
        p[N_FREE] = nf
        p[FREE : FREE + nf] = self.free
        p[WINV : WINV + nf] = self.winv
        p[SEC], p[FRAC], p[LEAD] = self._sec, self._f, self.lead
        p[TARGET], p[GAIN], p[MAX_RATE] = self.target, self.gain, self.max_rate
        p[RAMP] = np.nan if self.ramp is None else self.ramp
        p[Q_HOLD : Q_HOLD + n] = self.q_hold
        p[HOLD_GAIN : HOLD_GAIN + n] = self.hold_gain
        p[M] = self.m

    def compiled_parts(self) -> list[tuple[int, np.ndarray, np.ndarray]]:
        """Its part of the compiled step: (kind, parameters, state)."""
        return [(KIND, self.params, self.state)]

    def __setattr__(self, name: str, value: Any) -> None:
        # After construction, the target, gains, ramp and hold may be set (e.g. the hold
        # posture at the end of a wrap): checked, then repacked into ``params`` in place,
        # so they reach the compiled kernel. The rest is fixed.
        if "params" in self.__dict__:
            refuse_rebinding(self, name, _CURL_FIXED)
            value = _checked_curl(name, value, len(self.drive))
        object.__setattr__(self, name, value)
        if name in _CURL_PARAMS and "params" in self.__dict__:
            self._pack()

    def direction(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Unit-rate null-space direction n (n,) and its time derivative (n,)."""
        out = np.empty((2, len(self.drive)))
        curl_direction_kernel(
            np.asarray(q, float),
            np.asarray(qd, float),
            self._sec,
            self._f,
            self.drive,
            self.free,
            self.winv,
            self.m,
            out,
        )
        return out[0], out[1]

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        out = np.empty((2, len(self.drive)))
        curl_kernel(self.params, self.state, float(t), np.asarray(q, float), np.asarray(qd, float), out)
        return out[0], out[1]


def _checked_curl(name: str, value: Any, n: int) -> Any:
    """A CurlSubtask parameter set after construction, checked as the constructor does."""
    if name in ("q_hold", "hold_gain"):
        v = read_only(np.broadcast_to(np.asarray(value, float), (n,)), n, name)
        if name == "hold_gain" and np.any(v < 0):
            raise ValueError(f"CurlSubtask hold gain must be >= 0, got {v.tolist()}")
        return v
    if name in ("target", "gain", "max_rate", "ramp") and value is not None:
        x, need = float(value), "finite" if name == "target" else "> 0"
        if not math.isfinite(x) or (name != "target" and x <= 0):
            raise ValueError(f"CurlSubtask.{name} must be {need}, got {value!r}")
        return x
    return value
