"""Tests of octarm_mj.control.trajectory and octarm_mj.control.subtasks: desired paths x_d(t) and null-space
sub-tasks g(t, q, qd).

Derivatives are checked by central finite differences. A sub-task's ``g_dot`` must be the
*total* time derivative of g along the motion, so g is differenced along
q(t) = q + t qd + t^2 a / 2, qd(t) = qd + t a with an arbitrary acceleration a: the result
must not depend on a (g depends on t and q only; g_dot on qd as well).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _states import random_qd, regular_q
from scipy.linalg import null_space

from octarm_mj.control.subtasks import CurlSubtask, PostureSubtask, TimeSubtask, WeightedSubtask, ZeroSubtask
from octarm_mj.control.trajectory import HoldPose, MinJerk, PaperPath
from octarm_mj.model.kinematics import jacobian, jacobian_dot
from octarm_mj.model.params import ArmParams

P = ArmParams()
LO, HI = P.q_lower(), P.q_upper()
# The default metric of WeightedSubtask and CurlSubtask, README (Deviations, 5): "lengths
# weighted 100x". test_weighted_subtask_resolves_task_velocity builds the sub-task with
# its default weights and checks W-orthogonality in this metric, so it fails if the
# default changes.
W_DEFAULT = np.array([100.0, 100.0, 100.0, 1.0, 1.0, 1.0])


def fd_t(fun, t: float, h: float):
    """4th-order central difference of fun(t) (any array output)."""
    return (-fun(t + 2 * h) + 8 * fun(t + h) - 8 * fun(t - h) + fun(t - 2 * h)) / (12 * h)


def fd_along_motion(sub, t, q, qd, a, h=1e-4):
    """d/dt g(t, q(t), qd(t)) at t by a 4th-order central difference along the motion."""

    def g_at(s):
        return np.asarray(sub(t + s, q + s * qd + 0.5 * s * s * a, qd + s * a)[0], float)

    return fd_t(g_at, 0.0, h)


def rel_err(a, b) -> float:
    """max |a - b| relative to the largest entry of b."""
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


# 4th-order FD along the motion with h = 1e-4 s: the sub-tasks go through (J_F W^-1 J_F^T)^-1,
# whose conditioning amplifies both the truncation (~h^4 g^(5) / 30) and the round-off
# (~eps cond |g| / h); measured worst case over 40 random states ~3e-9 at h = 1e-4 (6e-9
# at h = 1e-5, round-off bound; 1e-6 at h = 1e-3, truncation bound). 1e-7 relative is safe.
FD_TOL = 1e-7


# =========================================================================== trajectories
def test_paper_path_values_eq25():
    p = PaperPath()
    x, v, a = p(0.0)
    assert np.allclose(x, [0.7494, 0.124, 0.0], atol=1e-15)
    assert np.allclose(v, [0.01 * math.pi / 6, 0.05 * math.pi / 6, 0.0], atol=1e-15)
    assert np.allclose(a, 0.0, atol=1e-15)
    x3 = p(3.0)[0]  # quarter period (12 s period): sin = 1
    assert np.allclose(x3, [0.7594, 0.174, 0.0], atol=1e-12)
    assert np.allclose(p(12.0)[0], x, atol=1e-12)  # periodic


@pytest.mark.parametrize("t", [0.0, 0.7, 3.0, 5.9, 17.3])
def test_paper_path_derivatives_fd(t):
    p = PaperPath()
    h = 1e-3  # smooth sinusoid at w = pi/6: truncation h^4 w^5 / 30 ~ 1e-15
    assert np.allclose(fd_t(lambda s: p(s)[0], t, h), p(t)[1], rtol=0, atol=1e-12)
    assert np.allclose(fd_t(lambda s: p(s)[1], t, h), p(t)[2], rtol=0, atol=1e-12)


def test_min_jerk_endpoints_and_hold():
    a, b = (0.70, 0.10, 0.0), (0.75, 0.15, 0.2)
    m = MinJerk(a, b, t0=1.0, duration=2.0)
    for t in (-5.0, 0.0, 1.0):
        x, v, acc = m(t)
        assert np.allclose(x, a, atol=1e-15) and np.all(v == 0) and np.all(acc == 0)
    for t in (3.0, 4.0, 100.0):
        x, v, acc = m(t)
        assert np.allclose(x, b, atol=1e-15) and np.all(v == 0) and np.all(acc == 0)
    # midpoint: s(1/2) = 1/2, peak velocity 15/8 |b - a| / T, zero acceleration
    x, v, acc = m(2.0)
    d = np.subtract(b, a)
    assert np.allclose(x, np.add(a, 0.5 * d), atol=1e-15)
    assert np.allclose(v, 15.0 / 8.0 * d / 2.0, atol=1e-14)
    assert np.allclose(acc, 0.0, atol=1e-13)


@pytest.mark.parametrize("t", [1.0 + 1e-3, 1.3, 1.9, 2.0, 2.71, 3.0 - 1e-3])
def test_min_jerk_derivatives_fd(t):
    m = MinJerk((0.70, 0.10, 0.0), (0.75, 0.15, 0.2), t0=1.0, duration=2.0)
    # h = 1e-4 keeps the stencil inside (t0, t0 + T); quintic -> the 4th-order stencil is
    # exact up to round-off eps |x| / h ~ 1e-11 (position), 1e-10 (velocity)
    h = 1e-4
    assert np.allclose(fd_t(lambda s: m(s)[0], t, h), m(t)[1], rtol=0, atol=1e-10)
    assert np.allclose(fd_t(lambda s: m(s)[1], t, h), m(t)[2], rtol=0, atol=1e-9)


def test_min_jerk_is_c2_at_the_ends():
    m = MinJerk((0.70, 0.10, 0.0), (0.75, 0.15, 0.2), t0=1.0, duration=2.0)
    eps = 1e-7
    for t_end in (1.0, 3.0):
        for side in (-eps, eps):
            x, v, a = m(t_end + side)
            # s'(r) ~ 30 r^2, s''(r) ~ 60 r near the ends: O(eps) continuity
            assert np.abs(v).max() < 1e-9 and np.abs(a).max() < 1e-4


def test_hold_pose():
    h = HoldPose((0.7, 0.1, 0.3))
    x, v, a = h(12.3)
    assert np.array_equal(x, [0.7, 0.1, 0.3]) and np.all(v == 0) and np.all(a == 0)
    x[0] = 5.0  # returned arrays are copies
    assert h(0.0)[0][0] == 0.7


@pytest.mark.parametrize(
    "make",
    [
        lambda: HoldPose((0.7, np.nan, 0.0)),
        lambda: MinJerk((0, 0), (0, 0, 0), 0.0, 1.0),
        lambda: MinJerk((0, 0, 0), (0, 0, np.inf), 0.0, 1.0),
        lambda: MinJerk((0, 0, 0), (1, 0, 0), 0.0, 0.0),
        lambda: MinJerk((0, 0, 0), (1, 0, 0), 0.0, -1.0),
        lambda: MinJerk((0, 0, 0), (1, 0, 0), 0.0, np.nan),
    ],
)
def test_trajectory_validation(make):
    with pytest.raises(ValueError):
        make()


# =========================================================================== simple subtasks
def test_zero_and_time_subtasks():
    q, qd = P.q_rest, np.ones(6)
    g, gd = ZeroSubtask()(0.0, q, qd)
    assert np.all(g == 0) and np.all(gd == 0) and g.shape == (6,) and gd.shape == (6,)
    ts = TimeSubtask(lambda t: np.full(6, t), lambda t: np.ones(6))
    g, gd = ts(2.5, q, qd)
    assert np.all(g == 2.5) and np.all(gd == 1.0)


def test_posture_subtask_value_and_derivative_unclipped():
    rng = np.random.default_rng(201)
    q_t = P.q_rest + np.r_[0.0, 0.01, -0.01, 1.0, -2.0, 3.0]
    gain = np.array([2.0, 2.0, 2.0, 0.5, 1.0, 1.5])
    sub = PostureSubtask(tuple(q_t), tuple(gain))
    for _ in range(10):
        q, qd, a = regular_q(rng), random_qd(rng), rng.normal(0, 50, 6)
        g, gd = sub(0.3, q, qd)
        assert np.allclose(g, gain * (q_t - q), atol=1e-15)
        assert np.allclose(gd, -gain * qd, atol=1e-15)
        assert rel_err(gd, fd_along_motion(sub, 0.3, q, qd, a)) < FD_TOL


def test_posture_subtask_clipped():
    rng = np.random.default_rng(202)
    q = regular_q(rng)
    q_t = q + np.r_[0.01, -0.01, 0.0, 5.0, -5.0, 0.1]
    lim = (1.0, 1.0, 1.0, 2.0, 2.0, 2.0)
    sub = PostureSubtask(tuple(q_t), 1.0, lim)
    qd, a = random_qd(rng), rng.normal(0, 50, 6)
    g, gd = sub(0.0, q, qd)
    assert np.allclose(g, [0.01, -0.01, 0.0, 2.0, -2.0, 0.1], atol=1e-12)
    clipped = np.array([False, False, False, True, True, False])
    assert np.all(gd[clipped] == 0.0)
    assert np.allclose(gd[~clipped], -qd[~clipped], atol=1e-15)
    # FD sees the same (the clipped components stay clipped over the stencil)
    assert np.abs(gd - fd_along_motion(sub, 0.0, q, qd, a)).max() < 1e-8


@pytest.mark.parametrize(
    "kw",
    [
        dict(q_target=(0.3, 0.3, 0.3, 0, 0, np.nan), gain=1.0),
        dict(q_target=(0.3,) * 6, gain=-1.0),
        dict(q_target=(0.3,) * 6, gain=(1.0,) * 5 + (np.nan,)),
        dict(q_target=(0.3,) * 6, gain=(1.0, 2.0)),
        dict(q_target=(0.3,) * 6, gain=1.0, max_rate=0.0),
        dict(q_target=(0.3,) * 6, gain=1.0, max_rate=(1.0,) * 5 + (-1.0,)),
        dict(q_target=(0.3,) * 6, gain=1.0, max_rate=np.nan),
    ],
)
def test_posture_subtask_validation(kw):
    with pytest.raises(ValueError):
        PostureSubtask(**kw)


# =========================================================================== CurlSubtask
CURL_CASES = [
    # (u, drive, fixed)
    (2.5, (0, 0, 0, 0, 0, 1.0), (2,)),  # the paper's grasping mode: curl k3, hold s3
    (3.0, (0, 0, 0, 0, 0, 1.0), ()),
    (2.5, (0, 0, 0, 0, 0.5, 1.0), (2,)),  # two driven coordinates, lead = k3
    (3.0, (0, 0, 0, 1.0, 0, 0), (0,)),
]


@pytest.mark.parametrize("u,drive,fixed", CURL_CASES)
def test_curl_direction_is_null_space(u, drive, fixed):
    rng = np.random.default_rng(301 + int(10 * u) + len(fixed))
    sub = CurlSubtask(u, drive, 0.0, fixed=fixed)
    d = np.asarray(drive, float)
    assert sub.lead == int(np.argmax(np.abs(d)))
    free = [i for i in range(6) if d[i] == 0 and i not in fixed]
    assert sub.free.tolist() == free
    for _ in range(10):
        q, qd = regular_q(rng, u), random_qd(rng)
        n, nd = sub.direction(q, qd)
        J = jacobian(q, u)
        # J n = 0 up to round-off relative to |J| |n| (amplified by cond(J_F W^-1 J_F^T))
        assert np.abs(J @ n).max() < 1e-10 * np.abs(J).max() * np.abs(n).max()
        assert n[sub.lead] == 1.0  # unit rate of the lead coordinate (drive[lead] = 1)
        assert np.array_equal(n[d != 0], d[d != 0])  # driven coordinates move as drive
        if fixed:
            assert np.all(n[list(fixed)] == 0.0)  # held coordinates do not move
        assert np.all(nd[d != 0] == 0.0)
        # weighted minimum norm: W_F y is W-orthogonal to null(J_F), i.e. W_F y in range(J_F^T)
        y = n[free]
        N = null_space(J[:, free])
        if N.size:
            wy = W_DEFAULT[free] * y
            assert np.abs(N.T @ wy).max() < 1e-10 * np.abs(wy).max()
        # n's time derivative along the motion: J n = 0 => Jdot n + J ndot = 0
        Jd = jacobian_dot(q, qd, u)
        scale = max(np.abs(Jd).max() * np.abs(n).max(), np.abs(J).max() * np.abs(nd).max())
        # round-off amplified by cond(J_F W^-1 J_F^T) (up to ~1e4 here): 1e-10 relative
        assert np.abs(Jd @ n + J @ nd).max() < 1e-10 * scale

        def n_at(s, q=q, qd=qd):
            return sub.direction(q + s * qd, qd)[0]

        assert rel_err(nd, fd_t(n_at, 0.0, 1e-4)) < FD_TOL


@pytest.mark.parametrize("with_hold", [False, True])
@pytest.mark.parametrize("u,drive,fixed", CURL_CASES[:2])
def test_curl_g_dot_is_total_derivative(u, drive, fixed, with_hold):
    rng = np.random.default_rng(311 + int(10 * u) + 2 * with_hold)
    for _ in range(8):
        q, qd, a = regular_q(rng, u), random_qd(rng), rng.normal(0, 50, 6)
        hold = None
        if with_hold:
            hold = (tuple(q + rng.normal(0, 0.01, 6)), (2.0, 2.0, 2.0, 0.0, 0.0, 0.5))
        # target within gain * 1.5 of q[lead]: the rate r stays unclipped (|r| < max_rate = 2)
        sub = CurlSubtask(u, drive, q[5] + 1.5, gain=1.0, max_rate=2.0, fixed=fixed, hold=hold)
        g, gd = sub(0.0, q, qd)
        n, _ = sub.direction(q, qd)
        r = 1.0 * (q[5] + 1.5 - q[5])
        expect = r * n
        if with_hold:
            expect = expect + np.asarray(hold[1]) * (np.asarray(hold[0]) - q)
        assert np.allclose(g, expect, rtol=1e-12, atol=1e-14)
        if not with_hold:
            J = jacobian(q, u)
            assert np.abs(J @ g).max() < 1e-12 * np.abs(J).max() * np.abs(g).max()  # P g = g
        assert rel_err(gd, fd_along_motion(sub, 0.0, q, qd, a)) < FD_TOL


def test_curl_rate_clipped():
    rng = np.random.default_rng(321)
    q, qd, a = regular_q(rng, 2.5), random_qd(rng), rng.normal(0, 50, 6)
    sub = CurlSubtask(2.5, (0, 0, 0, 0, 0, 1.0), q[5] + 10.0, gain=1.0, max_rate=2.0, fixed=(2,))
    g, gd = sub(0.0, q, qd)
    n, nd = sub.direction(q, qd)
    assert np.allclose(g, 2.0 * n, rtol=1e-14)  # r = +max_rate
    assert np.allclose(gd, 2.0 * nd, rtol=1e-14, atol=1e-14)  # rdot = 0 while saturated
    assert rel_err(gd, fd_along_motion(sub, 0.0, q, qd, a)) < FD_TOL
    sub_neg = CurlSubtask(2.5, (0, 0, 0, 0, 0, 1.0), q[5] - 10.0, gain=1.0, max_rate=2.0)
    assert np.allclose(sub_neg(0.0, q, qd)[0], -2.0 * sub_neg.direction(q, qd)[0], rtol=1e-14)


@pytest.mark.parametrize(
    "args,kw",
    [
        ((3.5, (0, 0, 0, 0, 0, 1.0), 0.0), {}),
        ((-0.5, (0, 0, 0, 0, 0, 1.0), 0.0), {}),
        ((3.0, (0,) * 6, 0.0), {}),
        ((3.0, (0, 0, 0, 0, 1.0), 0.0), {}),
        ((3.0, (0, 0, 0, 0, 0, np.nan), 0.0), {}),
        ((3.0, (0, 0, 0, 0, 0, 1.0), 0.0), dict(gain=0.0)),
        ((3.0, (0, 0, 0, 0, 0, 1.0), 0.0), dict(gain=-1.0)),
        ((3.0, (0, 0, 0, 0, 0, 1.0), 0.0), dict(max_rate=0.0)),
        ((3.0, (0, 0, 0, 0, 0, 1.0), 0.0), dict(weights=(1.0,) * 5 + (0.0,))),
        ((3.0, (0, 0, 0, 0, 0, 1.0), 0.0), dict(weights=(1.0,) * 5)),
        ((3.0, (0, 0, 0, 0, 0, 1.0), 0.0), dict(fixed=(0, 1, 2))),  # only 2 free
        ((3.0, (0, 0, 0, 0, 0, 1.0), 0.0), dict(hold=((0.3,) * 5, 1.0))),
        ((3.0, (0, 0, 0, 0, 0, 1.0), 0.0), dict(hold=((0.3,) * 6, -1.0))),
    ],
)
def test_curl_validation(args, kw):
    with pytest.raises(ValueError):
        CurlSubtask(*args, **kw)


def test_curl_three_free_coordinates_is_enough():
    sub = CurlSubtask(3.0, (0, 0, 0, 0, 0, 1.0), 0.0, fixed=(0, 1))
    assert sub.free.tolist() == [2, 3, 4]
    rng = np.random.default_rng(331)
    q = regular_q(rng)
    n, _ = sub.direction(q, random_qd(rng))
    assert np.abs(jacobian(q, 3.0) @ n).max() < 1e-10 * np.abs(n).max()
    assert n[0] == 0.0 and n[1] == 0.0


# =========================================================================== WeightedSubtask
@pytest.mark.parametrize("u", [3.0, 2.5])
@pytest.mark.parametrize("with_traj", [True, False])
def test_weighted_subtask_resolves_task_velocity(u, with_traj):
    rng = np.random.default_rng(401 + int(10 * u) + with_traj)
    traj = PaperPath() if with_traj else None
    for _ in range(10):
        q, qd, a = regular_q(rng, u), random_qd(rng), rng.normal(0, 50, 6)
        q_t = q + np.r_[rng.normal(0, 0.02, 3), rng.normal(0, 1.0, 3)]
        gain = rng.uniform(0.2, 3.0, 6)
        sub = WeightedSubtask(traj, u, q_t, gain=gain)
        t = float(rng.uniform(0, 12))
        g, gd = sub(t, q, qd)
        J = jacobian(q, u)
        v = traj(t)[1] if with_traj else np.zeros(3)
        # J J_W^# = I and J (I - J_W^# J) = 0  =>  J g = xdot_d (round-off ~ eps |J| |g|)
        assert np.abs(J @ g - v).max() < 1e-12 * np.abs(J).max() * np.abs(g).max()
        assert rel_err(gd, fd_along_motion(sub, t, q, qd, a)) < FD_TOL
        # the posture part is the W-orthogonal projection of K (q* - q) onto null(J)
        Wi = 1.0 / W_DEFAULT
        Jw = (Wi[:, None] * J.T) @ np.linalg.inv((J * Wi) @ J.T)
        y = gain * (q_t - q)
        post = g - Jw @ v
        assert np.allclose(post, y - Jw @ (J @ y), rtol=1e-10, atol=1e-13)
        # W-orthogonality: (y - post)^T W post = 0 (minimum W-distance to y in null(J))
        wdot = (y - post) @ (W_DEFAULT * post)
        assert abs(wdot) < 1e-10 * (y @ (W_DEFAULT * y))


def test_weighted_subtask_at_target_and_static():
    q = P.q_rest + np.r_[0.0, 0.0, 0.0, 1.0, -1.0, 2.0]
    sub = WeightedSubtask(None, 3.0, q, gain=1.0)
    g, gd = sub(0.0, q, np.zeros(6))
    assert np.abs(g).max() < 1e-15 and np.abs(gd).max() < 1e-15


@pytest.mark.parametrize(
    "kw",
    [
        dict(u=3.5),
        dict(u=np.nan),
        dict(q_target=(0.3,) * 5),
        dict(q_target=(0.3,) * 5 + (np.nan,)),
        dict(gain=-1.0),
        dict(gain=(1.0,) * 5 + (np.inf,)),
        dict(gain=(1.0, 1.0)),
        dict(weights=(1.0,) * 5 + (-1.0,)),
        dict(weights=(1.0,) * 3),
    ],
)
def test_weighted_subtask_validation(kw):
    args = dict(trajectory=None, u=3.0, q_target=tuple(P.q_rest))
    args.update(kw)
    with pytest.raises(ValueError):
        WeightedSubtask(args.pop("trajectory"), args.pop("u"), args.pop("q_target"), **args)
