"""The paper's task-space controller, eqs. (9)-(11), with the pseudo-inverse of eq. (27).

    e     = x_d - x                                                    (7)
    e_N   = (I - J+ J)(g - qd)                                         (9)
    tau   = M (J+ (xdd_d + Kv de + Kp e - Jdot qd) + phi_N) + V qd + B + E [+ G + D qd]  (10)
    phi_N = (I - J+ J)(g_dot + K_N e_N) - (J+ Jdot J+ + d/dt J+) J (g - qd)            (11)

On eq. (11): the paper prints ``K_N de_N/dt`` inside the first bracket. Substituting
(11) and the closed loop P qdd = P phi_N (P = I - J+ J, P J+ = 0) into eq. (18) gives
``de_N/dt = P g_dot - P phi_N - J+ Jdot e_N - (J+ Jdot J+ + d/dt J+) J (g - qd)``; eq. (20)
``de_N/dt = -P K_N e_N - J+ Jdot e_N`` follows only with ``K_N e_N`` (not its derivative)
inside phi_N, and only because ``J+ Jdot J+ + d/dt J+ = P Jdot^T (J J^T)^-1`` lies in the
range of P (so P phi_N = phi_N). This module therefore uses K_N e_N.

Near a singularity (smallest singular value of J below ``sigma_min``) J+ is replaced by
the damped least-squares inverse J^T (J J^T + lambda^2 I)^-1 with
lambda^2 = lambda_max^2 (1 - (sigma/sigma_min)^2), and the step is flagged.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .dynamics import model_terms
from .kinematics import point_kin

__all__ = ["law_kernel", "pinv_terms"]


@njit(cache=True, inline="always")
def pinv_terms(J, Jd, sig0, lam_max):  # pragma: no cover - compiled
    """J+ (6,3), d/dt J+ (6,3), smallest singular value, damping lambda^2 used."""
    A = J @ J.T
    ev = np.linalg.eigvalsh(A)
    smin = math.sqrt(max(ev[0], 0.0))
    lam2 = 0.0
    if smin < sig0:
        r = smin / sig0
        lam2 = lam_max * lam_max * (1.0 - r * r)
        for i in range(3):
            A[i, i] += lam2
    Ai = np.linalg.inv(A)
    Jp = J.T @ Ai
    Ad = Jd @ J.T + J @ Jd.T
    Jpd = Jd.T @ Ai - Jp @ Ad @ Ai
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
    tau,
    info,
    obs,
):  # pragma: no cover - compiled
    """Eqs. (9)-(11). info: [x(3), xdot(3), e(3), e_N(6), sigma, lambda^2, qdd_cmd(6)] (23,).

    obs (18,): the momentum observer's inputs at this state, [M qd, V^T qd - G - B - E - D,
    |G| + |B| + |E| + |D|] (see :mod:`octarm_mj.observer`).
    """
    buf = np.empty((7, 6))
    point_kin(q, qd, sec, f, buf)
    x = buf[0, :3]
    xv = buf[0, 3:]
    J = buf[1:4, :].copy()
    Jd = buf[4:7, :].copy()
    M, V, G, B, E, D = model_terms(arr, grav, q, qd, nodes, weights, True)
    Jp, Jpd, smin, lam2 = pinv_terms(J, Jd, sig0, lam_max)
    e = x_des - x  # (7)
    ed = v_des - xv  # (8)
    P = np.eye(6) - Jp @ J
    gq = g - qd
    eN = P @ gq  # (9)
    acc = a_des + kv * ed + kp * e - Jd @ qd
    qdd_task = Jp @ acc
    phiN = P @ (gd + kn * eN) - (Jp @ Jd @ Jp + Jpd) @ (J @ gq)  # (11), K_N e_N
    out = M @ (qdd_task + phiN) + V @ qd + B + E  # (10)
    if comp_g:
        out += G
    if comp_d:
        out += D
    for i in range(6):
        tau[i] = out[i]
    for i in range(3):
        info[i] = x[i]
        info[3 + i] = xv[i]
        info[6 + i] = e[i]
    for i in range(6):
        info[9 + i] = eN[i]
    info[15] = smin
    info[16] = lam2
    for i in range(6):
        info[17 + i] = qdd_task[i] + phiN[i]
    pm = M @ qd
    vt = V.T @ qd
    for i in range(6):
        obs[i] = pm[i]
        obs[6 + i] = vt[i] - G[i] - B[i] - E[i] - D[i]
        obs[12 + i] = abs(G[i]) + abs(B[i]) + abs(E[i]) + abs(D[i])
