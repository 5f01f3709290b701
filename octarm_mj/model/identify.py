"""Batch identification of the arm's masses and stiffnesses from a logged run.

The model of eq. (4) is linear in each section's mass m_i (M, V and G are sums of
per-section integrals, :mod:`octarm_mj.model.dynamics`) and in its stiffnesses EI_i / L0_i and
K_a,i (:mod:`octarm_mj.control.adaptation`). With Mdot = V + V^T (Property 2), the momentum
p = M qd obeys p_dot = tau + V^T qd - G - B - E - D qd, so over any window [a, b]:

    sum_i theta_i ( [M_i qd]_a^b - int (V_i^T qd - G_i) dt ) + (int Y dt) rho
        = int (tau - D qd) dt,

with M_i, V_i, G_i the terms of section i's mass alone, theta_i the plant's mass over the
model's, Y the stiffness regressor and rho the stiffnesses over the model's. No
acceleration is needed. :func:`identify_dynamics` stacks one such equation per window
and solves for (theta, rho) by least squares, each row scaled by the force scales of
:class:`~octarm_mj.control.adaptation.AdaptationGains`. The damping D is taken as the model's.

On the analytic plant this recovers the masses and stiffnesses
(``tests/model/test_identify.py``). On the MuJoCo arm it does not recover the masses: the
momentum it needs is the constant-curvature estimate's, and the discretized chain's
motion outside constant curvature dominates it (docs/robustness.md, "Why the masses are
not identified").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from octarm_mj.model.dynamics import GAUSS_NODES, GAUSS_WEIGHTS, _elastic, model_terms
from octarm_mj.model.params import ArmParams

__all__ = ["Identification", "identify_dynamics"]


@dataclass(frozen=True)
class Identification:
    """Result of :func:`identify_dynamics`, each relative to the model [-].

    Attributes:
        mass: (3,) plant / model section mass. bending: (3,) EI / L0. axial: (3,) K_a.
        residual: RMS of the scaled least-squares residual [-]. windows: equations' count.
    """

    mass: np.ndarray
    bending: np.ndarray
    axial: np.ndarray
    residual: float
    windows: int


def identify_dynamics(
    params: ArmParams,
    q: np.ndarray,
    qd: np.ndarray,
    tau: np.ndarray,
    *,
    dt: float,
    window: float = 0.05,
    force_scale: tuple[float, float] = (10.0, 0.1),
) -> Identification:
    """Identify mass and stiffness ratios from a run sampled every ``dt`` [s].

    Args:
        params: the model the ratios are relative to.
        q, qd: (n, 6) configuration and rate at the samples [m, 1/m].
        tau: (n, 6) generalized force applied from sample k to k + 1 [N, N m^2].
        dt: sample period [s]. window: length of each equation's window [s].
        force_scale: (F_s [N], F_k [N m^2]) scaling the length and curvature rows.

    Raises:
        ValueError: bad shapes, non-finite data, or fewer samples than 3 windows.
    """
    if not isinstance(params, ArmParams):
        raise ValueError(f"params must be an ArmParams, got {type(params).__name__}")
    q, qd, tau = (np.asarray(a, float) for a in (q, qd, tau))
    n = len(q)
    if any(a.ndim != 2 or a.shape != (n, 6) for a in (q, qd, tau)):
        raise ValueError(f"q, qd, tau must be (n, 6) arrays, got {q.shape}, {qd.shape}, {tau.shape}")
    if not all(np.all(np.isfinite(a)) for a in (q, qd, tau)):
        raise ValueError("q, qd and tau must be finite")
    if not (dt > 0 and window >= dt):
        raise ValueError(f"need dt > 0 and window >= dt, got {dt!r}, {window!r}")
    m = int(round(window / dt))
    if n < 3 * m + 1:
        raise ValueError(f"{n} samples are fewer than 3 windows of {m}")
    arr, grav = params.arrays, params.gravity_array
    P = np.empty((n, 3, 6))  # section i's momentum M_i qd
    F = np.empty((n, 3, 6))  # V_i^T qd - G_i
    Y = np.zeros((n, 6, 6))  # stiffness regressor, columns (c_1..3, K_a,1..3)
    Dq = np.empty((n, 6))
    one_mass = []  # the model with only section i's mass, i = 0, 1, 2
    for i in range(3):
        a = arr.copy()
        a[0] = 0.0
        a[0, i] = arr[0, i]
        one_mass.append(a)
    B, E = np.empty(6), np.empty(6)
    for k in range(n):
        for i, a in enumerate(one_mass):
            Mi, Vi, Gi, *_ = model_terms(a, grav, q[k], qd[k], GAUSS_NODES, GAUSS_WEIGHTS, True)
            P[k, i] = Mi @ qd[k]
            F[k, i] = Vi.T @ qd[k] - Gi
        _elastic(arr, q[k], qd[k], B, E, Dq[k])  # D(q) qd, without another quadrature
        s, c = q[k, :3], q[k, 3:]
        for i in range(3):
            Y[k, i, i] = arr[2, i] * s[i] * c[i] ** 2
            Y[k, 3 + i, i] = arr[2, i] * s[i] ** 2 * c[i]
            Y[k, i, 3 + i] = arr[3, i] * (s[i] - arr[4, i])

    def trapz(x: np.ndarray) -> np.ndarray:  # running trapezoid integral, row k = int_0^t_k
        out = np.zeros_like(x)
        out[1:] = np.cumsum(0.5 * (x[1:] + x[:-1]), axis=0) * dt
        return out

    Fi, Yi, Di = trapz(F), trapz(Y), trapz(Dq)
    Ti = np.zeros_like(tau)
    Ti[1:] = np.cumsum(tau[:-1], axis=0) * dt  # zero-order hold
    w = np.r_[np.full(3, 1.0 / force_scale[0]), np.full(3, 1.0 / force_scale[1])]
    rows, rhs = [], []
    for a0 in range(0, n - m, m):
        b0 = a0 + m
        A = np.empty((6, 9))
        A[:, :3] = (P[b0] - P[a0] - (Fi[b0] - Fi[a0])).T
        A[:, 3:] = Yi[b0] - Yi[a0]
        rows.append(w[:, None] * A)
        rhs.append(w * (Ti[b0] - Ti[a0] - (Di[b0] - Di[a0])))
    A, r = np.vstack(rows), np.concatenate(rhs)
    x, *_ = np.linalg.lstsq(A, r, rcond=None)
    res = float(np.sqrt(np.mean((A @ x - r) ** 2)))
    return Identification(mass=x[:3], bending=x[3:6], axial=x[6:], residual=res, windows=len(rows))
