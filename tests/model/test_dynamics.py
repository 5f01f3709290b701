"""Tests of octarm_mj.model.dynamics: the Euler-Lagrange model tau = M qdd + V qd + G + B + E (+ D qd).

Generalized coordinates have mixed units (lengths [m], curvatures [1/m]), so matrices are
compared after the unit-free normalization A_ij / sqrt(M_ii M_jj) (|M_ij| <= sqrt(M_ii M_jj)
by positive definiteness) and generalized forces as Q_i / sqrt(M_ii) (units sqrt(kg) m/s^2
for every i).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _fd import fd4, fd4_scalar
from _states import random_q, random_qd

from octarm_mj.model.dynamics import (
    GAUSS_NODES,
    N_GAUSS,
    bending_force,
    coriolis,
    damping_force,
    dynamics_terms,
    energy,
    extension_force,
    forward_dynamics,
    gravity_force,
    mass_matrix,
)
from octarm_mj.model.kinematics import jacobian, pose
from octarm_mj.model.params import ArmParams

P0 = ArmParams()  # the paper's set-up: no gravity in the arm's plane
PG = ArmParams(gravity=(0.0, -9.81))  # arm moving in a vertical plane
LO, HI = P0.q_lower(), P0.q_upper()
# FD steps per coordinate: lengths enter multiplied by k (|k| <= 20) -> smaller step.
H_Q = np.array([1e-4, 1e-4, 1e-4, 1e-3, 1e-3, 1e-3])
KINDS = ["random", "zero", "max", "mixed"]


def norm_mat(A: np.ndarray, M: np.ndarray) -> np.ndarray:
    d = np.sqrt(np.diag(M))
    return A / np.outer(d, d)


def norm_vec(v: np.ndarray, M: np.ndarray) -> np.ndarray:
    return v / np.sqrt(np.diag(M))


def elastic_energy(p: ArmParams, q: np.ndarray) -> float:
    """U_b + U_e written from the params docstring, independently of the package arrays."""
    s, k = q[:3], q[3:]
    ei, l0, ka = (np.asarray(x) for x in (p.bending_stiffness, p.rest_length, p.axial_stiffness))
    return float(np.sum(ei / (2 * l0) * (s * k) ** 2) + np.sum(ka / 2 * (s - l0) ** 2))


def ref_mass_matrix(p: ArmParams, q: np.ndarray, n: int = 60) -> np.ndarray:
    """M = sum_i m_i int_0^1 (Jx^T Jx + Jz^T Jz + r_i^2/4 Jpsi^T Jpsi) df, n-node Gauss."""
    x, w = np.polynomial.legendre.leggauss(n)
    f, w = 0.5 * (x + 1.0), 0.5 * w
    M = np.zeros((6, 6))
    for i in range(3):
        J = jacobian(q, i + f)  # (n, 3, 6)
        rho = p.radius[i] ** 2 / 4.0
        M += p.mass[i] * (
            np.einsum("g,ga,gb->ab", w, J[:, 0], J[:, 0])
            + np.einsum("g,ga,gb->ab", w, J[:, 1], J[:, 1])
            + rho * np.einsum("g,ga,gb->ab", w, J[:, 2], J[:, 2])
        )
    return M


def ref_gravity_potential(p: ArmParams, q: np.ndarray, n: int = 60) -> float:
    """U_g = -sum_i m_i int_0^1 g . p(i + f) df with an n-node Gauss rule."""
    x, w = np.polynomial.legendre.leggauss(n)
    f, w = 0.5 * (x + 1.0), 0.5 * w
    g = np.asarray(p.gravity)
    return float(-sum(p.mass[i] * np.sum(w * (pose(q, i + f)[:, :2] @ g)) for i in range(3)))


# ------------------------------------------------------------------------ mass matrix
@pytest.mark.parametrize("kind", KINDS)
def test_mass_matrix_symmetric_positive_definite(kind):
    rng = np.random.default_rng(7001 + KINDS.index(kind))
    for _ in range(10):
        q = random_q(rng, kind)
        M = mass_matrix(P0, q)
        assert M.shape == (6, 6)
        assert np.all(np.isfinite(M))
        # symmetric up to rounding of the r^2/4 * Jpsi_a * Jpsi_b products (a few ulps)
        np.testing.assert_allclose(norm_mat(M - M.T, M), 0.0, atol=1e-14)
        assert np.all(np.linalg.eigvalsh(M) > 0)
        # unit-free (normalized) matrix: well away from singular, Cholesky succeeds
        # (observed smallest normalized eigenvalue ~1.5e-2 over the limits)
        Mn = norm_mat(M, M)
        assert np.min(np.linalg.eigvalsh(Mn)) > 1e-3
        np.linalg.cholesky(M)


def test_mass_matrix_straight_closed_form():
    # straight arm: dX/ds_j = 1 (upstream) or f (own section), other couplings vanish, so
    # the length block is m_i-weighted integrals of f and f^2 and M_sk = 0.
    rng = np.random.default_rng(7101)
    m1, m2, m3 = P0.mass
    Mss = np.array(
        [
            [m1 / 3 + m2 + m3, m2 / 2 + m3, m3 / 2],
            [m2 / 2 + m3, m2 / 3 + m3, m3 / 2],
            [m3 / 2, m3 / 2, m3 / 3],
        ]
    )
    for _ in range(3):
        q = random_q(rng, "zero")
        M = mass_matrix(P0, q)
        # Gauss quadrature of polynomials of degree <= 2 is exact: round-off only
        np.testing.assert_allclose(M[:3, :3], Mss, rtol=1e-13)
        np.testing.assert_allclose(M[:3, 3:], 0.0, atol=1e-15)


@pytest.mark.parametrize("signs", [(1, 1, 1), (1, -1, 1), (-1, -1, 1), (-1, 1, -1)])
def test_mass_matrix_quadrature_converged_at_max_curvature(signs):
    # all lengths and |curvatures| at their limits: the most oscillatory integrand
    q = np.r_[HI[:3], np.array(signs) * HI[3:]]
    M = mass_matrix(P0, q)
    Mref = ref_mass_matrix(P0, q, 60)
    Mref2 = ref_mass_matrix(P0, q, 90)
    # the 60-node reference itself is converged (vs 90 nodes) to round-off (measured 1e-14)
    assert np.max(np.abs(norm_mat(Mref - Mref2, Mref))) < 1e-13
    # The dynamics module's docstring promises 1e-9 relative up to the limits; measured
    # 2.0e-13 normalized (2.2e-14 relative to the largest entry; the README's 2e-15 is for
    # in-range configurations, next test): asserted 1e-12, 5x the measured.
    err = np.max(np.abs(norm_mat(M - Mref, Mref)))
    assert err < 1e-12, (N_GAUSS, err)


def test_mass_matrix_quadrature_converged_random():
    """README (Model and parameters): 10 Gauss-Legendre nodes per section, "M converged to
    2e-15 relative": max |M - M_ref| / max |M_ref| against the 60-node reference."""
    rng = np.random.default_rng(7201)
    for _ in range(5):
        q = random_q(rng)
        M, Mref = mass_matrix(P0, q), ref_mass_matrix(P0, q)
        # Measured 0.6e-15 to 1.55e-15 relative to the largest entry (a few ulps: the
        # 10-node rule is converged to round-off here), asserted at the README's 2e-15; and
        # entrywise after the unit-free normalization (measured <= 8.4e-15): 2e-14.
        rel = np.max(np.abs(M - Mref)) / np.max(np.abs(Mref))
        assert rel < 2e-15, rel
        assert np.max(np.abs(norm_mat(M - Mref, Mref))) < 2e-14


def test_mass_matrix_independent_of_gravity_and_scales_with_mass():
    rng = np.random.default_rng(7301)
    q = random_q(rng)
    np.testing.assert_array_equal(mass_matrix(P0, q), mass_matrix(PG, q))
    # M is linear in the masses (one extra multiplication per term: ~1e-15)
    np.testing.assert_allclose(
        mass_matrix(P0.scaled(mass=2.0), q), 2.0 * mass_matrix(P0, q), rtol=1e-14, atol=1e-16
    )


# ----------------------------------------------------------------- Coriolis (Property 2)
def mdot_fd(p, q, qd, h=1e-4):
    # time step 1e-4 s: q moves by ~5e-4 (1/m); 4th-order truncation ~(h|qd|)^4 ~ 1e-13
    return fd4_scalar(lambda t: mass_matrix(p, q + t * qd), h)


@pytest.mark.parametrize("kind", KINDS)
def test_mdot_minus_2v_skew(kind):
    rng = np.random.default_rng(8001 + KINDS.index(kind))
    for _ in range(3):
        q, qd = random_q(rng, kind), random_qd(rng)
        M = mass_matrix(P0, q)
        Md = mdot_fd(P0, q, qd)
        V = coriolis(P0, q, qd)
        N = norm_mat(Md - 2 * V, M)
        scale = np.max(np.abs(norm_mat(Md, M))) + 2 * np.max(np.abs(norm_mat(V, M)))
        # FD error of Mdot (~1e-11 observed) relative to the size of the terms: 1e-8
        for _ in range(5):
            x = norm_vec(rng.normal(size=6), M)  # unit-consistent random direction
            xs = x * np.sqrt(np.diag(M))
            assert abs(xs @ N @ xs) <= 1e-8 * scale * (xs @ xs), (kind, xs @ N @ xs)
        # equivalently the whole normalized matrix is skew: N + N^T = 0
        np.testing.assert_allclose(N + N.T, 0.0, atol=1e-8 * scale)


@pytest.mark.parametrize("kind", KINDS)
def test_coriolis_equals_christoffel_form(kind):
    rng = np.random.default_rng(8101 + KINDS.index(kind))
    for _ in range(2):
        q, qd = random_q(rng, kind), random_qd(rng)
        M = mass_matrix(P0, q)
        dM = fd4(lambda x: mass_matrix(P0, x), q, H_Q)  # dM[a, b, i] = dM_ab / dq_i
        # Gamma_kij = 1/2 (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k)
        gamma = 0.5 * (np.einsum("kji->kij", dM) + np.einsum("kij->kij", dM) - np.einsum("ijk->kij", dM))
        Vref = np.einsum("kij,i->kj", gamma, qd)
        V = coriolis(P0, q, qd)
        scale = np.max(np.abs(norm_mat(Vref, M)))
        # FD of M with H_Q: truncation ~1e-11 relative; tolerance 1e-8 of the largest entry
        np.testing.assert_allclose(norm_mat(V, M), norm_mat(Vref, M), rtol=0, atol=1e-8 * scale)


def test_coriolis_linear_in_qd():
    rng = np.random.default_rng(8201)
    q, a, b = random_q(rng), random_qd(rng), random_qd(rng)
    np.testing.assert_array_equal(coriolis(P0, q, np.zeros(6)), np.zeros((6, 6)))
    # V(q, qd) = sum_i Gamma_i qd_i is linear: exact up to rounding of a sum
    V = coriolis(P0, q, 2.0 * a - 3.0 * b)
    Vl = 2.0 * coriolis(P0, q, a) - 3.0 * coriolis(P0, q, b)
    M = mass_matrix(P0, q)
    np.testing.assert_allclose(norm_mat(V - Vl, M), 0.0, atol=1e-12)


# ------------------------------------------------------------------- potential forces
@pytest.mark.parametrize("kind", KINDS)
def test_bending_and_extension_are_gradients(kind):
    rng = np.random.default_rng(9001 + KINDS.index(kind))
    ei, l0, ka = (np.asarray(x) for x in (P0.bending_stiffness, P0.rest_length, P0.axial_stiffness))

    def u_b(q):
        return np.sum(ei / (2 * l0) * (q[:3] * q[3:]) ** 2)

    def u_e(q):
        return np.sum(ka / 2 * (q[:3] - l0) ** 2)

    for _ in range(5):
        q = random_q(rng, kind)
        B, E = bending_force(P0, q), extension_force(P0, q)
        # U_b is a quartic, U_e a quadratic polynomial: the 4th-order stencil is exact, only
        # round-off ~1e-16 * |U| / h ~ 1e-12 remains; forces are O(1-100) -> atol 1e-9.
        np.testing.assert_allclose(B, fd4(u_b, q, H_Q), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(E, fd4(u_e, q, H_Q), rtol=1e-9, atol=1e-9)
        np.testing.assert_array_equal(E[3:], 0.0)


@pytest.mark.parametrize("kind", KINDS)
def test_gravity_force_is_gradient_of_potential(kind):
    rng = np.random.default_rng(9101 + KINDS.index(kind))
    for _ in range(3):
        q = random_q(rng, kind)
        G = gravity_force(PG, q)
        Gref = fd4(lambda x: ref_gravity_potential(PG, x), q, H_Q)
        # independent 60-node potential (converged to round-off) + 4th-order FD
        # (truncation ~1e-11): vs the 10-node kernel, 1e-9 relative to the largest force
        M = mass_matrix(PG, q)
        scale = np.max(np.abs(norm_vec(Gref, M)))
        np.testing.assert_allclose(norm_vec(G, M), norm_vec(Gref, M), rtol=0, atol=1e-9 * scale)


@pytest.mark.parametrize("kind", KINDS)
def test_energy_gradient_is_sum_of_potential_forces(kind):
    rng = np.random.default_rng(9201 + KINDS.index(kind))
    for _ in range(3):
        q = random_q(rng, kind)
        grad = fd4(lambda x: energy(PG, x, np.zeros(6)), q, H_Q)
        total = gravity_force(PG, q) + bending_force(PG, q) + extension_force(PG, q)
        M = mass_matrix(PG, q)
        scale = np.max(np.abs(norm_vec(total, M)))
        # same quadrature in energy() and G: only FD truncation/round-off (~1e-11) remains
        np.testing.assert_allclose(norm_vec(grad, M), norm_vec(total, M), rtol=0, atol=1e-9 * scale)


def test_energy_components():
    rng = np.random.default_rng(9301)
    q, qd = random_q(rng), random_qd(rng)
    M = mass_matrix(PG, q)
    # no gravity: energy = T + U_b + U_e exactly as the formulas (round-off ~1e-15 J)
    e0 = energy(P0, q, qd)
    assert e0 == pytest.approx(0.5 * qd @ M @ qd + elastic_energy(P0, q), rel=1e-13)
    # with gravity: U_g matches the 60-node reference (10-node rule converged, 1e-10 J)
    ug = energy(PG, q, np.zeros(6)) - elastic_energy(PG, q)
    assert ug == pytest.approx(ref_gravity_potential(PG, q), rel=1e-9, abs=1e-10)
    assert ug != 0.0


def test_gravity_closed_form_straight_arm():
    # gravity along -X on a straight arm: U_g = g sum_i m_i X_centre_i, so
    # dU_g/ds_j = g (m_j / 2 + sum_{i>j} m_i) and the curvature components vanish.
    g = 9.81
    p = ArmParams(gravity=(-g, 0.0))
    m1, m2, m3 = p.mass
    G = gravity_force(p, p.q_rest)
    expect = g * np.array([m1 / 2 + m2 + m3, m2 / 2 + m3, m3 / 2, 0.0, 0.0, 0.0])
    # Gauss quadrature of a linear integrand: exact up to round-off
    np.testing.assert_allclose(G, expect, rtol=1e-13, atol=1e-14)
    # default params have no gravity in the arm's plane
    np.testing.assert_array_equal(gravity_force(P0, random_q(np.random.default_rng(9401))), 0.0)


# --------------------------------------------------------------------- damping (Rayleigh)
@pytest.mark.parametrize("kind", KINDS)
def test_damping_is_rayleigh_gradient(kind):
    rng = np.random.default_rng(9501 + KINDS.index(kind))
    b, a = np.asarray(P0.bending_damping), np.asarray(P0.axial_damping)
    for _ in range(5):
        q, qd = random_q(rng, kind), random_qd(rng)

        def rayleigh(v, q=q):
            thd = v[:3] * q[3:] + q[:3] * v[3:]  # d(s k)/dt
            return np.sum(b / 2 * thd**2 + a / 2 * v[:3] ** 2)

        D = damping_force(P0, q, qd)
        # R is quadratic in qd: the stencil is exact, round-off ~1e-16 * |R| / h ~ 1e-12
        np.testing.assert_allclose(D, fd4(rayleigh, qd, np.full(6, 1e-3)), rtol=1e-9, atol=1e-9)
        # dissipation is non-negative
        assert qd @ D >= 0.0


# ----------------------------------------------------------------- equations of motion
@pytest.mark.parametrize("damping", [False, True])
@pytest.mark.parametrize("kind", KINDS)
def test_forward_dynamics_satisfies_lagrange_equations(kind, damping):
    rng = np.random.default_rng(10001 + KINDS.index(kind) + 10 * damping)
    for _ in range(2):
        q, qd = random_q(rng, kind), random_qd(rng)
        tau = np.r_[rng.normal(0, 20.0, 3), rng.normal(0, 1.0, 3)]  # [N], [N m^2]
        qdd = forward_dynamics(PG, q, qd, tau, damping=damping)
        M = mass_matrix(PG, q)
        # d/dt dL/dqd = M qdd + Mdot qd; dL/dq = dT/dq - dU/dq, all by FD of M and energy
        ddt_dl_dqd = M @ qdd + mdot_fd(PG, q, qd) @ qd
        dT_dq = fd4(lambda x, v=qd: 0.5 * v @ mass_matrix(PG, x) @ v, q, H_Q)
        dU_dq = fd4(lambda x: energy(PG, x, np.zeros(6)), q, H_Q)
        lhs = ddt_dl_dqd - (dT_dq - dU_dq)
        if damping:
            lhs = lhs + damping_force(PG, q, qd)
        terms = [M @ qdd, dT_dq, dU_dq, tau]
        scale = max(np.max(np.abs(norm_vec(t, M))) for t in terms)
        # FD errors ~1e-11 relative to the largest generalized force -> 1e-8
        np.testing.assert_allclose(norm_vec(lhs, M), norm_vec(tau, M), rtol=0, atol=1e-8 * scale)


def test_static_hold_and_rest():
    rng = np.random.default_rng(10101)
    # straight arm at rest length, no gravity, no input: an equilibrium
    np.testing.assert_allclose(forward_dynamics(P0, P0.q_rest, np.zeros(6), np.zeros(6)), 0.0, atol=1e-12)
    # any q is held still by tau = G + B + E (sign convention of eq. (4))
    for kind in KINDS:
        q = random_q(rng, kind)
        tau = gravity_force(PG, q) + bending_force(PG, q) + extension_force(PG, q)
        qdd = forward_dynamics(PG, q, np.zeros(6), tau)
        # residual = round-off of tau ~1e-14 amplified by cond(M) (~1e6 unnormalized)
        np.testing.assert_allclose(qdd, 0.0, atol=1e-7)


def test_dynamics_terms_consistent():
    rng = np.random.default_rng(10201)
    q, qd = random_q(rng), random_qd(rng)
    M, V, G, B, E, D = dynamics_terms(PG, q, qd)
    # the single-term helpers run the same kernels: bitwise identical
    np.testing.assert_array_equal(M, mass_matrix(PG, q))
    np.testing.assert_array_equal(V, coriolis(PG, q, qd))
    np.testing.assert_array_equal(G, gravity_force(PG, q))
    np.testing.assert_array_equal(B, bending_force(PG, q))
    np.testing.assert_array_equal(E, extension_force(PG, q))
    np.testing.assert_array_equal(D, damping_force(PG, q, qd))
    qdd = np.linalg.solve(M, -V @ qd - G - B - E - D)
    np.testing.assert_allclose(forward_dynamics(PG, q, qd, np.zeros(6)), qdd, rtol=1e-12)


# ----------------------------------------------------------------------- simulations
def rk4(p, q, qd, dt, n, damping, every=1):
    """Fixed-step RK4 of the unforced model; returns the energy every `every` steps."""
    tau = np.zeros(6)

    def f(x):
        return np.r_[x[6:], forward_dynamics(p, x[:6], x[6:], tau, damping=damping)]

    x = np.r_[q, qd]
    es = [energy(p, x[:6], x[6:])]
    for i in range(n):
        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        if (i + 1) % every == 0:
            es.append(energy(p, x[:6], x[6:]))
    return x, np.array(es)


def random_deflection(rng):
    # inside the middle half of the limits so the motion stays physically sensible
    mid, half = 0.5 * (LO + HI), 0.25 * (HI - LO)
    return rng.uniform(mid - half, mid + half), 0.2 * random_qd(rng)


def energy_scale(p, q, qd):
    """|T| + |U_b + U_e| + |U_g|: a positive size of the energy, whatever the sign of U_g."""
    t = energy(p, q, qd) - energy(p, q, np.zeros(6))
    uel = elastic_energy(p, q)
    ug = energy(p, q, np.zeros(6)) - uel
    return abs(t) + abs(uel) + abs(ug)


@pytest.mark.episode
def test_energy_conserved_without_damping():
    # Required: the unforced undamped model conserves its energy to 1e-6 (relative) over
    # 10 s. RK4 at dt = 2e-4 s with the package's compiled step (octarm_mj.plant.analytic.rk4_step;
    # the pure-Python RK4 of this file over forward_dynamics would take ~35 s): ~130 periods
    # of the fastest mode (~84 rad/s), ~5 of the slowest (~3 rad/s). Energy sampled every
    # 10 steps (2 ms).
    from octarm_mj.plant.analytic import rk4_step

    rng = np.random.default_rng(11001)
    q0, qd0 = random_deflection(rng)
    q, qd = q0.copy(), qd0.copy()
    es = [energy(PG, q, qd)]
    zero = np.zeros(6)
    for k in range(50_000):
        q, qd = rk4_step(PG, q, qd, zero, 2e-4, damping=False)
        if (k + 1) % 10 == 0:
            es.append(energy(PG, q, qd))
    es = np.array(es)
    x = np.r_[q, qd]
    assert np.all(np.isfinite(x))
    scale = energy_scale(PG, q0, qd0)
    assert scale > 1.0  # a real deflection, several J
    # RK4 at omega dt <= 0.017: energy error ~ (omega dt)^6 per step, ~1e-9 overall
    # (observed); 1e-6 relative drift is the required bound. Relative to energy_scale,
    # not to E(0), which with gravity can be close to zero (here ~ -0.3 J).
    drift = np.max(np.abs(es - es[0])) / scale
    assert drift < 1e-6, drift


@pytest.mark.episode
def test_energy_decreases_with_damping():
    # 1 s, energy after every step (observed: every step loses >= 3e-8 * scale)
    rng = np.random.default_rng(11101)
    q0, qd0 = random_deflection(rng)
    _, es = rk4(PG, q0, qd0, 2e-4, 5_000, damping=True)
    scale = energy_scale(PG, q0, qd0)
    # monotone up to round-off in evaluating the energy (~1e-15 * scale) and the RK4
    # per-step error (~1e-13 * scale), far below the dissipated energy per step.
    assert np.all(np.diff(es) <= 1e-12 * scale), np.max(np.diff(es)) / scale
    assert es[-1] < es[0] - 0.01 * scale  # it really dissipates


@pytest.mark.parametrize("forced", [False, True])
def test_power_balance(forced):
    # dE/dt along the model = qd . tau - qd . D qd (<= 0 when unforced)
    rng = np.random.default_rng(11201 + forced)
    for kind in KINDS:
        q, qd = random_q(rng, kind), random_qd(rng)
        tau = np.r_[rng.normal(0, 20.0, 3), rng.normal(0, 1.0, 3)] if forced else np.zeros(6)
        qdd = forward_dynamics(PG, q, qd, tau, damping=True)
        # time step 1e-5 s: state moves by <~1e-3 relative; 4th-order FD error ~1e-12 W
        dedt = fd4_scalar(lambda t, q=q, qd=qd, qdd=qdd: energy(PG, q + t * qd, qd + t * qdd), 1e-5)
        power = qd @ tau - qd @ damping_force(PG, q, qd)
        if not forced:
            assert power <= 0.0
        scale = abs(qd @ tau) + abs(qd @ damping_force(PG, q, qd)) + 1.0
        # round-off of E (~1e-15 * |E| ~ 1e-14 J) / h ~ 1e-9 W dominates -> 1e-7 * scale
        assert dedt == pytest.approx(power, abs=1e-7 * scale)


# --------------------------------------------------------------------------- bad input
Q_OK = np.array([0.3, 0.28, 0.26, 1.0, -2.0, 3.0])
Z6 = np.zeros(6)
CALLS = {
    "mass_matrix": lambda p: mass_matrix(p, Q_OK),
    "coriolis": lambda p: coriolis(p, Q_OK, Z6),
    "gravity_force": lambda p: gravity_force(p, Q_OK),
    "bending_force": lambda p: bending_force(p, Q_OK),
    "extension_force": lambda p: extension_force(p, Q_OK),
    "damping_force": lambda p: damping_force(p, Q_OK, Z6),
    "forward_dynamics": lambda p: forward_dynamics(p, Q_OK, Z6, Z6),
    "energy": lambda p: energy(p, Q_OK, Z6),
    "dynamics_terms": lambda p: dynamics_terms(p, Q_OK, Z6),
}


@pytest.mark.parametrize("bad", [None, {"mass": (1, 1, 1)}, "ArmParams", P0.arrays])
@pytest.mark.parametrize("fun", list(CALLS))
def test_bad_params_type(fun, bad):
    with pytest.raises(ValueError, match=r"params must be an ArmParams"):
        CALLS[fun](bad)


@pytest.mark.parametrize(
    "tau, pattern",
    [
        (np.zeros(5), r"tau must have shape \(6,\)"),
        (np.zeros((6, 1)), r"tau must have shape \(6,\)"),
        (np.zeros(7), r"tau must have shape \(6,\)"),
        ([0, 0, math.nan, 0, 0, 0], r"tau must be finite"),
        (None, r"tau must have shape \(6,\)"),
    ],
    ids=["len5", "6x1", "len7", "nan", "none"],
)
def test_forward_dynamics_bad_tau(tau, pattern):
    with pytest.raises(ValueError, match=pattern):
        forward_dynamics(P0, Q_OK, Z6, tau)


@pytest.mark.parametrize(
    "call, pattern",
    [
        (lambda: mass_matrix(P0, np.zeros(5)), r"q must have shape \(6,\)"),
        (lambda: mass_matrix(P0, [0.3, -0.1, 0.3, 0, 0, 0]), r"s2=-0\.1 must be > 0"),
        (lambda: forward_dynamics(P0, Q_OK, np.zeros(5), Z6), r"qd must have shape \(6,\)"),
        (lambda: forward_dynamics(P0, [math.nan, *Q_OK[1:]], Z6, Z6), r"q must be finite"),
        (lambda: coriolis(P0, Q_OK, [0, 0, 0, math.inf, 0, 0]), r"qd must be finite"),
        (lambda: energy(P0, Q_OK, np.zeros(3)), r"qd must have shape \(6,\)"),
        (lambda: damping_force(P0, Q_OK, np.zeros(7)), r"qd must have shape \(6,\)"),
    ],
    ids=["M-q5", "M-neg", "fd-qd5", "fd-qnan", "V-qdinf", "energy-qd3", "D-qd7"],
)
def test_bad_state(call, pattern):
    with pytest.raises(ValueError, match=pattern):
        call()


def test_gauss_nodes_inside_unit_interval():
    # the kernels evaluate sections at i + node; nodes must lie strictly in (0, 1)
    assert GAUSS_NODES.shape == (N_GAUSS,)
    assert np.all((GAUSS_NODES > 0) & (GAUSS_NODES < 1))
