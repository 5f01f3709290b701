"""Tests of octarm_mj.control.controller: the task-space law of Kapadia & Walker, eqs. (7)-(30).

* ``pinv_terms``: the pseudo-inverse of eq. (27) and its properties (28)-(30), its time
  derivative, the damped least-squares (DLS) branch.
* The closed loop of eqs. (12)-(13) at random states: tau fed to the exact model gives
  J qdd + Jdot qd = xdd_d + Kv de + Kp e (eq. (16)) and P qdd = phi_N (eq. (11)).
* Theorem 1 (e'' + Kv e' + Kp e = 0 in closed form) and Theorem 2 (|e_N| decays at rate
  K_N, eq. (24)) on continuous-time simulations with the exact model.
* Input validation, the task-point switch.

Scales: J+ mixes units ([-], [m^-2], ...), so matrices are compared relative to their own
largest entry; accelerations relative to the largest term of the equation being checked.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _states import random_qd, regular_q
from scipy.linalg import expm

from octarm_mj.control.controller import ControllerState, Gains, TaskSpaceController
from octarm_mj.control.integral import TaskIntegral
from octarm_mj.control.law import pinv_terms
from octarm_mj.control.subtasks import CurlSubtask, TimeSubtask, WeightedSubtask, ZeroSubtask
from octarm_mj.control.trajectory import HoldPose, PaperPath
from octarm_mj.model.dynamics import dynamics_terms, forward_dynamics
from octarm_mj.model.kinematics import jacobian, jacobian_dot, pose, pose_jacobian
from octarm_mj.model.params import ArmParams
from octarm_mj.plant.analytic import simulate

P = ArmParams()  # the paper's set-up: no gravity in the plane of motion
PG = ArmParams(gravity=(0.0, -9.81))  # arm in a vertical plane
LO, HI = P.q_lower(), P.q_upper()
SIG0, LAM = 0.02, 0.05  # controller defaults: DLS threshold and maximum damping
# A configuration that reaches the paper's x_d(0) = (0.7494, 0.124, 0) with the tip
# (octarm_mj.paper.nominal_posture, rounded; only needs to be a regular, in-range posture).
Q_REF = np.array([0.2772, 0.2428, 0.2422, 0.9421, -0.1067, -0.9712])


def small(a, ref) -> float:
    """max |a| relative to the largest entry of ref (for "a == 0" checks)."""
    return float(np.max(np.abs(a)) / max(np.max(np.abs(ref)), 1e-300))


def rel(a, b) -> float:
    """max |a - b| relative to the largest entry of b."""
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


class FixedTrajectory:
    """x_d, xd_dot, xd_ddot frozen at given values (a trajectory 'sample')."""

    def __init__(self, x, v, a):
        self.x, self.v, self.a = (np.asarray(z, float) for z in (x, v, a))

    def __call__(self, t):
        return self.x.copy(), self.v.copy(), self.a.copy()


def const_subtask(g, gd) -> TimeSubtask:
    g, gd = np.asarray(g, float), np.asarray(gd, float)
    return TimeSubtask(lambda t: g, lambda t: gd)


# =========================================================================== pinv_terms
def _pinv(q, qd, u=3.0):
    J = jacobian(q, u)
    Jd = jacobian_dot(q, qd, u)
    return J, Jd, pinv_terms(J, Jd, SIG0, LAM, np.ones(6))


@pytest.mark.parametrize("u", [3.0, 2.5, 2.0])
def test_pinv_properties_28_to_30(u):
    rng = np.random.default_rng(11 + int(10 * u))
    for _ in range(20):
        q = regular_q(rng, u)
        J, _, (Jp, _, smin, lam2) = _pinv(q, random_qd(rng), u)
        I3, I6 = np.eye(3), np.eye(6)
        # Returned sigma is sigma_min(J); above the threshold no damping is applied.
        sv = np.linalg.svd(J, compute_uv=False)
        assert smin == pytest.approx(sv[-1], rel=1e-9)  # eigvalsh of J J^T vs SVD: round-off
        assert lam2 == 0.0
        # Tolerances: J+ has entries up to 1/sigma_min <= 20 (sigma > 0.05), so products
        # carry round-off ~ cond(J J^T) eps ~ 1e-12; 1e-10 leaves margin.
        tol = 1e-10
        assert rel(Jp, np.linalg.pinv(J)) < tol  # eq. (27) is the Moore-Penrose inverse
        assert np.abs(J @ Jp - I3).max() < tol  # (28)
        assert rel(J @ Jp @ J, J) < tol  # (29)
        assert rel(Jp @ J @ Jp, Jp) < tol
        assert np.abs((Jp @ J).T - Jp @ J).max() < tol
        assert np.abs((J @ Jp).T - J @ Jp).max() < tol
        Pn = I6 - Jp @ J  # (30)
        assert np.abs(Pn @ Pn - Pn).max() < tol
        assert np.abs(Pn.T - Pn).max() < tol
        assert small(J @ Pn, J) < tol  # J P = 0 relative to |J|
        assert small(Pn @ Jp, Jp) < tol  # P J+ = 0 relative to |J+|
        # P has rank n - m = 3 (eigenvalues 0, 0, 0, 1, 1, 1)
        ev = np.sort(np.linalg.eigvalsh(0.5 * (Pn + Pn.T)))
        assert np.allclose(ev, [0, 0, 0, 1, 1, 1], atol=1e-10)


@pytest.mark.parametrize("u", [3.0, 2.5])
def test_pinv_dot_matches_finite_difference(u):
    rng = np.random.default_rng(21 + int(10 * u))
    for _ in range(10):
        q = regular_q(rng, u)
        qd = random_qd(rng)
        _, _, (_, Jpd, _, _) = _pinv(q, qd, u)

        def jp(s, q=q, qd=qd):
            return np.linalg.pinv(jacobian(q + s * qd, u))

        # 4th-order central difference along the motion q(s) = q + s qd; with h = 1e-4 s
        # the truncation error h^4 d^5J+/ds^5 / 30 and the round-off eps |J+| / h are both
        # < 1e-10 relative; 1e-7 is a safe bound.
        h = 1e-4
        fd = (-jp(2 * h) + 8 * jp(h) - 8 * jp(-h) + jp(-2 * h)) / (12 * h)
        assert rel(Jpd, fd) < 1e-7


def test_pinv_dot_identity_and_projector():
    """J+ Jdot J+ + d/dt J+ = (I - J+ J) Jdot^T (J J^T)^-1 (the reason P phi_N = phi_N)."""
    rng = np.random.default_rng(31)
    for _ in range(20):
        u = float(rng.choice([3.0, 2.5, 2.2]))
        q = regular_q(rng, u)
        J, Jd, (Jp, Jpd, _, _) = _pinv(q, random_qd(rng), u)
        Pn = np.eye(6) - Jp @ J
        lhs = Jp @ Jd @ Jp + Jpd
        rhs = Pn @ Jd.T @ np.linalg.inv(J @ J.T)
        assert rel(lhs, rhs) < 1e-10  # algebraic identity: round-off only
        assert rel(Pn @ lhs, lhs) < 1e-10  # its columns lie in the range of P
        assert small(J @ lhs, lhs) < 1e-10  # ... i.e. in the null space of J


def test_pinv_dls_branch_matches_svd_formula():
    """Below sigma_min: J^T (J J^T + lam^2 I)^-1 = V diag(s / (s^2 + lam^2)) U^T."""
    rng = np.random.default_rng(41)
    for s_small in (1.5e-2, 5e-3, 1e-6, 0.0):
        U, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        V, _ = np.linalg.qr(rng.normal(size=(6, 6)))
        s = np.array([1.2, 0.4, s_small])
        J = U @ np.diag(s) @ V[:, :3].T
        Jd = rng.normal(size=(3, 6))
        Jp, Jpd, smin, lam2 = pinv_terms(J, Jd, SIG0, LAM, np.ones(6))
        # sigma = sqrt(eig(J J^T)); an eigenvalue error of eps |J J^T| ~ 3e-16 gives <= 2e-8
        assert smin == pytest.approx(s_small, abs=1e-7)
        expect_lam2 = LAM**2 * (1 - (s_small / SIG0) ** 2)
        assert lam2 == pytest.approx(expect_lam2, rel=1e-6, abs=1e-12)
        ref = V[:, :3] @ np.diag(s / (s**2 + lam2)) @ U.T
        assert rel(Jp, ref) < 1e-10  # closed form; round-off only
        assert np.all(np.isfinite(Jpd))
        # d/dt J+ is the derivative at fixed damping lam^2 (lam^2 itself is not differentiated).
        h = 1e-6

        def dls(Jx, lam2=lam2):
            return Jx.T @ np.linalg.inv(Jx @ Jx.T + lam2 * np.eye(3))

        fd = (dls(J + h * Jd) - dls(J - h * Jd)) / (2 * h)
        # central FD: h^2 |d^3/ds^3| / 6 with |J+| <= 1/(2 lam) = 10, derivatives scale
        # with 1/lam^2 -> relative error < 1e-6
        assert rel(Jpd, fd) < 1e-5


def test_pinv_exactly_rank_deficient_is_finite():
    # u = 0.5: the point is inside section 1, J has only 2 non-zero columns -> rank 2.
    J = jacobian(P.q_rest, 0.5)
    assert np.linalg.matrix_rank(J) == 2
    Jp, Jpd, smin, lam2 = pinv_terms(J, jacobian_dot(P.q_rest, np.ones(6), 0.5), SIG0, LAM, np.ones(6))
    assert smin < 1e-7  # exact rank deficiency: sqrt(eps |J J^T|) ~ 1e-8 round-off
    assert lam2 == pytest.approx(LAM**2, rel=1e-9)
    assert np.all(np.isfinite(Jp)) and np.all(np.isfinite(Jpd))
    # J = 0 (the base, u = 0): A = lam^2 I, J+ = 0.
    Jp0, Jpd0, s0, l0 = pinv_terms(np.zeros((3, 6)), np.zeros((3, 6)), SIG0, LAM, np.ones(6))
    assert s0 == 0.0 and l0 == pytest.approx(LAM**2)
    assert np.all(Jp0 == 0) and np.all(Jpd0 == 0)


# =========================================================================== DLS in the law
def test_controller_flags_singular_steps_and_stays_finite():
    traj = HoldPose(tuple(pose(P.q_rest, 3.0) + [0.01, 0.02, 0.1]))
    ctrl = TaskSpaceController(P, Gains.paper(), traj, u=3.0)
    qd = np.r_[0.05, -0.02, 0.01, 1.0, -2.0, 0.5]
    # Regular: the straight arm at u = 3 has sigma_min ~ 0.10 > 0.02.
    tau = ctrl.torque(0.0, P.q_rest, qd)
    assert not ctrl.state.singular and ctrl.n_singular == 0 and ctrl.n_calls == 1
    assert ctrl.state.sigma_min == pytest.approx(0.1011, abs=1e-3)
    assert np.all(np.isfinite(tau))
    # Exact rank deficiency (u = 0.5, rank 2; u = 1.0, point at the end of section 1; u = 0,
    # J = 0): DLS, flagged, no NaN anywhere.
    for k, u in enumerate((0.5, 1.0, 0.0), start=1):
        ctrl.set_task_point(u)
        ctrl.trajectory = HoldPose(tuple(pose(P.q_rest, u) + [0.01, 0.01, 0.05]))
        tau = ctrl.torque(0.0, P.q_rest, qd)
        assert ctrl.state.singular
        assert ctrl.n_singular == k
        assert ctrl.state.sigma_min < 1e-7  # zero up to sqrt(eps |J J^T|)
        assert np.all(np.isfinite(tau))
        assert np.all(np.isfinite(ctrl.state.e_N))
    # Back to a regular configuration: the flag clears, the counter keeps its value.
    ctrl.set_task_point(3.0)
    ctrl.trajectory = traj
    ctrl.torque(0.0, P.q_rest, qd)
    assert not ctrl.state.singular and ctrl.n_singular == 3 and ctrl.n_calls == 5


def test_controller_dls_threshold():
    """A threshold above sigma_min(J) switches the same regular state to DLS."""
    rng = np.random.default_rng(51)
    q = regular_q(rng, 3.0, smin=0.1)
    sv = np.linalg.svd(jacobian(q, 3.0), compute_uv=False)[-1]
    traj = HoldPose(tuple(pose(q, 3.0)))
    lo = TaskSpaceController(P, Gains(), traj, sigma_min=0.5 * sv)
    hi = TaskSpaceController(P, Gains(), traj, sigma_min=2.0 * sv)
    qd = random_qd(rng)
    t_lo, t_hi = lo.torque(0.0, q, qd), hi.torque(0.0, q, qd)
    assert not lo.state.singular and hi.state.singular
    assert lo.state.sigma_min == pytest.approx(sv, rel=1e-9)
    assert np.all(np.isfinite(t_hi))
    assert not np.allclose(t_lo, t_hi)  # the damping changes the command


# =========================================================================== closed loop
CLOSED_LOOP_CASES = [
    # (params, u, compensate_damping, compensate_gravity)
    (P, 3.0, True, True),
    (P, 2.5, True, True),
    (PG, 3.0, True, True),
    (PG, 2.2, False, True),
]


@pytest.mark.parametrize("params,u,comp_d,comp_g", CLOSED_LOOP_CASES)
def test_closed_loop_acceleration_decomposition(params, u, comp_d, comp_g):
    """Eqs. (12)-(16): M qdd + ... = tau  =>  J qdd + Jdot qd = xdd_d + Kv de + Kp e and
    P qdd = phi_N (eq. (11), computed here independently with numpy's pinv and the identity
    J+ Jdot J+ + d/dt J+ = P Jdot^T (J J^T)^-1)."""
    rng = np.random.default_rng(61 + int(10 * u) + 7 * comp_d)
    for _ in range(10):
        q = regular_q(rng, u)
        qd = random_qd(rng)
        kp = rng.uniform(10, 300, 3)
        kv = rng.uniform(0, 40, 3)
        kn = rng.uniform(0.5, 10, 6)
        xd = pose(q, u) + rng.normal(0, [0.02, 0.02, 0.1])
        vd = rng.normal(0, [0.05, 0.05, 0.3])
        ad = rng.normal(0, [0.2, 0.2, 1.0])
        g = random_qd(rng)
        gd = rng.normal(0, [0.5, 0.5, 0.5, 20, 20, 20])
        ctrl = TaskSpaceController(
            params,
            Gains(kp=tuple(kp), kv=tuple(kv), kn=tuple(kn)),
            FixedTrajectory(xd, vd, ad),
            const_subtask(g, gd),
            u=u,
            compensate_damping=comp_d,
            compensate_gravity=comp_g,
        )
        tau = ctrl.torque(0.3, q, qd)
        qdd = forward_dynamics(params, q, qd, tau, damping=comp_d)
        x, xv, J, Jd = pose_jacobian(q, qd, u)
        e, ed = xd - x, vd - xv
        # Task-space closed loop, eq. (16): xdd = J qdd + Jdot qd = xdd_d + Kv de + Kp e.
        lhs = J @ qdd + Jd @ qd
        rhs = ad + kv * ed + kp * e
        # Tolerance: qdd passes through M (cond ~1e5) twice, so round-off ~ 1e5 eps |qdd|;
        # relative to the largest term of the equation it is < 1e-10; 1e-9 is the bound.
        scale = max(np.abs(rhs).max(), np.abs(Jd @ qd).max(), np.abs(kp * e).max())
        assert np.abs(lhs - rhs).max() < 1e-9 * scale
        # Null-space part, eq. (11) with K_N e_N.
        Jp = np.linalg.pinv(J)
        Pn = np.eye(6) - Jp @ J
        eN = Pn @ (g - qd)
        phiN = Pn @ (gd + kn * eN) - Pn @ Jd.T @ np.linalg.solve(J @ J.T, J @ (g - qd))
        qdd_ref = Jp @ (ad + kv * ed + kp * e - Jd @ qd) + phiN  # eq. (13)
        sq = np.abs(qdd_ref).max()
        assert np.abs(Pn @ qdd - phiN).max() < 1e-9 * sq  # same round-off bound
        assert np.abs(qdd - qdd_ref).max() < 1e-9 * sq
        # What the controller reports.
        assert np.allclose(ctrl.state.e, e, atol=1e-13)
        assert np.allclose(ctrl.state.x_dot, xv, atol=1e-13)
        assert np.allclose(ctrl.state.e_N, eN, atol=1e-10 * np.abs(g - qd).max())


def test_gravity_and_damping_compensation_terms():
    """compensate_gravity / compensate_damping add exactly G(q) and D(q) qd to eq. (10)."""
    rng = np.random.default_rng(71)
    q, qd = regular_q(rng), random_qd(rng)
    traj = FixedTrajectory(pose(q) + 0.01, [0.01, 0.0, 0.1], [0.0, 0.1, 0.0])
    torques = {}
    for cg in (False, True):
        for cd in (False, True):
            c = TaskSpaceController(PG, Gains(), traj, compensate_gravity=cg, compensate_damping=cd)
            torques[cg, cd] = c.torque(0.0, q, qd)
    _, _, G, _, _, D = dynamics_terms(PG, q, qd)
    scale = np.abs(torques[True, True]).max()
    # differences of O(scale) numbers: round-off ~ eps * scale; 1e-12 * scale bound
    assert np.abs(torques[True, False] - torques[False, False] - G).max() < 1e-12 * scale
    assert np.abs(torques[False, True] - torques[False, False] - D).max() < 1e-12 * scale
    assert np.abs(torques[True, True] - torques[False, False] - G - D).max() < 1e-12 * scale


def test_mismatched_damping_breaks_the_task_loop():
    """Sanity check of the previous test's sensitivity: without compensation of a damped
    plant, eq. (16) no longer holds (by far more than the 1e-9 tolerance)."""
    rng = np.random.default_rng(81)
    q, qd = regular_q(rng), random_qd(rng)
    xd = pose(q) + 0.01
    ctrl = TaskSpaceController(
        P, Gains(), FixedTrajectory(xd, np.zeros(3), np.zeros(3)), compensate_damping=False
    )
    tau = ctrl.torque(0.0, q, qd)
    qdd = forward_dynamics(P, q, qd, tau, damping=True)
    x, xv, J, Jd = pose_jacobian(q, qd)
    rhs = np.asarray(ctrl.gains.kv) * (-xv) + np.asarray(ctrl.gains.kp) * (xd - x)
    assert np.abs(J @ qdd + Jd @ qd - rhs).max() > 1e-3 * np.abs(rhs).max()


# =========================================================================== gains
def test_gains_paper_and_critically_damped():
    """The paper's eq. (26) and the README's default gains (Deviations, 2)."""
    g = Gains.paper()  # eq. (26)
    assert g.kp == (150.0,) * 3 and g.kv == (0.0,) * 3 and g.kn == (1.0,) * 6
    for kp in (1.0, 150.0, 400.0):
        c = Gains.critically_damped(kp)
        assert c.kp == (kp,) * 3
        assert c.kv == pytest.approx((2 * math.sqrt(kp),) * 3, rel=1e-15)
    assert Gains.critically_damped(150.0, kn=3.0).kn == (3.0,) * 6
    # README (Deviations, 2): the defaults are Kp = 100, Kv = 2 sqrt(Kp) = 20, K_N = 10; the
    # gains table's "Kv = 2sqrt(Kp) = 24.5" for Kp = 150.
    d = Gains()
    assert d.kp == (100.0,) * 3 and d.kv == (20.0,) * 3 and d.kn == (10.0,) * 6
    assert d == Gains.critically_damped(100.0, kn=10.0)
    assert round(Gains.critically_damped(150.0).kv[0], 1) == 24.5
    # scalars broadcast, tuples are stored as floats
    b = Gains(kp=100, kv=5, kn=2)
    assert b.kp == (100.0,) * 3 and b.kv == (5.0,) * 3 and b.kn == (2.0,) * 6


@pytest.mark.parametrize(
    "kw",
    [
        dict(kp=(-1.0, 150.0, 150.0)),
        dict(kp=(0.0, 150.0, 150.0)),
        dict(kp=(np.nan, 1.0, 1.0)),
        dict(kp=(np.inf, 1.0, 1.0)),
        dict(kv=(-0.1, 0.0, 0.0)),
        dict(kv=(np.nan, 0.0, 0.0)),
        dict(kn=(1.0,) * 5 + (-1.0,)),
        dict(kn=(np.nan,) * 6),
        dict(kp=(1.0, 2.0)),
        dict(kv="fast"),
    ],
)
def test_gains_validation(kw):
    with pytest.raises(ValueError):
        Gains(**kw)


# =========================================================================== Theorem 1
# Initial condition: off the posture that reaches x_d(0), moving.
# (The pseudo-inverse resolution of an oscillating error drifts in q, see README; these
# amplitudes keep the lengths near their physical range over the 2 s.)
Q0 = Q_REF + np.array([0.005, -0.005, 0.0025, 0.1, -0.1, 0.15])
QD0 = np.array([0.01, -0.005, 0.005, 0.25, -0.15, 0.2])
DT = 1e-3  # RK4 with continuous control: error ~ (w dt)^4 w t e0 with w ~ 14 rad/s is ~1e-9


def analytic_error(t, e0, ed0, kp, kv):
    """Per component solution of e'' + kv e' + kp e = 0 (any damping ratio)."""
    out = np.empty((t.size, 3))
    for i in range(3):
        A = np.array([[0.0, 1.0], [-kp[i], -kv[i]]])
        out[:, i] = [(expm(A * tt) @ [e0[i], ed0[i]])[0] for tt in t]
    return out


def _error_rate(log, traj):
    return np.array([traj(t)[1] for t in log.t]) - log.x_dot  # eq. (8)


THEOREM1_CASES = {
    "critical_hold": (Gains.critically_damped(150.0), HoldPose(tuple(pose(Q_REF))), None),
    "underdamped_path_weighted": (
        Gains(kp=(150.0, 100.0, 200.0), kv=(5.0, 3.0, 2.0), kn=(5.0,) * 6),
        PaperPath(),
        WeightedSubtask(PaperPath(), 3.0, Q_REF, gain=1.0),
    ),
    "undamped_path_weighted": (
        Gains(kp=(150.0,) * 3, kv=(0.0,) * 3, kn=(5.0,) * 6),
        PaperPath(),
        WeightedSubtask(PaperPath(), 3.0, Q_REF, gain=1.0),
    ),
}
_T1_LOGS: dict = {}


def theorem1_log(name):
    if name not in _T1_LOGS:
        gains, traj, sub = THEOREM1_CASES[name]
        ctrl = TaskSpaceController(P, gains, traj, sub)
        _T1_LOGS[name] = simulate(P, ctrl, Q0, QD0, duration=2.0, dt=DT, continuous=True)
    return _T1_LOGS[name]


@pytest.mark.episode
@pytest.mark.parametrize("name", list(THEOREM1_CASES))
def test_theorem1_error_follows_linear_ode(name):
    gains, traj, _ = THEOREM1_CASES[name]
    log = theorem1_log(name)
    assert log.status == "ok", log.message
    assert len(log.t) == 2001
    assert not log.singular.any()  # the theorem's precondition: no singularity on the way
    ed = _error_rate(log, traj)
    assert np.abs(log.e[0]).max() > 0.01 and np.abs(ed[0]).max() > 0.05  # a real transient
    idx = np.arange(0, len(log.t), 20)
    ea = analytic_error(log.t[idx], log.e[0], ed[0], gains.kp, gains.kv)
    dev = np.abs(ea - log.e[idx]).max(axis=0)
    # 1e-6 m / rad over 2 s: the RK4 error at dt = 1 ms (measured ~4e-10).
    assert np.all(dev < 1e-6), dev
    # the error signal seen by the controller is the true one (no noise)
    assert np.array_equal(log.e, log.e_true)


def test_theorem1_undamped_energy_is_conserved_damped_decays():
    """Kv = 0 (the paper's eq. (26)): (e'^2 + Kp e^2)/2 is an invariant of eq. (16) per
    component; with Kv > 0 it decays as ~exp(-Kv t).

    Backs the README (Results, "With Kv = 0 ..."): in continuous time the error energy
    with Kv = 0 is constant to 4.5e-9 over 2 s.
    """
    out = {}
    for name in ("undamped_path_weighted", "underdamped_path_weighted"):
        gains, traj, _ = THEOREM1_CASES[name]
        log = theorem1_log(name)
        assert log.status == "ok", log.message
        ed = _error_rate(log, traj)
        en = 0.5 * (ed**2 + np.asarray(gains.kp) * log.e**2)
        out[name] = en / en[0]
    # Only the integrator changes the invariant: RK4's global error, O(dt^4) (measured
    # max |E(t)/E(0) - 1| = 7.2e-8, 4.5e-9, 2.9e-10 at dt = 2, 1, 0.5 ms: a factor 15.5-15.8
    # per halving). At the test's dt = 1 ms: 4.54e-9 (X component; 4.9e-10 for Z and psi),
    # the README's 4.5e-9. Asserted < 5e-9, the README's figure to its last printed digit
    # (10 % over the measured; a decay, or any drift of the law, is orders of magnitude more).
    drift = np.abs(out["undamped_path_weighted"] - 1.0).max()
    assert drift < 5e-9, drift
    # Kv > 0: dE/dt = -Kv e'^2 and e'^2 averages to E over a cycle, so E ~ exp(-Kv t)
    # (measured 6.5e-5, 3.0e-3, 1.8e-2 vs exp(-Kv 2 s) = 4.5e-5, 2.5e-3, 1.8e-2); the factor 2
    # covers the ripple of an underdamped oscillator (damping ratio <= 0.2).
    kv = np.asarray(THEOREM1_CASES["underdamped_path_weighted"][0].kv)
    ratio = out["underdamped_path_weighted"][-1] / np.exp(-kv * 2.0)
    assert np.all((ratio > 0.5) & (ratio < 2.0)), ratio


# =========================================================================== Theorem 2
def _time_subtask():
    a = np.array([0.05, 0.05, 0.025, 0.25, 0.25, 0.25])
    return TimeSubtask(
        lambda t: a * np.array([np.sin(t), np.cos(t), np.sin(2 * t), np.cos(t), np.sin(t), np.sin(3 * t)]),
        lambda t: (
            a * np.array([np.cos(t), -np.sin(t), 2 * np.cos(2 * t), -np.sin(t), np.cos(t), 3 * np.cos(3 * t)])
        ),
    )


def _theorem2_run(u, kn, sub_name, duration):
    q0 = Q_REF + np.array([0.0, 0.0, 0.0, 0.1, -0.1, 0.15])
    qd0 = np.array([0.005, -0.005, 0.0025, 0.3, -0.3, 0.6])
    # Hold the task point where it starts: the task transient then comes from qd0 only (a
    # pose offset along J's weakest direction, sigma ~ 0.09, would swing the lengths).
    traj = HoldPose(tuple(pose(q0, u)))
    if sub_name == "curl":
        sub = CurlSubtask(u, (0, 0, 0, 0, 0, 1.0), q0[5] + 1.0, gain=1.0, max_rate=2.0, fixed=(2,))
    elif sub_name == "weighted":
        sub = WeightedSubtask(traj, u, Q_REF, gain=1.0)
    else:
        sub = _time_subtask()
    kn_t = (kn,) * 6 if np.isscalar(kn) else tuple(kn)
    gains = Gains(kp=(150.0,) * 3, kv=(2 * math.sqrt(150.0),) * 3, kn=kn_t)
    ctrl = TaskSpaceController(P, gains, traj, sub, u=u)
    return simulate(P, ctrl, q0, qd0, duration=duration, dt=DT, continuous=True)


@pytest.mark.parametrize(
    "u,kn,sub_name",
    [
        (3.0, 1.0, "curl"),
        (3.0, 5.0, "weighted"),
        (2.5, 1.0, "weighted"),
        (2.5, 5.0, "curl"),
        (3.0, 5.0, "time"),
    ],
)
def test_theorem2_null_space_error_decays_at_rate_kn(u, kn, sub_name):
    """Eq. (24) with K_N = kn I: d/dt |e_N|^2/2 = -kn |e_N|^2 (e_N^T J+ = 0), so
    |e_N(t)| = |e_N(0)| exp(-kn t) exactly.

    Backs the README (Deviations, 1): |e_N| decays exactly as e^(-K_N t), "rate
    -1.0000000000 and -5.0000000000 measured".
    """
    log = _theorem2_run(u, kn, sub_name, duration=1.0)
    assert log.status == "ok", log.message
    assert not log.singular.any()
    assert np.all(log.u == u)
    n = np.linalg.norm(log.e_N, axis=1)
    assert n[0] > 0.3  # a real initial sub-task error
    pred = n[0] * np.exp(-kn * log.t)
    # Only RK4's error at dt = 1 ms on the 12-state closed loop separates |e_N| from the
    # exponential: measured max |n / pred - 1| = 2.5e-11 over the five cases; asserted
    # 2.5e-10 (10x the measured).
    ratio = np.abs(n / pred - 1.0).max()
    assert ratio < 2.5e-10, ratio
    # README (Deviations, 1): "rate -1.0000000000 and -5.0000000000 measured", i.e. the
    # fitted rate equals -K_N to its 10th decimal (|error| < 5e-11). Measured |slope + K_N|
    # <= 2.6e-11 (the worst, u = 2.5, K_N = 5, curl; 2e-12 for u = 3, K_N = 1): asserted at
    # the README's printed precision, a 2x margin (10x would not back 10 decimals).
    slope = np.polyfit(log.t, np.log(n), 1)[0]
    assert abs(slope + kn) < 5e-11, slope


def test_theorem2_diagonal_kn_bounds_the_rate():
    """Non-uniform K_N: dV/dt = -e_N^T K_N e_N, so d/dt ln|e_N| lies in [-max K_N, -min K_N]."""
    kn = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)
    log = _theorem2_run(2.5, kn, "time", duration=0.5)
    assert log.status == "ok", log.message
    lnn = np.log(np.linalg.norm(log.e_N, axis=1))
    rate = np.diff(lnn) / np.diff(log.t)
    # finite differences of a smooth rate over 1 ms: 1e-3 slack on the bounds
    assert np.all(rate < -min(kn) + 1e-3) and np.all(rate > -max(kn) - 1e-3)
    assert rate.max() - rate.min() > 0.1  # the rate does vary (not a trivial case)


# =========================================================================== bad input
@pytest.fixture(scope="module")
def ctrl():
    return TaskSpaceController(P, Gains(), HoldPose(tuple(pose(Q_REF))))


@pytest.mark.parametrize(
    "q,qd,pattern",
    [
        (np.r_[Q_REF[:5], np.nan], np.zeros(6), "non-finite"),
        (Q_REF, np.r_[np.zeros(5), np.inf], "non-finite"),
        (Q_REF[:5], np.zeros(6), r"q must have shape \(6,\)"),
        (Q_REF, np.zeros(7), r"qd must have shape \(6,\)"),
        (np.tile(Q_REF, (2, 1)), np.zeros(6), "shape"),
        (np.r_[0.0, Q_REF[1:]], np.zeros(6), "non-positive section length"),
        (np.r_[Q_REF[0], -0.2, Q_REF[2:]], np.zeros(6), "non-positive section length"),
        ("abc", np.zeros(6), None),
    ],
)
def test_torque_bad_state(ctrl, q, qd, pattern):
    with pytest.raises(ValueError, match=pattern):
        ctrl.torque(0.0, q, qd)


@pytest.mark.parametrize("u", [3.5, -0.1, np.nan, np.inf])
def test_set_task_point_out_of_range(u):
    c = TaskSpaceController(P, Gains(), HoldPose((0.7, 0.1, 0.0)))
    with pytest.raises(ValueError, match="u"):
        c.set_task_point(u)
    assert c.u == 3.0  # unchanged
    with pytest.raises(ValueError, match="u"):
        TaskSpaceController(P, Gains(), HoldPose((0.7, 0.1, 0.0)), u=u)


def test_set_task_point_names_u_and_rejects_arrays():
    c = TaskSpaceController(P, Gains(), HoldPose((0.7, 0.1, 0.0)))
    with pytest.raises(ValueError, match=r"u=3\.5"):
        c.set_task_point(3.5)
    with pytest.raises(ValueError, match="scalar"):
        c.set_task_point([1.0, 2.0])


@pytest.mark.parametrize(
    "kw,pattern",
    [
        (dict(params="octarm"), "params must be an ArmParams"),
        (dict(params=None), "params must be an ArmParams"),
        (dict(gains={"kp": 1}), "gains must be a Gains"),
        (dict(gains=None), "gains must be a Gains"),
        (dict(sigma_min=0.0), "sigma_min"),
        (dict(sigma_min=-1e-3), "sigma_min"),
        (dict(sigma_min=np.nan), "sigma_min"),
        (dict(lambda_max=0.0), "lambda_max"),
        (dict(lookahead=-1e-3), "lookahead"),
    ],
)
def test_constructor_validation(kw, pattern):
    args = dict(params=P, gains=Gains(), trajectory=HoldPose((0.7, 0.1, 0.0)))
    args.update(kw)
    with pytest.raises(ValueError, match=pattern):
        TaskSpaceController(**args)


def test_defaults_and_state_before_first_call():
    c = TaskSpaceController(P, Gains(), HoldPose((0.7, 0.1, 0.0)))
    assert isinstance(c.subtask, ZeroSubtask)
    assert c.u == 3.0 and c.n_calls == 0 and c.n_singular == 0
    assert isinstance(c.state, ControllerState) and np.all(np.isnan(c.state.x))


# =========================================================================== task point
def test_set_task_point_switches_pose():
    rng = np.random.default_rng(91)
    q, qd = regular_q(rng, 2.5), random_qd(rng)
    c = TaskSpaceController(P, Gains(), HoldPose(tuple(pose(q, 3.0))), u=3.0)
    tau3 = c.torque(0.0, q, qd)
    assert np.allclose(c.state.x, pose(q, 3.0), rtol=0, atol=1e-14)  # same kernel: round-off
    assert c.state.u == 3.0
    c.set_task_point(2.5)
    assert c.u == 2.5
    tau25 = c.torque(0.0, q, qd)
    assert c.state.u == 2.5
    assert np.allclose(c.state.x, pose(q, 2.5), rtol=0, atol=1e-14)
    assert np.allclose(c.state.e, np.array(pose(q, 3.0)) - pose(q, 2.5), atol=1e-14)
    _, xv, J, _ = pose_jacobian(q, qd, 2.5)
    assert np.allclose(c.state.x_dot, xv, atol=1e-13)
    assert np.allclose(c.state.e_N, (np.eye(6) - np.linalg.pinv(J) @ J) @ (-qd), atol=1e-10)
    assert not np.allclose(tau3, tau25)
    # and back
    c.set_task_point(3)
    assert c.u == 3.0 and isinstance(c.u, float)
    c.torque(0.0, q, qd)
    assert np.allclose(c.state.x, pose(q, 3.0), atol=1e-14)


# =========================================================================== lookahead
def test_lookahead_evaluates_law_at_predicted_state():
    """lookahead h: from the 2nd call on, the law runs at (t + h, q + h qd + h^2/2 a, qd + h a)
    with a the acceleration commanded by the previous call."""
    rng = np.random.default_rng(95)
    h = 5e-4
    traj = PaperPath()
    sub = WeightedSubtask(traj, 3.0, Q_REF, gain=1.0)
    look = TaskSpaceController(P, Gains(), traj, sub, lookahead=h)
    plain = TaskSpaceController(P, Gains(), traj, sub)
    q0, qd0 = regular_q(rng), random_qd(rng)
    tau0 = look.torque(0.1, q0, qd0)
    assert np.array_equal(tau0, plain.torque(0.1, q0, qd0))  # 1st call: no prediction
    assert look.state.t == 0.1
    # with the exact model, the commanded acceleration is the forward dynamics of tau0
    a = forward_dynamics(P, q0, qd0, tau0, damping=True)
    q1, qd1 = regular_q(rng), random_qd(rng)
    tau1 = look.torque(0.2, q1, qd1)
    ref = plain.torque(0.2 + h, q1 + h * qd1 + 0.5 * h * h * a, qd1 + h * a)
    # a carries round-off ~cond(M) eps ~1e-11 relative; through h it is invisible: 1e-9
    assert rel(tau1, ref) < 1e-9
    assert look.state.t == pytest.approx(0.2 + h, abs=1e-15)


def _hold_ctrl(traj) -> TaskSpaceController:
    """K_p = 400, K_v = 20, K_N = 10 holding ``traj`` with the tip, posture at Q_REF."""
    return TaskSpaceController(
        P,
        Gains(kp=(400.0,) * 3, kv=(20.0,) * 3, kn=(10.0,) * 6),
        traj,
        WeightedSubtask(traj, 3.0, Q_REF, gain=5.0),
    )


def _held_under_load(ki: float, force: np.ndarray, *, seconds: float = 4.0, limit=(0.05, 0.05, 0.5)):
    """The exact model at 1 kHz (RK4, torque held per step) holding the tip's pose at Q_REF
    while a constant in-plane force (2,) [N] pushes the tip; returns the controller and
    the error history (n, 3) and the final configuration (6,)."""
    from octarm_mj.plant.analytic import rk4_step

    ctrl = _hold_ctrl(HoldPose(tuple(pose(Q_REF, 3.0))))
    if ki > 0:
        ctrl.set_integral(ki, limit=limit)
    q, qd, h = Q_REF.copy(), np.zeros(6), 1e-3
    errs = []
    for k in range(int(seconds / h)):
        tau = ctrl.torque(k * h, q, qd)
        f_ext = jacobian(q, 3.0)[:2].T @ force  # the push as a generalized force
        q, qd = rk4_step(P, q, qd, tau + f_ext, h)
        errs.append(ctrl.state.e.copy())
    return ctrl, np.array(errs), q


@pytest.mark.episode
def test_integral_action_removes_the_steady_error_of_a_constant_load():
    """Without it the load leaves the closed-form compliance error of eq. (10),
    K_p e = -(J M^-1 J^T) F (the controller cancels everything but the load); with
    K_I = 2000 1/s^3 (< K_v K_p = 8000) the error goes to zero. The load is small enough
    for the loop to stay near-linear (10 x more leaves ~0.2 rad and a limit cycle)."""
    force = np.array([0.03, -0.02])  # [N]
    _, e0, q0 = _held_under_load(0.0, force)
    ctrl, e1, _ = _held_under_load(2000.0, force)
    from octarm_mj.model.dynamics import mass_matrix

    M, J = mass_matrix(P, q0), jacobian(q0, 3.0)  # at the (static) final configuration
    e_ss = -(J @ np.linalg.solve(M, J[:2].T @ force)) / 400.0
    assert np.abs(e_ss[:2]).max() > 5e-4 and abs(e_ss[2]) > 0.01  # an error worth removing
    # 1 %: after 4 s the posture is still settling
    assert np.allclose(e0[-1], e_ss, rtol=0.01, atol=1e-7), (e0[-1], e_ss)
    assert np.abs(e1[-1]).max() < 1e-6, e1[-1]  # measured 1e-7
    # the integral only shifts the set point: the logged desired pose is the trajectory's
    assert np.array_equal(ctrl.state.x_d, np.asarray(ctrl.trajectory(0.0)[0]))


def test_integral_action_is_clipped_and_can_be_removed():
    force = np.array([0.05, 0.0])  # [N] more than a 0.2 mm shift can hold
    ctrl, _, q = _held_under_load(2000.0, force, seconds=1.5, limit=2e-4)
    qd = np.zeros(6)
    shift = ctrl.integral.shift
    assert np.all(np.abs(shift) <= 2e-4 + 1e-15) and np.isclose(np.abs(shift).max(), 2e-4)
    ctrl.set_integral(0.0, limit=1.0)
    a = ctrl.torque(2.0, q, qd)
    assert np.array_equal(a, _hold_ctrl(ctrl.trajectory).torque(2.0, q, qd))


@pytest.mark.parametrize(
    ("ki", "limit", "pattern"),
    [
        (-1.0, 0.01, "ki must be finite and >= 0"),
        (np.nan, 0.01, "ki must be finite and >= 0"),
        (8000.0, 0.01, "must be below kv kp"),
        (100.0, 0.0, "limit must be finite and > 0"),
        (100.0, np.inf, "limit must be finite and > 0"),
    ],
)
def test_set_integral_validation(ki, limit, pattern):
    ctrl = TaskSpaceController(
        P, Gains(kp=(400.0,) * 3, kv=(20.0,) * 3, kn=(10.0,) * 6), HoldPose((0.7, 0.1, 0.0))
    )
    with pytest.raises(ValueError, match=pattern):
        ctrl.set_integral(ki, limit=limit)


def test_set_gains_equals_a_controller_built_with_them_and_drops_the_integral():
    traj = HoldPose(tuple(pose(Q_REF, 3.0)))
    g1 = Gains(kp=(800.0,) * 3, kv=(20.0,) * 3, kn=(10.0,) * 6)
    a = TaskSpaceController(P, Gains(kp=(400.0,) * 3, kv=(20.0,) * 3, kn=(10.0,) * 6), traj)
    a.set_integral(100.0, limit=0.01)
    a.set_gains(g1)
    b = TaskSpaceController(P, g1, traj)
    q, qd = Q_REF + 0.01, np.full(6, 0.02)
    for k in range(3):
        assert np.array_equal(a.torque(0.001 * k, q, qd), b.torque(0.001 * k, q, qd))
    with pytest.raises(ValueError, match="gains must be a Gains"):
        a.set_gains((800.0, 20.0, 10.0))


def test_measured_integral_brings_the_measured_pose_to_the_trajectory():
    """With ``measured``, the integral acts on x_measured = x_model + d: a measurement
    that departs from the model by d (here from t = 0.5 s on, as the MuJoCo arm's pose
    departs from the constant-curvature estimate under load) is brought back to the
    trajectory; the model's own pose then ends d off it (closed form: e = d)."""
    traj = HoldPose(tuple(pose(Q_REF, 3.0)))
    ctrl = _hold_ctrl(traj)
    ctrl.set_integral(2000.0, limit=(0.05, 0.05, 0.5), measured=True)
    from octarm_mj.plant.analytic import rk4_step

    d = np.array([0.002, -0.001, 0.01])  # [m, m, rad]
    q, qd, h = Q_REF.copy(), np.zeros(6), 1e-3
    for k in range(4000):
        t = k * h
        tau = ctrl.torque(t, q, qd)
        ctrl.integral.measure(-d if t >= 0.5 else np.zeros(3))  # x_model - x_measured
        q, qd = rk4_step(P, q, qd, tau, h)
    x_model = pose(q, 3.0)
    x_d = np.asarray(traj(0.0)[0])
    assert np.abs(x_model + d - x_d).max() < 1e-6  # measured 3e-9
    assert np.abs(x_model - x_d).max() > 1e-3  # the model's pose really moved


def test_mujoco_loop_feeds_the_measured_integral():
    """run_mujoco gives a measured integral pose(q_hat, u) - MuJoCo's pose of u each step
    (the same noise as the controller's own pose); the first one is its reference."""
    import mujoco

    from octarm_mj.plant.mujoco.hardware import qpos_from_q
    from octarm_mj.plant.mujoco.loop import run_mujoco
    from octarm_mj.plant.mujoco.mjcf import build_mjcf

    model = mujoco.MjModel.from_xml_string(build_mjcf(P, 4, "arm"))
    data = mujoco.MjData(model)
    data.qpos[:] = qpos_from_q(model, Q_REF, qpos=data.qpos)
    mujoco.mj_forward(model, data)
    ctrl = _hold_ctrl(HoldPose(tuple(pose(Q_REF, 3.0))))
    ctrl.set_integral(100.0, limit=0.01, measured=True)
    log = run_mujoco(model, data, ctrl, duration=0.05, snr_db=50.0, seed=1)
    integ = ctrl.integral
    assert integ.offset is not None and integ.offset0 is not None
    np.testing.assert_allclose(integ.offset, pose(log.q_hat[-1], 3.0) - log.x_mj[-1], atol=1e-12)
    np.testing.assert_allclose(integ.offset0, pose(log.q_hat[0], 3.0) - log.x_mj[0], atol=1e-12)
    # N = 4 segments per section: the model's and MuJoCo's poses of the tip differ
    assert np.abs(integ.offset).max() > 1e-6
    with pytest.raises(ValueError, match="offset must be 3 finite"):
        integ.measure(np.array([0.0, np.nan, 0.0]))


# =========================================================================== venting
def test_vent_ramps_the_sections_moment_then_its_axial_force_to_zero():
    """set_vent(i, bend_s=Tb, axial_s=Ta): the bending moment goes linearly from the law's
    value at the first call t0 to 0 at t0 + Tb while the axial force stays at its t0 value,
    then the axial force goes to 0 at t0 + Tb + Ta; both stay 0. Every other component is
    the law's own (the same controller without the vent, called with the same inputs)."""
    traj = HoldPose(tuple(pose(Q_REF, 2.2) + np.array([0.01, -0.01, 0.05])))
    qd = np.array([0.01, -0.02, 0.03, 0.5, -0.4, 0.3])
    plain = TaskSpaceController(P, Gains(), traj, u=2.2)
    vented = TaskSpaceController(P, Gains(), traj, u=2.2)
    vented.set_vent(2, bend_s=2.0, axial_s=1.0)
    tau0 = plain.torque(1.0, Q_REF, qd)
    assert np.all(np.abs(tau0[[2, 5]]) > 1e-3)  # something to vent
    # (t, fraction of the axial force, fraction of the moment)
    for t, fa, fb in [
        (1.0, 1, 1),
        (1.5, 1, 0.75),
        (2.0, 1, 0.5),
        (3.0, 1, 0),
        (3.5, 0.5, 0),
        (4, 0, 0),
        (9, 0, 0),
    ]:
        want = plain.torque(t, Q_REF, qd)
        got = vented.torque(t, Q_REF, qd)
        np.testing.assert_allclose(got[[0, 1, 3, 4]], want[[0, 1, 3, 4]], rtol=0, atol=1e-12)
        np.testing.assert_allclose(got[[2, 5]], [fa * tau0[2], fb * tau0[5]], rtol=0, atol=1e-12)
    vented.set_vent(None)
    np.testing.assert_allclose(vented.torque(10.0, Q_REF, qd), plain.torque(10.0, Q_REF, qd), atol=1e-12)
    # axial_after_s: the axial ramp starts that long after t0 (0: with the moment's)
    vented.set_vent(2, bend_s=2.0, axial_s=1.0, axial_after_s=0.0)
    tau0 = plain.torque(20.0, Q_REF, qd)
    for t, fa, fb in [(20.0, 1, 1), (20.5, 0.5, 0.75), (21.0, 0, 0.5), (22.0, 0, 0)]:
        got = vented.torque(t, Q_REF, qd)
        np.testing.assert_allclose(got[[2, 5]], [fa * tau0[2], fb * tau0[5]], rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    "section,kw,pattern",
    [
        (3, {}, "section"),
        (-1, {}, "section"),
        (True, {}, "section"),
        (1.5, {}, "section"),
        (0, {"bend_s": 0.0}, "bend_s"),
        (1, {"axial_s": np.nan}, "axial_s"),
        (2, {"bend_s": -1.0}, "bend_s"),
        (2, {"axial_after_s": -0.5}, "axial_after_s"),
        (2, {"axial_after_s": np.inf}, "axial_after_s"),
    ],
)
def test_vent_refuses_bad_arguments(section, kw, pattern):
    c = TaskSpaceController(P, Gains(), HoldPose((0.7, 0.1, 0.0)))
    with pytest.raises(ValueError, match=pattern):
        c.set_vent(section, **kw)


# ============================================================================ grip
def test_grip_ramps_the_sections_bending_force_to_its_motor_moment_and_holds_it():
    """set_grip(i, moment=m, ramp_s=T): the bending force goes linearly from the law's
    value at t0 to m s (s the section's length in the q it is called with: the motor's
    moment is then m, tau_k = m s) over T and stays; every other component is the law's.
    A vent set afterwards ramps from the held value to zero."""
    from octarm_mj.plant.mujoco.hardware import ctrl_from_tau

    traj = HoldPose(tuple(pose(Q_REF, 2.2) + np.array([0.01, -0.01, 0.05])))
    qd = np.array([0.01, -0.02, 0.03, 0.5, -0.4, 0.3])
    plain = TaskSpaceController(P, Gains(), traj, u=2.2)
    grip = TaskSpaceController(P, Gains(), traj, u=2.2)
    grip.set_grip(2, moment=-1.5, ramp_s=0.5)
    tau0 = plain.torque(1.0, Q_REF, qd)
    for t, f in [(1.0, 1.0), (1.25, 0.5), (1.5, 0.0), (7.0, 0.0)]:
        want = plain.torque(t, Q_REF, qd)
        got = grip.torque(t, Q_REF, qd)
        np.testing.assert_allclose(got[:5], want[:5], rtol=0, atol=1e-12)
        np.testing.assert_allclose(got[5], f * tau0[5] + (1 - f) * (-1.5 * Q_REF[2]), rtol=0, atol=1e-12)
    assert ctrl_from_tau(Q_REF, got)[5] == pytest.approx(-1.5, abs=1e-12)  # the motor's moment
    grip.set_vent(2, bend_s=1.0, axial_s=1.0)
    grip.torque(8.0, Q_REF, qd)
    np.testing.assert_allclose(grip.torque(8.5, Q_REF, qd)[5], 0.5 * (-1.5 * Q_REF[2]), atol=1e-12)


@pytest.mark.parametrize(
    ("kw", "pattern"),
    [
        ({"section": 3, "moment": 1.0}, "section must be 0, 1, 2"),
        ({"section": 2, "moment": np.nan}, "moment must be a finite number"),
        ({"section": 2, "moment": 1.0, "ramp_s": 0.0}, "ramp_s must be > 0"),
    ],
)
def test_grip_refuses_bad_arguments(kw, pattern):
    c = TaskSpaceController(P, Gains(), HoldPose((0.7, 0.1, 0.0)))
    with pytest.raises(ValueError, match=pattern):
        c.set_grip(**kw)


# ======================================================================= anti-windup
def _integral(anti_windup: bool) -> TaskIntegral:
    """K_I = 1000 1/s^3 under K_p = 400, K_v = 20 (the shift gain K_I / K_p = 2.5 1/s),
    shift limit 1 m (never reached here)."""
    return TaskIntegral(1000.0, 1.0, np.full(3, 400.0), np.full(3, 20.0), anti_windup=anti_windup)


@pytest.mark.parametrize("anti_windup", [False, True])
def test_integral_does_not_grow_while_the_motors_are_clipped(anti_windup):
    """Conditional integration, by hand: z = (0.01, -0.01, 0.02) after 10 ms of the error
    (1, -1, 2); then 10 ms of (1, 1, -1) with a motor clipped. With anti-windup the first
    component (same sign as its z: it would grow) is held, the second and third (opposite
    signs: they shrink) integrate; without it all three integrate. Unclipped again,
    every component integrates."""
    integ = _integral(anti_windup)
    integ.update(0.0, np.zeros(3))
    integ.update(0.01, np.array([1.0, -1.0, 2.0]))
    np.testing.assert_allclose(integ.z, [0.01, -0.01, 0.02], rtol=1e-12)
    integ.motors_clipped(True)
    assert integ.clipped
    integ.update(0.02, np.array([1.0, 1.0, -1.0]))
    want = [0.01, 0.0, 0.01] if anti_windup else [0.02, 0.0, 0.01]
    np.testing.assert_allclose(integ.z, want, rtol=1e-12, atol=1e-15)
    integ.motors_clipped(False)
    integ.update(0.03, np.array([1.0, 1.0, -1.0]))
    np.testing.assert_allclose(integ.z, np.add(want, [0.01, 0.01, -0.01]), rtol=1e-12, atol=1e-15)


def _saturating_mujoco_run(anti_windup: bool, *, compiled: bool):
    """A MuJoCo arm (N = 4) told to hold its tip 0.3 m away with K_p = 400: every motor
    command is far beyond its limit from the first step, and the integral (K_I = 1000)
    sees that error for 0.1 s. ``compiled``: the package's trajectory (the compiled
    stretches) or a Python one (the loop's own Python step)."""
    import mujoco

    from octarm_mj.plant.mujoco.hardware import qpos_from_q
    from octarm_mj.plant.mujoco.loop import run_mujoco
    from octarm_mj.plant.mujoco.mjcf import build_mjcf

    model = mujoco.MjModel.from_xml_string(build_mjcf(P, 4, "arm"))
    data = mujoco.MjData(model)
    data.qpos[:] = qpos_from_q(model, Q_REF, qpos=data.qpos)
    mujoco.mj_forward(model, data)
    far = HoldPose(tuple(np.asarray(pose(Q_REF, 3.0)) + np.array([-0.3, 0.3, 0.0])))
    traj = far if compiled else (lambda t: far(t))
    ctrl = TaskSpaceController(P, Gains(kp=(400.0,) * 3, kv=(20.0,) * 3, kn=(10.0,) * 6), traj)
    ctrl.set_integral(1000.0, limit=1.0, anti_windup=anti_windup)
    log = run_mujoco(model, data, ctrl, duration=0.1, snr_db=None, seed=0)
    lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    return ctrl.integral, log, lo, hi


def test_mujoco_loop_tells_the_integral_when_a_motor_is_clipped():
    """The loop reports each step's clip to the integral, in the compiled stretches and
    in its Python step alike (the same z from both, to round-off): the flag after the
    last step says whether its command sat at a motor's limit, and with anti-windup the
    position components of z (the far set point's error, clipped almost throughout)
    gather under a fifth of what they gather without it."""
    runs = {c: _saturating_mujoco_run(True, compiled=c) for c in (True, False)}
    for integ, log, lo, hi in runs.values():
        last = log.ctrl[-1]
        assert integ.clipped == bool(np.any(np.isclose(last, lo) | np.isclose(last, hi)))
        assert integ.clipped  # (this run ends clipped)
    np.testing.assert_allclose(runs[True][0].z, runs[False][0].z, rtol=1e-9, atol=1e-12)
    free = _saturating_mujoco_run(False, compiled=True)[0]
    z = runs[True][0].z
    assert np.all(np.abs(z[:2]) < 0.2 * np.abs(free.z[:2])), (z, free.z)
