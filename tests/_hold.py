"""The hold task shared by the observer and adaptation tests (analytic plant).

The true arm ``P`` starts at rest at ``Q0`` (all sections bent) and the controller holds
the tip at ``X_GOAL``, 2.8 cm away, with a posture sub-task toward ``Q0``. The README's
Robustness figures on the analytic plant are measured on this task (default gains, unit
posture gain, 60 dB, 5 s; tests/control/test_observer.py).
"""

from __future__ import annotations

import numpy as np

from octarm_mj import ArmParams, Gains, HoldPose, TaskSpaceController, WeightedSubtask, simulate
from octarm_mj.model.kinematics import pose

P = ArmParams()
Q0 = np.array([0.30, 0.28, 0.26, 1.0, 1.0, 0.5])
X_GOAL = tuple(pose(Q0, 3.0) + np.array([0.02, 0.02, 0.0]))


def hold(model: ArmParams, *, posture_gain: float, duration: float, snr_db: float | None = None, **kw):
    """Run the hold task with the controller's ``model``; returns (log, controller).

    ``kw`` goes to :class:`TaskSpaceController` (``observer=``, ``adaptation=``).
    """
    c = TaskSpaceController(
        model, Gains(), HoldPose(X_GOAL), WeightedSubtask(None, 3.0, Q0, gain=posture_gain), **kw
    )
    return simulate(P, c, Q0, duration=duration, snr_db=snr_db, seed=0), c
