"""The arm model as the layers above see it: its dimensions, the layout of q, and the
compiled entry points of its kinematics and dynamics.

The controller, the loop and the scenarios size every array from an :class:`ArmDims`
(``ArmParams.dims``) or from the shapes of the arrays they are given, and reach the
model's kinematics and dynamics only through :func:`task_point`, :func:`model_terms`
and :func:`stiffness_regressor`,
whose arguments and results are shaped by (n, m): q and qd (n,), M and V (n, n), and one
point's kinematics as a (2 + 2 m, n) record (:func:`task_point`: the pose x (m,) and its
rate in rows 0 and 1, the task Jacobian J (m, n) and its rate below). The planar
three-section arm is the one arm model here: n = 6 (q = [s1, s2, s3, k1, k2, k3]),
m = 3 (x = [X, Z, psi]). A second arm (the spatial OctArm: each section extending and
bending about two axes, n = 9, m = 6) would bring its own parameters, kinematics and
dynamics in this subpackage, an :class:`ArmDims` of its own, and a branch of these entry
points on its parameters.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from octarm_mj.model.dims import PLANAR, ArmDims
from octarm_mj.model.dynamics import model_terms, stiffness_regressor
from octarm_mj.model.kinematics import point_kin, split_u
from octarm_mj.util.validation import check_q

__all__ = ["ArmDims", "PLANAR", "model_terms", "stiffness_regressor", "task_point", "task_pose"]


@njit(cache=True)
def task_point(q, qd, sec, f, kin):  # pragma: no cover - compiled
    """The kinematics of the material point at fraction f in [0, 1] of section ``sec``,
    for the configuration q (n,) and its rate qd (n,), into ``kin`` (2 + 2 m, n): row 0
    the pose x (m,) [m, m, rad], row 1 its rate (m,) (the rest of rows 0-1 zero), rows
    2 .. 2 + m the Jacobian J (m, n), the last m rows its rate Jd (eqs. (1)-(3) for the
    planar arm). Views of ``kin`` are the caller's x, xdot, J and Jd."""
    point_kin(q, qd, sec, f, kin)


def task_pose(q: np.ndarray, u: float, dims: ArmDims = PLANAR) -> np.ndarray:
    """The pose (m,) of material coordinate u (section index plus fraction) at the
    configuration q (n,), through :func:`task_point`."""
    sec, f = split_u(float(u))
    n, m = dims.n_q, dims.n_task
    qv = check_q(q, n=n, nsec=dims.sections)
    kin = np.empty((2 + 2 * m, n))
    task_point(qv, np.zeros(n), sec, f, kin)
    return kin[0, :m].copy()
