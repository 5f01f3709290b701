"""The wrap on the analytic model: the motion the grasp's curl sub-task asks for.

During a wrap the controller holds the pose of the contact point u_c (its task point) and
curls the tip section in the null space (:class:`~octarm_mj.control.subtasks.CurlSubtask`, driven
coordinate k3, ``CURL_FIXED`` held, the others moved by the ``CURL_WEIGHTS``-weighted
minimum-norm amount that keeps u_c's pose). Where nothing blocks it, the arm follows the
integral curve of that direction field; :func:`wrap_path` integrates it, so the planner
can check a wrap against the arm's limits before anything is simulated.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from octarm_mj.control.subtasks import CurlSubtask

__all__ = ["CURL_FIXED", "CURL_WEIGHTS", "WRAP_STEP", "wrap_path"]

# s3 held; the other coordinates weighted so that a 1 cm length change costs as much as a
# 0.1 1/m curvature change.
CURL_FIXED = (2,)
CURL_WEIGHTS = (100.0, 100.0, 100.0, 1.0, 1.0, 1.0)
WRAP_STEP = 0.5  # [1/m] largest step in k3 of the integration


def wrap_path(q_touch: Any, u: float, k_end: float, *, step: float = WRAP_STEP) -> np.ndarray:
    """The model's wrap from ``q_touch`` (6,): k3 moved to ``k_end`` [1/m] along the curl's
    null-space direction (:meth:`~octarm_mj.control.subtasks.CurlSubtask.direction` with the
    wrap's ``CURL_FIXED`` and ``CURL_WEIGHTS``: the pose of material point ``u`` and s3
    held), integrated in k3 by classical Runge-Kutta with steps of at most ``step``.

    This is the motion the wrap's sub-task asks for where nothing blocks the curl.
    Returns the configurations (n + 1, 6) [m, 1/m], q_touch first. It is kinematics
    only (the same for every arm's parameters).
    """
    drive = np.zeros(6)
    drive[5] = 1.0
    curl = CurlSubtask(u, drive, 0.0, fixed=CURL_FIXED, weights=CURL_WEIGHTS)
    zero = np.zeros(6)

    def f(q: np.ndarray) -> np.ndarray:
        return curl.direction(q, zero)[0]

    q = np.array(q_touch, float)
    n = max(1, math.ceil(abs(k_end - q[5]) / step))
    h = (k_end - q[5]) / n
    out = [q.copy()]
    for _ in range(n):
        a = f(q)
        b = f(q + 0.5 * h * a)
        c = f(q + 0.5 * h * b)
        d = f(q + h * c)
        q = q + h / 6.0 * (a + 2.0 * b + 2.0 * c + d)
        out.append(q.copy())
    return np.array(out)
