"""Compiled kernels of the sub-tasks of :mod:`octarm_mj.control.subtasks`: each sub-task's
__call__ and the controller's compiled step (:mod:`octarm_mj.control.fused`) evaluate g and
g_dot through these, from the sub-task's parameter and state arrays."""

from __future__ import annotations

import numpy as np
from numba import njit

from octarm_mj.control.trajectory import min_jerk_kernel, trajectory_kernel
from octarm_mj.model.kinematics import point_kin
from octarm_mj.model.linalg3 import inv3, mat_mul, mat_mul_bt_rate, mat_vec, right_inverse

__all__ = ["posture_kernel", "curl_kernel", "weighted_rest_kernel", "weighted_kernel", "subtask_kernel"]

SUB_ZERO, SUB_POSTURE, SUB_CURL, SUB_WEIGHTED = 0, 1, 2, 3
SUB_GIVEN = -1  # g given by the controller's caller (a sub-task evaluated in Python)
SUB_NP = 64  # length of a sub-task part's parameter array
MAX_PARTS = 3  # parts of a sum the compiled step evaluates


@njit(cache=True, inline="always")
def _weighted_kernel(q, qd, sec, f, v, a, winv, y, yd, out):  # pragma: no cover - compiled
    """g = J_W^# v + P_W y and its rate (given y_dot) of WeightedSubtask into out (2, 6):
    J_W^# = W^-1 J^T S^-1, S = J W^-1 J^T, so g = J_W^# (v - J y) + y and
    g_dot = d/dt J_W^# (v - J y) + J_W^# (a - Jd y - J y_dot) + y_dot."""
    buf = np.empty((7, 6))
    point_kin(q, qd, sec, f, buf)
    J = buf[1:4, :]
    Jd = buf[4:7, :]
    JW = np.empty((2, 3, 6))  # J W^-1, Jd W^-1
    for r in range(3):
        for c in range(6):
            JW[0, r, c] = J[r, c] * winv[c]
            JW[1, r, c] = Jd[r, c] * winv[c]
    S = np.empty((3, 3))  # J W^-1 J^T
    mat_mul(JW[0], J.T, S)
    Si = np.empty((3, 3))
    inv3(S, Si)
    Jw = np.empty((2, 6, 3))  # J_W^#, its rate
    right_inverse(JW[0], JW[1], J, Jd, Si, Jw[0], Jw[1])
    w = np.empty((2, 3))
    for i in range(3):
        jy = 0.0
        jdy = 0.0
        jyd = 0.0
        for c in range(6):
            jy += J[i, c] * y[c]
            jdy += Jd[i, c] * y[c]
            jyd += J[i, c] * yd[c]
        w[0, i] = v[i] - jy
        w[1, i] = a[i] - jdy - jyd
    for i in range(6):
        g = 0.0
        gd = 0.0
        for k in range(3):
            g += Jw[0, i, k] * w[0, k]
            gd += Jw[1, i, k] * w[0, k] + Jw[0, i, k] * w[1, k]
        out[0, i] = g + y[i]
        out[1, i] = gd + yd[i]


@njit(cache=True, inline="always")
def _curl_kernel(q, qd, sec, f, d, free, winv_f, out):  # pragma: no cover - compiled
    """Null-space direction n and its rate of CurlSubtask into out (2, 6): n = d + y on the
    free columns, y = W_f^-1 A^T S^-1 b the weighted least-squares correction that keeps the
    task point still (J n = 0), A the free columns of J, S = A W_f^-1 A^T, b = -J d."""
    buf = np.empty((7, 6))
    point_kin(q, qd, sec, f, buf)
    nf = free.shape[0]
    A = np.empty((4, 3, nf))  # A, Ad, A W^-1, Ad W^-1
    for r in range(3):
        for c in range(nf):
            A[0, r, c] = buf[1 + r, free[c]]
            A[1, r, c] = buf[4 + r, free[c]]
            A[2, r, c] = A[0, r, c] * winv_f[c]
            A[3, r, c] = A[1, r, c] * winv_f[c]
    v = np.empty((4, 3))  # b, bd, lambda, lambda_dot
    for r in range(3):
        sb = 0.0
        sbd = 0.0
        for c in range(6):
            sb += buf[1 + r, c] * d[c]
            sbd += buf[4 + r, c] * d[c]
        v[0, r] = -sb
        v[1, r] = -sbd
    S = np.empty((3, 3, 3))  # S, S_dot, S^-1
    mat_mul(A[2], A[0].T, S[0])
    mat_mul_bt_rate(A[2], A[3], A[0], A[1], S[1])
    inv3(S[0], S[2])
    mat_vec(S[2], v[0], v[2])
    for i in range(3):
        sd = 0.0
        for k in range(3):
            sd += S[1, i, k] * v[2, k]
        v[1, i] -= sd
    mat_vec(S[2], v[1], v[3])
    for i in range(6):
        out[0, i] = d[i]
        out[1, i] = 0.0
    for c in range(nf):
        y = 0.0
        yd = 0.0
        for k in range(3):
            y += A[2, k, c] * v[2, k]
            yd += A[3, k, c] * v[2, k] + A[2, k, c] * v[3, k]
        out[0, free[c]] += y
        out[1, free[c]] = yd


@njit(cache=True, inline="always")
def posture_kernel(p, q, qd, out):  # pragma: no cover - compiled
    """PostureSubtask: p = [q_target (6), gain (6), max_rate (6)]; g, g_dot into out (2, 6)."""
    for i in range(6):
        k = p[6 + i]
        lim = p[12 + i]
        raw = k * (p[i] - q[i])
        out[0, i] = min(max(raw, -lim), lim)
        out[1, i] = -k * qd[i] if abs(raw) < lim else 0.0


@njit(cache=True, inline="always")
def curl_kernel(p, state, t, q, qd, out):  # pragma: no cover - compiled
    """CurlSubtask: p = [drive (6), n_free, free (6), 1/w_free (6), sec, f, lead, target,
    gain, max_rate, ramp (NaN: none), q_hold (6), hold gain (6)]; state = [t0 (NaN: not
    started), c0]; g, g_dot into out (2, 6)."""
    nf = int(p[6])
    free = np.empty(nf, np.int64)
    winv = np.empty(nf)
    for c in range(nf):
        free[c] = int(p[7 + c])
        winv[c] = p[13 + c]
    d = p[0:6].copy()
    nn = np.empty((2, 6))
    _curl_kernel(q, qd, int(p[19]), p[20], d, free, winv, nn)
    lead = int(p[21])
    dl = d[lead]
    c = q[lead] / dl
    cd = qd[lead] / dl
    target, gain, rmax, ramp = p[22], p[23], p[24], p[25]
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
    for i in range(6):
        lam = p[32 + i]
        out[0, i] = r * nn[0, i] + lam * (p[26 + i] - q[i])
        out[1, i] = rd * nn[0, i] + r * nn[1, i] - lam * qd[i]


@njit(cache=True, inline="always")
def weighted_rest_kernel(p, t, q, qd, v, a, out):  # pragma: no cover - compiled
    """WeightedSubtask given its trajectory's xdot_d, xddot_d (3,): p = [sec, f, 1/w (6),
    gain (6), q_target (6), has_path, trajectory kind (-1: Python), trajectory (TRAJ_NP),
    shift (6), path (TRAJ_NP)]; g, g_dot into out (2, 6)."""
    gain = p[8:14]
    if p[20] != 0.0:
        cfg = np.empty((3, 6))
        pp = p[44:60]
        min_jerk_kernel(pp[0:6], pp[6:12], t, pp[12], pp[13], cfg)
        y = cfg[1] + gain * (cfg[0] - q)
        yd = cfg[2] + gain * (cfg[1] - qd)
    else:
        y = gain * (p[14:20] - q)
        yd = -gain * qd
    _weighted_kernel(q, qd, int(p[0]), p[1], v, a, p[2:8].copy(), y, yd, out)


@njit(cache=True, inline="always")
def weighted_kernel(p, t, q, qd, out):  # pragma: no cover - compiled
    """WeightedSubtask whose trajectory is compiled (p[21] >= 0) or absent (-2)."""
    if p[21] >= 0.0:
        tr = np.empty((3, 3))
        trajectory_kernel(int(p[21]), p[22:38], p[38:44], t, tr)
        v = tr[1].copy()
        a = tr[2].copy()
    else:
        v = np.zeros(3)
        a = np.zeros(3)
    weighted_rest_kernel(p, t, q, qd, v, a, out)


@njit(cache=True)
def subtask_kernel(kinds, p0, p1, p2, s0, s1, s2, t, q, qd, out):  # pragma: no cover - compiled
    """The sum of up to MAX_PARTS parts (kinds (MAX_PARTS,), SUB_ZERO = unused; p0-p2
    their parameters (SUB_NP,), s0-s2 their states): g, g_dot into out (2, 6)."""
    for i in range(6):
        out[0, i] = 0.0
        out[1, i] = 0.0
    part = np.empty((2, 6))
    for k in range(kinds.shape[0]):
        kind = kinds[k]
        if kind == SUB_ZERO:
            continue
        st = s0 if k == 0 else (s1 if k == 1 else s2)
        pk = p0 if k == 0 else (p1 if k == 1 else p2)
        if kind == SUB_POSTURE:
            posture_kernel(pk, q, qd, part)
        elif kind == SUB_CURL:
            curl_kernel(pk, st, t, q, qd, part)
        else:
            weighted_kernel(pk, t, q, qd, part)
        for i in range(6):
            out[0, i] += part[0, i]
            out[1, i] += part[1, i]
