"""The limit sub-task (joint-limit avoidance in the null space, a use of g(t) in eq. (9)):
its value and derivative, its compiled part, and on the analytic plant a null-space drift
that would cross a limit kept inside it with the task's error unchanged."""

from __future__ import annotations

import numpy as np
import pytest

from octarm_mj.control.controller import Gains, TaskSpaceController
from octarm_mj.control.subtasks import LimitSubtask, PostureSubtask, SumSubtask
from octarm_mj.control.trajectory import HoldPose
from octarm_mj.model.kinematics import pose
from octarm_mj.model.params import ArmParams
from octarm_mj.plant.analytic import simulate

P = ArmParams()
Q0 = np.array([0.30, 0.28, 0.26, 1.0, 0.5, -0.3])


def test_it_pushes_back_only_beyond_its_thresholds_with_the_exact_derivative():
    sub = LimitSubtask.of(P, band=0.1, gain=5.0)
    lo, hi = np.asarray(P.q_lower()), np.asarray(P.q_upper())
    np.testing.assert_allclose(sub.upper, hi - 0.1 * (hi - lo), rtol=1e-15)
    qd = np.array([0.01, -0.02, 0.03, 0.5, -0.4, 0.3])
    g, gd = sub(0.0, Q0, qd)  # mid-range: nothing to do
    assert np.all(g == 0.0) and np.all(gd == 0.0)
    q = Q0.copy()
    q[0] = sub.upper[0] + 0.01  # s1 past its upper threshold
    q[4] = sub.lower[4] - 0.2  # k2 past its lower one
    g, gd = sub(0.0, q, qd)
    np.testing.assert_allclose(g, [-0.05, 0, 0, 0, 1.0, 0], atol=1e-12)
    np.testing.assert_allclose(gd, [-5.0 * qd[0], 0, 0, 0, -5.0 * qd[4], 0], atol=1e-12)
    # the derivative along the motion, by central differences (g is piecewise linear in q)
    h = 1e-6
    fd = (sub(0.0, q + h * qd, qd)[0] - sub(0.0, q - h * qd, qd)[0]) / (2 * h)
    np.testing.assert_allclose(gd, fd, rtol=1e-7, atol=1e-9)
    clipped = LimitSubtask.of(P, gain=5.0, max_rate=0.5)
    g, gd = clipped(0.0, q, qd)
    assert g[4] == 0.5 and gd[4] == 0.0 and g[0] == pytest.approx(-0.05)


@pytest.mark.parametrize(
    "kw",
    [
        {"lower": (0.0,) * 6, "upper": (0.0,) * 6},
        {"lower": (0.0,) * 6, "upper": (1.0,) * 6, "gain": -1.0},
        {"lower": (0.0,) * 6, "upper": (1.0,) * 6, "max_rate": 0.0},
        {"lower": (0.0,) * 6, "upper": (1.0,) * 5},
    ],
)
def test_it_refuses_bad_arguments(kw):
    with pytest.raises(ValueError):
        LimitSubtask(**kw)
    with pytest.raises(ValueError, match="band"):
        LimitSubtask.of(P, band=0.5)


def _held_tip(subtask, duration=4.0):
    """The tip held where it starts (the task is feasible throughout) on the analytic
    plant, with ``subtask`` in the null space: the log."""
    traj = HoldPose(tuple(pose(Q0, 3.0)))
    ctrl = TaskSpaceController(P, Gains.critically_damped(), traj, subtask, u=3.0)
    return simulate(P, ctrl, Q0, duration=duration), ctrl


def test_it_keeps_a_null_space_drift_inside_the_limits_with_the_task_unchanged():
    # A posture drive toward s1 = 0.46 m, past its 0.40 m limit, while the tip holds its
    # pose: on the analytic plant (no limits of its own) s1 crosses the limit (measured
    # 0.450 m); with the limit sub-task summed it stops inside (K_g (0.46 - s1) = K_l (s1 -
    # a) at s1 = 0.389 m, a = 0.382 m; measured 0.388 m), and the tip's error is as small
    # as without it (0.20 mm at most in both).
    drive = PostureSubtask((0.46, *Q0[1:]), (2.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    free, _ = _held_tip(drive)
    both, ctrl = _held_tip(SumSubtask(drive, LimitSubtask.of(P, band=0.1, gain=20.0)))
    assert ctrl.compiled_plan() is not None  # the sum runs in the compiled step
    assert free.q[:, 0].max() > P.max_length[0] + 0.01
    assert both.q[:, 0].max() <= P.max_length[0]
    assert both.q[-1, 0] == pytest.approx(0.389, abs=0.003)
    err = [np.linalg.norm(log.e[:, :2], axis=1) for log in (free, both)]
    assert err[1].max() < 1e-3 and err[1].max() <= 1.5 * err[0].max() + 1e-5
