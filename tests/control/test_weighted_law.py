"""The law of eqs. (9)-(11) with the W-weighted right inverse in place of eq. (27)'s J+.

``TaskSpaceController.set_task_weights(W)`` replaces J+ = J^T (J J^T)^-1 by
J_W^# = W^-1 J^T (J W^-1 J^T)^-1 in the task term, the projector and phi_N. Checked here
against numpy's closed forms, finite differences, and the closed loop's two properties
(Theorem 1's task error ODE and Theorem 2's exponential decay of e_N, now in the W-norm),
and that unit weights give the default (Euclidean) torque bit for bit and None restores it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from octarm_mj.control.controller import Gains, TaskSpaceController
from octarm_mj.control.law import pinv_terms
from octarm_mj.control.subtasks import CurlSubtask, TimeSubtask, WeightedSubtask
from octarm_mj.control.trajectory import HoldPose
from octarm_mj.model.dynamics import forward_dynamics
from octarm_mj.model.kinematics import jacobian, jacobian_dot, pose, pose_jacobian
from octarm_mj.model.params import ArmParams
from octarm_mj.plant.analytic import simulate

P = ArmParams()
SIG0, LAM = 0.02, 0.05
W = np.array([100.0, 100.0, 100.0, 1.0, 1.0, 1.0])  # the grasp's wrap weights
Q_REF = np.array([0.2772, 0.2428, 0.2422, 0.9421, -0.1067, -0.9712])
DT = 1e-3


def _rng_q(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    q = Q_REF + rng.normal(0.0, [0.02, 0.02, 0.02, 1.0, 1.0, 1.0])
    qd = rng.normal(0.0, [0.02, 0.02, 0.02, 1.0, 1.0, 1.0])
    return q, qd


def _weighted_pinv(J: np.ndarray, w: np.ndarray) -> np.ndarray:
    wi = np.diag(1.0 / w)
    return wi @ J.T @ np.linalg.inv(J @ wi @ J.T)


@pytest.mark.parametrize("u", [3.0, 2.5, 2.1])
def test_the_weighted_inverse_and_its_rate_are_the_closed_forms(u):
    rng = np.random.default_rng(5 + int(10 * u))
    for _ in range(10):
        q, qd = _rng_q(rng)
        J, Jd = jacobian(q, u), jacobian_dot(q, qd, u)
        Jp, Jpd, smin, lam2 = pinv_terms(J, Jd, SIG0, LAM, 1.0 / W)
        assert lam2 == 0.0 and smin > SIG0
        ref = _weighted_pinv(J, W)
        # J_W^# has entries up to ~1/sigma^2 of J W^-1 J^T (< 1e3 here): round-off < 1e-12
        # relative; 1e-10 leaves margin.
        assert np.abs(Jp - ref).max() < 1e-10 * np.abs(ref).max()
        assert np.abs(J @ Jp - np.eye(3)).max() < 1e-10
        Pw = np.eye(6) - Jp @ J
        assert np.abs(Pw @ Pw - Pw).max() < 1e-10
        assert np.abs(J @ Pw).max() < 1e-10 * np.abs(J).max()
        assert np.abs(Pw @ Jp).max() < 1e-10 * np.abs(Jp).max()
        # P_W is the W-orthogonal projector onto the null space: W P_W is symmetric.
        WP = W[:, None] * Pw
        assert np.abs(WP - WP.T).max() < 1e-10 * np.abs(WP).max()
        # The rate against a 4th-order central difference along q + s qd (h = 1e-4: both
        # truncation and round-off below 1e-9 relative; 1e-7 as for J+).
        h = 1e-4

        def jw(s, q=q, qd=qd):
            return _weighted_pinv(jacobian(q + s * qd, u), W)

        fd = (-jw(2 * h) + 8 * jw(h) - 8 * jw(-h) + jw(-2 * h)) / (12 * h)
        assert np.abs(Jpd - fd).max() < 1e-7 * np.abs(fd).max()
        # The identity behind P phi_N = phi_N holds for any right inverse:
        # J (J_W^# Jdot J_W^# + d/dt J_W^#) = 0.
        lhs = Jp @ Jd @ Jp + Jpd
        assert np.abs(J @ lhs).max() < 1e-9 * np.abs(lhs).max()


@pytest.mark.parametrize("u", [3.0, 2.5])
def test_the_weighted_closed_loop_decomposes_as_eqs_12_to_16(u):
    """J qdd + Jdot qd = xdd_d + Kv de + Kp e, and P_W qdd = phi_N of eq. (11) written
    with J_W^#, computed here with numpy."""
    rng = np.random.default_rng(41 + int(10 * u))
    for _ in range(8):
        q, qd = _rng_q(rng)
        kp, kv, kn = rng.uniform(10, 300, 3), rng.uniform(0, 40, 3), rng.uniform(0.5, 10, 6)
        xd = pose(q, u) + rng.normal(0, [0.02, 0.02, 0.1])
        vd, ad = rng.normal(0, [0.05, 0.05, 0.3]), rng.normal(0, [0.2, 0.2, 1.0])
        g = rng.normal(0, [0.02, 0.02, 0.02, 1.0, 1.0, 1.0])
        gd = rng.normal(0, [0.5, 0.5, 0.5, 20, 20, 20])
        gains = Gains(kp=tuple(kp), kv=tuple(kv), kn=tuple(kn))
        sub = TimeSubtask(lambda t, g=g: g, lambda t, gd=gd: gd)
        ctrl = TaskSpaceController(P, gains, lambda t, x=(xd, vd, ad): x, sub, u=u)
        ctrl.set_task_weights(W)
        tau = ctrl.torque(0.2, q, qd)
        qdd = forward_dynamics(P, q, qd, tau)
        x, xv, J, Jd = pose_jacobian(q, qd, u)
        rhs = ad + kv * (vd - xv) + kp * (xd - x)
        scale = max(np.abs(rhs).max(), np.abs(Jd @ qd).max())
        # Round-off through M (cond ~1e5) twice, as for the Euclidean law: 1e-9.
        assert np.abs(J @ qdd + Jd @ qd - rhs).max() < 1e-9 * scale
        Jw = _weighted_pinv(J, W)
        Pw = np.eye(6) - Jw @ J
        eN = Pw @ (g - qd)
        Jwd = (  # d/dt J_W^# in closed form
            np.diag(1.0 / W) @ Jd.T - Jw @ (Jd @ np.diag(1.0 / W) @ J.T + J @ np.diag(1.0 / W) @ Jd.T)
        ) @ np.linalg.inv(J @ np.diag(1.0 / W) @ J.T)
        phiN = Pw @ (gd + kn * eN) - (Jw @ Jd @ Jw + Jwd) @ (J @ (g - qd))
        ref = Jw @ (rhs - Jd @ qd) + phiN
        assert np.abs(qdd - ref).max() < 1e-9 * np.abs(ref).max()
        assert np.allclose(ctrl.state.e_N, eN, atol=1e-10 * np.abs(g - qd).max())


@pytest.mark.episode
@pytest.mark.parametrize("u,kn,sub_name", [(3.0, 1.0, "curl"), (2.5, 5.0, "weighted")])
def test_theorem2_holds_in_the_w_norm(u, kn, sub_name):
    """With K_N = kn I, de_N/dt = -kn e_N - J_W^# Jdot e_N, and e_N^T W J_W^# = (J e_N)^T
    (J W^-1 J^T)^-1 = 0, so |e_N|_W = sqrt(e_N^T W e_N) decays exactly as exp(-kn t)."""
    q0 = Q_REF + np.array([0.0, 0.0, 0.0, 0.1, -0.1, 0.15])
    qd0 = np.array([0.005, -0.005, 0.0025, 0.3, -0.3, 0.6])
    traj = HoldPose(tuple(pose(q0, u)))
    if sub_name == "curl":
        sub = CurlSubtask(u, (0, 0, 0, 0, 0, 1.0), q0[5] + 1.0, gain=1.0, max_rate=2.0, fixed=(2,))
    else:
        sub = WeightedSubtask(traj, u, Q_REF, gain=1.0)
    gains = Gains(kp=(150.0,) * 3, kv=(2 * math.sqrt(150.0),) * 3, kn=(kn,) * 6)
    ctrl = TaskSpaceController(P, gains, traj, sub, u=u)
    ctrl.set_task_weights(W)
    log = simulate(P, ctrl, q0, qd0, duration=1.0, dt=DT, continuous=True)
    assert log.status == "ok", log.message
    assert not log.singular.any()
    n = np.sqrt(np.einsum("ti,i,ti->t", log.e_N, W, log.e_N))
    assert n[0] > 0.3
    # RK4's error at dt = 1 ms, as for the Euclidean law (measured there 2.5e-11).
    assert np.abs(n / (n[0] * np.exp(-kn * log.t)) - 1.0).max() < 2.5e-10
    # ... and the Euclidean norm does not decay exactly (measured deviations 3e-5 and up,
    # over 100x the bound above): the weights really act.
    e = np.linalg.norm(log.e_N, axis=1)
    assert np.abs(e / (e[0] * np.exp(-kn * log.t)) - 1.0).max() > 1e-6


def test_unit_weights_give_the_default_torque_and_none_restores_it():
    rng = np.random.default_rng(9)
    q, qd = _rng_q(rng)
    traj = HoldPose(tuple(pose(q, 2.5) + [0.01, -0.01, 0.05]))

    def make():
        sub = CurlSubtask(2.5, (0, 0, 0, 0, 0, 1.0), 5.0, fixed=(2,))
        return TaskSpaceController(P, Gains(), traj, sub, u=2.5)

    ref = make().torque(0.0, q, qd)
    c = make()
    c.set_task_weights((1.0,) * 6)
    assert np.array_equal(c.task_weights, np.ones(6))
    np.testing.assert_array_equal(c.torque(0.0, q, qd), ref)
    c = make()
    c.set_task_weights(W)
    assert np.array_equal(c.task_weights, W)
    c.set_task_weights((49.0,) * 3 + (1.0,) * 3)
    assert c.task_weights[0] == 49.0  # returned as given, not as 1 / (1 / w)
    c.set_task_weights(W)
    tau_w = c.torque(0.0, q, qd)
    assert np.abs(tau_w - ref).max() > 1e-3 * np.abs(ref).max()  # the weights change the law
    c.set_task_weights(None)
    np.testing.assert_array_equal(c.torque(0.0, q, qd), ref)  # and None restores it


@pytest.mark.parametrize(
    "weights,pattern",
    [
        ((1.0, 1.0, 1.0, 1.0, 1.0, 0.0), "task weights must be > 0"),
        ((1.0, 1.0, -1.0, 1.0, 1.0, 1.0), "task weights must be > 0"),
        ((1.0, 1.0, 1.0), "task weights"),
        ((1.0, 1.0, 1.0, 1.0, 1.0, math.nan), "task weights"),
    ],
)
def test_bad_task_weights_are_refused(weights, pattern):
    c = TaskSpaceController(P, Gains(), HoldPose((0.5, 0.0, 0.0)))
    with pytest.raises(ValueError, match=pattern):
        c.set_task_weights(weights)
    assert c.task_weights is None
