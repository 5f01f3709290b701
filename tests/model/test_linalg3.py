"""The compiled kernels' small linear algebra against numpy (LAPACK/BLAS)."""

import numpy as np
import pytest

from octarm_mj.model.linalg3 import (
    inverse,
    mat_mul,
    mat_mul_bt_rate,
    mat_vec,
    pairwise_sum,
    right_inverse,
    sym3_eig_min,
)

RNG = np.random.default_rng(20261223)


def test_products_match_numpy():
    """Each product equals numpy's to a few ulps of |A| |B| (summation order differs),
    transposes passed as views."""
    for m, k, n in ((3, 6, 6), (6, 3, 3), (6, 6, 6), (3, 2, 3)):
        A, B = RNG.normal(size=(m, k)), RNG.normal(size=(k, n))
        x = RNG.normal(size=k)
        tol = 1e-14 * k
        out = np.empty((m, n))
        mat_mul(A, B, out)
        assert np.abs(out - A @ B).max() < tol
        mat_mul(A, np.ascontiguousarray(B.T).T, out)
        assert np.abs(out - A @ B).max() < tol
        v = np.empty(m)
        mat_vec(A, x, v)
        assert np.abs(v - A @ x).max() < tol
        mat_vec(np.ascontiguousarray(A.T).T, x, v)
        assert np.abs(v - A @ x).max() < tol


def test_rate_of_a_product_and_the_right_inverse_match_numpy():
    """d/dt (X J^T) = Xd J^T + X Jd^T; the right inverse X^T (X J^T)^-1 of J and its rate
    Xd^T Ai - Xp (Xd J^T + X Jd^T) Ai, which for X = J is numpy's pseudo-inverse and for
    X = J W^-1 the weighted one; the rate also against a central difference of J + t Jd
    (step 1e-6, truncation O(1e-12))."""
    for _ in range(20):
        J, Jd = RNG.normal(size=(3, 6)), RNG.normal(size=(3, 6))
        winv = RNG.uniform(0.5, 2.0, 6)
        for X, Xd in ((J, Jd), (J * winv, Jd * winv)):
            ad = np.empty((3, 3))
            mat_mul_bt_rate(X, Xd, J, Jd, ad)
            assert np.abs(ad - (Xd @ J.T + X @ Jd.T)).max() < 1e-13
            ai = np.linalg.inv(X @ J.T)
            xp, xpd = np.empty((6, 3)), np.empty((6, 3))
            right_inverse(X, Xd, J, Jd, ai, xp, xpd)
            assert np.abs(xp - X.T @ ai).max() < 1e-12 * np.abs(xp).max()
            if X is J:
                np.testing.assert_allclose(xp, np.linalg.pinv(J), atol=1e-12)

            def right(t, X=X, Xd=Xd, J=J, Jd=Jd):
                Jt, Xt = J + t * Jd, X + t * Xd
                return Xt.T @ np.linalg.inv(Xt @ Jt.T)

            fd = (right(1e-6) - right(-1e-6)) / 2e-6
            assert np.abs(xpd - fd).max() < 1e-6 * max(1.0, np.abs(fd).max())


@pytest.mark.parametrize("cond", [1.0, 1e4, 1e8, 1e12])
def test_inverse_is_backward_stable(cond):
    """inverse of 3x3 matrices with condition number up to 1e12: A X - I within 1e-15 cond
    (the forward bound of any backward-stable inverse), and X within cond * 1e-15 of
    numpy's relative to |X|."""
    for _ in range(50):
        U, _s, Vt = np.linalg.svd(RNG.normal(size=(3, 3)))
        A = U @ np.diag([1.0, cond**-0.5, 1.0 / cond]) @ Vt
        X = np.empty((3, 3))
        inverse(A, X)
        ref = np.linalg.inv(A)
        assert np.abs(A @ X - np.eye(3)).max() < 1e-15 * cond * 10
        assert np.abs(X - ref).max() < 1e-15 * cond * 10 * np.abs(ref).max()


def test_a_singular_matrix_raises_as_numpy():
    with pytest.raises(np.linalg.LinAlgError, match="singular"):
        inverse(np.zeros((3, 3)), np.empty((3, 3)))


EPS = np.finfo(float).eps


def _spd(top, mid, lo):
    """A symmetric positive semi-definite 3x3 with eigenvalues (top, mid, lo), random axes."""
    Q, _ = np.linalg.qr(RNG.normal(size=(3, 3)))
    A = Q @ np.diag([top, mid, lo]) @ Q.T
    return 0.5 * (A + A.T)


@pytest.mark.parametrize("spread", [1.0, 1e-3, 1e-6])
def test_smallest_eigenvalue_matches_lapack(spread):
    """Eigenvalues (1-2, a, b), a = spread, b in [0, a/2]: the smallest within
    10 eps |A| max(1, |A| / (a - b)) of LAPACK's. A cubic's root moves with its
    coefficients' rounding over its slope, about the gap a - b; the worst of 2000 draws per
    spread was 3.0 of these units. Returning 0 or the second eigenvalue fails the bound."""
    for _ in range(200):
        a = spread
        b = a * 0.5 * RNG.uniform()
        A = _spd(1.0 + RNG.uniform(), a, b)
        n_a = np.abs(A).max()
        err = abs(sym3_eig_min(A) - np.linalg.eigvalsh(A)[0])
        assert err < 10.0 * EPS * n_a * max(1.0, n_a / (a - b))
    assert sym3_eig_min(np.eye(3) * 2.5) == 2.5


@pytest.mark.parametrize("spread", [1.0, 1e-3])
def test_smallest_eigenvalue_of_a_near_double_root(spread):
    """The two smallest equal to a relative 1e-9: within 1e-6 |A| of LAPACK's (the worst of
    4000 draws was 3.2e-7 |A|: near a double root a cubic's root moves with the square root
    of the rounding). Far finer than the controller's comparison of its square root with
    sigma_min = 0.02 needs; the eigenvalues here are at least 1e-4 |A|."""
    for _ in range(200):
        lo = spread * RNG.uniform(0.1, 1.0)
        A = _spd(1.0 + RNG.uniform(), lo * (1.0 + 1e-9 * RNG.uniform()), lo)
        assert abs(sym3_eig_min(A) - np.linalg.eigvalsh(A)[0]) < 1e-6 * np.abs(A).max()


@pytest.mark.parametrize("n", [0, 1, 3, 7, 8, 9, 11, 16, 17, 41, 101, 128, 129, 136, 255, 257, 1000, 4099])
def test_pairwise_sum_is_numpys_sum(n):
    """Bit for bit numpy's own sum (its pairwise summation), over the block sizes and the
    halving above 128, on values spread over 11 orders of magnitude (where the order of
    the additions shows) and indices in any order."""
    rng = np.random.default_rng(n)
    a = rng.standard_normal(5000) * 10.0 ** rng.uniform(-8, 3, 5000)
    idx = rng.choice(5000, n, replace=False)
    assert pairwise_sum(a, idx) == a[idx].sum()
    assert pairwise_sum(a, np.sort(idx)) == a[np.sort(idx)].sum()


@pytest.mark.parametrize("n", [1, 2, 4, 6, 9])
def test_the_inverse_and_smallest_eigenvalue_of_any_size_equal_numpy(n):
    # Any size (another arm's task dimension): the LU inverse and the Jacobi eigenvalue of
    # random symmetric positive definite matrices against LAPACK's, to rounding relative
    # to the matrix's condition (1e-10 relative: the matrices here have cond < 1e4).
    from octarm_mj.model.linalg3 import sym_eig_min, sym_eig_min_jacobi

    rng = np.random.default_rng(n)
    for _ in range(20):
        B = rng.standard_normal((n, n))
        A = B @ B.T + 0.1 * np.eye(n)
        out = np.empty((n, n))
        inverse(A, out)
        np.testing.assert_allclose(
            out, np.linalg.inv(A), rtol=1e-10, atol=1e-10 * np.abs(np.linalg.inv(A)).max()
        )
        lam = np.linalg.eigvalsh(A).min()
        assert abs(sym_eig_min_jacobi(A) - lam) <= 1e-12 * np.abs(A).max()
        assert abs(sym_eig_min(A) - lam) <= 1e-9 * np.abs(A).max()


def test_the_dispatch_keeps_the_3x3_closed_form_eigenvalue():
    from octarm_mj.model.linalg3 import sym_eig_min

    rng = np.random.default_rng(0)
    B = rng.standard_normal((3, 3))
    A = B @ B.T + np.eye(3)
    assert sym_eig_min(A) == sym3_eig_min(A)
