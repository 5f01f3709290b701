"""Small dense linear algebra for the compiled kernels, written out as loops.

The controller's step multiplies m x n, n x m and n x n matrices (the planar arm: m = 3
task coordinates, n = 6 joint coordinates) and inverts m x m symmetric ones a few dozen
times per call. Through numpy's ``@`` and ``np.linalg`` inside numba,
each of these is a BLAS or LAPACK call with its own checks, workspace and result
allocation, which at these sizes cost more than the arithmetic. These helpers write into
arrays the caller provides, the inverse is an LU factorization, the symmetric 3x3
smallest eigenvalue a closed form; other sizes (an arm with another task dimension)
take cyclic Jacobi eigenvalues (``sym_eig_min`` chooses). Each is tested against numpy
(``tests/model/test_linalg3.py``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "mat_mul", "mat_vec", "mat_mul_bt_rate", "right_inverse", "inverse", "sym3_eig_min", "sym_eig_min",
    "sym_eig_min_jacobi", "pairwise_sum",
]  # fmt: skip


@njit(cache=True)
def mat_mul(A, B, out):  # pragma: no cover - compiled
    """out (m, n) = A (m, k) @ B (k, n); a transpose is passed as a view (``B.T``)."""
    m, k = A.shape
    n = B.shape[1]
    for i in range(m):
        for j in range(n):
            s = 0.0
            for m_ in range(k):
                s += A[i, m_] * B[m_, j]
            out[i, j] = s


@njit(cache=True)
def mat_vec(A, x, out):  # pragma: no cover - compiled
    """out (m,) = A (m, k) @ x (k,); a transpose is passed as a view (``A.T``)."""
    m, k = A.shape
    for i in range(m):
        s = 0.0
        for m_ in range(k):
            s += A[i, m_] * x[m_]
        out[i] = s


@njit(cache=True)
def mat_mul_bt_rate(X, Xd, J, Jd, out):  # pragma: no cover - compiled
    """out (m, n) = d/dt (X J^T) = Xd J^T + X Jd^T; X, Xd (m, k), J, Jd (n, k)."""
    m, k = X.shape
    n = J.shape[0]
    for i in range(m):
        for j in range(n):
            s = 0.0
            for c in range(k):
                s += Xd[i, c] * J[j, c] + X[i, c] * Jd[j, c]
            out[i, j] = s


@njit(cache=True)
def right_inverse(X, Xd, J, Jd, Ai, Xp, Xpd):  # pragma: no cover - compiled
    """The right inverse Xp (k, m) = X^T Ai of J (m, k) and its rate Xpd (k, m) =
    Xd^T Ai - Xp (Xd J^T + X Jd^T) Ai, given Ai (m, m) = (X J^T + lambda^2 I)^-1. X = J
    gives the pseudo-inverse J+ of eq. (27), X = J W^-1 the weighted one of a sub-task."""
    m = X.shape[0]
    mat_mul(X.T, Ai, Xp)
    Ad = np.empty((2, m, m))  # d/dt (X J^T), then that times Ai
    mat_mul_bt_rate(X, Xd, J, Jd, Ad[0])
    mat_mul(Ad[0], Ai, Ad[1])
    for i in range(Xp.shape[0]):
        for j in range(m):
            s = 0.0
            for k in range(m):
                s += Xd[k, i] * Ai[k, j] - Xp[i, k] * Ad[1, k, j]
            Xpd[i, j] = s


@njit(cache=True)
def inverse(A, out):  # pragma: no cover - compiled
    """out (n, n) = inverse of the square A (n, n), by LU factorization with partial
    pivoting (as LAPACK's getrf/getri): backward stable, so A @ out - I stays near machine
    precision relative to |A| |out| even when A is ill-conditioned. Raises LinAlgError,
    as ``np.linalg.inv`` does, when a pivot is exactly zero; a matrix singular only up to
    rounding (an exactly singular one whose elimination rounds differently from
    LAPACK's) gives a finite inverse of huge entries instead."""
    n = A.shape[0]
    lu = A.copy()
    perm = np.arange(n)  # row r of the factored matrix is row perm[r] of A
    for c in range(n):
        p = c
        big = abs(lu[c, c])
        for r in range(c + 1, n):
            if abs(lu[r, c]) > big:
                big = abs(lu[r, c])
                p = r
        if big == 0.0:
            raise np.linalg.LinAlgError("Matrix is singular to machine precision.")
        if p != c:
            for j in range(n):
                tmp = lu[c, j]
                lu[c, j] = lu[p, j]
                lu[p, j] = tmp
            tp = perm[c]
            perm[c] = perm[p]
            perm[p] = tp
        for r in range(c + 1, n):
            lu[r, c] /= lu[c, c]
            for j in range(c + 1, n):
                lu[r, j] -= lu[r, c] * lu[c, j]
    for col in range(n):  # solve L y = P e_col, then U x = y, in out[:, col]
        for i in range(n):
            s = 1.0 if perm[i] == col else 0.0
            for j in range(i):
                s -= lu[i, j] * out[j, col]
            out[i, col] = s
        for i in range(n - 1, -1, -1):
            s = out[i, col]
            for j in range(i + 1, n):
                s -= lu[i, j] * out[j, col]
            out[i, col] = s / lu[i, i]


@njit(cache=True)
def sym_eig_min_jacobi(A):  # pragma: no cover - compiled
    """Smallest eigenvalue of the symmetric A (n, n), any n (upper triangle read): cyclic
    Jacobi rotations until the off-diagonal norm is below 1e-15 of the matrix's (at most
    50 sweeps; each sweep converges quadratically once the off-diagonal is small)."""
    n = A.shape[0]
    a = np.empty((n, n))
    for i in range(n):
        for j in range(i, n):
            a[i, j] = A[i, j]
            a[j, i] = A[i, j]
    total = 0.0
    for i in range(n):
        for j in range(n):
            total += a[i, j] * a[i, j]
    for _ in range(50):
        off = 0.0
        for i in range(n):
            for j in range(i + 1, n):
                off += a[i, j] * a[i, j]
        if off <= 1e-30 * total:
            break
        for p in range(n):
            for r in range(p + 1, n):
                if a[p, r] == 0.0:
                    continue
                theta = (a[r, r] - a[p, p]) / (2.0 * a[p, r])
                t = (1.0 if theta >= 0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):  # columns p, r
                    akp, akr = a[k, p], a[k, r]
                    a[k, p] = c * akp - s * akr
                    a[k, r] = s * akp + c * akr
                for k in range(n):  # rows p, r
                    apk, ark = a[p, k], a[r, k]
                    a[p, k] = c * apk - s * ark
                    a[r, k] = s * apk + c * ark
    lam = a[0, 0]
    for i in range(1, n):
        lam = min(lam, a[i, i])
    return lam


@njit(cache=True)
def sym_eig_min(A):  # pragma: no cover - compiled
    """Smallest eigenvalue of the symmetric square A: :func:`sym3_eig_min` for 3x3, else
    :func:`sym_eig_min_jacobi`."""
    if A.shape[0] == 3:
        return sym3_eig_min(A)
    return sym_eig_min_jacobi(A)


@njit(cache=True)
def sym3_eig_min(A):  # pragma: no cover - compiled
    """Smallest eigenvalue of the symmetric A (3, 3) (upper triangle read).

    The trigonometric closed form of the characteristic cubic (Smith 1961), then one
    Newton step on the cubic det(A - lambda I) = 0 from it, taken only if it is below
    1e-6 of the eigenvalues' spread p (it polishes the closed form's rounding; near a
    double root the cubic's own rounding makes the step meaningless). Accuracy: within
    about 1e-15 |A|^2 / gap of LAPACK's (gap: to the next eigenvalue; at most about
    3e-7 |A| when the two smallest nearly coincide): a cubic's root moves with its
    coefficients' rounding over its slope. The controller compares its square root
    with sigma_min = 0.02, far above that."""
    a00, a01, a02 = A[0, 0], A[0, 1], A[0, 2]
    a11, a12, a22 = A[1, 1], A[1, 2], A[2, 2]
    p1 = a01 * a01 + a02 * a02 + a12 * a12
    tr = a00 + a11 + a22
    qm = tr / 3.0
    d0, d1, d2 = a00 - qm, a11 - qm, a22 - qm
    p2 = d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * p1
    if p2 == 0.0:
        return qm
    p = math.sqrt(p2 / 6.0)
    b00, b11, b22 = d0 / p, d1 / p, d2 / p
    b01, b02, b12 = a01 / p, a02 / p, a12 / p
    r = 0.5 * (b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02))
    r = min(max(r, -1.0), 1.0)
    lam = qm + 2.0 * p * math.cos(math.acos(r) / 3.0 + 2.0 * math.pi / 3.0)
    # Newton on f(x) = det(A - x I) = -x^3 + tr x^2 - c1 x + det(A).
    c1 = a00 * a11 - a01 * a01 + a00 * a22 - a02 * a02 + a11 * a22 - a12 * a12
    det = a00 * (a11 * a22 - a12 * a12) - a01 * (a01 * a22 - a12 * a02) + a02 * (a01 * a12 - a11 * a02)
    f = ((-lam + tr) * lam - c1) * lam + det
    df = (-3.0 * lam + 2.0 * tr) * lam - c1
    if df != 0.0:
        step = f / df
        if abs(step) < 1e-6 * p:
            lam -= step
    return lam


@njit(cache=True)
def _pairwise_block(a, idx, lo, n):  # pragma: no cover - compiled
    """sum(a[idx[lo:lo + n]]) in numpy's order, for n <= 128 (8 accumulators)."""
    if n < 8:
        s = 0.0
        for i in range(lo, lo + n):
            s += a[idx[i]]
        return s
    r0, r1, r2, r3 = a[idx[lo]], a[idx[lo + 1]], a[idx[lo + 2]], a[idx[lo + 3]]
    r4, r5, r6, r7 = a[idx[lo + 4]], a[idx[lo + 5]], a[idx[lo + 6]], a[idx[lo + 7]]
    i = 8
    while i < n - n % 8:
        j = lo + i
        r0 += a[idx[j]]
        r1 += a[idx[j + 1]]
        r2 += a[idx[j + 2]]
        r3 += a[idx[j + 3]]
        r4 += a[idx[j + 4]]
        r5 += a[idx[j + 5]]
        r6 += a[idx[j + 6]]
        r7 += a[idx[j + 7]]
        i += 8
    s = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        s += a[idx[lo + i]]
        i += 1
    return s


@njit(cache=True)
def _pairwise_tree(a, idx, n):  # pragma: no cover - compiled
    """numpy's pairwise_sum on idx[:n] for n > 128: two halves split at a multiple of 8,
    recursively, down to blocks of at most 128, summed left + right. Walked with an
    explicit stack (numba's cache does not take a recursive function)."""
    los = np.empty(64, np.int64)
    ns = np.empty(64, np.int64)
    stage = np.zeros(64, np.int64)  # 0: new, 1: left half under way, 2: right half under way
    left = np.empty(64)
    sp, ret = 0, 0.0
    los[0], ns[0], stage[0] = 0, n, 0
    while sp >= 0:
        lo, k = los[sp], ns[sp]
        if k <= 128:
            ret = _pairwise_block(a, idx, lo, k)
            sp -= 1
            continue
        n2 = k // 2
        n2 -= n2 % 8
        if stage[sp] == 0:
            stage[sp] = 1
            sp += 1
            los[sp], ns[sp], stage[sp] = lo, n2, 0
        elif stage[sp] == 1:
            left[sp] = ret
            stage[sp] = 2
            sp += 1
            los[sp], ns[sp], stage[sp] = lo + n2, k - n2, 0
        else:
            ret = left[sp] + ret
            sp -= 1
    return ret


@njit(cache=True)
def pairwise_sum(a, idx):  # pragma: no cover - compiled
    """sum(a[idx]) in numpy's order: its pairwise summation of a contiguous float64
    array (blocks of at most 128 with 8 accumulators, halved at multiples of 8 above),
    so that a compiled sum equals numpy's ``a[idx].sum()`` bit for bit."""
    n = idx.shape[0]
    if n <= 128:  # (the common case, without the recursion's call)
        return _pairwise_block(a, idx, 0, n)
    return _pairwise_tree(a, idx, n)
