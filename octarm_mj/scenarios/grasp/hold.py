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
    "push_xy",
    "slide_without_arm",
    "GRIP_SETTLE_S",
    "GRIP_SIZE",
    "GripTest",
    "grip_state",
    "grip_step",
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


@njit(cache=True)
def push_xy(t_in, force):  # pragma: no cover - compiled
    """The hold test's in-plane push (fx, fy) [N] at time ``t_in`` [s] into the test, and
    whether the test is over: push k (k x 45 deg) for ``PUSH_S``, zeros for ``SETTLE_S``."""
    k = int(t_in // (PUSH_S + SETTLE_S))
    if k >= N_PUSHES:
        return 0.0, 0.0, True
    if t_in - k * (PUSH_S + SETTLE_S) >= PUSH_S:
        return 0.0, 0.0, False
    a = k * math.pi / 4
    return force * math.cos(a), force * math.sin(a), False


def push(t_in: float, force: float) -> np.ndarray | None:
    """:func:`push_xy` as an array (2,) [N], None once the test is over."""
    fx, fy, over = push_xy(float(t_in), float(force))
    return None if over else np.array([fx, fy])


def slide_without_arm(xml: str, force: float, *, duration: float = PUSH_S) -> float:
    """Displacement [m] of the cylinder pushed along +x by ``force`` [N] for ``duration``
    [s] with the arm's collisions off (the table's friction alone resists); NaN where
    MuJoCo's simulation went unstable."""
    model = mujoco.MjModel.from_xml_string(xml)
    ix = arm_index(model)
    model.geom_contype[ix.arm_geoms] = 0
    model.geom_conaffinity[ix.arm_geoms] = 0
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_forward(model, data)
    b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "cylinder")
    p0 = data.xpos[b][:2].copy()
    # Steps while MuJoCo's clock is short of ``duration``, at most as many as that takes
    # (MuJoCo resets data.time where the simulation goes unstable, so the clock alone
    # might never get there); unstable: NaN (a failure).
    for _ in range(int(math.ceil(duration / model.opt.timestep)) + 2):
        if not data.time < duration:
            break
        data.xfrc_applied[b, :2] = (force, 0.0)
        mujoco.mj_step(model, data)
    if data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0:
        return math.nan
    return float(np.linalg.norm(data.xpos[b][:2] - p0))


# the grip test's state, a float array (GripTest.state; a slice of the grasp hook's state):
# ramps done, the ramp's start time [s] and centre (x, y) [m] (nan: none under way), the
# end of the settling [s] (nan: none), the table's friction limit [N], the grip per
# direction [N] (nan until measured) and 1.0 where the ramp reached GRIP_MAX_NET
GRIP_K, GRIP_T0, GRIP_REF, GRIP_SETTLE, GRIP_FL, GRIP_NET = 0, 1, 2, 4, 5, 6
GRIP_CAP = GRIP_NET + N_PUSHES
GRIP_SIZE = GRIP_CAP + N_PUSHES


def grip_state(friction_limit: float) -> np.ndarray:
    """A grip test's state before its first ramp."""
    g = np.full(GRIP_SIZE, np.nan)
    g[GRIP_K], g[GRIP_FL] = 0.0, friction_limit
    g[GRIP_CAP:] = 0.0
    return g


@njit(cache=True)
def grip_step(t, cx, cy, g, write):  # pragma: no cover - compiled
    """One control step of the grip test at time t [s], the cylinder's centre at (cx, cy)
    [m]: the push (fx, fy) [N] and whether a ramp ends here. A ramp starts where none is
    under way (after the settling), grows at ``RAMP_RATE`` from the friction limit, and
    ends where the cylinder has slipped ``GRIP_SLIP_M`` from where it began or the net
    push reaches ``GRIP_MAX_NET``; its net push is recorded and the cylinder settles
    ``GRIP_SETTLE_S``. The state ``g`` changes only with ``write``."""
    k = int(g[GRIP_K])
    if k >= N_PUSHES:
        return 0.0, 0.0, False
    settle = g[GRIP_SETTLE]
    if settle == settle and t < settle:
        return 0.0, 0.0, False
    t0, rx, ry = g[GRIP_T0], g[GRIP_REF], g[GRIP_REF + 1]
    if t0 != t0:
        t0, rx, ry = t, cx, cy
    net = RAMP_RATE * (t - t0)
    slipped = planar_distance_xy(cx, cy, rx, ry) > GRIP_SLIP_M
    ended = slipped or net >= GRIP_MAX_NET
    if write:
        g[GRIP_SETTLE] = math.nan
        if ended:
            g[GRIP_NET + k] = min(net, GRIP_MAX_NET)
            g[GRIP_CAP + k] = 0.0 if slipped else 1.0
            g[GRIP_K] = k + 1
            g[GRIP_T0] = math.nan
            g[GRIP_SETTLE] = t + GRIP_SETTLE_S
        else:
            g[GRIP_T0], g[GRIP_REF], g[GRIP_REF + 1] = t0, rx, ry
    if ended:
        return 0.0, 0.0, True
    a = k * math.pi / 4
    f = g[GRIP_FL] + net
    return f * math.cos(a), f * math.sin(a), False


class GripTest:
    """The grip test's schedule and record, a face over its state array
    (:func:`grip_step`): call :meth:`step` once per control step.

    Attributes:
        state: the state array (its own, or a slice of the grasp hook's state).
        grip_net_N: (8,) largest net force [N] held within ``GRIP_SLIP_M`` per direction
            (k x 45 deg), NaN until measured. capped: (8,) bool, True where the ramp
            reached ``GRIP_MAX_NET`` without a slip (the grip is at least that).
    """

    def __init__(self, friction_limit: float, state: np.ndarray | None = None) -> None:
        g = grip_state(friction_limit)
        if state is not None:
            state[:] = g
        self.state = g if state is None else state

    @property
    def friction_limit(self) -> float:
        """The table's friction limit mu m g [N] the ramps start from."""
        return float(self.state[GRIP_FL])

    @property
    def k(self) -> int:
        """Ramps done."""
        return int(self.state[GRIP_K])

    @property
    def grip_net_N(self) -> np.ndarray:
        return self.state[GRIP_NET:GRIP_CAP]

    @property
    def capped(self) -> np.ndarray:
        return self.state[GRIP_CAP:GRIP_SIZE] != 0.0

    @property
    def done(self) -> bool:
        return self.k >= N_PUSHES

    def step(self, t: float, center: np.ndarray) -> np.ndarray:
        """The in-plane push (2,) [N] at time ``t`` [s] for cylinder centre ``center`` (2,)."""
        fx, fy, _ = grip_step(float(t), float(center[0]), float(center[1]), self.state, True)
        return np.array([fx, fy])
