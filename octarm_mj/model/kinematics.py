"""Constant-curvature kinematics of the planar 3-section arm (Jones & Walker), eqs. (1)-(3).

Conventions:
    * The base is at the origin with its tangent along +X; positive curvature bends toward
      +Z; psi is the tangent angle measured from +X toward +Z [rad].
    * ``q = [s1, s2, s3, k1, k2, k3]``: section lengths [m] and curvatures [1/m].
    * A backbone point is named by a material coordinate ``u`` in [0, 3]: section floor(u)
      (0-based) at fraction ``u - floor(u)`` of that section's *current* length (u = 3 is
      the tip). Points move with the material as sections extend, so the Jacobian is the
      derivative at fixed u.

Derivation (complex notation z = X + iZ): the chord of an arc of length l and curvature k
is ``l E(k l)`` with ``E(phi) = (exp(i phi) - 1) / (i phi)`` (a series near phi = 0, so
k = 0 is exact and smooth). A point at fraction f of section i lies at::

    z = P_i + exp(i psi_{i-1}) l E(phi),   l = f s_i,  phi = k_i l,  psi = psi_{i-1} + phi

with P_i the base of section i. Its derivatives with respect to an upstream section j < i
are ``dz/ds_j = exp(i psi_j) + i k_j (z - P_{j+1})`` and
``dz/dk_j = exp(i psi_{j-1}) s_j^2 E'(theta_j) + i s_j (z - P_{j+1})``; the time
derivatives of these columns give Jdot in closed form. Everything is evaluated by small
compiled kernels (numba) because the controller calls them at 1 kHz or faster.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from octarm_mj.util.validation import check_q, check_qd, check_u

__all__ = ["pose", "jacobian", "jacobian_dot", "backbone", "pose_jacobian", "many_point_kin"]

_NSER = 20  # series terms for |phi| < 1: truncation < 1/21! ~ 2e-20


def _series_table() -> np.ndarray:
    """(3, 2, 11): the series of E, E'/i and -E'' in powers of i phi (degree _NSER; c_n =
    1/(n+1)!, (n+1)/(n+2)! and (n+2)(n+1)/(n+3)!) split into real and imaginary parts,
    each a polynomial in x = phi^2: Re = sum_m c_2m (-1)^m x^m, Im = phi sum_m c_2m+1 (-1)^m x^m."""
    t = np.zeros((3, 2, _NSER // 2 + 1))
    for n in range(_NSER + 1):
        c = (
            1.0 / math.factorial(n + 1),
            (n + 1) / math.factorial(n + 2),
            (n + 2) * (n + 1) / math.factorial(n + 3),
        )
        m = n // 2
        for j in range(3):
            t[j, n % 2, m] = c[j] * (-1.0) ** m
    return t


_SER = _series_table()


@njit(cache=True, fastmath=False)
def _efun(phi: float) -> tuple[complex, complex, complex]:  # pragma: no cover - compiled
    """E(phi), E'(phi), E''(phi) for E(phi) = (exp(i phi) - 1)/(i phi), smooth at 0: its
    Taylor series for |phi| < 1 (real Horner sums in phi^2), closed forms beyond."""
    if abs(phi) < 1.0:
        x = phi * phi
        nm = _SER.shape[2]
        r0 = _SER[0, 0, nm - 1]
        i0 = _SER[0, 1, nm - 1]
        r1 = _SER[1, 0, nm - 1]
        i1 = _SER[1, 1, nm - 1]
        r2 = _SER[2, 0, nm - 1]
        i2 = _SER[2, 1, nm - 1]
        for m in range(nm - 2, -1, -1):
            r0 = r0 * x + _SER[0, 0, m]
            i0 = i0 * x + _SER[0, 1, m]
            r1 = r1 * x + _SER[1, 0, m]
            i1 = i1 * x + _SER[1, 1, m]
            r2 = r2 * x + _SER[2, 0, m]
            i2 = i2 * x + _SER[2, 1, m]
        return complex(r0, phi * i0), complex(-phi * i1, r1), complex(-r2, -phi * i2)
    ex = complex(math.cos(phi), math.sin(phi))
    e0 = (ex - 1.0) / (1j * phi)
    e1 = (ex - e0) / phi
    e2 = (1j * ex - 2.0 * e1) / phi
    return e0, e1, e2


@njit(cache=True)
def _cis(a: float) -> complex:  # pragma: no cover - compiled
    return complex(math.cos(a), math.sin(a))


@njit(cache=True)
def section_frames(q, qd, Pb, Pdb, psb, psdb):  # pragma: no cover - compiled
    """Base position Pb[j] (complex), its rate Pdb[j], tangent angle psb[j] and its rate
    psdb[j] of every section j = 0..2 and of the tip (index 3). Arrays of length 4."""
    psi_b = 0.0
    psid_b = 0.0
    P = 0.0 + 0.0j
    Pd = 0.0 + 0.0j
    for j in range(3):
        Pb[j] = P
        Pdb[j] = Pd
        psb[j] = psi_b
        psdb[j] = psid_b
        s = q[j]
        k = q[3 + j]
        th = s * k
        e0, e1, _ = _efun(th)
        rot = _cis(psi_b)
        sd = qd[j]
        kd = qd[3 + j]
        thd = sd * k + s * kd
        Pd = Pd + rot * (1j * psid_b * s * e0 + sd * e0 + s * e1 * thd)
        psid_b += thd
        P = P + rot * s * e0
        psi_b += th
    Pb[3] = P
    Pdb[3] = Pd
    psb[3] = psi_b
    psdb[3] = psid_b


@njit(cache=True)
def point_kin(q, qd, sec, f, out):  # pragma: no cover - compiled
    """Pose, Jacobian and Jacobian rate of one material point.

    Args:
        q: (6,) configuration [m, 1/m]. qd: (6,) its rate.
        sec: section index 0..2; f: fraction in [0, 1] of that section.
        out: (8, 6) buffer, the arm interface's layout (:func:`octarm_mj.model.arm.task_point`):
            row 0[:3] = [X, Z, psi], row 1[:3] = [Xdot, Zdot, psidot] (the rest of rows
            0-1 zero); rows 2-4 = J (3, 6); rows 5-7 = Jdot (3, 6) (zero for qd = 0).
    """
    Pb = np.empty(4, dtype=np.complex128)
    Pdb = np.empty(4, dtype=np.complex128)
    psb = np.empty(4)
    psdb = np.empty(4)
    section_frames(q, qd, Pb, Pdb, psb, psdb)
    point_from_frames(q, qd, sec, f, Pb, Pdb, psb, psdb, out)


@njit(cache=True, inline="always")
def _put(out, r, c, z, w):  # pragma: no cover - compiled
    """out[r, c], out[r + 1, c], out[r + 2, c] = Re z, Im z, w (a planar column)."""
    out[r, c] = z.real
    out[r + 1, c] = z.imag
    out[r + 2, c] = w


@njit(cache=True)
def section_consts(q, psb, nsec, C):  # pragma: no cover - compiled
    """The factors of the upstream columns that do not depend on the point: for each
    section j < nsec, C[j] = [E'(theta_j), E''(theta_j), exp(i psi_{j-1}), exp(i psi_j)]
    (psb from :func:`section_frames`). C is (3, 4) complex."""
    for j in range(nsec):
        th = q[j] * q[3 + j]
        _, e1, e2 = _efun(th)
        C[j, 0] = e1
        C[j, 1] = e2
        C[j, 2] = _cis(psb[j])
        C[j, 3] = _cis(psb[j] + th)


@njit(cache=True)
def point_from_frames(q, qd, sec, f, Pb, Pdb, psb, psdb, out):  # pragma: no cover
    """:func:`point_kin` given the section frames of :func:`section_frames`."""
    C = np.empty((3, 4), dtype=np.complex128)
    section_consts(q, psb, sec, C)
    point_from_consts(q, qd, sec, f, Pb, Pdb, psb, psdb, C, out)


@njit(cache=True)
def point_from_consts(q, qd, sec, f, Pb, Pdb, psb, psdb, C, out):  # pragma: no cover
    """:func:`point_from_frames` given also the upstream factors of :func:`section_consts`
    (computed once for many points, as the quadrature of :mod:`octarm_mj.model.dynamics` does)."""
    for r in range(8):
        for c in range(6):
            out[r, c] = 0.0
    P = Pb[sec]
    Pd = Pdb[sec]
    psi_b = psb[sec]
    psid_b = psdb[sec]
    # The point itself, in section `sec` at fraction f.
    s = q[sec]
    k = q[3 + sec]
    ll = f * s
    phi = k * ll
    e0, e1, e2 = _efun(phi)
    rot = _cis(psi_b)
    z = P + rot * ll * e0
    psi = psi_b + phi
    out[0, 0] = z.real
    out[0, 1] = z.imag
    out[0, 2] = psi
    sd = qd[sec]
    kd = qd[3 + sec]
    lld = f * sd
    phid = f * (sd * k + s * kd)
    zd = Pd + rot * (1j * psid_b * ll * e0 + lld * e0 + ll * e1 * phid)
    psid = psid_b + phid
    out[1, 0] = zd.real
    out[1, 1] = zd.imag
    out[1, 2] = psid
    # Columns of the own section.
    cs = f * _cis(psi)  # dz/ds_i
    ck = rot * ll * ll * e1  # dz/dk_i
    _put(out, 2, sec, cs, f * k)
    _put(out, 2, 3 + sec, ck, ll)
    dcs = 1j * f * psid * _cis(psi)
    dck = rot * (1j * psid_b * ll * ll * e1 + 2.0 * ll * lld * e1 + ll * ll * e2 * phid)
    _put(out, 5, sec, dcs, f * kd)
    _put(out, 5, 3 + sec, dck, lld)
    # Columns of upstream sections j < sec.
    for j in range(sec):
        s = q[j]
        k = q[3 + j]
        e1 = C[j, 0]
        e2 = C[j, 1]
        rb = C[j, 2]
        cj = C[j, 3]
        rel = z - Pb[j + 1]
        cs = cj + 1j * k * rel
        ck = rb * s * s * e1 + 1j * s * rel
        _put(out, 2, j, cs, k)
        _put(out, 2, 3 + j, ck, s)
        sd = qd[j]
        kd = qd[3 + j]
        thd = sd * k + s * kd
        reld = zd - Pdb[j + 1]
        psid_end = psdb[j] + thd
        dcs = 1j * psid_end * cj + 1j * kd * rel + 1j * k * reld
        dck = (
            rb * (1j * psdb[j] * s * s * e1 + 2.0 * s * sd * e1 + s * s * e2 * thd)
            + 1j * sd * rel
            + 1j * s * reld
        )
        _put(out, 5, j, dcs, kd)
        _put(out, 5, 3 + j, dck, sd)


@njit(cache=True)
def split_u(u):  # pragma: no cover - compiled
    """Material coordinate u in [0, 3] -> (section index, fraction)."""
    sec = int(math.floor(u))
    if sec >= 3:
        sec = 2
    return sec, u - sec


@njit(cache=True)
def many_point_kin(q, qd, us):  # pragma: no cover - compiled
    # The rates come with every point (Jdot = 0 for qd = 0).
    n = us.shape[0]
    res = np.empty((n, 8, 6))
    for a in range(n):
        sec, f = split_u(us[a])
        point_kin(q, qd, sec, f, res[a])
    return res


_NO_QD = object()


def _eval(q, u, qd=_NO_QD):
    qv = check_q(q)
    uv, scalar = check_u(u)
    want = qd is not _NO_QD
    qdv = check_qd(qd) if want else np.zeros(6)
    res = many_point_kin(qv, qdv, uv)
    return res, scalar


def pose(q, u=3.0) -> np.ndarray:
    """Pose [X, Z, psi] of material point(s) u.

    Args:
        q: (6,) configuration [m, m, m, 1/m, 1/m, 1/m].
        u: material coordinate in [0, 3] (3 = tip), scalar or (n,) array.

    Returns:
        (3,) [X [m], Z [m], psi [rad]] for scalar u, else (n, 3).
    """
    res, scalar = _eval(q, u)
    out = res[:, 0, :3].copy()
    return out[0] if scalar else out


def jacobian(q, u=3.0) -> np.ndarray:
    """Task Jacobian d[X, Z, psi]/dq at fixed material coordinate u, eq. (3).

    Returns:
        (3, 6) for scalar u (units: [-] and [m^2] for X, Z rows; [1/m] and [m] for psi),
        else (n, 3, 6).
    """
    res, scalar = _eval(q, u)
    out = res[:, 2:5, :].copy()
    return out[0] if scalar else out


def jacobian_dot(q, qd, u=3.0) -> np.ndarray:
    """Time derivative of :func:`jacobian` along qd, for eq. (2). (3, 6) or (n, 3, 6)."""
    res, scalar = _eval(q, u, qd)
    out = res[:, 5:8, :].copy()
    return out[0] if scalar else out


def pose_jacobian(q, qd, u=3.0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Pose (3,), task velocity (3,), J (3, 6) and Jdot (3, 6) of one point in one call."""
    res, scalar = _eval(q, u, qd)
    if not scalar:
        raise ValueError(f"pose_jacobian takes a scalar u, got shape {np.shape(u)}")
    r = res[0]
    return r[0, :3].copy(), r[1, :3].copy(), r[2:5].copy(), r[5:8].copy()


def backbone(q, n: int = 100) -> np.ndarray:
    """n points [X, Z, psi] evenly spaced in u from base (u=0) to tip (u=3). (n, 3)."""
    if not isinstance(n, (int, np.integer)) or n < 2:
        raise ValueError(f"backbone: n must be an integer >= 2, got {n!r}")
    return pose(q, np.linspace(0.0, 3.0, int(n)))
