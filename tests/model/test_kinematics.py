"""Tests of octarm_mj.model.kinematics: pose, jacobian, jacobian_dot, backbone, pose_jacobian."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _fd import fd4, fd4_scalar
from _states import random_q
from scipy.integrate import solve_ivp

from octarm_mj.model.kinematics import backbone, jacobian, jacobian_dot, pose, pose_jacobian
from octarm_mj.model.params import ArmParams

P = ArmParams()
LO, HI = P.q_lower(), P.q_upper()
# Finite-difference steps per coordinate: lengths enter multiplied by k (|k| <= 20), so a
# smaller step keeps the 4th-order truncation error (~h^4 |k|^5 / 30) below 1e-11.
H_Q = np.array([1e-4, 1e-4, 1e-4, 1e-3, 1e-3, 1e-3])
U_LIST = [0.0, 0.37, 1.0, 1.5, 2.0, 2.5, 2.93, 3.0]


def ode_pose(q: np.ndarray, u: float) -> np.ndarray:
    """Integrate dX/ds = cos psi, dZ/ds = sin psi, dpsi/ds = k section by section."""
    sec = min(int(math.floor(u)), 2)
    f = u - sec
    y = np.zeros(3)
    for i in range(sec + 1):
        length = q[i] * (f if i == sec else 1.0)
        if length == 0.0:
            continue
        k = q[3 + i]
        sol = solve_ivp(
            lambda _s, y, k=k: [math.cos(y[2]), math.sin(y[2]), k],
            (0.0, length),
            y,
            method="DOP853",
            rtol=1e-12,
            atol=1e-14,
        )
        assert sol.success
        y = sol.y[:, -1]
    return y


# --------------------------------------------------------------------------- pose vs ODE
@pytest.mark.parametrize("kind", ["random", "zero", "tiny", "max", "mixed"])
def test_pose_matches_backbone_ode(kind):
    rng = np.random.default_rng(1001 + ["random", "zero", "tiny", "max", "mixed"].index(kind))
    for _ in range(4):
        q = random_q(rng, kind)
        us = np.r_[rng.uniform(0.0, 3.0, size=4), [1.0, 3.0]]
        for u in us:
            # DOP853 at rtol 1e-12 / atol 1e-14 over < 1.2 m of arc turning < 17 rad:
            # integration error ~1e-11; 1e-9 [m, rad] leaves a wide margin.
            np.testing.assert_allclose(pose(q, u), ode_pose(q, u), rtol=0, atol=1e-9)


# --------------------------------------------------------------------- Jacobian vs FD
@pytest.mark.parametrize("kind", ["random", "zero", "tiny", "max", "mixed"])
def test_jacobian_matches_fd(kind):
    rng = np.random.default_rng(2001 + ["random", "zero", "tiny", "max", "mixed"].index(kind))
    for _ in range(3):
        q = random_q(rng, kind)
        for u in [*U_LIST, float(rng.uniform(0, 3))]:
            J = jacobian(q, u)
            Jfd = fd4(lambda x, u=u: pose(x, u), q, H_Q)
            # 4th-order FD: truncation ~h^4 * 5th derivative / 30 < 1e-11 with H_Q,
            # round-off ~1e-16 / h ~ 1e-12; entries are O(1) [-, m^2, 1/m, m] -> 1e-9.
            np.testing.assert_allclose(J, Jfd, rtol=0, atol=1e-9, err_msg=f"u={u}")


def test_jacobian_at_base_is_zero():
    rng = np.random.default_rng(2101)
    q = random_q(rng)
    # the base point is clamped: every column is exactly zero
    np.testing.assert_array_equal(jacobian(q, 0.0), np.zeros((3, 6)))
    np.testing.assert_array_equal(pose(q, 0.0), np.zeros(3))


@pytest.mark.parametrize("kind", ["random", "zero", "tiny", "max"])
def test_jacobian_dot_matches_fd(kind):
    rng = np.random.default_rng(3001 + ["random", "zero", "tiny", "max"].index(kind))
    for _ in range(3):
        q = random_q(rng, kind)
        # rates typical of the arm: ~0.1 m/s extension, ~5 (1/m)/s bending
        qd = np.r_[rng.normal(0, 0.1, 3), rng.normal(0, 5.0, 3)]
        for u in [*U_LIST, float(rng.uniform(0, 3))]:
            Jd = jacobian_dot(q, qd, u)
            # time step h = 1e-4 s moves k by ~5e-4 and s by ~1e-5: 4th-order truncation
            # ~(h |qd|)^4 * O(|k|^5) < 1e-10, round-off ~1e-16 / h = 1e-12; observed
            # max error ~4e-11 with |Jdot| up to ~25 -> atol 1e-9 plus rtol 1e-9.
            Jfd = fd4_scalar(lambda t, q=q, qd=qd, u=u: jacobian(q + t * qd, u), 1e-4)
            np.testing.assert_allclose(Jd, Jfd, rtol=1e-9, atol=1e-9, err_msg=f"u={u}")


def test_pose_jacobian_consistent():
    rng = np.random.default_rng(3101)
    for _ in range(5):
        q = random_q(rng)
        qd = rng.normal(size=6)
        u = float(rng.uniform(0, 3))
        x, xd, J, Jd = pose_jacobian(q, qd, u)
        # same kernel, same point: bitwise identical except J @ qd (summation order)
        np.testing.assert_array_equal(x, pose(q, u))
        np.testing.assert_array_equal(J, jacobian(q, u))
        np.testing.assert_array_equal(Jd, jacobian_dot(q, qd, u))
        # task velocity = J qd, independently accumulated: a few ulps of |J||qd|
        np.testing.assert_allclose(xd, J @ qd, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="scalar u"):
        pose_jacobian(q, qd, [1.0, 2.0])


# ------------------------------------------------------------------- smoothness at k=0
@pytest.mark.parametrize("eps", [1e-8, -1e-8, 1e-300])
def test_smooth_near_zero_curvature(eps):
    rng = np.random.default_rng(4001)
    for _ in range(3):
        q0 = random_q(rng, "zero")
        dq = np.zeros(6)
        dq[3:] = eps
        q1 = q0 + dq
        for u in U_LIST:
            x0, x1 = pose(q0, u), pose(q1, u)
            J0, J1 = jacobian(q0, u), jacobian(q1, u)
            Jd0 = jacobian_dot(q0, np.ones(6), u)
            Jd1 = jacobian_dot(q1, np.ones(6), u)
            for a in (x1, J1, Jd1):
                assert np.all(np.isfinite(a))
            # first-order Taylor: remainder O(|dq|^2 * |d2x/dk2|) ~ 1e-16, plus round-off
            # of O(1) quantities ~1e-15 -> 1e-14.
            np.testing.assert_allclose(x1 - x0, J0 @ dq, rtol=0, atol=1e-14)
            # J and Jdot are Lipschitz in k with O(1) constants: change <= ~10 |eps|
            np.testing.assert_allclose(J1, J0, rtol=0, atol=10 * abs(eps) + 1e-15)
            np.testing.assert_allclose(Jd1, Jd0, rtol=0, atol=100 * abs(eps) + 1e-14)
            assert np.max(np.abs(x1 - x0)) <= 10 * abs(eps) + 1e-15


# --------------------------------------------------------------- vectorization, backbone
def test_vectorized_u_matches_scalar_loop():
    rng = np.random.default_rng(5001)
    for kind in ["random", "zero", "max"]:
        q = random_q(rng, kind)
        qd = rng.normal(size=6)
        us = np.r_[U_LIST, rng.uniform(0, 3, size=7)]
        # the vector path runs the same compiled kernel per point: bitwise identical
        np.testing.assert_array_equal(pose(q, us), np.array([pose(q, u) for u in us]))
        np.testing.assert_array_equal(jacobian(q, us), np.array([jacobian(q, u) for u in us]))
        np.testing.assert_array_equal(jacobian_dot(q, qd, us), np.array([jacobian_dot(q, qd, u) for u in us]))
        assert pose(q, us).shape == (us.size, 3)
        assert jacobian(q, us).shape == (us.size, 3, 6)
        assert jacobian_dot(q, qd, list(us)).shape == (us.size, 3, 6)
    # scalar u (also numpy 0-d) gives the unbatched shape, 1-element array the batched one
    assert pose(q, np.float64(1.5)).shape == (3,)
    assert jacobian(q, 2).shape == (3, 6)
    assert pose(q, [1.5]).shape == (1, 3)


@pytest.mark.parametrize("n", [2, 3, 17, 100])
def test_backbone(n):
    rng = np.random.default_rng(5101 + n)
    q = random_q(rng)
    bb = backbone(q, n)
    assert bb.shape == (n, 3)
    np.testing.assert_array_equal(bb[0], [0.0, 0.0, 0.0])
    # same kernel at u = 3.0 exactly (linspace endpoint): bitwise identical
    np.testing.assert_array_equal(bb[-1], pose(q, 3.0))
    np.testing.assert_array_equal(bb, pose(q, np.linspace(0, 3, n)))
    # consecutive points are at most one chord apart (arc length / (n - 1) per u-step)
    step = np.linalg.norm(np.diff(bb[:, :2], axis=0), axis=1)
    assert np.all(step <= np.max(q[:3]) * 3.0 / (n - 1) + 1e-12)


def test_backbone_default_and_bad_n():
    q = P.q_rest
    assert backbone(q).shape == (100, 3)
    for bad in [1, 0, -3, 2.5, "10"]:
        with pytest.raises(ValueError, match="n must be an integer"):
            backbone(q, bad)


# ------------------------------------------------------------------- closed-form checks
@pytest.mark.parametrize("lengths", [(0.3, 0.28, 0.26), (0.22, 0.38, 0.2), (1.0, 2.0, 3.0)])
def test_straight_arm(lengths):
    a, b, c = lengths
    q = np.array([a, b, c, 0.0, 0.0, 0.0])
    # only additions of the lengths: a few ulps
    np.testing.assert_allclose(pose(q), [a + b + c, 0.0, 0.0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(pose(q, 1.5), [a + 0.5 * b, 0.0, 0.0], rtol=0, atol=1e-15)
    # straight-arm Jacobian: dX/ds_i = 1, dZ/dk_i = s_i^2/2 + s_i * (downstream length)
    J = jacobian(q, 3.0)
    np.testing.assert_allclose(J[0], [1, 1, 1, 0, 0, 0], atol=1e-15)
    expect_z = [a * a / 2 + a * (b + c), b * b / 2 + b * c, c * c / 2]
    np.testing.assert_allclose(J[1, 3:], expect_z, rtol=1e-14)
    np.testing.assert_allclose(J[2], [0, 0, 0, a, b, c], atol=1e-15)


@pytest.mark.parametrize("k", [8.0, -8.0, 3.0, 12.5, -20.0])
def test_half_circle(k):
    # first section bent through exactly pi: tip of section 1 at X=0, Z=2/k, psi=pi sign(k)
    s = math.pi / abs(k)
    q = np.array([s, 0.3, 0.25, k, 0.0, 0.0])
    # cos/sin of pi in double precision: errors ~1e-16/|k|; 1e-14 absolute
    np.testing.assert_allclose(pose(q, 1.0), [0.0, 2.0 / k, math.copysign(math.pi, k)], atol=1e-14)
    # quarter circle at u = 0.5: (1/|k|, 1/k, pi/2 sign k)
    np.testing.assert_allclose(
        pose(q, 0.5), [1.0 / abs(k), 1.0 / k, math.copysign(math.pi / 2, k)], atol=1e-14
    )
    # the straight rest of the arm continues backwards along -X
    np.testing.assert_allclose(pose(q, 3.0)[:2], [-0.55, 2.0 / k], atol=1e-14)


@pytest.mark.parametrize("k", [0.7, 5.0, -11.0])
def test_uniform_curvature_is_one_arc(k):
    # three sections with equal curvature form a single circular arc of length S
    rng = np.random.default_rng(6001)
    lengths = rng.uniform(0.2, 0.4, size=3)
    q = np.r_[lengths, [k, k, k]]
    S = lengths.sum()
    expect = [math.sin(k * S) / k, (1 - math.cos(k * S)) / k, k * S]
    # composition of three rotations + chords vs one closed form: ~1e-15 round-off
    np.testing.assert_allclose(pose(q), expect, rtol=0, atol=1e-13)


def test_full_circle_returns_to_origin():
    k = 10.0
    q = np.array([2 * math.pi / k, 0.3, 0.3, k, 0.0, 0.0])
    np.testing.assert_allclose(pose(q, 1.0), [0.0, 0.0, 2 * math.pi], atol=1e-14)


# ------------------------------------------------------------------------- bad input
Q_OK = np.array([0.3, 0.28, 0.26, 1.0, -2.0, 3.0])


# validation.py formats the bad value with !r, which numpy 2 renders "np.float64(3.1)";
# accept that wrapper (cosmetic), but require "u=" and the value itself.
def _num(v: str) -> str:
    return rf"u=(np\.float64\()?{v}\)? is outside \[0, 3\]"


@pytest.mark.parametrize(
    "u, pattern",
    [
        (-0.1, _num(r"-0\.1")),
        (3.1, _num(r"3\.1")),
        (math.nan, _num("nan")),
        (math.inf, _num("inf")),
        ([0.5, 3.2], _num(r"3\.2")),
        ([[1.0, 2.0]], r"u must be a scalar or a 1-D array"),
        ("abc", r"u must be a number"),
    ],
)
@pytest.mark.parametrize("fun", ["pose", "jacobian", "jacobian_dot"])
def test_bad_u(fun, u, pattern):
    call = {
        "pose": lambda: pose(Q_OK, u),
        "jacobian": lambda: jacobian(Q_OK, u),
        "jacobian_dot": lambda: jacobian_dot(Q_OK, np.zeros(6), u),
    }[fun]
    with pytest.raises(ValueError, match=pattern):
        call()


@pytest.mark.parametrize(
    "q, pattern",
    [
        ([0.3, -0.1, 0.26, 0, 0, 0], r"q: section length s2=-0\.1 must be > 0"),
        ([0.0, 0.28, 0.26, 0, 0, 0], r"q: section length s1=0\.0 must be > 0"),
        ([0.3, 0.28, math.nan, 0, 0, 0], r"q must be finite"),
        ([0.3, 0.28, 0.26, 0, math.inf, 0], r"q must be finite"),
        ([0.3, 0.28, 0.26, 0, 0], r"q must have shape \(6,\)"),
        (np.zeros((2, 6)) + 0.3, r"q must have shape \(6,\)"),
        ("abcdef", r"q must be 6 numbers"),
    ],
    ids=["neg-length", "zero-length", "nan", "inf", "shape5", "shape2x6", "str"],
)
@pytest.mark.parametrize("fun", ["pose", "jacobian", "jacobian_dot", "backbone"])
def test_bad_q(fun, q, pattern):
    call = {
        "pose": lambda: pose(q, 1.0),
        "jacobian": lambda: jacobian(q, 1.0),
        "jacobian_dot": lambda: jacobian_dot(q, np.zeros(6), 1.0),
        "backbone": lambda: backbone(q, 5),
    }[fun]
    with pytest.raises(ValueError, match=pattern):
        call()


@pytest.mark.parametrize(
    "qd, pattern",
    [
        (np.zeros(5), r"qd must have shape \(6,\)"),
        (np.zeros(7), r"qd must have shape \(6,\)"),
        ([0, 0, 0, 0, math.nan, 0], r"qd must be finite"),
        ("abcdef", r"qd must be 6 numbers"),
    ],
    ids=["shape5", "shape7", "nan", "str"],
)
@pytest.mark.parametrize("fun", ["jacobian_dot", "pose_jacobian"])
def test_bad_qd(fun, qd, pattern):
    f = jacobian_dot if fun == "jacobian_dot" else pose_jacobian
    with pytest.raises(ValueError, match=pattern):
        f(Q_OK, qd, 1.0)


@pytest.mark.parametrize("fun", ["jacobian_dot", "pose_jacobian"])
def test_qd_none_rejected(fun):
    f = jacobian_dot if fun == "jacobian_dot" else pose_jacobian
    with pytest.raises(ValueError, match="qd"):
        f(Q_OK, None, 1.0)
