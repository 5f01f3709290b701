"""The grasp's hold test: pushes on the cylinder, and the same pushes without the arm.

After the wrap, a horizontal force of ``HOLD_FORCE_FACTOR`` x mu m g (mu the table's
friction, m the cylinder's mass; the table alone resists at most mu m g) pushes the
cylinder for ``PUSH_S`` in each of 8 directions, ``SETTLE_S`` apart. The arm itself must
supply at least the excess, (``HOLD_FORCE_FACTOR`` - 1) mu m g. :func:`slide_without_arm`
shows that the same push slides a free cylinder away.

Then the *grip test* measures how strong the grip is: in each of the 8 directions a push
ramps from the table's friction limit upward at ``RAMP_RATE``; the largest net force
(beyond the friction limit) reached before the cylinder has moved ``GRIP_SLIP_M`` from
where that ramp began is the grip in that direction (``GRIP_MAX_NET`` if it never
slips: a lower bound). The push is released and the cylinder settles
``GRIP_SETTLE_S`` before the next direction.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from numba import njit

from octarm_mj.plant.mujoco.hardware import arm_index
from octarm_mj.plant.mujoco.mjcf import Cylinder

__all__ = [
    "HOLD_FORCE_FACTOR",
    "N_PUSHES",
    "PUSH_S",
    "SETTLE_S",
    "hold_duration",
    "hold_force",
    "planar_distance",
    "planar_distance_xy",
    "push",
    "slide_without_arm",
    "GRIP_SETTLE_S",
    "GripTest",
]

HOLD_FORCE_FACTOR = 1.25
PUSH_S = 0.6  # [s] push duration per direction
SETTLE_S = 0.3  # [s] pause between pushes
N_PUSHES = 8
G = 9.81  # [m/s^2]
RAMP_RATE = 5.0  # [N/s] growth of the grip test's net push
GRIP_MAX_NET = 3.0  # [N] the grip test's largest net push (a grip this strong is reported as >=)
GRIP_SETTLE_S = 0.5  # [s] release between the grip test's ramps (the wrap's rebound settles)
GRIP_SLIP_M = 0.01  # [m] a direction's grip is the net force at which the cylinder has moved this far


@njit(cache=True)
def planar_distance_xy(ax, ay, bx, by):  # pragma: no cover - compiled
    """|(ax, ay) - (bx, by)| [m] as sqrt(dx^2 + dy^2), in this order (the grasp's hook
    and its compiled counterpart compute every distance with it)."""
    dx, dy = ax - bx, ay - by
    return math.sqrt(dx * dx + dy * dy)


def planar_distance(a: np.ndarray, b: np.ndarray) -> float:
    """|a - b| of two in-plane points (2,) [m] (:func:`planar_distance_xy`)."""
    return float(planar_distance_xy(float(a[0]), float(a[1]), float(b[0]), float(b[1])))


def hold_force(cyl: Cylinder) -> float:
    """The push [N]: HOLD_FORCE_FACTOR x the table's friction limit mu m g."""
    return HOLD_FORCE_FACTOR * cyl.friction * cyl.mass * G


def hold_duration() -> float:
    """Length [s] of the whole hold test."""
    return N_PUSHES * (PUSH_S + SETTLE_S)


def push(t_in: float, force: float) -> np.ndarray | None:
    """The in-plane force (2,) [N] at time ``t_in`` [s] into the test, zeros between pushes,
    None once the test is over. Push k points at k x 45 deg."""
    k = int(t_in // (PUSH_S + SETTLE_S))
    if k >= N_PUSHES:
        return None
    if t_in - k * (PUSH_S + SETTLE_S) >= PUSH_S:
        return np.zeros(2)
    a = k * math.pi / 4
    return force * np.array([math.cos(a), math.sin(a)])


def slide_without_arm(xml: str, force: float, *, duration: float = PUSH_S) -> float:
    """Displacement [m] of the cylinder pushed along +x by ``force`` [N] for ``duration``
    [s] with the arm's collisions off (the table's friction alone resists)."""
    model = mujoco.MjModel.from_xml_string(xml)
    ix = arm_index(model)
    model.geom_contype[ix.arm_geoms] = 0
    model.geom_conaffinity[ix.arm_geoms] = 0
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_forward(model, data)
    b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "cylinder")
    p0 = data.xpos[b][:2].copy()
    while data.time < duration:
        data.xfrc_applied[b, :2] = (force, 0.0)
        mujoco.mj_step(model, data)
    return float(np.linalg.norm(data.xpos[b][:2] - p0))


class GripTest:
    """The grip test's schedule and record: call :meth:`step` once per control step.

    Attributes:
        grip_net_N: (8,) largest net force [N] held within ``GRIP_SLIP_M`` per direction
            (k x 45 deg), NaN until measured. capped: (8,) bool, True where the ramp
            reached ``GRIP_MAX_NET`` without a slip (the grip is at least that).
    """

    def __init__(self, friction_limit: float) -> None:
        self.friction_limit = friction_limit
        self.grip_net_N = np.full(N_PUSHES, np.nan)
        self.capped = np.zeros(N_PUSHES, dtype=bool)
        self.k = 0
        self._t0: float | None = None
        self._ref: np.ndarray | None = None
        self._settle_until: float | None = None

    @property
    def done(self) -> bool:
        return self.k >= N_PUSHES

    def step(self, t: float, center: np.ndarray) -> np.ndarray:
        """The in-plane push (2,) [N] at time ``t`` [s] for cylinder centre ``center`` (2,)."""
        if self.done:
            return np.zeros(2)
        if self._settle_until is not None:
            if t < self._settle_until:
                return np.zeros(2)
            self._settle_until = None
        if self._t0 is None:
            self._t0, self._ref = t, center.copy()
        assert self._ref is not None
        net = RAMP_RATE * (t - self._t0)
        slipped = planar_distance(center, self._ref) > GRIP_SLIP_M
        if slipped or net >= GRIP_MAX_NET:
            self.grip_net_N[self.k] = min(net, GRIP_MAX_NET)
            self.capped[self.k] = not slipped
            self.k += 1
            self._t0 = None
            self._settle_until = t + GRIP_SETTLE_S
            return np.zeros(2)
        a = self.k * math.pi / 4
        return (self.friction_limit + net) * np.array([math.cos(a), math.sin(a)])
