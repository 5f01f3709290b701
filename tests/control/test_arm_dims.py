"""The control layer takes the arm's dimensions from the arm model: its kernels on the
shapes of another arm (a 9-coordinate, 6-task arm such as the spatial OctArm), checked
against numpy, and a planar controller refusing parts built for other dimensions."""

import numpy as np
import pytest

from octarm_mj.control.controller import TaskSpaceController
from octarm_mj.control.gains import Gains
from octarm_mj.control.integral import TaskIntegral
from octarm_mj.control.law import info_slots, pinv_terms, slots_of
from octarm_mj.control.observer import MomentumObserver, ObserverGains, observer_slots
from octarm_mj.control.subtasks import PostureSubtask
from octarm_mj.control.trajectory import HoldPose, MinJerk
from octarm_mj.control.vent import SectionVent
from octarm_mj.model.dims import PLANAR, ArmDims
from octarm_mj.model.params import ArmParams

SPATIAL = ArmDims(
    sections=3, n_q=9, n_task=6, axial=(0, 1, 2), bending=((3, 6), (4, 7), (5, 8)),
    task_names=("X", "Y", "Z", "rx", "ry", "rz"),
)  # fmt: skip


def test_the_planar_layouts_are_the_planar_arms():
    s = slots_of(3, 6)
    assert (s.x, s.xdot, s.e, s.en, s.sigma, s.lambda2, s.qdd, s.size) == (0, 3, 6, 9, 15, 16, 17, 23)
    assert observer_slots(6)[-1] == 39 and info_slots(6, 9)[-1] == 3 * 6 + 2 * 9 + 2


def test_pinv_terms_on_a_6x9_jacobian_is_the_pseudo_inverse_and_its_rate():
    # The right inverse and its rate for m = 6, n = 9 (the general LU and Jacobi paths)
    # against numpy's pinv and a central difference of it along J(t) = J + t Jd.
    rng = np.random.default_rng(3)
    J, Jd = rng.standard_normal((2, 6, 9))
    Jp, Jpd, smin, lam2 = pinv_terms(J, Jd, 0.02, 0.05, np.ones(9))
    assert lam2 == 0.0
    np.testing.assert_allclose(Jp, np.linalg.pinv(J), rtol=0, atol=1e-12)
    h = 1e-6
    fd = (np.linalg.pinv(J + h * Jd) - np.linalg.pinv(J - h * Jd)) / (2 * h)
    np.testing.assert_allclose(Jpd, fd, rtol=0, atol=1e-7)  # central difference: O(h^2) + rounding/h
    np.testing.assert_allclose(smin, np.linalg.svd(J, compute_uv=False).min(), rtol=1e-12)


def test_the_observer_and_integral_size_themselves_from_the_arm():
    ob = MomentumObserver(ObserverGains(30.0, 0.5), SPATIAL)
    assert ob.state.shape == (observer_slots(9)[-1],)
    floor = ob.params[9:18]
    assert np.array_equal(floor, [2.0] * 3 + [0.02] * 6)  # lengths first, then the curvatures
    rng = np.random.default_rng(1)
    d = ob.update(0.0, *rng.standard_normal((2, 9)), np.ones(9))
    d = ob.update(1e-3, *rng.standard_normal((2, 9)), np.ones(9))
    assert d.shape == (9,) and np.all(np.isfinite(d))
    integ = TaskIntegral(1.0, 0.01, np.full(6, 100.0), np.full(6, 20.0))
    integ.update(0.0, np.ones(6))
    integ.update(0.5, np.ones(6))
    np.testing.assert_array_equal(integ.z, np.full(6, 0.5))


def test_a_vent_ramps_every_bending_coordinate_of_its_section():
    v = SectionVent(1, bend_s=1.0, axial_s=1.0, dims=SPATIAL)
    tau = np.arange(1.0, 10.0)
    v.apply(0.0, np.ones(9), tau)
    v.apply(0.5, np.ones(9), tau)
    np.testing.assert_array_equal(tau[[4, 7]], [0.5 * 5.0, 0.5 * 8.0])  # bending ramps halfway
    assert tau[1] == 2.0  # the axial force is held until the moments are off


def test_trajectories_take_their_length_from_their_pose():
    x, v, a = MinJerk((0.0,) * 6, (1.0,) * 6, 0.0, 2.0)(1.0)
    np.testing.assert_allclose(x, 0.5)
    assert HoldPose((1.0, 2.0))(0.0)[0].tolist() == [1.0, 2.0]


@pytest.mark.parametrize(
    "make",
    [
        lambda p: TaskSpaceController(p, Gains(kn=(10.0,) * 9), HoldPose((0.7, 0.1, 0.0))),
        lambda p: TaskSpaceController(p, Gains(), HoldPose((0.7, 0.1))),
        lambda p: TaskSpaceController(p, Gains(), HoldPose((0.7, 0.1, 0.0)), PostureSubtask((0.3,) * 5, 1.0)),
        lambda p: TaskSpaceController(
            p, Gains(), HoldPose((0.7, 0.1, 0.0)), observer=ObserverGains((1.0, 2.0))
        ),
    ],
)
def test_a_planar_controller_refuses_parts_built_for_other_dimensions(make):
    with pytest.raises(ValueError, match="arm has|joint coordinates"):
        make(ArmParams()).torque(0.0, ArmParams().q_rest, np.zeros(PLANAR.n_q))
