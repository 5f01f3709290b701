"""Euler-Lagrange dynamics of the planar 3-section arm, the paper's eq. (4).

    tau = M(q) qdd + V(q, qd) qd + G(q) + B(q) + E(q) [+ D(q) qd]

Kinetic energy: each section's mass m_i is spread uniformly over its *current* length and
every material point keeps its share as the section extends (the mass element of the
material coordinate f in [0, 1] is m_i df). The cross-sections are disks of radius r_i,
each rotating with the backbone tangent, contributing (r_i^2 / 4) dm psi_dot^2 / 2::

    T = 1/2 qd^T M qd,   M = sum_i m_i int_0^1 (J_X^T J_X + J_Z^T J_Z + r_i^2/4 J_psi^T J_psi) df

with J the fixed-u Jacobian of :mod:`octarm_mj.model.kinematics`, integrated by Gauss-Legendre
quadrature (``N_GAUSS`` nodes per section; converged to 1e-9 relative up to the
curvature limits, see tests). For a system of material points V = int J^T Jdot dm equals
the Christoffel-symbol form ``V_kj = sum_i Gamma_kij qd_i`` exactly (the Hessian terms
collapse to J_k . H_ij), so Mdot - 2V = int (Jdot^T J - J^T Jdot) dm is skew-symmetric
(Property 2, eq. (6)).

Potentials (theta_i = s_i k_i, see :mod:`octarm_mj.model.params`):
    U_b = sum EI_i/(2 L0_i) theta_i^2  ->  B = dU_b/dq,  B_s = EI/L0 theta k,  B_k = EI/L0 theta s
    U_e = sum K_a,i/2 (s_i - L0_i)^2    ->  E = dU_e/dq,  E_s = K_a (s - L0),  E_k = 0
    U_g = -sum m_i int g . p df         ->  G = dU_g/dq = -sum m_i int J_p^T g df
Rayleigh damping R = sum b_i/2 thetadot_i^2 + a_i/2 sdot_i^2 -> D(q) qd = dR/dqd.
All generalized forces are conjugate to q: [N] for the lengths, [N m^2] for curvatures.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from octarm_mj.model.kinematics import point_from_consts, section_consts, section_frames
from octarm_mj.model.params import ArmParams
from octarm_mj.util.validation import check_q, check_qd, check_vec

__all__ = [
    "N_GAUSS",
    "mass_matrix",
    "coriolis",
    "bending_force",
    "extension_force",
    "gravity_force",
    "damping_force",
    "forward_dynamics",
    "energy",
    "dynamics_terms",
]

N_GAUSS = 10
_GX, _GW = np.polynomial.legendre.leggauss(N_GAUSS)
GAUSS_NODES = 0.5 * (_GX + 1.0)
GAUSS_WEIGHTS = 0.5 * _GW


@njit(cache=True, inline="always")
def _terms(arr, grav, q, qd, nodes, weights, want_v, M, V, G):  # pragma: no cover - compiled
    """Accumulate M (6,6), V (6,6) (if want_v) and G (6,) by quadrature.

    A point of section i moves only with the lengths and curvatures of sections 0..i, so
    only those columns of its Jacobian are non-zero and only they are accumulated (the
    others would add exact zeros)."""
    buf = np.empty((8, 6))
    Pb = np.empty(4, dtype=np.complex128)
    Pdb = np.empty(4, dtype=np.complex128)
    psb = np.empty(4)
    psdb = np.empty(4)
    C = np.empty((3, 4), dtype=np.complex128)
    cols = np.empty(6, dtype=np.int64)
    section_frames(q, qd, Pb, Pdb, psb, psdb)  # (the rates too, used only with want_v)
    section_consts(q, psb, 2, C)
    for a in range(6):
        G[a] = 0.0
        for b in range(6):
            M[a, b] = 0.0
            V[a, b] = 0.0
    for i in range(3):
        m = arr[0, i]
        rho = arr[1, i]
        nc = 2 * (i + 1)
        for j in range(i + 1):
            cols[j] = j
            cols[i + 1 + j] = 3 + j
        for g in range(nodes.shape[0]):
            point_from_consts(q, qd, i, nodes[g], Pb, Pdb, psb, psdb, C, buf)
            w = weights[g] * m
            for ia in range(nc):
                a = cols[ia]
                jxa = buf[2, a]
                jza = buf[3, a]
                jpa = buf[4, a]
                G[a] -= w * (jxa * grav[0] + jza * grav[1])
                for ib in range(nc):
                    b = cols[ib]
                    M[a, b] += w * (jxa * buf[2, b] + jza * buf[3, b] + rho * jpa * buf[4, b])
                    if want_v:
                        V[a, b] += w * (jxa * buf[5, b] + jza * buf[6, b] + rho * jpa * buf[7, b])


@njit(cache=True)
def _elastic(arr, q, qd, B, E, D):  # pragma: no cover - compiled
    """B(q), E(q) and the damping force D(q) qd, all (6,)."""
    for i in range(3):
        s = q[i]
        k = q[3 + i]
        th = s * k
        kb = arr[2, i]
        B[i] = kb * th * k
        B[3 + i] = kb * th * s
        E[i] = arr[3, i] * (s - arr[4, i])
        E[3 + i] = 0.0
        thd = qd[i] * k + s * qd[3 + i]
        D[i] = arr[5, i] * thd * k + arr[6, i] * qd[i]
        D[3 + i] = arr[5, i] * thd * s


@njit(cache=True, inline="always")
def stiffness_regressor(arr, q, i):  # pragma: no cover - compiled
    """Section i's elastic force B + E as linear in its stiffness parameters (c_i = EI_i /
    L0_i, K_a,i): the regressor's entries (Y_sc, Y_sa, Y_kc) of rows (s_i, k_i) and
    columns (c_i, K_a,i) at the model's values ``arr`` (Y_ka = 0):
    B_s = Y_sc, E_s = Y_sa, B_k = Y_kc."""
    nsec = arr.shape[1]
    s, k = q[i], q[nsec + i]
    return arr[2, i] * s * k * k, arr[3, i] * (s - arr[4, i]), arr[2, i] * s * s * k


@njit(cache=True)
def model_terms(arr, grav, q, qd, nodes, weights, want_v):  # pragma: no cover - compiled
    """M (6,6), V (6,6), G, B, E and D qd (each (6,)) of eq. (4), freshly allocated."""
    M = np.empty((6, 6))
    V = np.empty((6, 6))
    G = np.empty(6)
    B = np.empty(6)
    E = np.empty(6)
    D = np.empty(6)
    _terms(arr, grav, q, qd, nodes, weights, want_v, M, V, G)
    _elastic(arr, q, qd, B, E, D)
    return M, V, G, B, E, D


def _check_params(params: object) -> ArmParams:
    if not isinstance(params, ArmParams):
        raise ValueError(f"params must be an ArmParams, got {type(params).__name__}")
    return params


def dynamics_terms(
    params: ArmParams, q, qd, *, want_v: bool = True
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """All model terms in one pass: M (6,6), V (6,6), G, B, E, D qd (each (6,))."""
    p = _check_params(params)
    qv = check_q(q)
    qdv = check_qd(qd)
    return model_terms(p.arrays, p.gravity_array, qv, qdv, GAUSS_NODES, GAUSS_WEIGHTS, want_v)


def mass_matrix(params: ArmParams, q) -> np.ndarray:
    """Inertia matrix M(q) (6, 6), symmetric positive definite (Property 1, eq. (5)).

    Units: [kg] (length-length), [kg m^2] (length-curvature), [kg m^4] (curvature block).
    """
    M, *_ = dynamics_terms(params, q, np.zeros(6), want_v=False)
    return M


def coriolis(params: ArmParams, q, qd) -> np.ndarray:
    """Centripetal-Coriolis matrix V(q, qd) (6, 6) with Mdot - 2V skew (eq. (6))."""
    _, V, *_ = dynamics_terms(params, q, qd)
    return V


def gravity_force(params: ArmParams, q) -> np.ndarray:
    """G(q) (6,) = dU_g/dq for gravity ``params.gravity`` in the arm's plane [N, N m^2]."""
    _, _, G, *_ = dynamics_terms(params, q, np.zeros(6), want_v=False)
    return G


def bending_force(params: ArmParams, q) -> np.ndarray:
    """B(q) (6,) = dU_b/dq, U_b = sum EI_i/(2 L0_i) (s_i k_i)^2  [N, N m^2]."""
    p = _check_params(params)
    qv = check_q(q)
    B, E, D = np.empty(6), np.empty(6), np.empty(6)
    _elastic(p.arrays, qv, np.zeros(6), B, E, D)
    return B


def extension_force(params: ArmParams, q) -> np.ndarray:
    """E(q) (6,) = dU_e/dq, U_e = sum K_a,i/2 (s_i - L0_i)^2  [N; zeros for curvatures]."""
    p = _check_params(params)
    qv = check_q(q)
    B, E, D = np.empty(6), np.empty(6), np.empty(6)
    _elastic(p.arrays, qv, np.zeros(6), B, E, D)
    return E


def damping_force(params: ArmParams, q, qd) -> np.ndarray:
    """D(q) qd (6,) = dR/dqd for R = sum b_i/2 thetadot_i^2 + a_i/2 sdot_i^2."""
    p = _check_params(params)
    qv, qdv = check_q(q), check_qd(qd)
    B, E, D = np.empty(6), np.empty(6), np.empty(6)
    _elastic(p.arrays, qv, qdv, B, E, D)
    return D


def forward_dynamics(params: ArmParams, q, qd, tau, *, damping: bool = True) -> np.ndarray:
    """qdd (6,) from eq. (4): M qdd = tau - V qd - G - B - E - D qd.

    Args:
        params: the arm. q, qd: state (6,). tau: generalized force (6,) [N, N m^2].
        damping: include the Rayleigh damping D qd (the paper's eq. (4) has none).
    """
    t = check_vec(tau, 6, "tau")
    M, V, G, B, E, D = dynamics_terms(params, q, qd)
    rhs = t - V @ np.asarray(qd, float) - G - B - E
    if damping:
        rhs = rhs - D
    return np.linalg.solve(M, rhs)


def energy(params: ArmParams, q, qd) -> float:
    """Total energy T + U_b + U_e + U_g [J] (conserved without damping and input)."""
    p = _check_params(params)
    qv, qdv = check_q(q), check_qd(qd)
    M = mass_matrix(p, qv)
    a = p.arrays
    th = qv[:3] * qv[3:]
    ub = 0.5 * np.sum(a[2] * th**2)
    ue = 0.5 * np.sum(a[3] * (qv[:3] - a[4]) ** 2)
    # U_g = -sum m_i int g . p df (same quadrature as M).
    ug = 0.0
    g = p.gravity_array
    if np.any(g != 0):
        from octarm_mj.model.kinematics import pose

        for i in range(3):
            pts = pose(qv, i + GAUSS_NODES)
            ug -= a[0, i] * np.sum(GAUSS_WEIGHTS * (pts[:, 0] * g[0] + pts[:, 1] * g[1]))
    return float(0.5 * qdv @ M @ qdv + ub + ue + ug)
