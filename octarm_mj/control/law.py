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

import numpy as np
from numba import njit

from octarm_mj.model.dynamics import model_terms
from octarm_mj.model.kinematics import point_kin
from octarm_mj.model.linalg3 import inv3, mat_mul, mat_vec, right_inverse, sym3_eig_min

__all__ = [
    "INFO_E", "INFO_EN", "INFO_LAMBDA2", "INFO_QDD", "INFO_SIGMA", "INFO_SIZE", "INFO_X", "INFO_XDOT",
    "law_kernel", "pinv_terms",
]  # fmt: skip

# The law's ``info`` record, by slot: the task point's pose x (3,) and rate (3,), the error
# e (3,), the null-space error e_N (6,), sigma_min, lambda^2 (> 0: damped least squares,
# near a singularity) and the commanded qdd (6,).
INFO_X, INFO_XDOT, INFO_E, INFO_EN, INFO_SIGMA, INFO_LAMBDA2, INFO_QDD, INFO_SIZE = 0, 3, 6, 9, 15, 16, 17, 23


@njit(cache=True, inline="always")
def pinv_terms(J, Jd, sig0, lam_max, winv):  # pragma: no cover - compiled
    """J+ (6,3), d/dt J+ (6,3), smallest singular value, damping lambda^2 used.

    J+ = X^T A^-1 and d/dt J+ = Xd^T A^-1 - J+ (Xd J^T + X Jd^T) A^-1, A = X J^T (+ lambda^2 I),
    X = J W^-1 with winv (6,) the diagonal of W^-1 (all ones: the Euclidean J+ of eq. (27))."""
    X = np.empty((3, 6))
    Xd = np.empty((3, 6))
    for i in range(3):
        for k in range(6):
            X[i, k] = J[i, k] * winv[k]
            Xd[i, k] = Jd[i, k] * winv[k]
    A = np.empty((3, 3))
    mat_mul(X, J.T, A)
    smin = math.sqrt(max(sym3_eig_min(A), 0.0))
    lam2 = 0.0
    if smin < sig0:
        r = smin / sig0
        lam2 = lam_max * lam_max * (1.0 - r * r)
        for i in range(3):
            A[i, i] += lam2
    Ai = np.empty((3, 3))
    inv3(A, Ai)
    Jp = np.empty((6, 3))
    Jpd = np.empty((6, 3))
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
    """Eqs. (9)-(11). info: [x(3), xdot(3), e(3), e_N(6), sigma, lambda^2, qdd_cmd(6)] (23,).

    obs (18,): the momentum observer's inputs at this state, [M qd, V^T qd - G - B - E - D,
    |G| + |B| + |E| + |D|] (see :mod:`octarm_mj.control.observer`).
    """
    buf = np.empty((7, 6))
    point_kin(q, qd, sec, f, buf)
    J = buf[1:4, :]
    Jd = buf[4:7, :]
    M, V, G, B, E, D = model_terms(arr, grav, q, qd, nodes, weights, True)
    Jp, Jpd, smin, lam2 = pinv_terms(J, Jd, sig0, lam_max, winv)
    w = np.empty((8, 6))  # the step's vectors, one allocation
    x = buf[0, :3]
    xv = buf[0, 3:]
    e, ed, acc = w[0, 0:3], w[0, 3:6], w[1, 0:3]
    _task_acceleration(x, xv, x_des, v_des, a_des, kp, kv, Jd, qd, e, ed, acc)
    eN, qc = w[3], w[7]  # the null-space error and the commanded qdd
    _null_space(J, Jd, Jp, Jpd, qd, g, gd, kn, acc, w, eN, qc)
    _torque(M, V, G, B, E, D, qd, qc, comp_g, comp_d, tau)
    for i in range(3):
        info[INFO_X + i] = x[i]
        info[INFO_XDOT + i] = xv[i]
        info[INFO_E + i] = e[i]
    for i in range(6):
        info[INFO_EN + i] = eN[i]
        info[INFO_QDD + i] = qc[i]
    info[INFO_SIGMA] = smin
    info[INFO_LAMBDA2] = lam2
    _observer_inputs(M, V, G, B, E, D, qd, obs)


@njit(cache=True)
def _task_acceleration(x, xv, x_des, v_des, a_des, kp, kv, Jd, qd, e, ed, acc):  # pragma: no cover
    """The errors e = x_des - x (7) and ed = v_des - xdot (8) and the task acceleration
    a_des + K_v ed + K_p e - Jd qd the law inverts."""
    for i in range(3):
        e[i] = x_des[i] - x[i]  # (7)
        ed[i] = v_des[i] - xv[i]  # (8)
        s = 0.0
        for k in range(6):
            s += Jd[i, k] * qd[k]
        acc[i] = a_des[i] + kv[i] * ed[i] + kp[i] * e[i] - s


@njit(cache=True)
def _null_space(J, Jd, Jp, Jpd, qd, g, gd, kn, acc, w, eN, qc):  # pragma: no cover - compiled
    """e_N = P (g - qd) (9) with P = I - J+ J, and the commanded qdd = J+ acc + phi_N,
    phi_N = P (gd + K_N e_N) - (J+ Jd J+ + d/dt J+) (J (g - qd)) (11, K_N e_N); ``w`` the
    step's scratch rows."""
    jg = w[1, 3:6]
    gq = w[2]
    for i in range(6):
        gq[i] = g[i] - qd[i]
    mat_vec(J, gq, jg)
    P = np.empty((6, 6))  # I - J+ J
    mat_mul(Jp, J, P)
    for i in range(6):
        for j in range(6):
            P[i, j] = (1.0 if i == j else 0.0) - P[i, j]
    mat_vec(P, gq, eN)  # (9)
    qdd_task = w[4]
    mat_vec(Jp, acc, qdd_task)
    r6 = w[5]
    for i in range(6):
        r6[i] = gd[i] + kn[i] * eN[i]
    phiN = w[6]
    mat_vec(P, r6, phiN)
    y3 = np.empty((2, 3))
    mat_vec(Jp, jg, r6)  # J+ (J gq)
    mat_vec(Jd, r6, y3[0])  # Jd J+ (J gq)
    mat_vec(Jpd, jg, r6)
    for i in range(6):
        s = 0.0
        for k in range(3):
            s += Jp[i, k] * y3[0, k]
        phiN[i] -= s + r6[i]
    for i in range(6):
        qc[i] = qdd_task[i] + phiN[i]


@njit(cache=True)
def _torque(M, V, G, B, E, D, qd, qc, comp_g, comp_d, tau):  # pragma: no cover - compiled
    """Eq. (10): tau = M qc + V qd + B + E (+ G, + D where compensated)."""
    for i in range(6):
        s = 0.0
        for k in range(6):
            s += M[i, k] * qc[k]
        v = 0.0
        for k in range(6):
            v += V[i, k] * qd[k]
        t = s + v + B[i] + E[i]
        if comp_g:
            t += G[i]
        if comp_d:
            t += D[i]
        tau[i] = t


@njit(cache=True)
def _observer_inputs(M, V, G, B, E, D, qd, obs):  # pragma: no cover - compiled
    """The momentum observer's inputs (18,): [M qd, V^T qd - G - B - E - D, |G| + |B| +
    |E| + |D|]."""
    pm = np.empty(6)
    vt = np.empty(6)
    mat_vec(M, qd, pm)
    mat_vec(V.T, qd, vt)
    for i in range(6):
        obs[i] = pm[i]
        obs[6 + i] = vt[i] - G[i] - B[i] - E[i] - D[i]
        obs[12 + i] = abs(G[i]) + abs(B[i]) + abs(E[i]) + abs(D[i])
