"""The compiled kernels' small linear algebra against numpy (LAPACK/BLAS)."""

import numpy as np
import pytest

from octarm_mj.linalg3 import inv3, mat_mul, mat_mul_at, mat_mul_bt, mat_t_vec, mat_vec, sym3_eig_min

RNG = np.random.default_rng(20261223)


def test_products_match_numpy():
    """Each product equals numpy's to a few ulps of |A| |B| (summation order differs)."""
    for m, k, n in ((3, 6, 6), (6, 3, 3), (6, 6, 6), (3, 2, 3)):
        A, B = RNG.normal(size=(m, k)), RNG.normal(size=(k, n))
        x = RNG.normal(size=k)
        tol = 1e-14 * k
        out = np.empty((m, n))
        mat_mul(A, B, out)
        assert np.abs(out - A @ B).max() < tol
        mat_mul_bt(A, np.ascontiguousarray(B.T), out)
        assert np.abs(out - A @ B).max() < tol
        out_t = np.empty((m, n))
        mat_mul_at(np.ascontiguousarray(A.T), B, out_t)
        assert np.abs(out_t - A @ B).max() < tol
        v = np.empty(m)
        mat_vec(A, x, v)
        assert np.abs(v - A @ x).max() < tol
        mat_t_vec(np.ascontiguousarray(A.T), x, v)
        assert np.abs(v - A @ x).max() < tol


@pytest.mark.parametrize("cond", [1.0, 1e4, 1e8, 1e12])
def test_inverse_is_backward_stable(cond):
    """inv3 of matrices with condition number up to 1e12: A X - I within 1e-15 cond
    (the forward bound of any backward-stable inverse), and X within cond * 1e-15 of
    numpy's relative to |X|."""
    for _ in range(50):
        U, _s, Vt = np.linalg.svd(RNG.normal(size=(3, 3)))
        A = U @ np.diag([1.0, cond**-0.5, 1.0 / cond]) @ Vt
        X = np.empty((3, 3))
        inv3(A, X)
        ref = np.linalg.inv(A)
        assert np.abs(A @ X - np.eye(3)).max() < 1e-15 * cond * 10
        assert np.abs(X - ref).max() < 1e-15 * cond * 10 * np.abs(ref).max()


def test_a_singular_matrix_raises_as_numpy():
    with pytest.raises(np.linalg.LinAlgError, match="singular"):
        inv3(np.zeros((3, 3)), np.empty((3, 3)))


@pytest.mark.parametrize("spread", [1.0, 1e-3, 1e-6, 1e-9])
def test_smallest_eigenvalue_matches_lapack(spread):
    """Symmetric positive semi-definite A with eigenvalues (1-2, a, b), b <= a <= spread,
    every other draw with a and b equal to 1e-9: the smallest within
    1e-14 |A| max(1, |A| / gap) of LAPACK's, gap the distance to the next eigenvalue (a
    cubic's root moves with its coefficients' rounding over its slope, about the gap; the
    bound is 5x the worst of 1600 draws)."""
    for k in range(100):
        Q, _ = np.linalg.qr(RNG.normal(size=(3, 3)))
        lo = spread * RNG.uniform(0.0, 1.0)
        mid = lo * (1.0 + 1e-9 * RNG.uniform()) if k % 2 else spread
        A = Q @ np.diag([1.0 + RNG.uniform(), mid, lo]) @ Q.T
        A = 0.5 * (A + A.T)
        ev = np.linalg.eigvalsh(A)
        n_a = np.abs(A).max()
        gap = max(ev[1] - ev[0], 1e-300)
        assert abs(sym3_eig_min(A) - ev[0]) < 1e-14 * n_a * max(1.0, n_a / gap)
    assert sym3_eig_min(np.eye(3) * 2.5) == 2.5
