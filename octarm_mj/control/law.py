"""The paper's task-space controller, eqs. (9)-(11), with the pseudo-inverse of eq. (27)
or, given the diagonal of W^-1 (``winv``, (6,); all ones = J+), the W-weighted right
inverse J_W^# = W^-1 J^T (J W^-1 J^T)^-1 in its place throughout (J+ below stands for
either; the identities used hold for any right inverse, P J+ = 0 and J P = 0).

    e     = x_d - x                                                    (7)
    e_N   = (I - J+ J)(g - qd)                                         (9)
    tau   = M (J+ (xdd_d + Kv de + Kp e - Jdot qd) + phi_N) + V qd + B + E [+ G + D qd]  (10)
    phi_N = (I - J+ J)(g_dot + K_N e_N) - (J+ Jdot J+ + d/dt J+) J (g - qd)            (11)

On eq. (11): the paper prints ``K_N de_N/dt`` inside the first bracket. Substituting
(11) and the closed loop P qdd = P phi_N (P = I - J+ J, P J+ = 0) into eq. (18) gives
``de_N/dt = P g_dot - P phi_N - J+ Jdot e_N - (J+ Jdot J+ + d/dt J+) J (g - qd)``; eq. (20)
``de_N/dt = -P K_N e_N - J+ Jdot e_N`` follows only with ``K_N e_N`` (not its derivative)
inside phi_N, and only because ``J+ Jdot J+ + d/dt J+ = P Jdot^T (J J^T)^-1`` (weighted:
``P W^-1 Jdot^T (J W^-1 J^T)^-1``) lies in the range of P (so P phi_N = phi_N). This
module therefore uses K_N e_N.

Near a singularity (smallest singular value of J, or of J W^-1/2, below ``sigma_min``)
J+ is replaced by the damped least-squares inverse X^T (X J^T + lambda^2 I)^-1 (X = J or
J W^-1) with
lambda^2 = lambda_max^2 (1 - (sigma/sigma_min)^2), and the step is flagged.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from octarm_mj.model.arm import model_terms, task_point
from octarm_mj.model.linalg3 import inverse, mat_mul, mat_vec, right_inverse, sym_eig_min

__all__ = ["InfoSlots", "info_slots", "law_kernel", "pinv_terms"]


class InfoSlots(NamedTuple):
    """Where each quantity sits in the law's ``info`` record, for an arm of n joint and m
    task coordinates: the task point's pose x (m,) and rate (m,), the error e (m,), the
    null-space error e_N (n,), sigma_min, lambda^2 (> 0: damped least squares, near a
    singularity) and the commanded qdd (n,); ``size`` the record's length."""

    x: int
    xdot: int
    e: int
    en: int
    sigma: int
    lambda2: int
    qdd: int
    size: int


@njit(cache=True)
def info_slots(m, n):  # pragma: no cover - compiled
    """The slots of :class:`InfoSlots` (as a tuple) for m task and n joint coordinates."""
    return 0, m, 2 * m, 3 * m, 3 * m + n, 3 * m + n + 1, 3 * m + n + 2, 3 * m + 2 * n + 2


def slots_of(m: int, n: int) -> InfoSlots:
    """The law's :class:`InfoSlots` for m task and n joint coordinates."""
    return InfoSlots(*info_slots(m, n))


@njit(cache=True, inline="always")
def pinv_terms(J, Jd, sig0, lam_max, winv):  # pragma: no cover - compiled
    """J+ (n, m), d/dt J+ (n, m), smallest singular value, damping lambda^2 used, for J
    and Jd (m, n).

    J+ = X^T A^-1 and d/dt J+ = Xd^T A^-1 - J+ (Xd J^T + X Jd^T) A^-1, A = X J^T (+ lambda^2 I),
    X = J W^-1 with winv (n,) the diagonal of W^-1 (all ones: the Euclidean J+ of eq. (27))."""
    m, n = J.shape
    X = np.empty((m, n))
    Xd = np.empty((m, n))
    for i in range(m):
        for k in range(n):
            X[i, k] = J[i, k] * winv[k]
            Xd[i, k] = Jd[i, k] * winv[k]
    A = np.empty((m, m))
    mat_mul(X, J.T, A)
    smin = math.sqrt(max(sym_eig_min(A), 0.0))
    lam2 = 0.0
    if smin < sig0:
        r = smin / sig0
        lam2 = lam_max * lam_max * (1.0 - r * r)
        for i in range(m):
            A[i, i] += lam2
    Ai = np.empty((m, m))
    inverse(A, Ai)
    Jp = np.empty((n, m))
    Jpd = np.empty((n, m))
    right_inverse(X, Xd, J, Jd, Ai, Jp, Jpd)
    return Jp, Jpd, smin, lam2


@njit(cache=True)
def law_kernel(
    arr,
    grav,
    nodes,
    weights,
    q,
    qd,
    sec,
    f,
    x_des,
    v_des,
    a_des,
    kp,
    kv,
    kn,
    g,
    gd,
    sig0,
    lam_max,
    comp_g,
    comp_d,
    winv,
    tau,
    info,
    obs,
):  # pragma: no cover - compiled
    """Eqs. (9)-(11) for q, qd, g, gd, tau (n,) and x_des, v_des, a_des (m,). info: [x (m),
    xdot (m), e (m), e_N (n), sigma, lambda^2, qdd_cmd (n)] (:class:`InfoSlots`).

    obs (3 n,): the momentum observer's inputs at this state, [M qd, V^T qd - G - B - E - D,
    |G| + |B| + |E| + |D|] (see :mod:`octarm_mj.control.observer`).
    """
    m, n = x_des.shape[0], q.shape[0]
    kin = np.empty((2 + 2 * m, n))
    task_point(q, qd, sec, f, kin)
    x, xv, J, Jd = kin[0, :m], kin[1, :m], kin[2 : 2 + m], kin[2 + m :]
    w = np.empty(4 * m + 6 * n)  # the step's vectors, one allocation
    e, ed, acc, jg = w[0:m], w[m : 2 * m], w[2 * m : 3 * m], w[3 * m : 4 * m]
    M, V, G, B, E, D = model_terms(arr, grav, q, qd, nodes, weights, True)
    Jp, Jpd, smin, lam2 = pinv_terms(J, Jd, sig0, lam_max, winv)
    _task_acceleration(x, xv, x_des, v_des, a_des, kp, kv, Jd, qd, e, ed, acc)
    wn = w[4 * m :].reshape((6, n))
    eN, qc = wn[0], wn[5]  # the null-space error and the commanded qdd
    _null_space(J, Jd, Jp, Jpd, qd, g, gd, kn, acc, jg, wn, eN, qc)
    _torque(M, V, G, B, E, D, qd, qc, comp_g, comp_d, tau)
    sx, sxd, se, sen, ssig, slam, sqdd, _ = info_slots(m, n)
    for i in range(m):
        info[sx + i] = x[i]
        info[sxd + i] = xv[i]
        info[se + i] = e[i]
    for i in range(n):
        info[sen + i] = eN[i]
        info[sqdd + i] = qc[i]
    info[ssig] = smin
    info[slam] = lam2
    _observer_inputs(M, V, G, B, E, D, qd, obs)


@njit(cache=True)
def _task_acceleration(x, xv, x_des, v_des, a_des, kp, kv, Jd, qd, e, ed, acc):  # pragma: no cover
    """The errors e = x_des - x (7) and ed = v_des - xdot (8) and the task acceleration
    a_des + K_v ed + K_p e - Jd qd the law inverts."""
    m, n = Jd.shape
    for i in range(m):
        e[i] = x_des[i] - x[i]  # (7)
        ed[i] = v_des[i] - xv[i]  # (8)
        s = 0.0
        for k in range(n):
            s += Jd[i, k] * qd[k]
        acc[i] = a_des[i] + kv[i] * ed[i] + kp[i] * e[i] - s


@njit(cache=True)
def _null_space(J, Jd, Jp, Jpd, qd, g, gd, kn, acc, jg, w, eN, qc):  # pragma: no cover - compiled
    """e_N = P (g - qd) (9) with P = I - J+ J, and the commanded qdd = J+ acc + phi_N,
    phi_N = P (gd + K_N e_N) - (J+ Jd J+ + d/dt J+) (J (g - qd)) (11, K_N e_N); ``jg``
    (m,) and the rows of ``w`` (6, n) the step's scratch."""
    m, n = J.shape
    gq = w[1]
    for i in range(n):
        gq[i] = g[i] - qd[i]
    mat_vec(J, gq, jg)
    P = np.empty((n, n))  # I - J+ J
    mat_mul(Jp, J, P)
    for i in range(n):
        for j in range(n):
            P[i, j] = (1.0 if i == j else 0.0) - P[i, j]
    mat_vec(P, gq, eN)  # (9)
    qdd_task = w[2]
    mat_vec(Jp, acc, qdd_task)
    rn = w[3]
    for i in range(n):
        rn[i] = gd[i] + kn[i] * eN[i]
    phiN = w[4]
    mat_vec(P, rn, phiN)
    ym = np.empty(m)
    mat_vec(Jp, jg, rn)  # J+ (J gq)
    mat_vec(Jd, rn, ym)  # Jd J+ (J gq)
    mat_vec(Jpd, jg, rn)
    for i in range(n):
        s = 0.0
        for k in range(m):
            s += Jp[i, k] * ym[k]
        phiN[i] -= s + rn[i]
    for i in range(n):
        qc[i] = qdd_task[i] + phiN[i]


@njit(cache=True)
def _torque(M, V, G, B, E, D, qd, qc, comp_g, comp_d, tau):  # pragma: no cover - compiled
    """Eq. (10): tau = M qc + V qd + B + E (+ G, + D where compensated)."""
    n = qd.shape[0]
    for i in range(n):
        s = 0.0
        for k in range(n):
            s += M[i, k] * qc[k]
        v = 0.0
        for k in range(n):
            v += V[i, k] * qd[k]
        t = s + v + B[i] + E[i]
        if comp_g:
            t += G[i]
        if comp_d:
            t += D[i]
        tau[i] = t


@njit(cache=True)
def _observer_inputs(M, V, G, B, E, D, qd, obs):  # pragma: no cover - compiled
    """The momentum observer's inputs (3 n,): [M qd, V^T qd - G - B - E - D, |G| + |B| +
    |E| + |D|]."""
    n = qd.shape[0]
    pv = np.empty((2, n))
    pm, vt = pv[0], pv[1]
    mat_vec(M, qd, pm)
    mat_vec(V.T, qd, vt)
    for i in range(n):
        obs[i] = pm[i]
        obs[n + i] = vt[i] - G[i] - B[i] - E[i] - D[i]
        obs[2 * n + i] = abs(G[i]) + abs(B[i]) + abs(E[i]) + abs(D[i])
