"""The arm model's interface (:mod:`octarm_mj.model.arm`): the planar arm's dimensions and
layout, and its entry points against the kinematics they wrap."""

import numpy as np
import pytest

from octarm_mj.model.arm import task_point, task_pose
from octarm_mj.model.dims import PLANAR, ArmDims
from octarm_mj.model.kinematics import pose, pose_jacobian
from octarm_mj.model.params import ArmParams


def test_the_planar_arm_dims():
    assert ArmParams().dims is PLANAR
    assert (PLANAR.sections, PLANAR.n_q, PLANAR.n_task) == (3, 6, 3)
    assert PLANAR.axial_index.tolist() == [0, 1, 2] and PLANAR.bending == ((3,), (4,), (5,))


@pytest.mark.parametrize(
    "kw",
    [
        dict(n_task=7),
        dict(axial=(0, 1)),
        dict(axial=(3, 4, 5), bending=((0,), (1,), (2,))),  # the lengths must come first
        dict(bending=((3,), (4,), (4,))),
        dict(task_names=("X", "Z")),
    ],
)
def test_arm_dims_validation(kw):
    base = dict(
        sections=3, n_q=6, n_task=3, axial=(0, 1, 2), bending=((3,), (4,), (5,)), task_names=("X", "Z", "psi")
    )
    with pytest.raises(ValueError):
        ArmDims(**{**base, **kw})


def test_task_point_is_the_kinematics_pose_jacobian_and_rates():
    rng = np.random.default_rng(2)
    q = np.r_[rng.uniform(0.22, 0.36, 3), rng.uniform(-6, 6, 3)]
    qd = rng.standard_normal(6)
    for u in (0.4, 1.5, 3.0):
        kin = np.empty((8, 6))
        sec, f = min(int(u), 2), u - min(int(u), 2)
        task_point(q, qd, sec, f, kin)
        x, xv, J, Jd = kin[0, :3], kin[1, :3], kin[2:5], kin[5:8]
        assert not kin[:2, 3:].any()  # the rest of rows 0-1 is zero
        x0, xv0, J0, Jd0 = pose_jacobian(q, qd, u)
        assert np.array_equal(x, x0) and np.array_equal(xv, xv0)
        assert np.array_equal(J, J0) and np.array_equal(Jd, Jd0)
        np.testing.assert_allclose(xv, J @ qd, rtol=1e-12, atol=1e-14)  # the rate is J qd
        assert np.array_equal(task_pose(q, u), pose(q, u))
    with pytest.raises(ValueError, match="s2"):
        task_pose(np.array([0.3, -0.1, 0.3, 0, 0, 0]), 3.0)
