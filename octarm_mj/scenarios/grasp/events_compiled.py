"""The grasp's per-step work, compiled: the one implementation of what
:class:`~octarm_mj.scenarios.grasp.events.GraspEvents` does at every control step.

A step is three kernels on the hook's state (one float array, :data:`STATE_SIZE`, indices
below; nan stands for "none"):

* :func:`grasp_due` says what the step leaves to Python (bit flags ``DUE_*``): the contact
  that starts the wrap, the end of the wrap, the centre feedback's update (every
  :data:`HOLD_EVERY` steps while it steers the held point), the end of the pushes, the
  end of the grip test's last ramp. It changes nothing.
* :func:`grasp_book`, every step in every phase: the largest penetration, the contact
  window, the contact force's record and the step count.
* :func:`grasp_phase_step`, the grasp's phases: the object's first position, its
  displacement during the approach and the hold test, the hold test's wrap angle (every
  :data:`HOLD_EVERY` steps) and pushes, the grip test's ramps
  (:func:`~octarm_mj.scenarios.grasp.hold.grip_step`).

``GraspEvents.__call__`` runs the three on every step it takes in Python and then makes
the transitions the flags name. :func:`grasp_row` is the same step inside the loop's
compiled stretches (:mod:`octarm_mj.plant.mujoco.stretches`), reading MuJoCo's contacts
straight from ``mjData`` (:mod:`octarm_mj.plant.mujoco.mjraw`): where a flag is due, or the
buffers are too small, it changes nothing and hands the step back to Python.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from octarm_mj.model.linalg3 import pairwise_sum
from octarm_mj.plant.mujoco.mjraw import raw_arm_contacts
from octarm_mj.scenarios.grasp.contact import FORCE_MIN, window_add, window_wrap_deg
from octarm_mj.scenarios.grasp.hold import GRIP_K, GRIP_SIZE, N_PUSHES, grip_step, planar_distance_xy, push_xy

__all__ = [
    "DUE_END_WRAP",
    "DUE_GRIP_OVER",
    "DUE_NOT_OURS",
    "DUE_PUSHES_OVER",
    "DUE_START_WRAP",
    "DUE_STEER",
    "HOLD_EVERY",
    "STATE_SIZE",
    "GraspRowArrays",
    "grasp_book",
    "grasp_due",
    "grasp_hook",
    "grasp_phase_step",
    "grasp_row",
]

HOLD_EVERY = 10  # in the hold and grip tests, every this many steps: the wrap angle, the centre feedback

APPROACH, WRAP, HOLD, GRIP = 0, 1, 2, 3  # the grasp's phases (events.PHASES)

# indices into the state array
PHASE, SWITCH_AT, T_WRAP_END, T_HOLD0, FORCE, OBJ0, REF = 0, 1, 2, 3, 4, 5, 7
MAX_PEN, MOVED, HOLD_MAX, K, NCF = 9, 10, 11, 12, 13
WRAP_MIN, STEER = 14, 15  # the hold test's smallest wrap angle [deg]; 1: the centre feedback steers
GRIP0 = 16  # the grip test's state (hold.GRIP_*) from here
STATE_SIZE = GRIP0 + GRIP_SIZE

# what a step leaves to Python (grasp_due)
DUE_START_WRAP, DUE_END_WRAP, DUE_STEER, DUE_PUSHES_OVER, DUE_GRIP_OVER, DUE_NOT_OURS = 1, 2, 4, 8, 16, 32


@njit(cache=True)
def grasp_due(t, st, m, cx, cy):  # pragma: no cover - compiled
    """The transitions due at MuJoCo time t [s] with m arm-cylinder contacts and the
    cylinder at (cx, cy) [m] (``DUE_*`` flags; 0: none). ``DUE_NOT_OURS``: a phase after
    the grasp's (done, or a subclass's)."""
    ph = int(st[PHASE])
    if ph > GRIP:
        return DUE_NOT_OURS
    if ph == APPROACH:
        hit = (m > 0) if st[SWITCH_AT] != st[SWITCH_AT] else (t >= st[SWITCH_AT] - 1e-9)
        return DUE_START_WRAP if hit else 0
    if ph == WRAP:
        return DUE_END_WRAP if (st[T_WRAP_END] == st[T_WRAP_END] and t >= st[T_WRAP_END]) else 0
    due = DUE_STEER if ((int(st[K]) + 1) % HOLD_EVERY == 0 and st[STEER] != 0.0) else 0
    if ph == HOLD:
        _, _, over = push_xy(t - st[T_HOLD0], st[FORCE])
        return due | (DUE_PUSHES_OVER if over else 0)
    g = st[GRIP0:]
    _, _, ended = grip_step(t, cx, cy, g, False)
    return due | (DUE_GRIP_OVER if ended and int(g[GRIP_K]) == N_PUSHES - 1 else 0)


@njit(cache=True)
def grasp_book(st, m, dmin, spos, sf, sidx, wpos, wf, wcnt, wmeta, cf):  # pragma: no cover - compiled
    """A step's record in any phase: m contacts at spos[:m] with normal forces sf[:m] [N]
    (dmin the smallest signed distance [m]) into the largest penetration, the contact
    window and the contact force's record cf; the step count. cf has room at st[NCF],
    the window at least m per slot, sidx at least m indices 0, 1, ..."""
    if m:
        st[MAX_PEN] = max(st[MAX_PEN], -dmin)
    window_add(wpos, wf, wcnt, wmeta, spos, sf, m)
    cf[int(st[NCF])] = pairwise_sum(sf, sidx[:m])
    st[NCF] += 1.0
    st[K] += 1.0


@njit(cache=True)
def grasp_phase_step(t, st, cx, cy, wpos, wf, wcnt, wmeta, xfrc, cyl):  # pragma: no cover - compiled
    """The grasp phases' work at MuJoCo time t [s] after :func:`grasp_book`, the cylinder
    (body ``cyl`` of ``xfrc``, MuJoCo's xfrc_applied) at (cx, cy) [m]."""
    if st[OBJ0] != st[OBJ0]:
        st[OBJ0], st[OBJ0 + 1] = cx, cy
    ph = int(st[PHASE])
    if ph == APPROACH:
        st[MOVED] = max(st[MOVED], planar_distance_xy(cx, cy, st[OBJ0], st[OBJ0 + 1]))
        return
    if ph == HOLD:
        st[HOLD_MAX] = max(st[HOLD_MAX], planar_distance_xy(cx, cy, st[REF], st[REF + 1]))
        if int(st[K]) % HOLD_EVERY == 0:
            st[WRAP_MIN] = min(st[WRAP_MIN], window_wrap_deg(cx, cy, wpos, wf, wcnt, wmeta, FORCE_MIN))
        fx, fy, _ = push_xy(t - st[T_HOLD0], st[FORCE])
    elif ph == GRIP:
        fx, fy, _ = grip_step(t, cx, cy, st[GRIP0:], True)
    else:
        return
    for j in range(6):
        xfrc[cyl, j] = 0.0
    xfrc[cyl, 0] = fx
    xfrc[cyl, 1] = fy


@njit(cache=True)
def grasp_row(
    t, st, ncon, cptr, eptr, lay, cid, mask, elliptic, spos, sf, sidx,
    wpos, wf, wcnt, wmeta, cf, xpos, xfrc, cyl,
):  # fmt: skip  # pragma: no cover - compiled
    """One step of the grasp hook inside a compiled stretch, at MuJoCo time t [s]; returns
    True (and changes nothing) where the step is Python's."""
    if ncon[0] > spos.shape[0] or int(st[NCF]) >= cf.shape[0]:
        return True
    m, dmin = raw_arm_contacts(ncon, cptr, eptr, lay, cid, mask, elliptic, spos, sf)
    if m > wf.shape[1]:
        return True
    cx, cy = xpos[cyl, 0], xpos[cyl, 1]
    if grasp_due(t, st, m, cx, cy):
        return True
    grasp_book(st, m, dmin, spos, sf, sidx, wpos, wf, wcnt, wmeta, cf)
    grasp_phase_step(t, st, cx, cy, wpos, wf, wcnt, wmeta, xfrc, cyl)
    return False


class GraspRowArrays(NamedTuple):
    """What :func:`grasp_row` reads and writes: the hook's state (:data:`STATE_SIZE`),
    MuJoCo's contacts as :class:`~octarm_mj.plant.mujoco.mjraw.RawContacts` reads them
    (ncon, the contact and efc_force pointers, the layout), the arm-cylinder filter (the
    cylinder's geom, the arm's geom mask, elliptic cones), the contacts' buffers (points,
    forces, indices), the contact window, the contact force's record, and MuJoCo's xpos
    and xfrc_applied with the cylinder's body."""

    st: np.ndarray
    ncon: np.ndarray
    cptr: np.ndarray
    eptr: np.ndarray
    lay: np.ndarray
    cid: int
    mask: np.ndarray
    elliptic: bool
    spos: np.ndarray
    sf: np.ndarray
    sidx: np.ndarray
    wpos: np.ndarray
    wf: np.ndarray
    wcnt: np.ndarray
    wmeta: np.ndarray
    cf: np.ndarray
    xpos: np.ndarray
    xfrc: np.ndarray
    cyl: int


@njit(cache=True)
def grasp_hook(t, a):  # pragma: no cover - compiled
    """:func:`grasp_row` on its :class:`GraspRowArrays`: the grasp's per-row hook of the
    MuJoCo loop's compiled stretches (a :class:`~octarm_mj.plant.mujoco.stretches.CompiledHook`)."""
    return grasp_row(
        t, a.st, a.ncon, a.cptr, a.eptr, a.lay, a.cid, a.mask, a.elliptic, a.spos, a.sf, a.sidx,
        a.wpos, a.wf, a.wcnt, a.wmeta, a.cf, a.xpos, a.xfrc, a.cyl,
    )  # fmt: skip
