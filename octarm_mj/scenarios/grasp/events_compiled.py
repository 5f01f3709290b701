"""The grasp's event hook for the loop's compiled stretches (:mod:`octarm_mj.plant.mujoco.stretches`).

:func:`grasp_row` does, for one control step, what :class:`~octarm_mj.scenarios.grasp.events.
GraspEvents` does between its transitions: read the arm-cylinder contacts (straight from
``mjData``, :mod:`octarm_mj.plant.mujoco.mjraw`), keep the largest penetration, the contact window and
the contact force, the cylinder's displacement before the wrap and in the hold test, and
apply the hold test's pushes and the grip test's ramps, and take the hold test's wrap
angle every 10th call. Where the hook has more to do (the first call, the contact that
starts the wrap, the end of the wrap, every 10th call in the hold test while the centre
feedback steers the held point, the end of a push schedule, a grip ramp starting or
ending, more contacts than its buffers take), it changes nothing and hands the step back
to the Python hook. The arithmetic is the hook's, in its order, so a run's log and its
event record are the same either way (``tests/plant/test_loop.py``).

The hook's state travels as one float array (:data:`STATE_SIZE`; indices below).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from octarm_mj.model.linalg3 import pairwise_sum
from octarm_mj.plant.mujoco.mjraw import raw_arm_contacts
from octarm_mj.scenarios.grasp.contact import FORCE_MIN, window_add, window_wrap_deg
from octarm_mj.scenarios.grasp.hold import (
    GRIP_MAX_NET,
    GRIP_SLIP_M,
    N_PUSHES,
    PUSH_S,
    RAMP_RATE,
    SETTLE_S,
    planar_distance_xy,
)

__all__ = ["HOLD_EVERY", "STATE_SIZE", "GraspRowArrays", "grasp_hook", "grasp_row"]

HOLD_EVERY = 10  # in the hold test, every this many calls: the wrap angle and (in Python) the centre feedback

# indices into the state array (nan: "None" of the Python hook)
PHASE, SWITCH_AT, T_WRAP_END, T_HOLD0, FORCE, OBJ0, REF = 0, 1, 2, 3, 4, 5, 7
MAX_PEN, MOVED, HOLD_MAX, K, NCF = 9, 10, 11, 12, 13
G_K, G_T0, G_REF, G_SETTLE, G_FL = 14, 15, 16, 18, 19
WRAP_MIN, STEER = 20, 21  # the hold test's smallest wrap angle [deg]; 1: the centre feedback steers
STATE_SIZE = 22


@njit(cache=True)
def grasp_row(
    t, st, ncon, cptr, eptr, lay, cid, mask, elliptic, spos, sf, sidx,
    wpos, wf, wcnt, wmeta, cf, xpos, xfrc, cyl,
):  # fmt: skip  # pragma: no cover - compiled
    """One call of the grasp hook at MuJoCo time t [s]; returns True (and changes
    nothing) where the Python hook must make it."""
    ph = int(st[PHASE])
    if ph > 3 or st[OBJ0] != st[OBJ0] or ncon[0] > spos.shape[0]:
        return True
    m, dmin = raw_arm_contacts(ncon, cptr, eptr, lay, cid, mask, elliptic, spos, sf)
    if m > wf.shape[1] or m > 128 or int(st[NCF]) >= cf.shape[0]:
        return True
    k_new = int(st[K]) + 1
    cx, cy = xpos[cyl, 0], xpos[cyl, 1]
    fx, fy = 0.0, 0.0
    apply = False
    wrap_now = False
    if ph == 0:
        hit = (m > 0) if st[SWITCH_AT] != st[SWITCH_AT] else (t >= st[SWITCH_AT] - 1e-9)
        if hit:
            return True
    elif ph == 1:
        if st[T_WRAP_END] == st[T_WRAP_END] and t >= st[T_WRAP_END]:
            return True
    elif ph == 2:
        wrap_now = k_new % HOLD_EVERY == 0
        if wrap_now and st[STEER] != 0.0:
            return True  # (the centre feedback steers the held point: Python's)
        t_in = t - st[T_HOLD0]
        kk = int(t_in // (PUSH_S + SETTLE_S))
        if kk >= N_PUSHES:
            return True
        if not (t_in - kk * (PUSH_S + SETTLE_S) >= PUSH_S):
            a = kk * math.pi / 4
            fx, fy = st[FORCE] * math.cos(a), st[FORCE] * math.sin(a)
        apply = True
    else:
        gk = int(st[G_K])
        if gk >= N_PUSHES:
            return True
        if st[G_SETTLE] == st[G_SETTLE]:
            if not (t < st[G_SETTLE]):
                return True
        else:
            if st[G_T0] != st[G_T0]:
                return True
            net = RAMP_RATE * (t - st[G_T0])
            slipped = planar_distance_xy(cx, cy, st[G_REF], st[G_REF + 1]) > GRIP_SLIP_M
            if slipped or net >= GRIP_MAX_NET:
                return True
            a = gk * math.pi / 4
            fx, fy = (st[G_FL] + net) * math.cos(a), (st[G_FL] + net) * math.sin(a)
        apply = True
    if m:
        st[MAX_PEN] = max(st[MAX_PEN], -dmin)
    window_add(wpos, wf, wcnt, wmeta, spos, sf, m)
    cf[int(st[NCF])] = pairwise_sum(sf, sidx[:m])
    st[NCF] += 1.0
    st[K] = k_new
    if ph == 0:
        st[MOVED] = max(st[MOVED], planar_distance_xy(cx, cy, st[OBJ0], st[OBJ0 + 1]))
    elif ph == 2:
        st[HOLD_MAX] = max(st[HOLD_MAX], planar_distance_xy(cx, cy, st[REF], st[REF + 1]))
        if wrap_now:
            st[WRAP_MIN] = min(st[WRAP_MIN], window_wrap_deg(cx, cy, wpos, wf, wcnt, wmeta, FORCE_MIN))
    if apply:
        for j in range(6):
            xfrc[cyl, j] = 0.0
        xfrc[cyl, 0] = fx
        xfrc[cyl, 1] = fy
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
